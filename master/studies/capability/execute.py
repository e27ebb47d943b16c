"""Running the analysis: the checks before the first run, Level 1, the time-domain runs on Dask,
the stored runs read back (resume), the outputs.

Order of a run of :func:`run_analysis`:

1. the spec is checked against the built FMUs (every case's failure events, every parameter):
   a :class:`CapabilityError` before anything runs;
2. Level 1 for every case and direction (master.studies.capability.level1), and the static
   balance of the plant's own loads (dnv (S1)) for the cases the time domain runs;
3. the time-domain cases of each direction: intact, and the failure cases of the spec's
   ``time_domain_failures``: ``"worst"`` = at each direction the failure case with the lowest
   Level-1 number (then the lowest limiting wind), ``"all"``, or a list;
4. the searches (master.studies.capability.search), one per (case, direction), a failure case's
   once its direction's intact search has its number (the failure case is not tried above it);
   their runs go to
   a Dask cluster (a LocalCluster of ``workers`` processes, or the scheduler at ``scheduler``), each
   as soon as its search knows what it needs. Seeds of a trial go one after the other; only when a
   worker would otherwise be idle is the next seed of a running trial started ahead (it is kept
   for resume if it turns out not to be needed);
5. every finished run is a JSON record in ``OUT/runs`` (:mod:`.run`: its verdict, maxima,
   utilisation, a 1 s trace, the hash of its inputs and the checksum of its content). A record is
   reused only if it is a well-formed record of this run's key with this run's input hash and a
   checksum that matches its content; any other is run again, and the output says which and why.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Callable

from master.studies import dnv
from master.studies.capability import level1 as L1
from master.studies.capability.report import summarise, write_outputs
from master.studies.capability.run import (UTILISATION_WINDOW_FULL_S, record_problem, run_capability_task, run_key,
                                           run_raw, task_hash)
from master.studies.capability.search import Search, Trial
from master.studies.capability.spec import CapabilityError, Spec


# ----------------------------------------------------------------------------- checks before the runs
def check_spec_against_fmus(spec: Spec, fmu_dir: Path) -> set[str]:
    """Refuse, before any run, what the built FMUs do not have: every case's failure events and
    every parameter (CapabilityError naming the case); return the filter's variable names."""
    from master.studies.runner import system_path
    from master.system.scenario import ScenarioError, parse_scenario
    from master.system.ssd import load_ssd

    cache: dict = {}
    filt: set[str] = set()
    for case in spec.case_names:
        raw = run_raw(spec, case, spec.directions[0], dnv.wind_of(1))
        try:
            sc = parse_scenario(raw, spec.base_path)
            ssd = system_path(sc, Path(fmu_dir))
            if ssd not in cache:
                cache[ssd] = load_ssd(ssd)
            sc.check_against(cache[ssd])
        except (ScenarioError, OSError, ValueError) as e:
            key = "scenario" if case == "intact" else (f"failures.{case}" if spec.cases[case].origin == "spec"
                                                       else f"case {case}")
            raise CapabilityError(spec.path, key, str(e).splitlines()[0]) from None
        comps = cache[ssd].components
        if "ekf" in comps:
            filt = set(comps["ekf"].variables)
    return filt


def fmu_sources(spec: Spec, fmu_dir: Path) -> dict[str, str]:
    """The source hash of every FMU of the spec's system (master.system.build, without the
    interpreter's path the build records): a change of an FMU's sources makes the stored runs of
    the old one stale, another virtual environment of the same Python does not."""
    from master.studies.runner import system_path
    from master.system import build as _build
    from master.system.scenario import parse_scenario
    from master.system.ssd import load_ssd

    sc = parse_scenario(run_raw(spec, "intact", spec.directions[0], dnv.wind_of(1)), spec.base_path)
    ssd = load_ssd(system_path(sc, Path(fmu_dir)))
    out = {}
    for c in ssd.components.values():
        name = Path(c.source).stem
        if name in _build.FMU_SPECS:
            out[name] = _build.source_hash(name, recorded=False)
    return out


# ----------------------------------------------------------------------------- Level 1 and the statics
def level1_results(spec: Spec) -> dict[str, list[dict]]:
    """Level-1 number, limiting wind and margins per case and direction."""
    return {case: [L1.number(spec.level1, d, spec.failed_thrusters(case)) for d in spec.directions]
            for case in spec.case_names}


