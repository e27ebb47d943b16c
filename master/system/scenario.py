"""Scenarios: small TOML files (tomllib), strictly validated before any run.

A scenario says *what happens* (sea, current, setpoints, faults, initial
state, rates, parameter overrides); the .ssd says *what is connected*. Any
unknown key, wrong type, bad value or time beyond the duration is refused
with :class:`ScenarioError` naming the file, the key and the reason.

Format (all keys but ``duration`` and ``setpoints`` optional)::

    description = "..."
    duration = 2000.0            # s
    seed = 1                     # plant random seed (waves, bias, sensor noise)
    interpretation = "froude"    # Table 1 sea state: "froude" (scaled to 1:scale) | "unscaled"
    system = "SystemStructure.ssd"   # optional .ssd (relative to the FMU folder) or a controller name

    [sea]                        # FULL scale, as in the paper's Table 1
    Hs = 0.05                    # m, significant wave height
    omega0 = 1.455               # rad/s, JONSWAP peak frequency (or Tp = ... s, not both)
    gamma = 3.3                  # JONSWAP peak enhancement
    direction_deg = 150.0        # direction the waves travel towards, {n}
    scale = 30.0                 # model scale factor
    # enable = false             # no first-order waves and no wave drift (calm water)

    [current]                    # MODEL scale
    speed = 0.0                  # m/s
    direction_deg = 0.0          # direction it flows towards, {n}

    [initial]                    # MODEL scale, low-frequency state at t = 0
    n = 0.0                      # m
    e = 0.0                      # m
    psi_deg = 0.0                # deg (a number, or "first-setpoint")

    [rates]                      # communication step of each component, s
    plant = 0.05
    ekf = 0.1
    ctrl = 0.1

    setpoints = [[0.0, 0.0, 0.0, 0.0], [1000.0, 2.0, 2.0, 20.0]]  # [t s, n m, e m, psi deg | "atan2(n,e)"]
    faults = [[500.0, "plant", "thruster_failed[3]", true]]        # [t s, component, variable, value]

    [filter]
    wave_omega0 = "sea"          # filter wave model (4) omega0: "sea" (the sea's peak, model
                                 # scale, default), "default" (the FMU's), "first-guess" (0.9 rad/s
                                 # full scale under this interpretation), or rad/s (model scale)
    identify = false             # in-loop wave identification (paper Sec. 2.2): wave_id.enabled,
                                 # with wave_id.scale from the interpretation
    sea_state = "any"            # Table 1 band a credible identified peak must lie in

    [parameters.plant]           # any FMI parameter (or input start value), by component
    "wave.n_comp" = 100

Sea-state mapping onto the plant's FMI parameters: ``sea.Hs``,
``sea.omega0``/``sea.Tp``, ``sea.gamma``, ``sea.dir`` (rad), ``sea.scale``
and ``sea.froude`` (true for ``interpretation = "froude"``); the plant does
the scaling. Current: the plant inputs ``current.speed``/``current.dir``.
Initial state: ``eta0.n/e/psi``. Setpoints: the controller inputs
``eta_ref.n/e/psi``, written by an event manipulator at their times.

Order: setpoints and faults follow one rule: each list is written in time
order, or the scenario is refused with the entry named (never sorted
silently). Faults at the same time are applied in the order listed (a later
one on the same variable wins); two setpoints at the same time are refused.
:meth:`Scenario.events` merges the two lists by time (stably: at equal times
the setpoints come first, then the faults as listed).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.system.paper_system import CONTROLLER, FILTER, PLANT
from master.system.ssd import SystemDescription
from master.system.spec import SpecError

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
INTERPRETATIONS = ("froude", "unscaled")
# rad/s FULL scale: the filter's first guess of the wave peak before identification (``wave_omega0 =
# "first-guess"``): mid-band of Table 1's moderate sea, the mr_ekf default; not the scenario's own peak
FIRST_GUESS_OMEGA0_FULL = 0.9
ID_INTERVAL_FULL = 1200.0  # s FULL scale: the paper's 20 min identification interval (Sec. 2.2)


class ScenarioError(SpecError):
    """A scenario that cannot be run: file, key and reason (:class:`master.system.spec.SpecError`)."""


@dataclass
class Scenario:
    path: Path
    name: str
    description: str
    duration: float  # s
    seed: int
    interpretation: str
    sea: dict[str, float]  # full scale: Hs m, omega0 rad/s | Tp s, gamma, direction_deg, scale, enable
    current: dict[str, float]  # model scale: speed m/s, direction_deg
    initial: dict[str, float]  # n m, e m, psi_deg
    rates: dict[str, float]  # s
    setpoints: list[tuple[float, float, float, float]]  # (t s, n m, e m, psi rad)
    faults: list[tuple[float, str, str, Any]]
    parameters: dict[str, dict[str, Any]]
    system: str | None = None
    filter: dict[str, Any] = field(default_factory=dict)  # wave_omega0: "sea" | "default" | rad/s (model scale)
    raw: dict = field(default_factory=dict)

    # --------------------------------------------------------- derived
    def with_overrides(self, duration: float | None = None, seed: int | None = None,
                       interpretation: str | None = None,
                       parameters: dict[str, dict[str, Any]] | None = None) -> "Scenario":
        """A copy with a shorter duration (events after it are dropped), another
        seed, another Table-1 interpretation or more parameter overrides."""
        import copy

        s = copy.deepcopy(self)
        for comp, pars in (parameters or {}).items():
            s.parameters.setdefault(comp, {}).update(pars)
        if duration is not None:
            if not (duration > 0) or not math.isfinite(duration):
                raise ScenarioError(self.path, "duration", f"stop time {duration!r} s must be > 0")
            s.duration = float(duration)
            s.setpoints = [p for p in s.setpoints if p[0] <= duration]
            s.faults = [f for f in s.faults if f[0] <= duration]
        if seed is not None:
            s.seed = int(seed)
        if interpretation is not None:
            if interpretation not in INTERPRETATIONS:
                raise ScenarioError(self.path, "interpretation", f"{interpretation!r} not in {INTERPRETATIONS}")
            s.interpretation = interpretation
        return s

    def fmu_parameters(self) -> dict[str, dict[str, Any]]:
        """FMI parameter/start values per component (plant sea state, seed,
        initial state, current; then the explicit overrides)."""
        plant: dict[str, Any] = {"seed": self.seed}
        sea = self.sea
        if sea.get("enable", True) is False:
            plant["wave.mode"] = 0
            plant["drift.enable"] = False
        if "Hs" in sea:
            plant["sea.Hs"] = sea["Hs"]
        if "omega0" in sea:
            plant["sea.omega0"] = sea["omega0"]
        if "Tp" in sea:
            plant["sea.Tp"] = sea["Tp"]
        if "gamma" in sea:
            plant["sea.gamma"] = sea["gamma"]
        if "direction_deg" in sea:
            plant["sea.dir"] = math.radians(sea["direction_deg"])
        if "scale" in sea:
            plant["sea.scale"] = sea["scale"]
        plant["sea.froude"] = self.interpretation == "froude"
        plant["eta0.n"] = self.initial.get("n", 0.0)
        plant["eta0.e"] = self.initial.get("e", 0.0)
        plant["eta0.psi"] = self.initial_psi()
        if self.current:
            plant["current.speed"] = self.current.get("speed", 0.0)
            plant["current.dir"] = math.radians(self.current.get("direction_deg", 0.0))
        # one initial state for the whole system (docs/INTERFACES.md, "Start-up"): the plant starts
        # there, the filter's prior eta0.* is it, and the controller's reference starts from it
        eta0 = {"n": plant["eta0.n"], "e": plant["eta0.e"], "psi": plant["eta0.psi"]}
        filt: dict[str, Any] = {f"eta0.{k}": v for k, v in eta0.items()}
        ctrl: dict[str, Any] = {"ref.start": 1, **{f"ref.eta0.{k}": v for k, v in eta0.items()}}
        out: dict[str, dict[str, Any]] = {PLANT: plant, FILTER: filt, CONTROLLER: ctrl}
        w = self.filter.get("wave_omega0", "sea")
        froude_scale = math.sqrt(self.sea.get("scale", 30.0)) if self.interpretation == "froude" else 1.0
        if w == "sea":  # the sea's peak frequency (model scale): what a perfect identification would give
            w0 = self.model_omega0()
        elif w == "first-guess":  # knows only "a Table 1 sea": the filter's default 0.9 rad/s full scale
            w0 = FIRST_GUESS_OMEGA0_FULL * froude_scale
        else:
            w0 = None if w == "default" else float(w)
        if w0 is not None and self.sea.get("enable", True) is not False:
            filt.update({f"wave.omega0.{k}": w0 for k in ("n", "e", "psi")})
        if self.filter.get("identify", False):
            # in-loop identification of (4) (paper Sec. 2.2, docs/WAVE_ID.md): the Table 1 band and the
            # 20 min interval (window = interval) at the scale of this interpretation's sea: Froude-scaled
            # (219 s at 1:30) or as they are (1200 s: unscaled periods of 7 s need a 340 s window)
            lam = self.sea.get("scale", 30.0) if self.interpretation == "froude" else 1.0
            filt.update({"wave_id.enabled": True, "wave_id.scale": lam,
                         "wave_id.interval": ID_INTERVAL_FULL / math.sqrt(lam),
                         "wave_id.window": ID_INTERVAL_FULL / math.sqrt(lam),
                         "wave_id.sea_state": SEA_STATES.index(self.filter.get("sea_state", "any"))})
        for comp, pars in self.parameters.items():
            out.setdefault(comp, {}).update(pars)
        return out

    def model_omega0(self) -> float | None:
        """Peak frequency of the sea at MODEL scale (rad/s) under this
        interpretation: Froude omega0 * sqrt(scale), unscaled omega0."""
        if "Tp" in self.sea:
            w = 2.0 * math.pi / self.sea["Tp"]
        elif "omega0" in self.sea:
            w = self.sea["omega0"]
        else:
            return None
        return w * math.sqrt(self.sea.get("scale", 30.0)) if self.interpretation == "froude" else w

    def initial_psi(self) -> float:
        """rad"""
        p = self.initial.get("psi_deg", 0.0)
        if p == "first-setpoint":
            return self.setpoints[0][3]
        return math.radians(p)

    def events(self) -> list[tuple[float, str, str, Any]]:
        """Setpoints and faults as (time s, component, variable, value), in time
        order; a stable merge (each list is already in order, see the module doc)."""
        ev: list[tuple[float, str, str, Any]] = []
        for t, n, e, psi in self.setpoints:
            ev += [(t, CONTROLLER, "eta_ref.n", n), (t, CONTROLLER, "eta_ref.e", e), (t, CONTROLLER, "eta_ref.psi", psi)]
        ev += list(self.faults)
        return sorted(ev, key=lambda x: x[0])

    def setpoint_at(self, t: float) -> tuple[float, float, float]:
        cur = self.setpoints[0][1:]
        for p in self.setpoints:
            if p[0] <= t:
                cur = p[1:]
        return cur

    def to_dict(self) -> dict:
        return dict(name=self.name, file=str(self.path), description=self.description, duration=self.duration,
                    seed=self.seed, interpretation=self.interpretation, sea=self.sea, current=self.current,
                    initial=self.initial, rates=self.rates,
                    setpoints=[[t, n, e, math.degrees(p)] for t, n, e, p in self.setpoints],
                    faults=[list(f) for f in self.faults], parameters=self.parameters, system=self.system,
                    filter=self.filter, fmu_parameters=self.fmu_parameters())

    # --------------------------------------------------------- checks against the FMUs
    def check_against(self, system: SystemDescription) -> None:
        """Refuse parameter overrides, rates and fault variables that the
        system's FMUs do not have (file, key, reason)."""
        comps = system.components
        for c in self.rates:
            if c not in comps:
                raise ScenarioError(self.path, f"rates.{c}", f"no component '{c}' in {system.path.name}; "
                                    f"components: {list(comps)}")
        for c, pars in self.fmu_parameters().items():
            if c == FILTER and c not in self.parameters and c not in comps:
                continue  # the derived filter wave model only applies to systems with a filter
            if c not in comps:
                raise ScenarioError(self.path, f"parameters.{c}", f"no component '{c}' in {system.path.name}; "
                                    f"components: {list(comps)}")
            for var, val in pars.items():
                key = f"parameters.{c}.{var}" if var in self.parameters.get(c, {}) else f"{c}.{var} (from the scenario)"
                v = comps[c].variables.get(var)
                if v is None:
                    raise ScenarioError(self.path, key, f"FMU '{comps[c].source}' has no variable '{var}'")
                if v.causality not in ("parameter", "input"):
                    raise ScenarioError(self.path, key, f"'{var}' is an {v.causality}; only parameters and inputs "
                                        "can be given values")
                _check_value(self.path, key, v, val)
        for i, (t, c, var, val) in enumerate(self.events()):
            if c not in comps:
                raise ScenarioError(self.path, f"faults/setpoints ({t:g} s)", f"no component '{c}'")
            v = comps[c].variables.get(var)
            if v is None:
                raise ScenarioError(self.path, f"faults ({t:g} s, {c})", f"FMU '{comps[c].source}' has no variable "
                                    f"'{var}'")
            if v.causality != "input":
                raise ScenarioError(self.path, f"faults ({t:g} s, {c}.{var})", f"'{var}' is an {v.causality}; "
                                    "events can only write inputs")
            _check_value(self.path, f"faults ({t:g} s, {c}.{var})", v, val)


