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
import hashlib
import itertools
import json
import math
import os
import signal
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from master.engine.api import Manipulator, Observer
from master.engine.signals import Stopped
from master.system.spec import SpecError, array, integer, number, required, string, unknown_keys
from master.system.spec import read_toml as spec_read_toml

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
    (default :class:`CampaignError`): :func:`master.system.spec.read_toml`."""
    return spec_read_toml(path, error or CampaignError)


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
    E = CampaignError
    unknown_keys(path, "", raw, _TOP, error=E)
    desc = string(path, "description", raw.get("description", ""), error=E)
    base_name = string(path, "scenario", required(path, raw, "scenario", "the base scenario: a built-in name or a "
                                                  ".toml path", error=E), error=E)
    p = Path(base_name)
    if p.suffix == ".toml" and not p.is_absolute() and (path.parent / p).exists():
        p = path.parent / p
    try:
        base = load_scenario(p if p.suffix == ".toml" else resolve(base_name))
    except ScenarioError as e:
        raise E(path, "scenario", str(e)) from None
    duration = raw.get("duration")
    if duration is not None:
        duration = number(path, "duration", duration, 0.0, lo_open=True, unit="s", error=E)
    algorithm = string(path, "algorithm", raw.get("algorithm", "gauss-seidel"), ALGORITHMS, error=E)
    seeds = array(path, "seeds", raw.get("seeds", [base.seed]), min_len=1, error=E)
    for i, sd in enumerate(seeds):
        integer(path, f"seeds[{i}]", sd, 0, 2**31 - 1, error=E)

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


# --------------------------------------------------------------------------- stopping
# A campaign stops on the driver's word, never on a signal a worker catches on its own: the
# local workers ignore SIGINT and SIGTERM (a Ctrl-C reaches the whole process group) and watch
# one stop event instead, before a task starts and between ticks while it runs (Dask workers
# watch a distributed.Event of the campaign). So a stopped campaign stops within a tick of
# every running scenario, and no queued scenario starts.
_STOP_EVENT = None  # the local workers' multiprocessing.Event, set by _worker_init
STOP_CHECK_S = 0.2  # s of wall time between two looks at the stop event during a run


def _worker_init(stop_event) -> None:
    global _STOP_EVENT
    import signal

    _STOP_EVENT = stop_event
    for sg in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sg, signal.SIG_IGN)


def _stop_requested(task: dict[str, Any]) -> Callable[[], bool]:
    if _STOP_EVENT is not None:
        return _STOP_EVENT.is_set
    name = task.get("stop_event")
    if name:  # a Dask worker: the campaign's distributed.Event
        from distributed import Event

        return Event(name).is_set
    return lambda: False


class _StopCheck(Manipulator):
    """Ends the run (as a signal would: :class:`~master.engine.signals.Stopped`, between two
    ticks, recorders flushed) once ``requested()``, looked at every :data:`STOP_CHECK_S` s."""

    def __init__(self, requested: Callable[[], bool]):
        self.requested = requested
        self._next = time.monotonic() + STOP_CHECK_S

    def manipulate(self, sim, tick, t):
        if tick % 20 == 0 and time.monotonic() >= self._next:
            self._next = time.monotonic() + STOP_CHECK_S
            if self.requested():
                raise Stopped(signal.SIGTERM, t)


def run_task(task: dict[str, Any], fmu_dir: str | None = None, runs_dir: str | None = None) -> dict[str, Any]:
    """Run one campaign scenario (on a worker) and return its result row. A campaign being
    stopped raises :class:`~master.engine.signals.Stopped` instead: before the run starts, or
    between two of its ticks."""
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()  # no effect if numpy is loaded already; workers get it through their environment
    from master.studies.runner import run_scenario
    from master.system.scenario import parse_scenario

    requested = _stop_requested(task)
    if requested():
        raise Stopped(signal.SIGTERM)  # a queued scenario of a stopped campaign never starts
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
                         extra_observers=[exc], extra_manipulators=[_StopCheck(requested)])
        ise = s.get("ise") or {}
        row.update(ise_n=ise.get("n"), ise_e=ise.get("e"), ise_psi=ise.get("psi"), error=None)
    except Exception as e:  # noqa: BLE001 - one failed scenario is a row with its error, not a lost campaign
        row.update(ise_n=None, ise_e=None, ise_psi=None, error=f"{type(e).__name__}: {e}".splitlines()[0])
    finally:  # also when stopped: no row then, and no scratch folder left behind
        if tmp is not None:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    row["max_excursion_m"] = exc.max_ne
    row["max_heading_error_deg"] = exc.max_psi
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0  # this worker process's CPU time for the task
    return row


def _run_task_star(args):
    return run_task(*args)


# ----------------------------------------------------------------------------- results on disk
ROWS_DIR = "rows"  # OUT/rows/<id>.json: one finished scenario each, written as it finishes
STOP_GRACE_S = 10.0  # s the driver waits for the running scenarios to stop (each does at its next tick)
STOP_EXIT_S = 5.0  # s it then waits for the workers to exit before it kills them


def task_fingerprint(task: dict[str, Any]) -> str:
    """What a scenario's result depends on: its id, scenario (the merged TOML table) and
    algorithm. A stored result of another fingerprint is not this task's."""
    blob = json.dumps({k: task.get(k) for k in ("id", "raw", "algorithm")}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _check_of(rec: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(rec, sort_keys=True, default=str).encode()).hexdigest()


def store_row(rows_dir: Path, task: dict[str, Any], row: dict[str, Any]) -> Path:
    """Write a finished scenario's row to ``rows_dir/<id>.json`` (atomically: a file appears
    whole or not at all), with its task's fingerprint and a checksum of both."""
    rec = {"fingerprint": task_fingerprint(task), "row": row}
    rec["check"] = _check_of(rec)
    rows_dir.mkdir(parents=True, exist_ok=True)
    dest = rows_dir / f"{task['id']}.json"
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(rec, indent=1, default=str))
    os.replace(tmp, dest)
    return dest