def worst_failures(spec: Spec, l1: dict[str, list[dict]]) -> list[str | None]:
    """Per direction, the failure case with the lowest Level-1 number, then the lowest limiting
    wind, then the lowest margin at the last condition tried (for cases that all hold to number 11:
    the least reserve at 11); the first in spec order among equals; None without failure cases."""
    out = []
    for i in range(len(spec.directions)):
        best = None
        for case in spec.failure_cases:
            r = l1[case][i]
            key = (r["number"], r["limit_wind_mps"], r["margins"][-1] if r["margins"] else 0.0)
            if best is None or key < best[0]:
                best = (key, case)
        out.append(best[1] if best else None)
    return out


def time_domain_cases(spec: Spec, worst: list[str | None]) -> list[list[str]]:
    """Per direction, the cases the time domain runs: intact first."""
    out = []
    for i in range(len(spec.directions)):
        if spec.time_domain_failures == "worst":
            fl = [worst[i]] if worst[i] else []
        elif spec.time_domain_failures == "all":
            fl = list(spec.failure_cases)
        else:
            fl = list(spec.time_domain_failures)
        out.append(["intact"] + fl)
    return out


def static_plant(spec: Spec, td_cases: list[list[str]]) -> dict[str, list[float | None]]:
    """The static limit (m/s) of the plant's own loads (dnv (S1), no factors) per case and
    direction, where the time domain runs the case (None elsewhere)."""
    out: dict[str, list[float | None]] = {c: [None] * len(spec.directions) for c in spec.case_names}
    for i, d in enumerate(spec.directions):
        for c in td_cases[i]:
            out[c][i] = L1.plant_static_limit(spec.plant_params, d, spec.failed_thrusters(c), spec.spreading)
    return out


# ----------------------------------------------------------------------------- stored runs
class Store:
    """The run records of ``OUT/runs``: read once, each checked before reuse (run.record_problem)."""

    def __init__(self, runs_dir: Path, say: Callable[[str], None]):
        self.dir = runs_dir
        self.say = say
        self.records: dict[str, dict] = {}
        self.problems: dict[str, str] = {}
        for f in sorted(runs_dir.glob("*.json")):
            try:
                rec = json.loads(f.read_text())
            except (OSError, ValueError) as e:
                self.problems[f.stem] = f"not readable JSON ({type(e).__name__})"
                continue
            why = record_problem(rec, f.stem)
            if why:
                self.problems[f.stem] = why
            else:
                self.records[f.stem] = rec
        for k, why in self.problems.items():
            say(f"  stored run {self.dir / (k + '.json')}: {why}: it is run again")
        self.other_inputs = 0
        self.redone = 0
        self.reused = 0

    def get(self, key: str, thash: str) -> dict | None:
        rec = self.records.get(key)
        if rec is None:
            if key in self.problems:
                self.redone += 1
                del self.problems[key]
            return None
        if rec["task_hash"] != thash:
            self.other_inputs += 1
            if self.other_inputs == 1:  # said at once: a resume that runs everything again is no surprise
                self.say(f"  stored run {self.dir / (key + '.json')} is of other inputs (spec, criteria or FMU "
                         "sources): it and any other such run are run again")
            del self.records[key]
            return None
        self.reused += 1
        return rec

    def put(self, rec: dict) -> None:
        self.records[rec["key"]] = rec
        tmp = self.dir / f".{rec['key']}.json.tmp"
        tmp.write_text(json.dumps(rec))
        os.replace(tmp, self.dir / f"{rec['key']}.json")  # a run killed while writing leaves no half record


#: the files of an FMU folder the runs need (the .ssp archives repeat the FMUs and are not shipped)
SHIPPED = ("*.fmu", "*.ssd", "*.xml")


def fmu_files(fmu_dir: Path) -> dict[str, bytes]:
    """The built FMUs and system files of ``fmu_dir`` by name, to ship to a cluster's workers once."""
    out: dict[str, bytes] = {}
    for pat in SHIPPED:
        for f in sorted(Path(fmu_dir).glob(pat)):
            out[f.name] = f.read_bytes()
    return out


