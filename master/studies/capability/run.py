"""One run of the analysis on a worker: its scenario, its acceptance criteria, its record."""
from __future__ import annotations

import copy
import math
import os
import socket
import time
from pathlib import Path

from master.engine.api import Observer
from master.studies import dnv
from master.studies.capability.spec import RAMP_FRACTION, Criteria, Spec


class CriteriaBreach(Exception):
    """Raised by :class:`CriteriaObserver` to stop a run at the first breach."""


def run_raw(spec: Spec, case: str, direction: float, wind: float) -> dict:
    """The scenario dict of one run: the base scenario in the DNV environment at ``wind``
    (full scale) from ``direction`` (deg, relative to the bow; heading 0), with the case's
    failure at ``settle``."""
    env = dnv.environment(wind)
    towards = (direction + 180.0) % 360.0
    r = copy.deepcopy(spec.base_raw)
    i_dir = spec.directions.index(direction) if direction in spec.directions else int(round(direction / 10.0))
    r["seed"] = spec.seed + i_dir
    sea = {k: v for k, v in r.get("sea", {}).items() if k not in ("omega0", "Tp", "Hs", "gamma", "direction_deg")}
    if env["Hs"] > 0:
        sea.update(Hs=env["Hs"], Tp=env["Tp"], gamma=dnv.JONSWAP_GAMMA, direction_deg=towards)
    else:
        sea.update(enable=False)
    r["sea"] = sea
    r["current"] = {"speed": env["current"] / math.sqrt(spec.scale), "direction_deg": towards}  # model scale
    pars = r.setdefault("parameters", {}).setdefault("plant", {})
    # the plant's NPD gusts are about the 1-hour mean, the table's wind is the 10-minute mean (dnv (E1));
    # the cos^2 spreading's mean drift (dnv (E2)) through the drift coefficients
    pars.update({"wind.speed": dnv.mean_wind_1h(env["wind"]), "wind.dir": math.radians(towards),
                 "env.ramp": RAMP_FRACTION * spec.settle})
    sp = dnv.sea_parameters(spec.plant_params, wind, direction)
    pars.update({k: sp[k] for k in ("drift.cx", "drift.cy", "drift.cn")})
    if case != "intact":
        r["faults"] = [[spec.settle, c, v, val] for c, v, val in spec.failures[case]]
    if spec.system is not None:
        r["system"] = spec.system
    return r


class CriteriaObserver(Observer):
    """Footprint, heading and utilisation of one run (see the module docstring); raises
    :class:`CriteriaBreach` at the first footprint or heading breach after ``settle``.
    Keeps a footprint trace (t, n_LF, e_LF, psi_LF deg) every ``trace_dt`` s."""

    def __init__(self, criteria: Criteria, settle: float, n_thr: int, f_max: list[float], trace_dt: float = 1.0):
        self.c, self.settle, self.n_thr, self.f_max, self.trace_dt = criteria, settle, n_thr, f_max, trace_dt
        self.max_r = 0.0
        self.max_psi = 0.0
        self.util_sum = [0.0] * n_thr
        self.n_util = 0
        self.trace: list[list[float]] = []
        self._next_trace = 0.0

    def start(self, sim, t0):
        cols = [("plant", "eta_lf.n"), ("plant", "eta_lf.e"), ("plant", "eta_lf.psi"),
                ("ctrl", "eta_ref.n"), ("ctrl", "eta_ref.e"), ("ctrl", "eta_ref.psi")]
        cols += [("plant", f"thrust[{i}]") for i in range(1, self.n_thr + 1)]
        self.read = sim.reader(cols)

    def observe(self, sim, tick, t):
        v = self.read()
        n, e, psi, rn, re, rpsi = (float(x) for x in v[:6])
        if t >= self._next_trace - 1e-9:
            self.trace.append([round(t, 3), n, e, math.degrees(psi)])
            self._next_trace += self.trace_dt
        r = math.hypot(n - rn, e - re)
        if t < self.settle - 1e-9:
            if r > self.c.drift_off * self.c.radius_m:
                raise CriteriaBreach(f"drift-off while settling: footprint {r:.4g} m > {self.c.drift_off:g} x "
                                     f"{self.c.radius_m:.4g} m at t = {t:.1f} s")
            return
        a = abs(math.degrees(math.remainder(rpsi - psi, 2.0 * math.pi)))
        self.max_r = max(self.max_r, r)
        self.max_psi = max(self.max_psi, a)
        f = self.f_max
        for i in range(self.n_thr):
            self.util_sum[i] += abs(float(v[6 + i])) / f[i]
        self.n_util += 1
        if r > self.c.radius_m:
            raise CriteriaBreach(f"footprint {r:.4g} m > {self.c.radius_m:.4g} m at t = {t:.1f} s")
        if a > self.c.heading_deg:
            raise CriteriaBreach(f"heading deviation {a:.3g} deg > {self.c.heading_deg:g} deg at t = {t:.1f} s")

    def utilisation(self) -> list[float]:
        return [s / self.n_util if self.n_util else 0.0 for s in self.util_sum]


def run_key(case: str, direction: float, wind: float) -> str:
    return f"{case}__d{direction:05.1f}__w{wind:07.3f}"


def run_capability_task(task: dict, fmu_dir: str | None = None) -> dict:
    """One run on a worker: returns its record (plain values)."""
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    import shutil
    import tempfile

    from master.studies.campaign import worker_fmus
    from master.studies.runner import run_scenario
    from master.system.scenario import parse_scenario

    fmu_dir = fmu_dir or str(worker_fmus())
    sc = parse_scenario(task["raw"], task["base_path"])
    sc.name = task["key"]
    crit = Criteria(**task["criteria"])
    obs = CriteriaObserver(crit, task["settle"], len(task["f_max"]), task["f_max"])
    rec = {k: task[k] for k in ("key", "case", "direction_deg", "wind_mps", "seed", "fingerprint")}
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    tmp = tempfile.mkdtemp(prefix="dpcosim_cap_")
    t0, c0 = time.perf_counter(), time.process_time()
    breach = error = None
    try:
        run_scenario(sc, Path(tmp), fmu_dir=fmu_dir, plots=False, record_interval=sc.duration,
                     extra_observers=[obs])
    except CriteriaBreach as e:
        breach = str(e)
    except Exception as e:  # noqa: BLE001 - a failed run is a record with its error
        error = f"{type(e).__name__}: {e}".splitlines()[0]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    util = obs.utilisation()
    working = [i for i in range(len(util)) if (i + 1) not in task["failed"]]
    max_util = max((util[i] for i in working), default=0.0)
    if breach is None and error is None and max_util > crit.utilisation:
        breach = f"mean utilisation {max_util:.3f} > {crit.utilisation:g}"
    rec.update(held=breach is None and error is None, breach=breach, error=error, max_radius_m=obs.max_r,
               max_heading_deg=obs.max_psi, utilisation=util, end_time_s=obs.trace[-1][0] if obs.trace else 0.0,
               trace=obs.trace, wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
    return rec


