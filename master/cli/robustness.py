"""``dpcosim robustness [--out DIR] [--seeds N] [--stop-time T]``: the fault set.

Runs every scenario of ``master/scenarios/faults/*.toml`` (station keeping in
moderate sea with one fault each, plus the fault-free ``none``) through the
FMUs via the master, computes the fault metrics of :mod:`master.studies.metrics`
and writes into ``--out`` (default ``./robustness``):

* ``robustness.json``: per fault the metrics, their comparison with the
  fault-free run, filter/allocation indicators, the ISE spread over the seeds,
  and the thrust-capacity check (R6) of each thruster failure;
* ``robustness.md``: the same as markdown tables (the README's "Robustness" table);
* ``plots/<fault>.png``: per fault, the north-east excursion with the watch
  circle, the position and the heading error against time, each over the
  fault-free run;
* ``runs/<fault>/`` (and ``seeds/<fault>/seed_<s>/`` for ``--seeds N > 1``):
  each run folder (timeseries.csv, summary.json).

``--stop-time T`` shortens every run to T s and moves each fault to T/2
(a dropout keeps its length), for quick checks. ``--seeds N`` runs every
scenario also with the seeds s0+1..s0+N-1 and reports the ISE's mean, std,
min and max beside the single seed s0.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from master.cli.options import count, number, positive_seconds
from master.studies import metrics as R
from master.studies.faults import fault_names, print_table, run_set


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def add_arguments(p):
    p.add_argument("--out", type=Path, default=Path("robustness"), help="output folder (default ./robustness)")
    p.add_argument("--seeds", type=count, default=1, help="seeds per scenario for the ISE spread (default 1)")
    p.add_argument("--stop-time", type=positive_seconds, default=None,
                   help="shorten every run to T s, the fault moved to T/2 (default: each scenario's duration)")
    p.add_argument("--faults", nargs="+", default=None, help=f"subset of the fault set (default all: {fault_names()})")
    p.add_argument("--radius", type=number(0.0, lo_open=True, unit="m"), default=R.DEFAULT_WATCH_RADIUS,
                   help=f"watch-circle radius, m model scale (default {R.DEFAULT_WATCH_RADIUS:g})")
    p.add_argument("--heading-limit", type=number(0.0, 180.0, lo_open=True, unit="deg"),
                   default=R.DEFAULT_HEADING_LIMIT_DEG,
                   help="largest heading excursion, deg, for station to count as kept (default "
                        f"{R.DEFAULT_HEADING_LIMIT_DEG:g}: the wave-model re-identification trigger; docs/ROBUSTNESS.md)")
    p.add_argument("--jobs", type=count, default=min(2, os.cpu_count() or 1), help="parallel runs (processes)")
    p.add_argument("--fmus", type=Path, default=None, help="folder with built FMUs, used as they are (default OUT/fmus, rebuilt when stale)")
    p.add_argument("--reuse", action="store_true",
                   help="reuse run folders under OUT that already hold a finished run of the same scenario, seed "
                        "and duration (re-evaluate without re-running)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true")




def main(args) -> int:
    # a bad fault name, retiming or scenario is a SpecError: one line, exit 2 (master.cli)
    res = run_set(args.out, names=args.faults, seeds=args.seeds, stop_time=args.stop_time, radius=args.radius,
                  jobs=args.jobs, fmu_dir=args.fmus, plots=not args.no_plots, quiet=args.quiet,
                  reuse=args.reuse, heading_limit=args.heading_limit)
    print_table(res)
    print(f"\nwrote {args.out / 'robustness.md'}, {args.out / 'robustness.json'} and plots/ "
          f"({res['wall_time_s']:.0f} s)")
    failed = [n for n, e in res["faults"].items() if e.get("error")]
    if failed:
        print(f"runs that ended with an error (recorded up to the failure): {failed}", file=sys.stderr)
    return 0