def install_fmus(files: dict[str, bytes], dask_worker=None) -> str:
    """On a worker (``client.run``): write the client's built FMUs into the worker's FMU folder
    (master.studies.campaign.worker_fmu_dir) and make it this process's runs' folder
    (run.shipped_fmu_dir), so that no worker builds them again. Each file is written whole (a
    temporary name, then renamed)."""
    from master.studies.campaign import worker_fmu_dir
    from master.studies.capability import run as _run

    d = worker_fmu_dir(dask_worker)
    d.mkdir(parents=True, exist_ok=True)
    for name, blob in files.items():
        p = d / name
        if p.is_file() and p.read_bytes() == blob:
            continue
        tmp = d / f".{name}.{os.getpid()}.tmp"
        tmp.write_bytes(blob)
        os.replace(tmp, p)
    _run._SHIPPED["dir"] = str(d)
    return str(d)


def _client(scheduler, workers):
    from distributed import Client, LocalCluster

    from master.engine.threads import SINGLE_THREAD_ENV

    if scheduler is not None:
        return Client(scheduler), None
    for k, v in SINGLE_THREAD_ENV.items():  # inherited by the worker processes before they import numpy
        os.environ.setdefault(k, v)
    n = max(1, workers or os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40)
    return Client(cluster), cluster


