"""``dpcosim paper [--out DIR] [--controller NAME]``: the paper's three cases.

Builds the FMUs (into ``OUT/fmus``, if missing or stale), runs Cases 1-3
(2000 s each) through them via FMI under BOTH readings of Table 1 (sea state
Froude-scaled to 1:30, the tank's, set beside the Exp column; and unscaled, set
beside the Sim column), then the other readings of the paper's text
(``--readings``, one choice changed each, master/studies/paper.py READINGS),
prints our ISE beside the paper's Table 3 and the readings table, and writes:

* ``OUT/table3.json``: ``{"case1": {"n", "e", "psi"}, ...}`` for the
  interpretation set beside the paper (default ``unscaled``, see ``--beside``)
  and the ISE variant against the step setpoint;
* ``OUT/table3_all.json``: every interpretation, reading and ISE variant;
* ``OUT/table3.md``: the same as markdown tables;
* ``OUT/<interpretation>/<case>/``, ``OUT/readings/<reading>/<case>/``: each run folder (timeseries.csv,
  summary.json, plots); ``OUT/fig3_case1_*.png`` and ``OUT/fig4_case3_*.png``
  copy the plots that correspond to the paper's Figures 3 and 4 (path, heading,
  and a zoom on each move and turn, ``*_zoom_<k>.png``).
"""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from master.cli.options import count, positive_seconds
from master.studies.paper import READINGS, CASES, markdown, print_readings, print_table, run_all, run_readings, tables
from master.system.scenario import INTERPRETATIONS, params_from_options


def add_arguments(p):
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder (default results/paper)")
    p.add_argument("--controller", default="dtvsc",
                   help="controller: dtvsc (the paper's), pid (dp_pid FMU) or a PATH.ssd with the same interface")
    p.add_argument("--beside", choices=INTERPRETATIONS, default="unscaled",
                   help="Table 1 interpretation set beside the paper's Table 3 Sim column (default unscaled: the "
                        "paper's simulations could use Table 1 as printed; the tank's sea is the Froude-scaled one)")
    p.add_argument("--interpretations", nargs="+", choices=INTERPRETATIONS, default=list(INTERPRETATIONS),
                   help="interpretations to run (default both)")
    p.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    p.add_argument("--stop-time", type=positive_seconds, default=None, help="shorten every case (s; for quick checks)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    p.add_argument("--jobs", type=count, default=min(2, os.cpu_count() or 1), help="parallel runs (processes)")
    p.add_argument("--fmus", type=Path, default=None, help="folder with built FMUs, used as they are (default OUT/fmus, rebuilt when stale)")
    p.add_argument("--seeds", type=count, default=1,
                   help="also run seeds 1..N of each case (interpretation --beside) and report the ISE spread "
                        "(master/studies/seeds.py; default 1)")
    p.add_argument("--wave-model", choices=("identified", "true-peak", "both"), default="both",
                   help="filter wave model (4): identified in the loop from the scenario's first guess (the "
                        "paper's Sec. 2.2, the cases' default), the sea's true peak, or both (default; the "
                        "true-peak reading is run for --beside only)")
    p.add_argument("--readings", nargs="*", choices=list(READINGS), default=list(READINGS), metavar="READING",
                   help="other readings of the paper, one choice changed each, run under the Sim sea (default all: "
                        + ", ".join(READINGS) + "; none with an empty list)")
    p.add_argument("--param", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="FMI parameter override for every case, repeatable (e.g. plant.thr.slew=10)")


def main(args) -> int:
    params_from_options(args.param)  # a malformed --param: one line, before anything runs
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    interps = list(dict.fromkeys(([args.beside] if args.beside in args.interpretations else []) + args.interpretations))
    t0 = time.perf_counter()
    first = "true-peak" if args.wave_model == "true-peak" else "identified"
    res = run_all(out, controller=args.controller, interpretations=interps, cases=args.cases,
                  stop_time=args.stop_time, algorithm=args.algorithm, jobs=args.jobs, fmu_dir=args.fmus,
                  parameters=params_from_options(args.param), wave_model=first)
    beside = args.beside if args.beside in res else interps[0]
    t3, allt, _ = tables(res, beside)
    allt["wave_model"] = first
    res_tp = None
    if args.wave_model == "both":  # the other reading: the filter handed the sea's true peak, no identification
        res_tp = run_all(out, controller=args.controller, interpretations=[beside], cases=args.cases,
                         stop_time=args.stop_time, algorithm=args.algorithm, jobs=args.jobs, fmu_dir=args.fmus,
                         parameters=params_from_options(args.param), wave_model="true-peak")
        allt["ours_true_peak"] = {beside: {c: {"setpoint": r["ise"], "trajectory": r["ise_trajectory"]}
                                           for c, r in res_tp[beside].items()}}
    overrides = params_from_options(args.param)
    if args.readings and args.controller == "dtvsc":  # one choice changed per reading (master/studies/paper.py)
        rr = run_readings(out, readings=args.readings, cases=args.cases, stop_time=args.stop_time,
                          algorithm=args.algorithm, jobs=args.jobs, fmu_dir=args.fmus, parameters=overrides or None,
                          wave_model=first)
        allt["readings"] = {r: {c: {"setpoint": s["ise"], "trajectory": s["ise_trajectory"]} for c, s in cs.items()}
                            for r, cs in rr.items()}
    allt["parameter_overrides"] = overrides
    allt["controller"] = args.controller
    md = markdown(allt)  # table3.md from exactly what table3_all.json holds
    dest = out if args.controller == "dtvsc" else out / Path(args.controller).stem
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "table3.json").write_text(json.dumps(t3, indent=2))
    (dest / "table3_all.json").write_text(json.dumps(allt, indent=2))
    (dest / "table3.md").write_text(md)
    for c, fig in (("case1", "fig3"), ("case3", "fig4")):
        run = dest / beside / c
        zooms = sorted(p.stem for p in run.glob("zoom_*.png")) if run.is_dir() else []
        for name in ("path_ne", "heading", *zooms):
            if (run / f"{name}.png").is_file():
                shutil.copyfile(run / f"{name}.png", dest / f"{fig}_{c}_{name}.png")
    print_table(res, beside)
    print_readings(allt)
    if res_tp is not None:
        print("\nWith the filter handed the true sea peak (identification off):")
        print_table(res_tp, beside)
    if args.seeds > 1:  # ISE spread over N seeds (master/studies/seeds.py, docs/ROBUSTNESS.md)
        from master.studies.seeds import format_stats, run_seeds

        spread = {}
        for c in args.cases:
            s1 = res[beside][c]
            spread[c] = run_seeds(c, args.seeds, dest / "seeds" / c, args.fmus or out / "fmus",
                                  stop_time=args.stop_time, base_seed=s1["seed"], known={s1["seed"]: s1["ise"]},
                                  jobs=args.jobs, system=args.controller, algorithm=args.algorithm,
                                  interpretation=beside, parameters=overrides or None)
            print("\n".join(format_stats(c, spread[c])))
        (dest / "table3_seeds.json").write_text(json.dumps(spread, indent=2))
    print(f"\nwrote {dest / 'table3.json'}, {dest / 'table3.md'} and the run folders under {dest} "
          f"({time.perf_counter() - t0:.0f} s)")
    if args.controller != "dtvsc":  # both controllers' ISE side by side
        from master.studies.compare import compare_with_dtvsc

        compare_with_dtvsc(args, out, res, interps)
    return 0
