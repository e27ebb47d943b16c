"""The system and its files: what to run, not how.

* :mod:`~master.system.ssd`: the SSP 1.0 ``.ssd`` reader and its validation against the FMUs;
* :mod:`~master.system.ssd_writer`: ``.ssd`` and ``.ssp`` (archive) writers;
* :mod:`~master.system.osp_config`: the ``OspSystemStructure.xml`` writer (libcosim's format);
* :mod:`~master.system.ssp_names`: the formats' namespaces, shared by reader and writers;
* :mod:`~master.system.paper_system`: the paper's components, connections and step sizes;
* :mod:`~master.system.system_files`: the system files ``dpcosim build`` writes beside the FMUs;
* :mod:`~master.system.ticks`: integer-tick time (step sizes as fractions, the base step);
* :mod:`~master.system.scenario`: scenario TOML files (paper cases, faults, sea states);
* :mod:`~master.system.spec`: the checks and the one error class of every reader;
* :mod:`~master.system.build`: building the FMUs and writing the system files beside them;
* :mod:`~master.system.osp`: OSP-IS model descriptions;
* :mod:`~master.system.crosscheck`: FMI cross-check reference runs.
"""
