"""Studies: what is done with the engine and the system.

* :mod:`~master.studies.runner`: one scenario into a run folder (CSV, summary, plots);
* :mod:`~master.studies.paper`: the paper's three cases and Table 3;
* :mod:`~master.studies.compare`: two controllers side by side;
* :mod:`~master.studies.seeds`: the ISE spread over seeds;
* :mod:`~master.studies.faults`: the fault set and its robustness table;
* :mod:`~master.studies.metrics`: fault metrics over a run's time series;
* :mod:`~master.studies.campaign`: campaigns on local processes or Dask;
* :mod:`~master.studies.plots`: the plots of a run;
* :mod:`~master.studies.timeseries`: the one reader of a run's timeseries.csv;
* :mod:`~master.studies.wave_id_study`: wave-identification truth and the Case 2 loop (tests, benchmark).

Studies depend on :mod:`master.engine` and :mod:`master.system`, never on :mod:`master.cli`.
"""
