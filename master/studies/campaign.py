"""Campaigns: many scenarios (seeds x sea states x faults x parameter
variations) run in parallel, one gathered results table.

Spec (TOML, strictly validated; example: master/campaigns/example.toml)::

    description = "..."
    scenario = "case1"           # base scenario: built-in name or .toml path (relative to the spec)
    duration = 300.0             # s, optional: shortens the base scenario
    algorithm = "gauss-seidel"   # or "jacobi"
    seeds = [1, 2]               # plant seeds (waves, bias, sensor noise)

    [sea_states]                 # name -> overrides of the scenario's [sea] table (FULL scale)
    calm = { Hs = 0.05, omega0 = 1.455 }
    moderate = { Hs = 0.895, omega0 = 0.925 }

    [faults]                     # name -> extra fault events [t s, component, variable, value]
    none = []
    thruster3 = [[150.0, "plant", "thruster_failed[3]", true]]

    [variations]                 # name -> parameter overrides {component = {variable = value}}
    nominal = {}
    heavy = { plant = { "M[1,1]" = 30.0 } }

A missing table is one entry named "base" (the scenario as it is). The
scenarios are the Cartesian product, in a fixed order; scenario ids
``s000, s001, ...``. Every merged scenario is parsed again by
:func:`master.system.scenario.parse_scenario`, so a bad sea state or fault is
refused before anything runs, with the spec file and key.

Execution:

* default: local processes (``concurrent.futures.ProcessPoolExecutor``,
  ``spawn``), ``workers`` of them; the FMUs are built once into
  ``OUT/fmus`` (:func:`master.studies.runner.ensure_built`) and every worker loads
  them from there;
* ``scheduler`` = a dask.distributed address (or a ``Client`` / a
  ``LocalCluster``): each task runs :func:`run_task` on a worker, which
  builds or loads the FMUs itself into a worker-local folder
  (``ensure_built`` keyed by the source hash, so a worker builds once) and
  returns its result row (a one-row table, a dict of plain values).

Each task runs :func:`master.studies.runner.run_scenario` (streaming CSV, ISE,
summary.json; no plots) into a scratch folder (kept under ``OUT/runs`` in
local mode with ``keep_runs``) and returns one row:

    id, seed, sea_state, fault, variation, ise_n (m^2), ise_e (m^2),
    ise_psi (deg^2), max_excursion_m (max over the run of the horizontal
    distance between the true total position and the setpoint, m),
    max_heading_error_deg (deg), wall_s (s), worker, error

The ISE is the master's (summary.json "ise": step setpoint against the true
total position, see master/engine/observers.py). The gathered table is written as
``results.csv`` and ``results.md``.
"""
from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import itertools
import math
import os
import socket
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.engine.api import Observer
from master.system.spec import SpecError

COLUMNS = ["id", "seed", "sea_state", "fault", "variation", "ise_n", "ise_e", "ise_psi", "max_excursion_m",
           "max_heading_error_deg", "wall_s", "cpu_s", "worker", "error"]
UNITS = {"ise_n": "m^2", "ise_e": "m^2", "ise_psi": "deg^2", "max_excursion_m": "m", "max_heading_error_deg": "deg",
         "wall_s": "s", "cpu_s": "s"}
_TOP = {"description", "scenario", "duration", "algorithm", "seeds", "sea_states", "faults", "variations"}


class CampaignError(SpecError):
    """A campaign spec that cannot be run: file, key and reason (:class:`master.system.spec.SpecError`)."""


@dataclass
class Campaign:
    path: Path
    description: str
    tasks: list[dict[str, Any]] = field(default_factory=list)


def _merge_params(a: dict, b: dict) -> dict:
    out = copy.deepcopy(a)
    for comp, pars in b.items():
        out.setdefault(comp, {}).update(pars)
    return out