def parse_param_option(text: str) -> tuple[str, str, Any]:
    """``COMP.VAR=VALUE`` (command line) -> (component, variable, value);
    VALUE is true/false, an integer or a number."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ValueError(f"--param {text!r}: expected COMPONENT.VARIABLE=VALUE, e.g. plant.thr.slew=10")
    lhs, rhs = text.split("=", 1)
    comp, var = lhs.split(".", 1)
    r = rhs.strip().lower()
    if r in ("true", "false"):
        return comp, var, r == "true"
    try:
        return comp, var, int(rhs)
    except ValueError:
        pass
    try:
        v = float(rhs)
    except ValueError:
        raise ValueError(f"--param {text!r}: value {rhs!r} is not true/false or a number") from None
    if not math.isfinite(v):
        raise ValueError(f"--param {text!r}: value must be finite")
    return comp, var, v


def params_from_options(items: list[str] | None) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for it in items or []:
        c, v, val = parse_param_option(it)
        out.setdefault(c, {})[v] = val
    return out


def _check_value(path, key, v, val) -> None:
    typ = v.type
    if typ == "Boolean" and not isinstance(val, bool):
        raise ScenarioError(path, key, f"'{v.name}' is Boolean; got {val!r}")
    if typ == "Integer" and (isinstance(val, bool) or not isinstance(val, int)):
        raise ScenarioError(path, key, f"'{v.name}' is Integer; got {val!r}")
    if typ == "Real":
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ScenarioError(path, key, f"'{v.name}' is Real; got {val!r}")
    if typ in ("Real", "Integer"):
        lo = float(v.min) if getattr(v, "min", None) not in (None, "") else None
        hi = float(v.max) if getattr(v, "max", None) not in (None, "") else None
        if (lo is not None and val < lo) or (hi is not None and val > hi):
            raise ScenarioError(path, key, f"'{v.name}' = {val!r} is outside its range "
                                f"[{'-inf' if lo is None else f'{lo:g}'}, {'+inf' if hi is None else f'{hi:g}'}]"
                                f"{' ' + v.unit if getattr(v, 'unit', None) else ''}")


# ---------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------
_TOP = {"description", "duration", "seed", "interpretation", "system", "sea", "current", "initial", "rates",
        "setpoints", "faults", "parameters", "filter"}
_FIL = {"wave_omega0", "identify", "sea_state"}
SEA_STATES = ("any", "calm", "moderate", "high")  # mr_ekf wave_id.sea_state 0..3 (Table 1 bands)
_SEA = {"Hs": "m", "omega0": "rad/s", "Tp": "s", "gamma": "1", "direction_deg": "deg", "scale": "1", "enable": "bool"}
_CUR = {"speed": "m/s", "direction_deg": "deg"}
_INI = {"n": "m", "e": "m", "psi_deg": "deg"}


def _num(path, key, v, lo=None, hi=None, lo_open=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(path, key, f"must be a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(path, key, f"must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ScenarioError(path, key, f"{v!r} must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise ScenarioError(path, key, f"{v!r} must be <= {hi:g}")
    return v


def _table(path, key, v) -> dict:
    if not isinstance(v, dict):
        raise ScenarioError(path, key, f"must be a table, got {type(v).__name__}")
    return v


def _unknown(path, prefix, d, allowed) -> None:
    for k in d:
        if k not in allowed:
            raise ScenarioError(path, f"{prefix}{k}", f"unknown key; allowed: {sorted(allowed)}")


def resolve(name_or_path: str | Path) -> Path:
    """``case1`` -> master/scenarios/case1.toml; a path is taken as it is."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    q = SCENARIO_DIR / f"{name_or_path}.toml"
    if q.exists():
        return q
    known = sorted(x.stem for x in SCENARIO_DIR.glob("*.toml"))
    raise ScenarioError(p, "file", f"no scenario file; built-in scenarios: {known}")


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = resolve(name_or_path)
    if not path.is_file():
        raise ScenarioError(path, "file", "no such file")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(path, "file", f"not valid TOML: {e}") from None
    return parse_scenario(raw, path)


