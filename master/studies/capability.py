"""Time-domain DP capability analysis (DNV-ST-0111 Level 3 style), on Dask.

For each environment direction (the direction the collinear wind, waves and current
come FROM, relative to the bow, clockwise: 0 head, 90 starboard beam, 180 astern) and
each case (intact, and every failure case of the spec), the highest DP capability
number (master.studies.dnv) at which the vessel keeps position and heading within the
acceptance criteria, then a bisection on the wind speed between that number and the
next for the limiting wind speed.

One run = the spec's base scenario (station keeping at the origin, heading 0) in the
environment of one wind speed, through the FMUs and the master
(master.studies.runner.run_scenario). Acceptance criteria (:class:`Criteria`), on the
low-frequency position and heading (the DP system does not counteract the
wave-frequency motion), from ``settle`` s on:

* footprint: |(n, e)_LF - (n, e)_ref| <= radius (m);
* heading: |psi_LF - psi_ref| <= heading (deg);
* thruster utilisation: the mean of |thrust_i| / f_max_i over the window <= utilisation
  for every working thruster.

A run stops at the first breach of the footprint or the heading (an observer raises
:class:`CriteriaBreach`); the utilisation is judged at the end. A failure case applies
its events (a fault scenario of master/scenarios/faults, e.g. ``thruster1``: lost and
announced to the filter and the controller) at ``settle``, so the transient after the
failure is part of the run.

Search (per case and direction): the DP numbers are tried from the static
(Level-1-style, master.studies.dnv.static_limit) number downwards, or upwards while
held; then ``bisection_steps`` halvings of [V_n, V_n+1]. A run's result is cached by
(case, direction, wind speed): a search never runs the same environment twice, and
every finished run is a JSON file in ``OUT/runs`` which a restarted analysis reads back
(resume). Seeds are deterministic: ``seed + direction index``, the same for every case
and wind speed of a direction (common random numbers: the cases differ by the failure only).

Runs go to a Dask cluster (a LocalCluster of ``workers`` processes by default, or the
scheduler at ``scheduler``), through the campaign machinery's worker FMU handling
(master.studies.campaign). Outputs: see :func:`write_outputs`.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from master.engine.api import Observer
from master.studies import dnv
from master.system.spec import SpecError

SPEC_DIR = Path(__file__).resolve().parents[1] / "capability"
DEFAULT_SPEC = SPEC_DIR / "cs3.toml"

#: Level-3 acceptance defaults (FULL scale; our choice, configurable in the spec's [criteria]):
#: a 5 m position footprint and 3 deg heading deviation (the order of the position and heading
#: limits an operator sets for close-proximity DP work), mean thruster utilisation <= 95 % (a 5 %
#: dynamic reserve, as DNV-ST-0111's Level 1 keeps the thrust utilisation below 100 %);
#: ``drift_off``: already during settling, a footprint beyond drift_off x radius is a drift-off
#: (the run stops: the settling time is for the filter and the integral action, not for a
#: recovery from tens of metres).
DEFAULT_CRITERIA = {"radius_m": 5.0, "heading_deg": 3.0, "utilisation": 0.95, "drift_off": 3.0}
#: simulated time, FULL scale: settling before the window, and the window. 1 h by default: the
#: 3 h storm duration of time-domain station-keeping analyses (duration_full_s = 10800) costs
#: about 24 s CPU per held CS3 run and ~40 min for the 36-direction analysis on 2 cores, over
#: the 30 min budget (docs/CAPABILITY.md, "Cost")
DEFAULT_SETTLE_FULL_S = 600.0
DEFAULT_DURATION_FULL_S = 3600.0
DEFAULT_BISECTION = 1
#: the environment ramps in over this fraction of the settling time (plant env.ramp, model.py (P5))
RAMP_FRACTION = 0.5
QUICK = {"directions_deg": [float(d) for d in range(0, 360, 30)], "duration_full_s": 1800.0, "bisection_steps": 1}
_TOP = {"description", "vessel", "scenario", "system", "seed", "directions_deg", "duration_full_s", "settle_full_s",
        "bisection_steps", "max_number", "criteria", "failures", "quick", "parameters"}


class CapabilityError(SpecError):
    """A capability spec that cannot be run: file, key and reason (:class:`master.system.spec.SpecError`)."""


class CriteriaBreach(Exception):
    """Raised by :class:`CriteriaObserver` to stop a run at the first breach."""


@dataclass
class Criteria:
    radius_m: float  # model scale
    heading_deg: float
    utilisation: float
    radius_full_m: float = 0.0
    drift_off: float = 3.0

    def to_dict(self) -> dict:
        return {"radius_m_full_scale": self.radius_full_m, "radius_m_model_scale": self.radius_m,
                "heading_deg": self.heading_deg, "utilisation": self.utilisation,
                "drift_off_during_settling_x_radius": self.drift_off,
                "on": "low-frequency position and heading (plant eta_lf) against the setpoint, after settling"}


@dataclass
class Spec:
    path: Path
    description: str
    vessel: str
    base_raw: dict
    base_path: str
    scale: float  # model scale lambda (1 = full scale)
    directions: list[float]
    settle: float  # s, model scale
    duration: float  # s, model scale (settle + window)
    bisection_steps: int
    max_number: int
    criteria: Criteria
    failures: dict[str, list[tuple[str, str, Any]]]
    seed: int
    system: str | None = None
    quick: bool = False
    plant_params: dict = field(default_factory=dict)

    @property
    def cases(self) -> list[str]:
        return ["intact"] + list(self.failures)

    def failed_thrusters(self, case: str) -> list[int]:
        out = []
        for comp, var, val in self.failures.get(case, []):
            if comp == "plant" and var.startswith("thruster_failed[") and val:
                out.append(int(var[len("thruster_failed["):-1]))
        return out

    def fingerprint(self) -> str:
        """Hash of everything a run's result depends on (resume refuses other runs)."""
        blob = json.dumps({"base": self.base_raw, "settle": self.settle, "ramp": RAMP_FRACTION, "duration": self.duration,
                           "criteria": self.criteria.to_dict(), "failures": self.failures, "seed": self.seed,
                           "system": self.system}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- spec
def _num(path, key, v, lo=None, hi=None, integer=False):
    ok = not isinstance(v, bool) and isinstance(v, int if integer else (int, float)) and math.isfinite(v)
    if not ok or (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        raise CapabilityError(path, key, f"must be {'an integer' if integer else 'a number'} in {rng}, got {v!r}")
    return v


def load_spec(path: Path | str | None = None, quick: bool = False) -> Spec:
    """Parse and validate a capability spec (TOML); None = CS3's default spec."""
    from master.studies.campaign import read_toml

    path = Path(path) if path is not None else DEFAULT_SPEC
    return parse_spec(read_toml(path, CapabilityError), path, quick=quick)


def parse_spec(raw: dict, path: Path | str = "<capability>", quick: bool = False) -> Spec:
    from fmus.vessel_plant.params import check_ranges, default_params
    from master.studies.faults import load_fault
    from master.system.scenario import ScenarioError, load_scenario, parse_scenario, resolve

    path = Path(path)
    bad = sorted(set(raw) - _TOP)
    if bad:
        raise CapabilityError(path, bad[0], f"unknown key; allowed: {sorted(_TOP)}")
    if quick:
        q = dict(QUICK)
        qs = raw.get("quick", {})
        if not isinstance(qs, dict) or set(qs) - set(QUICK):
            raise CapabilityError(path, "quick", f"must be a table with keys from {sorted(QUICK)}")
        q.update(qs)
        raw = {**raw, **q}
    name = raw.get("scenario", "faults/none.toml")
    if not isinstance(name, str):
        raise CapabilityError(path, "scenario", "must be a scenario name or .toml path")
    p = Path(name)
    cands = [Path(__file__).resolve().parents[1] / "scenarios" / p, path.parent / p,
             Path(resolve(name)) if p.suffix != ".toml" else p]
    sp = next((c for c in cands if c.is_file() and c.resolve() != path.resolve()), None)
    if sp is None:
        raise CapabilityError(path, "scenario", f"no scenario {name!r}")
    try:
        base = load_scenario(sp)
    except ScenarioError as e:
        raise CapabilityError(path, "scenario", str(e)) from None
    scale = float(base.sea.get("scale", 30.0)) if base.interpretation == "froude" else 1.0
    sq = math.sqrt(scale)
    dirs = raw.get("directions_deg", [float(d) for d in range(0, 360, 10)])
    if not isinstance(dirs, list) or not dirs:
        raise CapabilityError(path, "directions_deg", "must be a non-empty list of degrees in [0, 360)")
    dirs = [float(_num(path, "directions_deg", d, 0.0, 359.999)) for d in dirs]
    settle_full = float(_num(path, "settle_full_s", raw.get("settle_full_s", DEFAULT_SETTLE_FULL_S), 0.0, 1e6))
    dur_full = float(_num(path, "duration_full_s", raw.get("duration_full_s", DEFAULT_DURATION_FULL_S), 1.0, 1e6))
    step = base.raw.get("rates", {}).get("plant", 0.05)
    settle = round(settle_full / sq / 1.0) * 1.0  # s, model scale, whole seconds
    duration = settle + max(1.0, round(dur_full / sq))
    bis = int(_num(path, "bisection_steps", raw.get("bisection_steps", DEFAULT_BISECTION), 0, 10, integer=True))
    maxn = int(_num(path, "max_number", raw.get("max_number", dnv.MAX_NUMBER), 1, dnv.MAX_NUMBER, integer=True))
    seed = int(_num(path, "seed", raw.get("seed", base.seed), 0, 2**31 - 1000, integer=True))
    crit = {**DEFAULT_CRITERIA, **raw.get("criteria", {})}
    if set(crit) - set(DEFAULT_CRITERIA):
        raise CapabilityError(path, "criteria", f"unknown key {sorted(set(crit) - set(DEFAULT_CRITERIA))[0]!r}; "
                                                f"allowed: {sorted(DEFAULT_CRITERIA)}")
    r_full = float(_num(path, "criteria.radius_m", crit["radius_m"], 1e-6, 1e4))
    criteria = Criteria(radius_m=r_full / scale, radius_full_m=r_full,
                        heading_deg=float(_num(path, "criteria.heading_deg", crit["heading_deg"], 1e-3, 180.0)),
                        utilisation=float(_num(path, "criteria.utilisation", crit["utilisation"], 0.01, 1.0)),
                        drift_off=float(_num(path, "criteria.drift_off", crit["drift_off"], 1.0, 1e3)))
    failures: dict[str, list] = {}
    fl = raw.get("failures", {})
    if not isinstance(fl, dict):
        raise CapabilityError(path, "failures", "must be a table name = fault scenario name | [[component, variable, value], ...]")
    for fname, v in fl.items():
        key = f"failures.{fname}"
        if fname == "intact":
            raise CapabilityError(path, key, "'intact' is the name of the case without failure")
        if isinstance(v, str):
            try:
                sc = load_fault(v)
            except ScenarioError as e:
                raise CapabilityError(path, key, str(e)) from None
            ev = [(c, var, val) for _, c, var, val in sc.faults]
        elif isinstance(v, list) and all(isinstance(e, list) and len(e) == 3 for e in v):
            ev = [tuple(e) for e in v]
        else:
            raise CapabilityError(path, key, f"must be a fault scenario name or [[component, variable, value], ...], "
                                             f"got {v!r}")
        failures[fname] = ev
    r = copy.deepcopy(base.raw)
    r["duration"] = float(duration)
    r["setpoints"] = [s for s in r.get("setpoints", [[0.0, 0.0, 0.0, 0.0]]) if s[0] <= duration][:1]
    r["faults"] = []
    r.pop("description", None)
    extra = raw.get("parameters", {})
    if not isinstance(extra, dict) or any(not isinstance(v, dict) for v in extra.values()):
        raise CapabilityError(path, "parameters", "must be a table {component = {variable = value}}")
    for comp, pars in extra.items():
        r.setdefault("parameters", {}).setdefault(comp, {}).update(pars)
    plant_params = default_params()
    try:
        merged = parse_scenario(r, base.path)
        plant_params.update({k: v for k, v in merged.fmu_parameters().get("plant", {}).items() if k in plant_params})
        check_ranges(plant_params)
    except (ScenarioError, Exception) as e:  # noqa: BLE001 - named, never silent
        raise CapabilityError(path, "parameters" if extra else "scenario", str(e)) from None
    if step and abs(settle / step - round(settle / step)) > 1e-9:
        raise CapabilityError(path, "settle_full_s", "the model-scale settling time must be a whole number of steps")
    desc = raw.get("description", "")
    vessel = raw.get("vessel", base.name)
    if not isinstance(desc, str) or not isinstance(vessel, str):
        raise CapabilityError(path, "description", "description and vessel must be strings")
    system = raw.get("system")
    if system is not None and not isinstance(system, str):
        raise CapabilityError(path, "system", "must be a string (a controller name or .ssd)")
    return Spec(path=path, description=desc, vessel=vessel, base_raw=r, base_path=str(base.path), scale=scale,
                directions=dirs, settle=float(settle), duration=float(duration), bisection_steps=bis, max_number=maxn,
                criteria=criteria, failures=failures, seed=seed, system=system, quick=quick, plant_params=plant_params)


# ----------------------------------------------------------------------------- one run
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
    pars.update({"wind.speed": env["wind"], "wind.dir": math.radians(towards), "env.ramp": RAMP_FRACTION * spec.settle})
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


# ----------------------------------------------------------------------------- search
class Search:
    """The limit of one (case, direction). Numbers: integer bisection on the bracket
    (held, failed) = (0, max + 1), first trying ``start`` (the static number), so a
    monotone outcome is found in about log2(12) runs; then ``steps`` wind bisections of
    [V_n, V_n+1]. ``next()`` gives the wind speed to try (None when done), ``feed(held)``
    its outcome."""

    def __init__(self, case: str, direction: float, start: int, max_number: int, steps: int):
        self.case, self.direction, self.max_number, self.steps = case, direction, max_number, steps
        self.held_n, self.fail_n = 0, max_number + 1  # number 0 (calm) holds; above max: not tested
        self.n = max(1, min(start, max_number))
        self.lo = self.hi = None  # wind bracket during bisection
        self.done_steps = 0
        self.result: tuple[int, float, bool] | None = None  # (number, limit wind, capped at max)
        self.tried = 0

    def next(self) -> float | None:
        if self.result is not None:
            return None
        if self.lo is None:
            return dnv.wind_of(self.n)
        return 0.5 * (self.lo + self.hi)

    def feed(self, held: bool) -> None:
        self.tried += 1
        if self.lo is None:  # number bisection
            if held:
                self.held_n = self.n
            else:
                self.fail_n = self.n
            if self.fail_n - self.held_n > 1:
                self.n = (self.held_n + self.fail_n) // 2
                return
            if self.held_n >= self.max_number:
                self.result = (self.held_n, dnv.wind_of(self.held_n), True)
                return
            self.lo, self.hi = dnv.wind_of(self.held_n), dnv.wind_of(self.held_n + 1)
            if self.steps == 0:
                self.result = (self.held_n, self.lo, False)
            return
        mid = 0.5 * (self.lo + self.hi)
        if held:
            self.lo = mid
        else:
            self.hi = mid
        self.done_steps += 1
        if self.done_steps >= self.steps:
            self.result = (self.held_n, self.lo, False)

    def remaining_estimate(self) -> int:
        if self.result is not None:
            return 0
        if self.lo is None:
            return max(1, math.ceil(math.log2(max(2, self.fail_n - self.held_n)))) + self.steps
        return self.steps - self.done_steps


def static_limits(spec: Spec) -> dict[str, list[float]]:
    """Level-1-style static limit (m/s, full scale) per case and direction."""
    return {case: [dnv.static_limit(spec.plant_params, d, spec.failed_thrusters(case)) for d in spec.directions]
            for case in spec.cases}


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


def summarise(spec: Spec, searches: list[Search], statics: dict, records: dict, wall: float, n_new: int,
              resumed: int) -> dict:
    cases: dict[str, dict] = {}
    step = {}
    for case in spec.cases:
        ss = [s for s in searches if s.case == case]
        cases[case] = {"dp_number": [s.result[0] for s in ss], "limit_wind_mps": [round(s.result[1], 4) for s in ss],
                       "capped": [s.result[2] for s in ss],
                       "static_dp_number": [dnv.number_of(v) for v in statics[case]],
                       "static_limit_wind_mps": [round(v, 4) for v in statics[case]],
                       "failed_thrusters": spec.failed_thrusters(case)}
        step[case] = [(dnv.wind_of(min(s.result[0] + 1, dnv.MAX_NUMBER)) - dnv.wind_of(s.result[0]))
                      / 2 ** spec.bisection_steps for s in ss]
    checks = {"time_domain_above_static": {}, "failure_above_intact": {}}
    for case in spec.cases:
        c = cases[case]
        checks["time_domain_above_static"][case] = [
            spec.directions[i] for i in range(len(spec.directions))
            if c["limit_wind_mps"][i] > c["static_limit_wind_mps"][i] + step[case][i] + 1e-9]
        if case != "intact":
            it = cases["intact"]
            checks["failure_above_intact"][case] = [
                spec.directions[i] for i in range(len(spec.directions))
                if c["limit_wind_mps"][i] > it["limit_wind_mps"][i] + step["intact"][i] + 1e-9]
    return {"vessel": spec.vessel, "description": spec.description, "criteria": spec.criteria.to_dict(),
            "directions_deg": spec.directions, "direction_convention": "environment coming FROM, relative to the bow, "
            "clockwise (0 head, 90 starboard beam); wind, waves and current collinear",
            "cases": cases, "runs": len(records), "runs_new": n_new, "runs_resumed": resumed, "wall_s": round(wall, 2),
            "scale": spec.scale, "duration_s_model": spec.duration, "settle_s_model": spec.settle,
            "duration_s_full": spec.duration * math.sqrt(spec.scale), "bisection_steps": spec.bisection_steps,
            "quick": spec.quick, "environment": [list(r) for r in dnv.DNV_TABLE],
            "environment_columns": ["dp_number", "wind_mps", "Hs_m", "Tp_s", "current_mps"], "checks": checks,
            "spec": str(spec.path)}


# ----------------------------------------------------------------------------- outputs
def write_outputs(spec: Spec, res: dict, records: dict, out: Path) -> None:
    """capability.json, capability.md, capability.png and footprints/dir_XXX.png."""
    (out / "capability.json").write_text(json.dumps(res, indent=2))
    (out / "capability.md").write_text(markdown(res))
    plot_polar(res, out / "capability.png")
    plot_footprints(spec, res, records, out / "footprints")


def markdown(res: dict) -> str:
    cases = list(res["cases"])
    c = res["criteria"]
    lines = [f"# DP capability: {res['vessel']}\n", res.get("description", "") + "\n",
             f"Time-domain (DNV-ST-0111 Level 3 style); criteria: footprint {c['radius_m_full_scale']:g} m (full scale), "
             f"heading {c['heading_deg']:g} deg, mean thruster utilisation <= {c['utilisation']:g}; "
             f"{res['duration_s_full']:.0f} s full scale per run ({res['duration_s_model']:g} s model scale), "
             f"{res['bisection_steps']} wind bisection step(s) between numbers. {res['runs']} runs "
             f"({res['runs_new']} new), {res['wall_s']:.0f} s wall.\n",
             "Direction: environment coming from (deg, relative to the bow, clockwise). Each cell: DP number "
             "(limiting wind speed m/s, full scale); static = Level-1-style balance of the same force models.\n"]
    head = ["direction (deg)"]
    for case in cases:
        head += [f"{case}", f"{case} static"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for i, d in enumerate(res["directions_deg"]):
        row = [f"{d:g}"]
        for case in cases:
            cc = res["cases"][case]
            cap = ">=" if cc["capped"][i] else ""
            row += [f"{cc['dp_number'][i]} ({cap}{cc['limit_wind_mps'][i]:.1f})",
                    f"{cc['static_dp_number'][i]} ({cc['static_limit_wind_mps'][i]:.1f})"]
        lines.append("| " + " | ".join(row) + " |")
    ch = res["checks"]
    lines.append("")
    for case, dirs in ch["time_domain_above_static"].items():
        lines.append(f"- {case}: time-domain limit above the static limit by more than one bisection step at: "
                     f"{', '.join(f'{d:g}' for d in dirs) if dirs else 'no direction'}")
    for case, dirs in ch["failure_above_intact"].items():
        lines.append(f"- {case}: holds more than one bisection step above the intact vessel at: "
                     f"{', '.join(f'{d:g}' for d in dirs) if dirs else 'no direction'}")
    return "\n".join(lines) + "\n"


def plot_polar(res: dict, png: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(7.5, 7.5))
    ax = fig.add_subplot(111, projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    d = np.radians(res["directions_deg"] + res["directions_deg"][:1])
    styles = ["-", "--", "-.", ":"]
    for k, (case, c) in enumerate(res["cases"].items()):
        v = c["limit_wind_mps"] + c["limit_wind_mps"][:1]
        ax.plot(d, v, styles[k % 4], lw=2, marker="o", ms=3, label=f"{case} (time domain)")
        sv = c["static_limit_wind_mps"] + c["static_limit_wind_mps"][:1]
        ax.plot(d, sv, styles[k % 4], lw=0.8, color=ax.lines[-1].get_color(), alpha=0.6, label=f"{case} (static)")
    rings = [r for r in dnv.DNV_TABLE if r[0] > 0]
    ax.set_rgrids([r[1] for r in rings], labels=[f"DP{r[0]}" for r in rings], fontsize=7, angle=100)
    ax.set_ylim(0, dnv.DNV_TABLE[-1][1] * 1.02)
    ax.set_title(f"DP capability: {res['vessel']}\nlimiting wind speed (m/s, full scale) by environment direction "
                 f"(from, deg)", fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8, ncol=2)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def plot_footprints(spec: Spec, res: dict, records: dict, folder: Path) -> list[Path]:
    """Per direction: the LF footprint (n, e) of the run at each case's limiting wind speed,
    and of the first breached run above it, with the criteria circle (model-scale metres)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    R = spec.criteria.radius_m
    out = []
    for i, d in enumerate(res["directions_deg"]):
        fig, ax = plt.subplots(figsize=(5, 5))
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(R * np.sin(th), R * np.cos(th), "k--", lw=1, label=f"footprint {spec.criteria.radius_full_m:g} m full")
        for case, c in res["cases"].items():
            lim = c["limit_wind_mps"][i]
            rk = records.get(run_key(case, d, lim))
            above = sorted((r for r in records.values() if r["case"] == case and r["direction_deg"] == d
                            and r["wind_mps"] > lim + 1e-9), key=lambda r: r["wind_mps"])
            for r, ls, lab in ((rk, "-", "held"), (above[0] if above else None, ":", "breached")):
                if r is None or not r.get("trace"):
                    continue
                tr = np.array(r["trace"])
                w = tr[:, 0] >= spec.settle - 1e-9  # the settling part in grey
                ax.plot(tr[~w, 2], tr[~w, 1], ls, lw=0.5, color="0.75")
                ax.plot(tr[w, 2], tr[w, 1], ls, lw=0.8, label=f"{case} {r['wind_mps']:.1f} m/s ({lab})")
        ax.set_aspect("equal")
        ax.set_xlim(-2.5 * R, 2.5 * R)
        ax.set_ylim(-2.5 * R, 2.5 * R)
        ax.set_xlabel("east (m, model scale)" if spec.scale > 1 else "east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"{res['vessel']}: environment from {d:g} deg", fontsize=9)
        ax.legend(fontsize=6, loc="upper right")
        fig.tight_layout()
        p = folder / f"dir_{int(round(d)):03d}.png"
        fig.savefig(p, dpi=80)
        plt.close(fig)
        out.append(p)
    return out


__all__ = ["Spec", "Criteria", "CapabilityError", "CriteriaBreach", "CriteriaObserver", "Search", "load_spec",
           "parse_spec", "run_raw", "run_capability_task", "run_analysis", "static_limits", "summarise", "markdown",
           "plot_polar", "DEFAULT_SPEC", "DEFAULT_CRITERIA"]