def read_toml(path: Path, error=None) -> dict:
    """The table of a spec file; a missing file or bad TOML raises ``error(path, "file", why)``
    (default :class:`CampaignError`)."""
    error = error or CampaignError
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(path, "file", "no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise error(path, "file", f"not valid TOML: {e}") from None


def load_campaign(path: Path | str) -> Campaign:
    """Parse and validate a campaign spec; return its task list (nothing runs)."""
    path = Path(path)
    return parse_campaign(read_toml(path), path)


def parse_campaign(raw: dict, path: Path | str = "<campaign>") -> Campaign:
    from master.engine.execution import ALGORITHMS
    from master.system.scenario import (
        ScenarioError,
        load_scenario,
        parse_scenario,
        resolve,
    )

    path = Path(path)
    bad = sorted(set(raw) - _TOP)
    if bad:
        raise CampaignError(path, bad[0], f"unknown key; allowed: {sorted(_TOP)}")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise CampaignError(path, "description", "must be a string")
    base_name = raw.get("scenario")
    if not isinstance(base_name, str):
        raise CampaignError(path, "scenario", "missing: the base scenario (built-in name or .toml path)")
    p = Path(base_name)
    if p.suffix == ".toml" and not p.is_absolute() and (path.parent / p).exists():
        p = path.parent / p
    try:
        base = load_scenario(p if p.suffix == ".toml" else resolve(base_name))
    except ScenarioError as e:
        raise CampaignError(path, "scenario", str(e)) from None
    duration = raw.get("duration")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))
                                 or not duration > 0 or not math.isfinite(duration)):
        raise CampaignError(path, "duration", f"must be a number > 0 (s), got {duration!r}")
    algorithm = raw.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise CampaignError(path, "algorithm", f"{algorithm!r} not in {ALGORITHMS}")
    seeds = raw.get("seeds", [base.seed])
    if (not isinstance(seeds, list) or not seeds
            or any(isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**31 for s in seeds)):
        raise CampaignError(path, "seeds", f"must be a non-empty list of integers in [0, 2^31), got {seeds!r}")

    def table(key, check):
        t = raw.get(key, {"base": None})
        if not isinstance(t, dict) or not t:
            raise CampaignError(path, key, "must be a non-empty table of name = value")
        for name, v in t.items():
            if v is not None:
                check(f"{key}.{name}", v)
        return t

    def check_sea(key, v):
        if not isinstance(v, dict):
            raise CampaignError(path, key, f"must be a table of [sea] keys, got {v!r}")

    def check_fault(key, v):
        if not isinstance(v, list):
            raise CampaignError(path, key, f"must be a list of [t s, component, variable, value], got {v!r}")

    def check_var(key, v):
        if not isinstance(v, dict) or any(not isinstance(x, dict) for x in v.values()):
            raise CampaignError(path, key, f"must be a table {{component = {{variable = value}}}}, got {v!r}")

    seas = table("sea_states", check_sea)
    faults = table("faults", check_fault)
    variations = table("variations", check_var)
    camp = Campaign(path=path, description=desc)
    for i, (seed, (sname, sea), (fname, flt), (vname, var)) in enumerate(
            itertools.product(seeds, seas.items(), faults.items(), variations.items())):
        r = copy.deepcopy(base.raw)
        if sea is not None:
            r["sea"] = {**r.get("sea", {}), **sea}
            if "Tp" in sea:
                r["sea"].pop("omega0", None)
            if "omega0" in sea:
                r["sea"].pop("Tp", None)
        if duration is not None:
            # the base scenario's events after the shortened duration are dropped, as
            # Scenario.with_overrides does; the spec's own faults must fit (checked below)
            r["duration"] = float(duration)
            r["setpoints"] = [s for s in r.get("setpoints", []) if s[0] <= duration]
            r["faults"] = [f for f in r.get("faults", []) if isinstance(f, list) and f and f[0] <= duration]
        if flt:
            # the campaign's own faults follow the scenario rule (listed in time order,
            # checked by parse_scenario below on them alone); merged with the base
            # scenario's by time, stably (at equal times the base's first)
            try:
                parse_scenario({**r, "faults": [list(f) for f in flt]}, base.path)
            except ScenarioError as e:
                raise CampaignError(path, f"faults.{fname}", str(e)) from None
            r["faults"] = sorted(list(r.get("faults", [])) + [list(f) for f in flt],
                                 key=lambda f: f[0] if isinstance(f[0], (int, float)) else 0.0)
        if var:
            r["parameters"] = _merge_params(r.get("parameters", {}), var)
        r["seed"] = seed
        key = f"scenario s{i:03d} (seed {seed}, sea_states.{sname}, faults.{fname}, variations.{vname})"
        try:
            parse_scenario(r, base.path)
        except ScenarioError as e:
            raise CampaignError(path, key, str(e)) from None
        camp.tasks.append({"id": f"s{i:03d}", "seed": seed, "sea_state": sname, "fault": fname, "variation": vname,
                           "raw": r, "base_path": str(base.path), "algorithm": algorithm})
    return camp


