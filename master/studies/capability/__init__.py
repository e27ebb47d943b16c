"""Time-domain DP capability analysis (DNV-ST-0111 Level 3 style), on Dask.

For each environment direction (the direction the collinear wind, waves and current
come FROM, relative to the bow, clockwise: 0 head, 90 starboard beam, 180 astern) and
each case (intact, and every failure case of the spec), the highest DP capability
number (master.studies.dnv) at which the vessel keeps position and heading within the
acceptance criteria, then a bisection on the wind speed between that number and the
next for the limiting wind speed.

One run = the spec's base scenario (station keeping at the origin, heading 0) in the
environment of one wind speed, through the FMUs and the master
(master.studies.runner.run_scenario). Acceptance criteria (:class:`Criteria`), on the
low-frequency position and heading (the DP system does not counteract the
wave-frequency motion), from ``settle`` s on:

* footprint: |(n, e)_LF - (n, e)_ref| <= radius (m);
* heading: |psi_LF - psi_ref| <= heading (deg);
* thruster utilisation: the mean of |thrust_i| / f_max_i over the window <= utilisation
  for every working thruster.

A run stops at the first breach of the footprint or the heading (an observer raises
:class:`CriteriaBreach`); the utilisation is judged at the end. A failure case applies
its events (a fault scenario of master/scenarios/faults, e.g. ``thruster1``: lost and
announced to the filter and the controller) at ``settle``, so the transient after the
failure is part of the run.

Search (per case and direction): the DP numbers are tried from the static
(Level-1-style, master.studies.dnv.static_limit) number downwards, or upwards while
held; then ``bisection_steps`` halvings of [V_n, V_n+1]. A run's result is cached by
(case, direction, wind speed): a search never runs the same environment twice, and
every finished run is a JSON file in ``OUT/runs`` which a restarted analysis reads back
(resume). Seeds are deterministic: ``seed + direction index``, the same for every case
and wind speed of a direction (common random numbers: the cases differ by the failure only).

Runs go to a Dask cluster (a LocalCluster of ``workers`` processes by default, or the
scheduler at ``scheduler``), through the campaign machinery's worker FMU handling
(master.studies.campaign). Outputs: see :func:`write_outputs`.

Modules: :mod:`.spec` (the spec), :mod:`.run` (one run on a worker and its criteria),
:mod:`.search` (the search over DP numbers), :mod:`.execute` (Dask, resume),
:mod:`.report` (capability.json and .md), :mod:`.plots` (the figures).
"""
from __future__ import annotations

from master.studies.capability.execute import run_analysis
from master.studies.capability.plots import plot_footprints, plot_polar
from master.studies.capability.report import markdown, summarise, write_outputs
from master.studies.capability.run import CriteriaBreach, CriteriaObserver, run_capability_task, run_key, run_raw
from master.studies.capability.search import Search, static_limits
from master.studies.capability.spec import (DEFAULT_CRITERIA, DEFAULT_SPEC, CapabilityError, Criteria, Spec,
                                            load_spec, parse_spec)

__all__ = ["Spec", "Criteria", "CapabilityError", "CriteriaBreach", "CriteriaObserver", "Search", "load_spec",
           "parse_spec", "run_raw", "run_capability_task", "run_analysis", "static_limits", "summarise", "markdown",
           "plot_polar", "plot_footprints", "write_outputs", "run_key", "DEFAULT_SPEC", "DEFAULT_CRITERIA"]