def _check_time_order(path, key: str, t: float, t_prev: float | None, what: str) -> None:
    """The one ordering rule of timed entries (setpoints and faults): listed in
    time order, never sorted silently (a list out of order is more likely a
    typo in a time than an intent). Entries at the same time are applied in
    the order listed."""
    if t_prev is not None and t < t_prev:
        raise ScenarioError(path, f"{key} time", f"{what} must be listed in time order ({t:g} s after {t_prev:g} s)")


def parse_scenario(raw: dict, path: Path | str = "<scenario>") -> Scenario:
    path = Path(path)
    _unknown(path, "", raw, _TOP)
    if "duration" not in raw:
        raise ScenarioError(path, "duration", "missing (simulated time, s)")
    duration = _num(path, "duration", raw["duration"], 0.0, lo_open=True)
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(path, "description", "must be a string")
    seed = raw.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise ScenarioError(path, "seed", f"must be an integer in [0, 2^31), got {seed!r}")
    interp = raw.get("interpretation", "froude")
    if interp not in INTERPRETATIONS:
        raise ScenarioError(path, "interpretation", f"{interp!r} not in {INTERPRETATIONS}")
    system = raw.get("system")
    if system is not None and not isinstance(system, str):
        raise ScenarioError(path, "system", "must be a string (.ssd file or controller name)")

    sea = dict(_table(path, "sea", raw.get("sea", {})))
    _unknown(path, "sea.", sea, _SEA)
    if "omega0" in sea and "Tp" in sea:
        raise ScenarioError(path, "sea.Tp", "give either sea.omega0 or sea.Tp, not both")
    for k, v in sea.items():
        if k == "enable":
            if not isinstance(v, bool):
                raise ScenarioError(path, "sea.enable", "must be true or false")
        elif k == "Hs":
            sea[k] = _num(path, "sea.Hs", v, 0.0, 20.0)
        elif k in ("omega0", "Tp"):
            sea[k] = _num(path, f"sea.{k}", v, 0.0, 100.0, lo_open=True)
        elif k == "gamma":
            sea[k] = _num(path, "sea.gamma", v, 1.0, 10.0)
        elif k == "scale":
            sea[k] = _num(path, "sea.scale", v, 1.0, 1000.0)
        else:
            sea[k] = _num(path, f"sea.{k}", v, -360.0, 360.0)
    cur = dict(_table(path, "current", raw.get("current", {})))
    _unknown(path, "current.", cur, _CUR)
    if "speed" in cur:
        cur["speed"] = _num(path, "current.speed", cur["speed"], 0.0, 5.0)
    if "direction_deg" in cur:
        cur["direction_deg"] = _num(path, "current.direction_deg", cur["direction_deg"], -360.0, 360.0)
    ini = dict(_table(path, "initial", raw.get("initial", {})))
    _unknown(path, "initial.", ini, _INI)
    for k in ("n", "e"):
        if k in ini:
            ini[k] = _num(path, f"initial.{k}", ini[k])
    if "psi_deg" in ini and ini["psi_deg"] != "first-setpoint":
        ini["psi_deg"] = _num(path, "initial.psi_deg", ini["psi_deg"], -360.0, 360.0)
    fil = dict(_table(path, "filter", raw.get("filter", {})))
    _unknown(path, "filter.", fil, _FIL)
    w = fil.get("wave_omega0", "sea")
    if w not in ("sea", "default", "first-guess"):
        fil["wave_omega0"] = _num(path, "filter.wave_omega0", w, 0.0, 1000.0, lo_open=True)
    else:
        fil["wave_omega0"] = w
    if not isinstance(fil.get("identify", False), bool):
        raise ScenarioError(path, "filter.identify", f"{fil['identify']!r} must be true or false")
    if fil.get("sea_state", "any") not in SEA_STATES:
        raise ScenarioError(path, "filter.sea_state", f"{fil['sea_state']!r} not in {SEA_STATES}")
    rates = dict(_table(path, "rates", raw.get("rates", {})))
    for k, v in rates.items():
        rates[k] = _num(path, f"rates.{k}", v, 0.0, duration, lo_open=True)

    sps = raw.get("setpoints")
    if not isinstance(sps, list) or not sps:
        raise ScenarioError(path, "setpoints", "missing or empty: a list of [time s, n m, e m, psi deg]")
    setpoints = []
    for i, sp in enumerate(sps):
        key = f"setpoints[{i}]"
        if not isinstance(sp, list) or len(sp) != 4:
            raise ScenarioError(path, key, f"must be [time s, n m, e m, psi deg], got {sp!r}")
        t = _num(path, f"{key} time", sp[0], 0.0)
        if t > duration:
            raise ScenarioError(path, f"{key} time", f"{t:g} s is beyond the duration {duration:g} s")
        n = _num(path, f"{key} n", sp[1])
        e = _num(path, f"{key} e", sp[2])
        if sp[3] == "atan2(n,e)":
            # Table 2, Case 3: "arctan(n/e)" of the reference position (docs/PAPER.md#table-2)
            psi = math.atan2(n, e)
        else:
            psi = math.radians(_num(path, f"{key} psi", sp[3], -360.0, 360.0))
        _check_time_order(path, key, t, setpoints[-1][0] if setpoints else None, "setpoints")
        if setpoints and t == setpoints[-1][0]:
            raise ScenarioError(path, f"{key} time", f"setpoint times must increase: two setpoints at {t:g} s")
        setpoints.append((t, n, e, psi))
    if setpoints[0][0] != 0.0:
        raise ScenarioError(path, "setpoints[0] time", "the first setpoint must be at t = 0 s")

    faults = []
    for i, f in enumerate(raw.get("faults", [])):
        key = f"faults[{i}]"
        if not isinstance(f, list) or len(f) != 4 or not isinstance(f[1], str) or not isinstance(f[2], str):
            raise ScenarioError(path, key, f"must be [time s, component, variable, value], got {f!r}")
        t = _num(path, f"{key} time", f[0], 0.0)
        if t > duration:
            raise ScenarioError(path, f"{key} time", f"{t:g} s is beyond the duration {duration:g} s")
        if isinstance(f[3], (dict, list, str)):
            raise ScenarioError(path, f"{key} value", f"must be a number or true/false, got {f[3]!r}")
        _check_time_order(path, key, t, faults[-1][0] if faults else None, "faults")
        faults.append((t, f[1], f[2], f[3]))

    pars_raw = _table(path, "parameters", raw.get("parameters", {}))
    pars: dict[str, dict[str, Any]] = {}
    for comp, d in pars_raw.items():
        d = _table(path, f"parameters.{comp}", d)
        for k, v in d.items():
            if isinstance(v, (dict, list, str)):
                raise ScenarioError(path, f"parameters.{comp}.{k}", f"must be a number or true/false, got {v!r}")
            if isinstance(v, float) and not math.isfinite(v):
                raise ScenarioError(path, f"parameters.{comp}.{k}", f"must be finite, got {v!r}")
        pars[comp] = dict(d)
    return Scenario(path=path, name=path.stem, description=desc, duration=duration, seed=seed, interpretation=interp,
                    sea=sea, current=cur, initial=ini, rates=rates, setpoints=setpoints, faults=faults,
                    parameters=pars, system=system, filter=fil, raw=raw)


__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario", "resolve", "SCENARIO_DIR",
           "INTERPRETATIONS", "PLANT", "FILTER", "CONTROLLER"]