# ----------------------------------------------------------------------------- worker side
class ExcursionObserver(Observer):
    """Max horizontal distance |(n, e)_ref - (n, e)| (m) and max |psi_ref - psi|
    (deg, wrapped) of the plant's true total position against the
    controller's setpoint input, over every base tick."""

    def __init__(self, plant: str = "plant", ctrl: str = "ctrl"):
        self.plant, self.ctrl = plant, ctrl
        self.max_ne = 0.0
        self.max_psi = 0.0

    def start(self, sim, t0):
        p, c = self.plant, self.ctrl
        self.read = sim.reader([(p, "eta.n"), (p, "eta.e"), (p, "eta.psi"),
                                (c, "eta_ref.n"), (c, "eta_ref.e"), (c, "eta_ref.psi")])

    def observe(self, sim, tick, t):
        n, e, psi, rn, re, rpsi = self.read()
        d = math.hypot(float(rn) - float(n), float(re) - float(e))
        if d > self.max_ne:
            self.max_ne = d
        a = math.remainder(float(rpsi) - float(psi), 2.0 * math.pi)
        a = abs(math.degrees(a))
        if a > self.max_psi:
            self.max_psi = a


_WORKER_FMUS: dict[str, Path] = {}


def worker_fmu_dir(worker=None) -> Path:
    """A worker-local FMU folder: the dask worker's local directory if this
    runs inside a dask worker task (or ``worker`` is given), else a per-user
    temp folder."""
    try:
        if worker is None:
            from distributed import get_worker

            worker = get_worker()
        base = Path(worker.local_directory)
    except Exception:  # noqa: BLE001 - not in a dask worker
        base = Path(tempfile.gettempdir()) / f"dpcosim_worker_{os.getuid() if hasattr(os, 'getuid') else 'u'}"
    return base / "dpcosim_fmus"


def worker_fmus() -> Path:
    """The FMUs of this worker process: built or loaded into :func:`worker_fmu_dir` once
    per process (keyed by the source hash, so a worker builds once)."""
    from master.studies.runner import ensure_built

    key = "local"
    if key not in _WORKER_FMUS:
        _WORKER_FMUS[key] = ensure_built(worker_fmu_dir(), quiet=True)
    return _WORKER_FMUS[key]


def run_task(task: dict[str, Any], fmu_dir: str | None = None, runs_dir: str | None = None) -> dict[str, Any]:
    """Run one campaign scenario (on a worker) and return its result row."""
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()  # no effect if numpy is loaded already; workers get it through their environment
    from master.studies.runner import run_scenario
    from master.system.scenario import parse_scenario

    if fmu_dir is None:  # dask: build or load into a worker-local folder, once per process
        fmu_dir = str(worker_fmus())
    sc = parse_scenario(task["raw"], task["base_path"])
    sc.name = task["id"]
    row = {k: task[k] for k in ("id", "seed", "sea_state", "fault", "variation")}
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    exc = ExcursionObserver()
    t0 = time.perf_counter()
    c0 = time.process_time()
    tmp = None
    if runs_dir is None:
        tmp = tempfile.mkdtemp(prefix=f"dpcosim_{task['id']}_")
        out = Path(tmp)
    else:
        out = Path(runs_dir) / task["id"]
    try:
        s = run_scenario(sc, out, fmu_dir=fmu_dir, algorithm=task.get("algorithm", "gauss-seidel"), plots=False,
                         extra_observers=[exc])
        ise = s.get("ise") or {}
        row.update(ise_n=ise.get("n"), ise_e=ise.get("e"), ise_psi=ise.get("psi"), error=None)
    except Exception as e:  # noqa: BLE001 - one failed scenario is a row with its error, not a lost campaign
        row.update(ise_n=None, ise_e=None, ise_psi=None, error=f"{type(e).__name__}: {e}".splitlines()[0])
    row["max_excursion_m"] = exc.max_ne
    row["max_heading_error_deg"] = exc.max_psi
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0  # this worker process's CPU time for the task
    if tmp is not None:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    return row


def _run_task_star(args):
    return run_task(*args)


