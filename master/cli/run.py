"""``dpcosim run case1|case2|case3|PATH.toml [--out DIR] [--stop-time T]
[--algorithm gauss-seidel|jacobi] [--seed N]``: run one scenario through
the FMUs (built into ``--fmus`` if missing or stale) and write its run
folder (timeseries.csv, summary.json, plots)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from master.engine.execution import ALGORITHMS, SimulationError
from master.system.scenario import (
    INTERPRETATIONS,
    ScenarioError,
    load_scenario,
    params_from_options,
)
from master.system.ssd import SsdError


def add_arguments(p):
    p.add_argument("scenario", help="case1 | case2 | case3 | PATH.toml")
    p.add_argument("--out", type=Path, default=None, help="run folder (default results/<scenario>)")
    p.add_argument("--stop-time", type=float, default=None, help="simulate only up to T s (default: the scenario's duration)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel", help="co-simulation algorithm")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--interpretation", choices=INTERPRETATIONS, default=None,
                   help="Table 1 sea state: froude (scaled to 1:30) or unscaled (default: the scenario's)")
    p.add_argument("--system", default=None, help="a .ssd file or a controller name (dtvsc, pid)")
    p.add_argument("--fmus", type=Path, default=None,
                   help="folder with built FMUs, used as they are: nothing is built or written there, a missing "
                        "FMU is an error (default build/fmus, built and rebuilt when stale)")
    p.add_argument("--param", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="FMI parameter override, repeatable (e.g. plant.thr.slew=10)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the run to the wall clock (monotonic, drift-free; overruns and jitter go into "
                        "summary.json under 'realtime'); without it the run goes as fast as it can")
    p.add_argument("--rtf", type=float, default=1.0,
                   help="with --realtime: simulated seconds per wall-clock second (default 1)")
    p.add_argument("--priority", default=None, choices=["fifo", "nice"],
                   help="with --realtime: ask for SCHED_FIFO or a lower nice value (better jitter, may be refused)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--seeds", type=int, default=1,
                   help="also run seeds s..s+N-1 and print the ISE spread (master/studies/seeds.py; default 1)")


def given_fmus_system(sc, fmu_dir: Path, system, out: Path):
    """The system to run from a folder of FMUs the user gave (``--fmus``),
    which is input only: nothing is built or written there.

    If the folder holds the .ssd that ``system`` selects (``dpcosim build``
    writes them beside the FMUs), that is the system (its FMUs are checked when
    it is loaded). If it does not, the paper system (with the selected
    controller) is written into the run folder ``out``, pointing at the FMUs
    in ``fmu_dir``. A missing FMU raises FileNotFoundError naming it."""
    from master.studies.runner import system_path
    from master.system import paper_system as paper
    from master.system.ssd import load_ssd
    from master.system.ssd_writer import write_ssd

    fmu_dir = Path(fmu_dir)
    if not fmu_dir.is_dir():
        raise FileNotFoundError(f"{fmu_dir} is not a folder")
    sel = system if system is not None else sc.system
    path = system_path(sc, fmu_dir, system)
    if path.is_file():
        load_ssd(path)  # SsdError naming a missing FMU or a bad connector, before anything runs
        return system
    if sel is not None and str(sel) not in paper.CONTROLLER_FMUS:
        raise FileNotFoundError(f"system {sel}: {path} does not exist")
    comps = dict(paper.PAPER_COMPONENTS)
    comps[paper.CONTROLLER] = paper.CONTROLLER_FMUS[str(sel) if sel is not None else "dtvsc"]
    missing = [f for f in comps.values() if not (fmu_dir / f).is_file()]
    if missing:
        raise FileNotFoundError(f"missing FMU{'s' if len(missing) > 1 else ''} {', '.join(missing)} (this folder is "
                                f"used as it is; build with 'dpcosim build --out {fmu_dir}', or omit --fmus)")
    out.mkdir(parents=True, exist_ok=True)
    return write_ssd(out / path.name, {c: str((fmu_dir / f).resolve()) for c, f in comps.items()})


def main(args) -> int:
    from master.studies.runner import DEFAULT_FMU_DIR, ensure_built, run_scenario

    try:
        sc = load_scenario(args.scenario)
        sc = sc.with_overrides(parameters=params_from_options(args.param))
    except (ScenarioError, ValueError) as e:
        print(f"dpcosim run: scenario refused: {e}", file=sys.stderr)
        return 2
    out = args.out or Path("results") / sc.name
    system = args.system
    if args.fmus is None:
        fmu_dir = ensure_built(DEFAULT_FMU_DIR, quiet=args.quiet)
    else:
        fmu_dir = args.fmus
        try:
            system = given_fmus_system(sc, fmu_dir, system, out)
        except (FileNotFoundError, SsdError) as e:
            print(f"dpcosim run: --fmus {fmu_dir}: {e}", file=sys.stderr)
            return 2
    pacer = None
    if args.realtime:
        from master.engine.realtime import RealTimePacer

        try:
            pacer = RealTimePacer(rtf=args.rtf, priority=args.priority)
        except ValueError as e:
            print(f"dpcosim run: --rtf refused: {e}", file=sys.stderr)
            return 2
    elif args.rtf != 1.0 or args.priority:
        print("dpcosim run: --rtf and --priority need --realtime", file=sys.stderr)
        return 2
    try:
        s = run_scenario(sc, out, fmu_dir=fmu_dir, system=system, algorithm=args.algorithm,
                         stop_time=args.stop_time, seed=args.seed, interpretation=args.interpretation,
                         progress=not args.quiet, plots=not args.no_plots, pacer=pacer)
    except (ScenarioError, SsdError, ValueError) as e:
        print(f"dpcosim run: refused: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"dpcosim run: {e}\nwhat was recorded up to t = {e.time:g} s is in {out}", file=sys.stderr)
        return 1
    ise = s["ise"] or {}
    tr = s["ise_trajectory"] or {}
    print(f"{sc.name}: {sc.description}")
    print(f"  interpretation {s['interpretation']}, seed {s['seed']}, algorithm {s['algorithm']}, "
          f"wall {s['wall_time_s']:.1f} s")
    if ise:
        print(f"  ISE vs setpoint  : n {ise['n']:.4g} m2, e {ise['e']:.4g} m2, psi {ise['psi']:.4g} deg2")
    if tr:
        print(f"  ISE vs trajectory: n {tr['n']:.4g} m2, e {tr['e']:.4g} m2, psi {tr['psi']:.4g} deg2")
    if args.seeds > 1:  # ISE spread over N seeds (master/studies/seeds.py, docs/ROBUSTNESS.md)
        from master.studies.seeds import format_stats, run_seeds

        sp = run_seeds(sc, args.seeds, out / "seeds", fmu_dir, stop_time=args.stop_time, base_seed=s["seed"],
                       known={s["seed"]: s["ise"]}, system=system, algorithm=args.algorithm,
                       interpretation=args.interpretation)
        (out / "seeds.json").write_text(json.dumps(sp, indent=2))
        print("\n".join(format_stats(sc.name, sp)))
    rt = s.get("realtime")
    if rt:
        print("  real time: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in rt.items() if not isinstance(v, (dict, list))))
    print(f"  run folder: {out}")
    return 0
