"""One run of the analysis on a worker: its scenario, its acceptance criteria, its record.

A run is the spec's base scenario (station keeping at the origin, heading 0) in the Table 2-1
environment of one wind speed (master.studies.dnv), through the FMUs and the master
(master.studies.runner.run_scenario), with the seed of its (case, direction, run index)
(:meth:`Spec.seed_of`). Start (spec ``start``):

* ``"ramp"``: the vessel at rest at the setpoint, the filter and the controller at their
  initial state; wind, drift and current ramp in from zero over half the settling time (plant
  ``env.ramp``, model.py (P5)), so that a run starting in a storm starts without an impulse; the
  filter's wave model is the sea's peak (the scenario's ``[filter] wave_omega0 = "sea"``);
* ``"warm"``: the converged start: the full environment from t = 0 and the filter's bias
  estimate started at the mean environmental load (``b0``: the plant's own load (S1) in {n} at
  psi = 0, the value the filter converges to), with whatever warm-start parameters the filter
  FMU declares (:data:`FILTER_WARM_START`, set only where the built FMU has them).

Acceptance criteria (:class:`Criteria`), on the low-frequency position and heading (plant
``eta_lf``; the DP system does not counteract the wave-frequency motion) against the setpoint:

* while settling (t < settle): only a drift-off, footprint > drift_off x radius, ends the run;
* from settle on: footprint |(n, e)_LF - (n, e)_ref| <= radius, heading deviation <= heading;
* a failure case's failure happens at ``failure_at`` (after settling, so that the vessel is in
  the steady state of the environment when it fails); for ``transient_s`` after it the limits
  are transient_radius and transient_heading (the transient), then the steady limits again;
* thruster utilisation: the mean of |thrust_i| / f_max_i of every working thruster over every
  10 minutes (full scale; the table's averaging period, :data:`UTILISATION_WINDOW_FULL_S`) of the
  window (after the transient for a failure case) <= utilisation. Sustained saturation is a loss
  of the thrust reserve however the position fares, and a 10-minute mean decides it within 10
  minutes rather than at the end of a 3 h window.

A run stops at the first breach of the footprint or the heading (an observer raises
:class:`CriteriaBreach`); its record says in which phase ("settling", "window", "before the
failure", "transient", "after the failure").
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import socket
import time
from collections import deque
from pathlib import Path

from master.engine.api import Observer
from master.studies import dnv
from master.studies.capability.spec import RAMP_FRACTION, Criteria, Spec

#: filter warm-start parameters set where the filter FMU declares them: name -> what it takes
#: (``"bias"``: the mean load b0.n/e/psi in {n}); the ones the wave filter may add later go here
FILTER_WARM_START = {"b0.n": "bias.n", "b0.e": "bias.e", "b0.psi": "bias.psi"}
#: what makes a record (runs/*.json) usable: these keys with these types (checked before reuse)
RECORD_SCHEMA = {"key": str, "case": str, "direction_deg": float, "wind_mps": float, "k": int, "seed": int,
                 "task_hash": str, "held": bool, "phase": (str, type(None)), "breach": (str, type(None)),
                 "error": type(None), "max_radius_m": float, "max_heading_deg": float, "utilisation": list,
                 "end_time_s": float, "trace": list, "checksum": str}
METHOD_VERSION = 3
UTILISATION_WINDOW_FULL_S = 600.0  # s, full scale: the moving mean of the utilisation criterion  # a change of what a run measures invalidates every stored run


#: the FMU folder the client shipped to this worker process (execute.install_fmus), if it did
_SHIPPED: dict[str, str] = {}


def shipped_fmu_dir() -> str | None:
    """The folder of the FMUs the analysis's client built and shipped to this worker process, None
    if it shipped none. A run uses them as they are (as ``--fmus DIR``): the client checked them
    against its checkout, and a worker's own check can differ where only the interpreter's path
    does (``dask worker`` runs ``python3``, the command ``python``) and would build them again."""
    return _SHIPPED.get("dir")


class CriteriaBreach(Exception):
    """Raised by :class:`CriteriaObserver` to stop a run at the first breach."""


def run_raw(spec: Spec, case: str, direction: float, wind: float, k: int = 0,
            filter_vars: set[str] | None = None) -> dict:
    """The scenario dict of run ``k`` of a trial: the base scenario in the Table 2-1 environment
    at ``wind`` (m/s, the table's 10-minute mean, full scale) from ``direction`` (deg, relative to
    the bow; heading 0), with the case's failure at ``spec.failure_at``. ``filter_vars``: the
    filter FMU's variables (for the warm start; None: the ones it has always had)."""
    env = dnv.environment(wind)
    towards = (direction + 180.0) % 360.0
    r = copy.deepcopy(spec.base_raw)
    r["seed"] = spec.seed_of(case, direction, k)
    sea = {key: v for key, v in r.get("sea", {}).items() if key not in ("omega0", "Tp", "Hs", "gamma", "direction_deg")}
    if env["Hs"] > 0:
        sea.update(Hs=env["Hs"], Tp=env["Tp"], gamma=dnv.JONSWAP_GAMMA, direction_deg=towards)
    else:
        sea.update(enable=False)
    r["sea"] = sea
    r["current"] = {"speed": env["current"] / math.sqrt(spec.scale), "direction_deg": towards}  # model scale
    pars = r.setdefault("parameters", {}).setdefault("plant", {})
    # the plant's NPD gusts are about the 1-hour mean, the table's wind is the 10-minute mean (dnv (E1))
    pars.update({"wind.speed": dnv.mean_wind_1h(env["wind"]), "wind.dir": math.radians(towards),
                 "env.ramp": RAMP_FRACTION * spec.settle if spec.start == "ramp" else 0.0})
    if spec.spreading:  # the cos^2 spreading's mean drift (dnv (E2)) through the drift coefficients
        sp = dnv.sea_parameters(spec.plant_params, wind, direction)
        pars.update({key: sp[key] for key in ("drift.cx", "drift.cy", "drift.cn")})
    if spec.start == "warm":
        b = dnv.mean_load(spec.plant_params, wind, direction, spec.spreading)  # {b} = {n} at psi = 0
        values = {"bias.n": b[0], "bias.e": b[1], "bias.psi": b[2]}
        filt = r["parameters"].setdefault("ekf", {})
        for var, what in FILTER_WARM_START.items():
            if filter_vars is None or var in filter_vars:
                filt[var] = values[what]
    if spec.identify:
        # the trial's sea replaces the scenario's, so a wave model (4) set for the scenario's sea (or
        # the filter's default sigma) does not describe it: the filter identifies it in the loop, as
        # the paper's does (Sec. 2.2; fmus/mr_ekf/wave_id.py), from the first window on
        r.setdefault("filter", {})["identify"] = True
    if case != "intact":
        r["faults"] = [[spec.failure_at, c, v, val] for c, v, val in spec.cases[case].events]
    if spec.system is not None:
        r["system"] = spec.system
    return r