# ----------------------------------------------------------------------------- driver
def run_campaign(campaign: Campaign | Path | str, out_dir: Path | str, workers: int | None = None,
                 scheduler=None, keep_runs: bool = False, fmu_dir: Path | str | None = None,
                 progress=None) -> list[dict[str, Any]]:
    """Run every task; write ``results.csv`` and ``results.md`` into
    ``out_dir``; return the rows (in task order).

    ``scheduler``: None (local processes), a dask scheduler address
    (``"tcp://host:8786"``), a ``distributed.Client``, or a cluster object
    (e.g. ``LocalCluster``). ``workers``: local worker processes (default:
    the CPU count); ignored with a scheduler. ``fmu_dir``: local mode only,
    the FMU folder (default ``OUT/fmus``, built if missing or stale)."""
    from master.engine.threads import SINGLE_THREAD_ENV

    camp = campaign if isinstance(campaign, Campaign) else load_campaign(campaign)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = camp.tasks
    t0 = time.perf_counter()
    if scheduler is None:
        from master.studies.runner import ensure_built

        fdir = ensure_built(Path(fmu_dir) if fmu_dir else out / "fmus", quiet=True).resolve()
        check_tasks(tasks, fdir, camp.path)
        runs = str((out / "runs").resolve()) if keep_runs else None
        n = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
        import multiprocessing as mp

        for k, v in SINGLE_THREAD_ENV.items():  # inherited by the spawned workers before they import numpy
            os.environ.setdefault(k, v)
        rows: list[dict[str, Any] | None] = [None] * len(tasks)
        with cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_run_task_star, (t, str(fdir), runs)): i for i, t in enumerate(tasks)}
            for f in cf.as_completed(futs):
                rows[futs[f]] = f.result()
                if progress:
                    progress(rows[futs[f]])
    else:
        rows = _run_dask(tasks, scheduler, progress)
    wall = time.perf_counter() - t0
    write_results(rows, out, camp, wall)
    return rows


def check_tasks(tasks: list[dict], fmu_dir: Path, path: Path | str = "<campaign>") -> None:
    """Refuse, before anything runs, parameter overrides, rates and fault
    variables that the FMUs do not have (:meth:`Scenario.check_against`)."""
    from master.studies.runner import system_path
    from master.system.scenario import ScenarioError, parse_scenario
    from master.system.ssd import load_ssd

    cache: dict[Path, Any] = {}
    for t in tasks:
        sc = parse_scenario(t["raw"], t["base_path"])
        ssd = system_path(sc, Path(fmu_dir))
        if ssd not in cache:
            cache[ssd] = load_ssd(ssd)
        try:
            sc.check_against(cache[ssd])
        except ScenarioError as e:
            raise CampaignError(path, f"scenario {t['id']} (sea_states.{t['sea_state']}, faults.{t['fault']}, "
                                      f"variations.{t['variation']})", str(e)) from None


def _run_dask(tasks, scheduler, progress):
    from distributed import Client, as_completed

    own = False
    if isinstance(scheduler, Client):
        client = scheduler
    else:
        client = Client(scheduler)
        own = True
    try:
        futs = [client.submit(run_task, t, None, None, key=f"dpcosim-{t['id']}-{os.getpid()}-{time.time_ns()}",
                              pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futs)}
        rows: list[dict[str, Any] | None] = [None] * len(tasks)
        for f in as_completed(futs):
            rows[index[f.key]] = f.result()
            if progress:
                progress(rows[index[f.key]])
        return rows
    finally:
        if own:
            client.close()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_results(rows: list[dict], out: Path, camp: Campaign | None = None, wall: float | None = None) -> None:
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in COLUMNS])
    head = [c + (f" ({UNITS[c]})" if c in UNITS else "") for c in COLUMNS]
    lines = []
    if camp is not None:
        lines.append(f"# Campaign {camp.path.name}\n")
        if camp.description:
            lines.append(camp.description + "\n")
    if wall is not None:
        lines.append(f"{len(rows)} scenarios, campaign wall time {wall:.1f} s.\n")
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)) for c in COLUMNS) + " |")
    (out / "results.md").write_text("\n".join(lines) + "\n")


def read_results(path: Path | str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


__all__ = ["Campaign", "CampaignError", "load_campaign", "parse_campaign", "run_campaign", "run_task",
           "write_results", "read_results", "ExcursionObserver", "COLUMNS", "worker_fmus"]
