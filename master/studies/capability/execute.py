"""Running the analysis: the runs on Dask, the finished runs read back (resume), the outputs."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Callable

from master.studies import dnv
from master.studies.capability.report import summarise, write_outputs
from master.studies.capability.run import run_capability_task, run_key, run_raw
from master.studies.capability.search import Search, static_limits
from master.studies.capability.spec import Spec


def _load_records(runs_dir: Path, fingerprint: str) -> dict[str, dict]:
    out = {}
    for f in sorted(runs_dir.glob("*.json")):
        try:
            r = json.loads(f.read_text())
        except (OSError, ValueError):
            continue  # a run killed while writing: run again
        if r.get("fingerprint") == fingerprint and r.get("error") is None:
            out[r["key"]] = r
    return out


def _client(scheduler, workers):
    from distributed import Client, LocalCluster

    from master.engine.threads import SINGLE_THREAD_ENV

    if scheduler is not None:
        return Client(scheduler), None
    for k, v in SINGLE_THREAD_ENV.items():  # inherited by the worker processes before they import numpy
        os.environ.setdefault(k, v)
    n = max(1, workers or os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster


def run_analysis(spec: Spec, out: Path | str, workers: int | None = None, scheduler=None,
                 fmu_dir: Path | str | None = None, progress: Callable[[str], None] | None = print) -> dict:
    """Run (or resume) the analysis into ``out``; write the outputs; return capability.json's dict."""
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    fp = spec.fingerprint()
    cache = _load_records(runs_dir, fp)
    resumed = len(cache)
    say = progress or (lambda s: None)
    say(f"capability {spec.path.name}: {spec.vessel}, {len(spec.directions)} directions x {len(spec.cases)} cases, "
        f"runs of {spec.duration:g} s (model scale; settle {spec.settle:g} s)"
        + (f", {resumed} finished runs read back from {runs_dir}" if resumed else ""))
    statics = static_limits(spec)
    fdir = None
    if scheduler is None:
        from master.studies.runner import ensure_built

        fdir = str(ensure_built(Path(fmu_dir) if fmu_dir else out / "fmus", quiet=True).resolve())
        from master.studies.campaign import check_tasks
        from master.system.scenario import parse_scenario

        probe = run_raw(spec, spec.cases[-1], spec.directions[0], dnv.wind_of(1))
        parse_scenario(probe, spec.base_path)
        check_tasks([{"id": "probe", "raw": probe, "base_path": spec.base_path, "sea_state": "dnv",
                      "fault": spec.cases[-1], "variation": "-"}], Path(fdir), spec.path)
    thr = dnv.thrusters_of(spec.plant_params)
    f_max = [t[2] for t in thr]
    searches = [Search(c, d, dnv.number_of(statics[c][i]), spec.max_number, spec.bisection_steps)
                for c in spec.cases for i, d in enumerate(spec.directions)]
    records: dict[str, dict] = {}

    def task_of(s: Search, wind: float) -> dict:
        key = run_key(s.case, s.direction, wind)
        return {"key": key, "case": s.case, "direction_deg": s.direction, "wind_mps": wind,
                "seed": spec.seed + spec.directions.index(s.direction), "fingerprint": fp,
                "raw": run_raw(spec, s.case, s.direction, wind), "base_path": spec.base_path,
                "criteria": {"radius_m": spec.criteria.radius_m, "heading_deg": spec.criteria.heading_deg,
                             "utilisation": spec.criteria.utilisation, "radius_full_m": spec.criteria.radius_full_m,
                             "drift_off": spec.criteria.drift_off},
                "settle": spec.settle, "f_max": f_max, "failed": spec.failed_thrusters(s.case)}

    def advance(s: Search) -> dict | None:
        """Feed cached results until the search needs a new run; return that task (or None)."""
        while True:
            w = s.next()
            if w is None:
                return None
            key = run_key(s.case, s.direction, w)
            if key in cache:
                records[key] = cache[key]
                s.feed(cache[key]["held"])
                continue
            return task_of(s, w)

    n_new = 0
    first = [(s, advance(s)) for s in searches]
    first = [(s, t) for s, t in first if t is not None]
    client, cluster = _client(scheduler, workers) if first else (None, None)
    try:
        pending = {}
        if client is not None:
            from distributed import as_completed

            ac = as_completed()
            for s, t in first:
                f = client.submit(run_capability_task, t, fdir, key=f"dpcosim-cap-{t['key']}-{time.time_ns()}",
                                  pure=False)
                pending[f.key] = (s, t)
                ac.add(f)
            n_workers = max(1, len(client.scheduler_info().get("workers", {})) or 1)
            for f in ac:
                s, t = pending.pop(f.key)
                rec = f.result()
                n_new += 1
                records[rec["key"]] = rec
                if rec.get("error") is None:
                    cache[rec["key"]] = rec
                    (runs_dir / f"{rec['key']}.json").write_text(json.dumps(rec))
                    s.feed(rec["held"])
                else:
                    s.feed(False)
                nt = advance(s)
                if nt is not None:
                    nf = client.submit(run_capability_task, nt, fdir, key=f"dpcosim-cap-{nt['key']}-{time.time_ns()}",
                                       pure=False)
                    pending[nf.key] = (s, nt)
                    ac.add(nf)
                left = sum(x.remaining_estimate() for x in searches)
                el = time.perf_counter() - t_start
                eta = el / n_new * left if n_new else float("nan")
                verdict = "held" if rec["held"] else ("ERROR " + rec["error"] if rec.get("error") else rec["breach"])
                say(f"  [{n_new} done, ~{left} to go, ETA {eta / 60:.1f} min] {rec['case']} {rec['direction_deg']:g} deg "
                    f"{rec['wind_mps']:.2f} m/s: {verdict} ({rec['wall_s']:.1f} s on {n_workers} worker(s))")
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t_start
    res = summarise(spec, searches, statics, records, wall, n_new, resumed)
    write_outputs(spec, res, records, out)
    return res