class CriteriaObserver(Observer):
    """The criteria of one run (module docstring); raises :class:`CriteriaBreach` at the first
    footprint or heading breach. Keeps a trace (t, n_LF, e_LF, psi_LF deg, and the filter's bias
    estimate b_hat n, e, psi where the system has the filter) every ``trace_dt`` s."""

    def __init__(self, criteria: Criteria, settle: float, f_max: list[float], failure_at: float | None = None,
                 failed: list[int] | None = None, util_window: float = 0.0, trace_dt: float = 1.0):
        self.c, self.settle, self.f_max, self.trace_dt = criteria, settle, f_max, trace_dt
        self.n_thr = len(f_max)
        self.failure_at = failure_at
        self.failed = set(failed or [])  # 1-based: thrusters lost at failure_at (not judged on utilisation)
        self.util_window = util_window  # s, model scale
        self.max_r = self.max_psi = 0.0
        self.max_r_transient = self.max_psi_transient = 0.0
        self.util_sum = [0.0] * self.n_thr
        self.n_util = 0
        self.max_util_mean = 0.0  # the highest moving mean of a judged thruster
        self._win: deque = deque()
        self._win_sum = [0.0] * self.n_thr
        self._n_win = 1
        self.trace: list[list[float]] = []
        self._next_trace = 0.0
        self.phase = "settling"

    def start(self, sim, t0):
        self._n_win = max(1, round(self.util_window / sim.base_step))
        cols = [("plant", "eta_lf.n"), ("plant", "eta_lf.e"), ("plant", "eta_lf.psi"),
                ("ctrl", "eta_ref.n"), ("ctrl", "eta_ref.e"), ("ctrl", "eta_ref.psi")]
        cols += [("plant", f"thrust[{i}]") for i in range(1, self.n_thr + 1)]
        bias = [("ekf", f"b_hat.{d}") for d in ("n", "e", "psi")]
        try:
            self.read, self.n_bias = sim.reader(cols + bias), 3
        except Exception:  # noqa: BLE001 - a system without the filter: no bias in the trace
            self.read, self.n_bias = sim.reader(cols), 0

    def _phase(self, t: float) -> str:
        if t < self.settle - 1e-9:
            return "settling"
        if self.failure_at is None:
            return "window"
        if t < self.failure_at - 1e-9:
            return "before the failure"
        if t < self.failure_at + self.c.transient_s - 1e-9:
            return "transient"
        return "after the failure"

    def observe(self, sim, tick, t):
        v = self.read()
        n, e, psi, rn, re, rpsi = (float(x) for x in v[:6])
        if t >= self._next_trace - 1e-9:
            row = [round(t, 3), n, e, math.degrees(psi)]
            if self.n_bias:
                row += [float(x) for x in v[6 + self.n_thr:]]
            self.trace.append(row)
            self._next_trace += self.trace_dt
        r = math.hypot(n - rn, e - re)
        self.phase = ph = self._phase(t)
        if ph == "settling":
            if r > self.c.drift_off * self.c.radius_m:
                raise CriteriaBreach(f"drift-off while settling: footprint {r:.4g} m > {self.c.drift_off:g} x "
                                     f"{self.c.radius_m:.4g} m at t = {t:.1f} s")
            return
        a = abs(math.degrees(math.remainder(rpsi - psi, 2.0 * math.pi)))
        if ph == "transient":
            self.max_r_transient = max(self.max_r_transient, r)
            self.max_psi_transient = max(self.max_psi_transient, a)
            lim_r, lim_a = self.c.transient_radius_m, self.c.transient_heading_deg
        else:
            self.max_r = max(self.max_r, r)
            self.max_psi = max(self.max_psi, a)
            lim_r, lim_a = self.c.radius_m, self.c.heading_deg
            if ph != "before the failure":
                self._utilisation(v, t)
        if r > lim_r:
            raise CriteriaBreach(f"footprint {r:.4g} m > {lim_r:.4g} m at t = {t:.1f} s ({ph})")
        if a > lim_a:
            raise CriteriaBreach(f"heading deviation {a:.3g} deg > {lim_a:g} deg at t = {t:.1f} s ({ph})")

    def _utilisation(self, v, t: float) -> None:
        f = self.f_max
        u = [abs(float(v[6 + i])) / f[i] for i in range(self.n_thr)]
        for i in range(self.n_thr):
            self.util_sum[i] += u[i]
            self._win_sum[i] += u[i]
        self.n_util += 1
        self._win.append(u)
        if len(self._win) > self._n_win:
            old = self._win.popleft()
            for i in range(self.n_thr):
                self._win_sum[i] -= old[i]
        if len(self._win) == self._n_win:
            judged = [i for i in range(self.n_thr) if (i + 1) not in self.failed]
            m = max(self._win_sum[i] for i in judged) / self._n_win if judged else 0.0
            self.max_util_mean = max(self.max_util_mean, m)
            if m > self.c.utilisation:
                raise CriteriaBreach(f"mean utilisation {m:.3f} > {self.c.utilisation:g} over {self.util_window:g} s "
                                     f"to t = {t:.1f} s ({self._phase(t)})")

    def short_window_mean(self) -> float | None:
        """The mean utilisation of the busiest judged thruster where the judged part was shorter than
        the moving window (None where the window filled, or nothing was judged)."""
        if self.n_util == 0 or len(self._win) >= self._n_win:
            return None
        judged = [i for i in range(self.n_thr) if (i + 1) not in self.failed]
        m = max((self._win_sum[i] for i in judged), default=0.0) / len(self._win)
        self.max_util_mean = max(self.max_util_mean, m)
        return m

    def utilisation(self) -> list[float]:
        """The mean utilisation of each thruster over the judged part of the run."""
        return [s / self.n_util if self.n_util else 0.0 for s in self.util_sum]