# ----------------------------------------------------------------------------- the analysis
def run_analysis(spec: Spec, out: Path | str, workers: int | None = None, scheduler=None,
                 fmu_dir: Path | str | None = None, progress: Callable[[str], None] | None = print) -> dict:
    """Run (or resume) the analysis into ``out``; write the outputs; return capability.json's dict."""
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    say = progress or (lambda s: None)
    from master.studies.runner import ensure_built

    local_fmus = ensure_built(Path(fmu_dir) if fmu_dir else out / "fmus", quiet=True).resolve()
    filter_vars = check_spec_against_fmus(spec, local_fmus)
    sources = fmu_sources(spec, local_fmus)
    fdir = None if scheduler is not None else str(local_fmus)
    l1 = level1_results(spec)
    worst = worst_failures(spec, l1)
    td_cases = time_domain_cases(spec, worst)
    statics = static_plant(spec, td_cases)
    store = Store(runs_dir, say)
    n_td = sum(len(c) for c in td_cases)
    say(f"capability {spec.path.name}: {spec.vessel}, {len(spec.directions)} directions, {n_td} time-domain "
        f"searches ({spec.search}), {spec.seeds} seed(s) a trial, runs of {spec.duration:g} s (model scale; settle "
        f"{spec.settle:g} s), {len(store.records)} stored run(s) in {runs_dir}")
    f_max = [t[2] for t in dnv.thrusters_of(spec.plant_params)]
    crit = spec.criteria.task()
    searches: dict[tuple[str, float], Search] = {}
    trials: dict[tuple[str, float, float], Trial] = {}
    records: dict[str, dict] = {}
    for i, d in enumerate(spec.directions):
        searches[("intact", d)] = Search("intact", d, l1["intact"][i]["number"], spec.max_number,
                                         spec.bisection_steps, spec.search)

    def task_of(s: Search, wind: float, k: int) -> dict:
        t = {"key": run_key(s.case, s.direction, wind, k), "case": s.case, "direction_deg": s.direction,
             "wind_mps": wind, "k": k, "seed": spec.seed_of(s.case, s.direction, k),
             "raw": run_raw(spec, s.case, s.direction, wind, k, filter_vars), "base_path": spec.base_path,
             "criteria": crit, "settle": spec.settle, "failure_at": spec.failure_at if s.case != "intact" else None,
             "f_max": f_max, "failed": spec.failed_thrusters(s.case), "sources": sources,
             "util_window": round(UTILISATION_WINDOW_FULL_S / math.sqrt(spec.scale), 6)}
        t["task_hash"] = task_hash(t)
        return t

    def finished(s: Search) -> None:
        """A finished intact search starts its direction's failure searches, from the intact number
        (from_static) or 1 (ascending), never above it."""
        if s.case != "intact":
            return
        i = spec.directions.index(s.direction)
        for c in td_cases[i][1:]:  # a failure is not tried above the intact vessel's number
            searches[(c, s.direction)] = Search(c, s.direction, s.result[0], s.result[0], spec.bisection_steps,
                                                spec.search)

    in_flight: dict[str, tuple] = {}  # run key -> (search, trial, k, task, future)
    by_future: dict[str, str] = {}  # future key -> run key
    n_new = 0
    client = cluster = None
    ac = None

    def submit(s: Search, trial: Trial, k: int, task: dict) -> None:
        nonlocal client, cluster, ac
        if client is None:
            from distributed import as_completed

            client, cluster = _client(scheduler, workers)
            if scheduler is not None:  # the FMUs built once, here, and shipped to every worker
                client.run(install_fmus, fmu_files(local_fmus))
            ac = as_completed()
        f = client.submit(run_capability_task, task, fdir, key=f"dpcosim-cap-{task['key']}-{time.time_ns()}",
                          pure=False)
        in_flight[task["key"]] = (s, trial, k, task, f)
        by_future[f.key] = task["key"]
        ac.add(f)

    def n_workers() -> int:
        if client is None:
            return max(1, workers or os.cpu_count() or 1)
        return max(1, len(client.scheduler_info().get("workers", {})) or 1)

    def pump() -> None:
        """Feed stored results and submit what the searches need; then, with idle workers, the
        next seed of a running trial ahead."""
        progress_made = True
        while progress_made:
            progress_made = False
            for s in list(searches.values()):
                while s.result is None:
                    w = s.next()
                    trial = trials.setdefault((s.case, s.direction, w), Trial(spec.seeds))
                    k = trial.needed()
                    while k is not None:
                        t = task_of(s, w, k)
                        rec = store.get(t["key"], t["task_hash"])
                        if rec is None:
                            break
                        records[rec["key"]] = rec
                        trial.feed(k, rec["held"])
                        k = trial.needed()
                    if trial.verdict is not None:
                        s.feed(trial.verdict)
                        progress_made = True
                        if s.result is not None:
                            finished(s)
                        continue
                    key = run_key(s.case, s.direction, w, k)
                    if key not in in_flight:
                        submit(s, trial, k, task_of(s, w, k))
                    break
        # speculation: idle workers take the next seed of a running trial
        while len(in_flight) < n_workers():
            cand = None
            for (s, trial, k, task, f) in in_flight.values():
                for k2 in range(k + 1, spec.seeds):
                    key = run_key(s.case, s.direction, task["wind_mps"], k2)
                    if key not in in_flight and k2 not in trial.results:
                        cand = (s, trial, k2, task["wind_mps"])
                        break
                if cand:
                    break
            if cand is None:
                break
            s, trial, k2, w = cand
            t = task_of(s, w, k2)
            rec = store.get(t["key"], t["task_hash"])
            if rec is not None:
                records[rec["key"]] = rec
                trial.feed(k2, rec["held"])
                continue
            submit(s, trial, k2, t)

    try:
        pump()
        while in_flight:
            f = next(ac)
            key = by_future.pop(f.key)
            s, trial, k, task, _f = in_flight.pop(key)
            rec = f.result()
            n_new += 1
            records[rec["key"]] = rec
            if rec.get("error") is None:
                store.put(rec)
            trial.feed(k, bool(rec["held"]))
            pump()
            left = sum(x.remaining_estimate() for x in searches.values()) + \
                sum(len(td_cases[i]) - 1 for i, d in enumerate(spec.directions)
                    if ("intact", d) in searches and searches[("intact", d)].result is None) * 2
            el = time.perf_counter() - t_start
            verdict = "held" if rec["held"] else ("ERROR " + rec["error"] if rec.get("error") else rec["breach"])
            say(f"  [{n_new} done, ~{left} trials to go, {el / 60:.1f} min] {rec['case']} {rec['direction_deg']:g} deg "
                f"{rec['wind_mps']:.2f} m/s seed {rec['k'] + 1}/{spec.seeds}: {verdict} ({rec['wall_s']:.1f} s)")
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t_start
    if store.other_inputs:
        say(f"  {store.other_inputs} stored run(s) were of other inputs (spec, criteria or FMU sources): run again")
    res = summarise(spec, searches, trials, l1, worst, td_cases, statics, records, wall, n_new,
                    resumed=store.reused, redone=store.redone, other_inputs=store.other_inputs)
    write_outputs(spec, res, records, out)
    return res


__all__ = ["run_analysis", "check_spec_against_fmus", "fmu_files", "install_fmus", "level1_results", "worst_failures", "time_domain_cases",
           "static_plant", "Store"]
