"""``dpcosim capability [SPEC.toml] [--quick] [--out DIR] [--scheduler ADDR | --workers N] [--search S]
[--publish DIR]``:
the DP capability analysis of :mod:`master.studies.capability`: DNV-ST-0111 Level 1 and the
time domain beside it; with no SPEC, CS3's default spec (master/capability/cs3.toml). Writes
capability.json, capability.md, capability.png and footprints/ into DIR; a killed analysis started
again with the same DIR resumes. ``--publish DIR`` also copies the three files there as
``<spec name>[_quick].json``, ``.md`` and ``.png`` (the published results: written by this command only)."""
from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(p) -> None:
    p.add_argument("spec", type=Path, nargs="?", default=None,
                   help="capability spec (.toml); default master/capability/cs3.toml (CS3)")
    p.add_argument("--quick", action="store_true", help="the spec's [quick] table: 12 directions, 30 min full scale "
                                                        "per run, 2 seeds (a first look)")
    p.add_argument("--out", type=Path, default=Path("runs/capability"), help="output folder (default runs/capability)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, help="dask.distributed scheduler address (e.g. tcp://host:8786)")
    g.add_argument("--workers", type=int, default=None, help="local Dask worker processes (default: CPU count)")
    p.add_argument("--fmus", type=Path, default=None, help="FMU folder (default OUT/fmus; built if stale)")
    p.add_argument("--search", choices=("from_static", "ascending"), default=None,
                   help="override the spec's search: from the Level-1 number, or the standard's from number 1 up "
                        "(the stored runs of one are reused by the other)")
    p.add_argument("--publish", type=Path, default=None, metavar="DIR",
                   help="also copy capability.json/.md/.png into DIR as <spec name>[_quick].json/.md/.png "
                        "(the docs' published results)")


def main(args) -> int:
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    from master.studies.capability import load_spec, publish, run_analysis

    if args.workers is not None and args.workers < 1:
        print("dpcosim capability: --workers must be >= 1", file=sys.stderr)
        return 2
    spec = load_spec(args.spec, quick=args.quick, overrides={"search": args.search} if args.search else None)  # a bad spec: SpecError, exit 2 (master.cli)
    res = run_analysis(spec, args.out, workers=args.workers, scheduler=args.scheduler, fmu_dir=args.fmus,
                       progress=lambda s: print(s, flush=True))
    print(f"capability: {args.out / 'capability.json'}, capability.md, capability.png, footprints/ "
          f"({res['runs']} runs, {res['runs_new']} new, {res['runs_resumed']} stored, {res['runs_redone']} redone, "
          f"{res['wall_s']:.0f} s)")
    print(f"  {res['notation']['level1']}   {res['notation']['level3']}")
    print(f"  Level 1 intact: {res['level1']['cases']['intact']['dp_number']}")
    print(f"  time domain intact: {res['time_domain']['cases']['intact']['dp_number']}")
    if any(x is not None for x in res["time_domain"]["worst"]["dp_number"]):
        print(f"  time domain worst single failure: {res['time_domain']['worst']['dp_number']}")
    if args.publish is not None:
        paths = publish(args.out, args.publish / (spec.path.stem + ("_quick" if spec.quick else "")))
        print("  published " + ", ".join(str(p) for p in paths))
    return 0