def run_key(case: str, direction: float, wind: float, k: int = 0) -> str:
    return f"{case}__d{direction:05.1f}__w{wind:07.3f}__s{k}"


def task_hash(task: dict) -> str:
    """Hash of everything a run's result depends on: its scenario, criteria, times, the FMUs'
    source hashes and the method version (a stored run of other inputs is not reused)."""
    blob = json.dumps({k: task[k] for k in ("raw", "criteria", "settle", "failure_at", "f_max", "failed", "sources",
                                            "util_window")}
                      | {"method": METHOD_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def checksum(record: dict) -> str:
    """The record's content checksum (every key but ``checksum``)."""
    blob = json.dumps({k: v for k, v in record.items() if k != "checksum"}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def record_problem(record, key: str | None = None) -> str | None:
    """Why a stored record cannot be reused (None: it can): not a JSON object, a key missing or
    of the wrong type, another run's key, a checksum that does not match its content."""
    if not isinstance(record, dict):
        return f"not a run record (a JSON {type(record).__name__})"
    for k, typ in RECORD_SCHEMA.items():
        if k not in record:
            return f"no '{k}'"
        ok = isinstance(record[k], typ) and not (typ in (int, float) and isinstance(record[k], bool))
        if typ is float:
            ok = isinstance(record[k], (int, float)) and not isinstance(record[k], bool)
        if not ok:
            return f"'{k}' is {type(record[k]).__name__} {record[k]!r}"
    if key is not None and record["key"] != key:
        return f"it is the record of {record['key']!r}"
    if record["checksum"] != checksum(record):
        return "its content does not match its checksum"
    return None


def judged_run(sc, obs: "CriteriaObserver", utilisation_limit: float, fmu_dir, extra_observers=(),
               engine=None) -> dict:
    """Run the scenario ``sc`` judged by ``obs`` (a :class:`CriteriaObserver`, which stops the run
    with :class:`CriteriaBreach` at the first breach), in a temporary folder that is removed after.

    Returns ``breach`` (None if held), ``phase`` (of the breach), ``error`` (one line if the run
    itself failed, None otherwise), ``wall_s`` and ``cpu_s``. A run that held whose judged part
    is shorter than the moving mean's window is judged by its own mean utilisation instead
    (:meth:`CriteriaObserver.short_window_mean` against ``utilisation_limit``)."""
    import shutil
    import tempfile

    from master.studies.runner import run_scenario

    kw = {} if engine is None else {"engine": engine}
    tmp = tempfile.mkdtemp(prefix="dpcosim_cap_")
    t0, c0 = time.perf_counter(), time.process_time()
    breach = error = None
    try:
        run_scenario(sc, Path(tmp), fmu_dir=fmu_dir, plots=False, record_interval=sc.duration,
                     extra_observers=[obs, *extra_observers], ise=False, **kw)
    except CriteriaBreach as e:
        breach = str(e)
    except Exception as e:  # noqa: BLE001 - a failed run is a record with its error
        error = f"{type(e).__name__}: {e}".splitlines()[0]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    phase = obs.phase if breach is not None else None
    short = obs.short_window_mean()
    if breach is None and error is None and short is not None and short > utilisation_limit:
        # a judged part shorter than the moving mean's 10 minutes: its own mean decides
        breach, phase = (f"mean utilisation {short:.3f} > {utilisation_limit:g} over the run's "
                         f"{obs.n_util} ticks"), obs.phase
    return {"breach": breach, "phase": phase, "error": error, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0}


def run_capability_task(task: dict, fmu_dir: str | None = None) -> dict:
    """One run on a worker: returns its record (plain values, with its checksum)."""
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    from master.studies.campaign import worker_fmus
    from master.system.scenario import parse_scenario

    fmu_dir = fmu_dir or shipped_fmu_dir() or str(worker_fmus())
    sc = parse_scenario(task["raw"], task["base_path"])
    sc.name = task["key"]
    crit = Criteria(**task["criteria"])
    obs = CriteriaObserver(crit, task["settle"], task["f_max"], task["failure_at"], task["failed"],
                           task["util_window"])
    rec = {k: task[k] for k in ("key", "case", "direction_deg", "wind_mps", "k", "seed", "task_hash")}
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    j = judged_run(sc, obs, crit.utilisation, fmu_dir)
    breach, phase, error, util = j["breach"], j["phase"], j["error"], obs.utilisation()
    rec.update(max_utilisation_10min=obs.max_util_mean, held=breach is None and error is None, phase=phase, breach=breach, error=error,
               max_radius_m=obs.max_r, max_heading_deg=obs.max_psi, max_radius_transient_m=obs.max_r_transient,
               max_heading_transient_deg=obs.max_psi_transient, utilisation=util,
               end_time_s=float(obs.trace[-1][0]) if obs.trace else 0.0, trace=obs.trace,
               wall_s=j["wall_s"], cpu_s=j["cpu_s"])
    rec["checksum"] = checksum(rec)
    return rec


__all__ = ["CriteriaBreach", "CriteriaObserver", "run_raw", "run_key", "task_hash", "checksum", "record_problem",
           "run_capability_task", "judged_run", "shipped_fmu_dir", "FILTER_WARM_START", "METHOD_VERSION"]
