"""The capability spec (TOML): parsed and checked before anything runs."""
from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.studies import dnv
from master.system.spec import SpecError

SPEC_DIR = Path(__file__).resolve().parents[2] / "capability"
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
    cands = [Path(__file__).resolve().parents[2] / "scenarios" / p, path.parent / p,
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


