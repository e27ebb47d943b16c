"""DP capability analysis after DNV-ST-0111: Level 1 (the standard's static method) beside a
time-domain analysis in the manner of its Level 3, on Dask.

For each environment direction (the direction the coincident wind, waves and current come
FROM, relative to the bow, clockwise: 0 head, 90 starboard beam, 180 astern) and each case
(intact, every single thruster lost, the spec's groups and failure scenarios):

* Level 1 (:mod:`.level1`): the standard's load formulas x 1.25 against the effective thrust,
  the DP capability number from the lowest condition up, the limiting wind, the summary
  numbers DP capability-L1(A, B, C, D);
* the time domain (:mod:`.run`, :mod:`.search`): the highest DP number at which the vessel, with
  its filter and controller, keeps position and heading within the acceptance criteria in every
  one of ``seeds`` runs of the standard's 3 h, for the intact vessel and its worst single failure.

Modules: :mod:`.spec` (the spec, checked before anything runs), :mod:`.level1` (the standard's
Level 1), :mod:`.run` (one run on a worker: scenario, criteria, record), :mod:`.search` (trials,
verdicts, the search over numbers), :mod:`.execute` (checks against the FMUs, Dask, the stored
runs), :mod:`.report` (capability.json and .md), :mod:`.plots` (the figures).
"""
from __future__ import annotations

from master.studies.capability.execute import run_analysis
from master.studies.capability.plots import plot_footprints, plot_polar
from master.studies.capability.report import markdown, publish, summarise, write_outputs
from master.studies.capability.run import CriteriaBreach, CriteriaObserver, run_capability_task, run_key, run_raw
from master.studies.capability.search import Search, Trial
from master.studies.capability.spec import (DEFAULT_CRITERIA, DEFAULT_SPEC, CapabilityError, Criteria, Spec,
                                            load_spec, parse_spec)

__all__ = ["Spec", "Criteria", "CapabilityError", "CriteriaBreach", "CriteriaObserver", "Search", "Trial",
           "load_spec", "parse_spec", "run_raw", "run_capability_task", "run_analysis", "summarise", "markdown",
           "plot_polar", "plot_footprints", "write_outputs", "publish", "run_key", "DEFAULT_SPEC", "DEFAULT_CRITERIA"]
