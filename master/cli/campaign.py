"""``dpcosim campaign SPEC.toml [--scheduler ADDRESS] [--workers N] [--out DIR]``:
run a campaign (seeds x sea states x faults x parameter variations,
:mod:`master.studies.campaign`) on local processes or a dask.distributed cluster and
write one results table (``results.csv``, ``results.md``).

Each scenario's result is kept in ``OUT/rows/`` as it finishes. SIGINT or SIGTERM stops the
campaign within seconds (the running scenarios between two ticks, no queued one starts) and
the same command resumes it, running only what is not finished: a stored result that fails
its checks is run again, with a message naming it.
"""
from __future__ import annotations

from pathlib import Path

from master.cli.options import count


def add_arguments(p) -> None:
    p.add_argument("spec", type=Path, help="campaign spec (.toml), e.g. master/campaigns/example.toml")
    p.add_argument("--scheduler", default=None,
                   help="dask.distributed scheduler address (e.g. tcp://host:8786); default: local processes")
    p.add_argument("--workers", type=count, default=None, help="local worker processes (default: CPU count)")
    p.add_argument("--out", type=Path, default=Path("runs/campaign"),
                   help="output folder (default runs/campaign); a folder of an earlier run of the spec resumes it")
    p.add_argument("--keep-runs", action="store_true",
                   help="local mode: keep each scenario's run folder (timeseries.csv, summary.json) under OUT/runs")
    p.add_argument("--fmus", type=Path, default=None, help="local mode: FMU folder, used as it is (default OUT/fmus, built there and rebuilt when stale)")


def main(args) -> int:
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    from master.studies.campaign import ROWS_DIR, load_campaign, load_rows, run_campaign

    camp = load_campaign(args.spec)  # a bad spec: one line naming the key, exit 2 (master.cli)
    where = f"dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers or 'CPU-count'} local process(es)"
    print(f"campaign {args.spec}: {len(camp.tasks)} scenarios on {where}", flush=True)

    def progress(row):
        status = "ERROR " + row["error"] if row.get("error") else (
            f"ISE n {row['ise_n']:.3g} e {row['ise_e']:.3g} psi {row['ise_psi']:.3g}")
        print(f"  {row['id']} seed {row['seed']} {row['sea_state']}/{row['fault']}/{row['variation']}: {status} "
              f"({row['wall_s']:.1f} s)", flush=True)

    def say(msg):
        print(f"  {msg}", flush=True)

    try:
        rows = run_campaign(camp, args.out, workers=args.workers, scheduler=args.scheduler, keep_runs=args.keep_runs,
                            fmu_dir=args.fmus, progress=progress, say=say)
    except KeyboardInterrupt as e:  # SIGINT, SIGTERM: the one line says what is kept (master.cli)
        rows_dir = args.out / ROWS_DIR
        n = len(load_rows(rows_dir, camp.tasks))
        e.detail = f"{n} of {len(camp.tasks)} scenarios finished, kept in {rows_dir}; the same command resumes"
        raise
    n_err = sum(1 for r in rows if r.get("error"))
    print(f"results: {args.out / 'results.csv'}, {args.out / 'results.md'} ({len(rows)} rows, {n_err} failed)")
    return 1 if n_err else 0