def load_rows(rows_dir: Path, tasks: list[dict[str, Any]], say: Callable[[str], None] | None = None
              ) -> dict[str, dict[str, Any]]:
    """The stored rows of ``tasks`` whose checks hold (task id -> row). A file that does
    not parse, fails its checksum or belongs to another spec is left to be run again, and
    ``say`` is told why."""
    say = say or (lambda m: None)
    out: dict[str, dict[str, Any]] = {}
    for t in tasks:
        f = rows_dir / f"{t['id']}.json"
        if not f.is_file():
            continue
        try:
            rec = json.loads(f.read_text())
            check = rec.pop("check")
            ok = check == _check_of(rec) and isinstance(rec.get("row"), dict) and rec["row"].get("id") == t["id"]
        except (OSError, ValueError, KeyError, AttributeError, TypeError):
            ok = False
        if not ok:
            say(f"{f}: the stored result fails its integrity check; scenario {t['id']} is run again")
            continue
        if rec.get("fingerprint") != task_fingerprint(t):
            say(f"{f}: stored for another spec of scenario {t['id']}; it is run again")
            continue
        out[t["id"]] = rec["row"]
    return out


# ----------------------------------------------------------------------------- driver
def run_campaign(campaign: Campaign | Path | str, out_dir: Path | str, workers: int | None = None,
                 scheduler=None, keep_runs: bool = False, fmu_dir: Path | str | None = None,
                 progress=None, say: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run every task not finished yet; write ``results.csv`` and ``results.md`` into
    ``out_dir``; return the rows (in task order).

    Each scenario's row is stored in ``OUT/rows/<id>.json`` as it finishes (and the results
    files rewritten), so a stopped campaign keeps what it finished and the same call resumes
    it: stored rows whose checks hold (:func:`load_rows`) are not run again. A signal
    (KeyboardInterrupt, :class:`~master.engine.signals.Stopped`) stops the running scenarios
    between two ticks and starts no queued one; it is re-raised once they have stopped.

    ``scheduler``: None (local processes), a dask scheduler address
    (``"tcp://host:8786"``), a ``distributed.Client``, or a cluster object
    (e.g. ``LocalCluster``). ``workers``: local worker processes (default:
    the CPU count); ignored with a scheduler. ``fmu_dir``: local mode only,
    the FMU folder, used as it is (default ``OUT/fmus``, built if missing or stale). ``progress``: called
    with each new row; ``say``: with each message (rows read back, rows run again)."""
    from master.engine.threads import SINGLE_THREAD_ENV

    camp = campaign if isinstance(campaign, Campaign) else load_campaign(campaign)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = camp.tasks
    rows_dir = out / ROWS_DIR
    t0 = time.perf_counter()
    done = load_rows(rows_dir, tasks, say)
    if done and say:
        say(f"{len(done)} of {len(tasks)} scenarios finished before, read back from {rows_dir}")
    rows: list[dict[str, Any] | None] = [done.get(t["id"]) for t in tasks]
    todo = [i for i, t in enumerate(tasks) if t["id"] not in done]

    def finished(i: int, row: dict[str, Any]) -> None:
        rows[i] = row
        store_row(rows_dir, tasks[i], row)
        write_results(rows, out, camp)
        if progress:
            progress(row)

    if todo and scheduler is None:
        from master.studies.runner import ensure_built

        # a folder the caller names is used as it is (only missing FMUs are built there)
        fdir = ensure_built(Path(fmu_dir) if fmu_dir else out / "fmus", quiet=True,
                            rebuild_stale=fmu_dir is None).resolve()
        check_tasks([tasks[i] for i in todo], fdir, camp.path)
        runs = str((out / "runs").resolve()) if keep_runs else None
        n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
        for k, v in SINGLE_THREAD_ENV.items():  # inherited by the spawned workers before they import numpy
            os.environ.setdefault(k, v)
        _run_local([(i, tasks[i]) for i in todo], str(fdir), runs, n, finished)
    elif todo:
        _run_dask([(i, tasks[i]) for i in todo], scheduler, finished)
    write_results(rows, out, camp, time.perf_counter() - t0)
    return rows


def _run_local(todo: list[tuple[int, dict]], fdir: str, runs: str | None, n: int,
               finished: Callable[[int, dict], None]) -> None:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init, initargs=(stop,))
    futs: dict[cf.Future, int] = {}
    try:
        futs = {ex.submit(_run_task_star, (t, fdir, runs)): i for i, t in todo}
        for f in cf.as_completed(futs):
            finished(futs[f], f.result())
    except BaseException:
        stop.set()  # every worker: no new scenario, the running ones end at their next tick
        with _signals_held():
            for f in futs:
                f.cancel()
            left = [f for f in futs if not f.cancelled()]
            cf.wait(left, timeout=STOP_GRACE_S)
            for f in left:  # those that finished while the others stopped are results too
                if f.done() and not f.cancelled() and f.exception() is None:
                    finished(futs[f], f.result())
            procs = list((getattr(ex, "_processes", None) or {}).values())  # CPython's worker processes
            ex.shutdown(wait=False, cancel_futures=True)
            deadline = time.monotonic() + STOP_EXIT_S
            for pr in procs:  # each exits once told to; one still busy after that is ended by force
                pr.join(timeout=max(0.0, deadline - time.monotonic()))
                if pr.is_alive():
                    pr.kill()
                    pr.join(timeout=STOP_EXIT_S)
        raise
    ex.shutdown(wait=True)


class _signals_held:
    """SIGINT and SIGTERM ignored while a stopping campaign waits for its workers (bounded by
    :data:`STOP_GRACE_S`), so that a second signal does not leave them running."""

    def __enter__(self):
        self._old = {}
        for sg in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sg] = signal.signal(sg, signal.SIG_IGN)
            except ValueError:  # not the main thread
                pass

    def __exit__(self, *exc):
        for sg, h in self._old.items():
            signal.signal(sg, h)
        return False


def check_tasks(tasks: list[dict], fmu_dir: Path, path: Path | str = "<campaign>") -> None:
    """Refuse, before anything runs, parameter overrides, rates, fault variables and values
    that the FMUs do not have or take (:func:`master.system.mapping.run_setup`)."""
    from master.studies.runner import system_path
    from master.system.mapping import run_setup
    from master.system.scenario import ScenarioError, parse_scenario
    from master.system.ssd import load_ssd

    cache: dict[Path, Any] = {}
    for t in tasks:
        sc = parse_scenario(t["raw"], t["base_path"])
        ssd = system_path(sc, Path(fmu_dir))
        if ssd not in cache:
            cache[ssd] = load_ssd(ssd)
        try:
            run_setup(sc, cache[ssd], t.get("algorithm", "gauss-seidel"))
        except ScenarioError as e:
            raise CampaignError(path, f"scenario {t['id']} (sea_states.{t['sea_state']}, faults.{t['fault']}, "
                                      f"variations.{t['variation']})", str(e)) from None


def _run_dask(todo: list[tuple[int, dict]], scheduler, finished: Callable[[int, dict], None]) -> None:
    from distributed import Client, Event, as_completed

    own = False
    if isinstance(scheduler, Client):
        client = scheduler
    else:
        client = Client(scheduler)
        own = True
    name = f"dpcosim-stop-{socket.gethostname()}-{os.getpid()}-{time.time_ns()}"
    stop = Event(name, client=client)
    futs = []
    try:
        futs = [client.submit(run_task, {**t, "stop_event": name}, None, None,
                              key=f"dpcosim-{t['id']}-{os.getpid()}-{time.time_ns()}", pure=False) for _, t in todo]
        index = {f.key: i for f, (i, _) in zip(futs, todo)}
        for f in as_completed(futs):
            finished(index[f.key], f.result())
    except BaseException:
        with _signals_held():
            stop.set()
            client.cancel([f for f in futs if not f.done()])
        raise
    finally:
        if own:
            client.close()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_results(rows: list[dict | None], out: Path, camp: Campaign | None = None, wall: float | None = None) -> None:
    """``results.csv`` and ``results.md`` of the rows finished so far (None: not yet), in task
    order, each file replaced whole."""
    tmp = out / f".results.csv.{os.getpid()}.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            if r is not None:
                w.writerow([_fmt(r.get(c)) for c in COLUMNS])
    os.replace(tmp, out / "results.csv")
    head = [c + (f" ({UNITS[c]})" if c in UNITS else "") for c in COLUMNS]
    lines = []
    if camp is not None:
        lines.append(f"# Campaign {camp.path.name}\n")
        if camp.description:
            lines.append(camp.description + "\n")
    n_done = sum(r is not None for r in rows)
    if n_done < len(rows):
        lines.append(f"{n_done} of {len(rows)} scenarios finished so far.\n")
    elif wall is not None:
        lines.append(f"{len(rows)} scenarios, campaign wall time {wall:.1f} s.\n")
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        if r is not None:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in COLUMNS) + " |")
    tmp = out / f".results.md.{os.getpid()}.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, out / "results.md")


def read_results(path: Path | str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


__all__ = ["Campaign", "CampaignError", "load_campaign", "parse_campaign", "run_campaign", "run_task",
           "write_results", "read_results", "ExcursionObserver", "COLUMNS", "worker_fmus", "load_rows", "store_row",
           "task_fingerprint", "ROWS_DIR"]
