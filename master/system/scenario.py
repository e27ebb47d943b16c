"""Scenarios: small TOML files (tomllib), strictly validated before any run.

A scenario says *what happens* (sea, current, setpoints, faults, initial
state, rates, parameter overrides); the .ssd says *what is connected*. Any
unknown key, wrong type, bad value or time beyond the duration is refused
with :class:`ScenarioError` naming the file, the key and the reason: when the
file is read (:func:`load_scenario`), and against the FMUs of the system it
runs on (:meth:`Scenario.check_against`), whose modelDescriptions declare the
ranges of what the scenario gives them (the plant's ``sea.Hs``, say).
What a system's FMUs are given is :func:`master.system.mapping.run_setup`.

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
                                 # full scale under this interpretation), "class" (omega0 and sigma
                                 # of the sea_state's Table 1 class, wave_id.prior = 1; needs
                                 # identify = true and a sea_state), or rad/s (model scale)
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.system.paper_system import CONTROLLER, FILTER, PLANT
from master.system.ssd import SystemDescription
from master.system.spec import (
    SpecError,
    array,
    boolean,
    fmi_value,
    integer,
    number,
    read_toml,
    required,
    string,
    table,
    unknown_keys,
)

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
        initial state, current; then the explicit overrides). What a system's master adds
        (``Ts``, ``delay.predict``) is :func:`master.system.mapping.run_setup`'s."""
        out: dict[str, dict[str, Any]] = {}
        for comp, var, val, _key in self.fmu_assignments():
            out.setdefault(comp, {})[var] = val
        return out

    def fmu_assignments(self) -> list[tuple[str, str, Any, str]]:
        """(component, FMI variable, value, scenario key it comes from) of every value this
        scenario gives the FMUs, in order (a later one on the same variable wins). The key is
        what an error names: ``sea.Hs``, ``initial.psi_deg``, ``parameters.plant.seed``."""
        a: list[tuple[str, str, Any, str]] = []
        sea = self.sea
        a.append((PLANT, "seed", self.seed, "seed"))
        if sea.get("enable", True) is False:
            a += [(PLANT, "wave.mode", 0, "sea.enable"), (PLANT, "drift.enable", False, "sea.enable")]
        for k in ("Hs", "omega0", "Tp", "gamma", "direction_deg", "scale"):
            if k == "direction_deg" and k in sea:
                a.append((PLANT, "sea.dir", math.radians(sea[k]), "sea.direction_deg"))
            elif k in sea:
                a.append((PLANT, f"sea.{k}", sea[k], f"sea.{k}"))
        a.append((PLANT, "sea.froude", self.interpretation == "froude", "interpretation"))
        # one initial state for the whole system (docs/INTERFACES.md, "Start-up"): the plant starts
        # there, the filter's prior eta0.* is it, and the controller's reference starts from it
        eta0 = {"n": (self.initial.get("n", 0.0), "initial.n"), "e": (self.initial.get("e", 0.0), "initial.e"),
                "psi": (self.initial_psi(), "initial.psi_deg")}
        a += [(PLANT, f"eta0.{k}", v, key) for k, (v, key) in eta0.items()]
        if self.current:
            a.append((PLANT, "current.speed", self.current.get("speed", 0.0), "current.speed"))
            a.append((PLANT, "current.dir", math.radians(self.current.get("direction_deg", 0.0)),
                      "current.direction_deg"))
        a += [(FILTER, f"eta0.{k}", v, key) for k, (v, key) in eta0.items()]
        a.append((CONTROLLER, "ref.start", 1, "initial"))
        a += [(CONTROLLER, f"ref.eta0.{k}", v, key) for k, (v, key) in eta0.items()]
        w = self.filter.get("wave_omega0", "sea")
        froude_scale = math.sqrt(self.sea.get("scale", 30.0)) if self.interpretation == "froude" else 1.0
        if w == "sea":  # the sea's peak frequency (model scale): what a perfect identification would give
            w0, wkey = self.model_omega0(), ("sea.Tp" if "Tp" in sea else "sea.omega0")
        elif w == "first-guess":  # knows only "a Table 1 sea": the filter's default 0.9 rad/s full scale
            w0, wkey = FIRST_GUESS_OMEGA0_FULL * froude_scale, "filter.wave_omega0"
        elif w == "class":  # knows the sea-state class: the filter starts from the class's band (wave_id.prior)
            w0, wkey = None, "filter.wave_omega0"
            a.append((FILTER, "wave_id.prior", 1, wkey))
        else:
            w0, wkey = (None if w == "default" else float(w)), "filter.wave_omega0"
        if w0 is not None and self.sea.get("enable", True) is not False:
            a += [(FILTER, f"wave.omega0.{k}", w0, f"{wkey} (the filter's wave model (4), model scale)")
                  for k in ("n", "e", "psi")]
        if self.filter.get("identify", False):
            # in-loop identification of (4) (paper Sec. 2.2, docs/WAVE_ID.md): the Table 1 band and the
            # 20 min interval (window = interval) at the scale of this interpretation's sea: Froude-scaled
            # (219 s at 1:30) or as they are (1200 s: unscaled periods of 7 s need a 340 s window)
            lam = self.sea.get("scale", 30.0) if self.interpretation == "froude" else 1.0
            key = "filter.identify"
            a += [(FILTER, "wave_id.enabled", True, key), (FILTER, "wave_id.scale", lam, key),
                  (FILTER, "wave_id.interval", ID_INTERVAL_FULL / math.sqrt(lam), key),
                  (FILTER, "wave_id.window", ID_INTERVAL_FULL / math.sqrt(lam), key),
                  (FILTER, "wave_id.sea_state", SEA_STATES.index(self.filter.get("sea_state", "any")),
                   "filter.sea_state")]
        for comp, pars in self.parameters.items():
            a += [(comp, var, val, f"parameters.{comp}.{var}") for var, val in pars.items()]
        return a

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
    def check_against(self, system: SystemDescription, partial: bool = False) -> None:
        """Refuse parameter overrides, rates and fault variables that the system's FMUs do
        not have or do not take, and values outside the ranges the FMUs declare (file, the
        scenario's key, reason). ``partial``: the system holds only some of the components (a
        HIL role); values and events of the others are not its to check."""
        comps = system.components
        where = system.path.name
        for c in self.rates:
            if c not in comps and not partial:
                raise ScenarioError(self.path, f"rates.{c}", f"no component '{c}' in {where}; components: {list(comps)}")
        final = {(c, var): (val, key) for c, var, val, key in self.fmu_assignments()}  # what the FMUs get
        for (c, var), (val, key) in final.items():
            if c not in comps:
                if partial or (c == FILTER and c not in self.parameters):
                    continue  # another role's, or the derived filter values of a system without a filter
                raise ScenarioError(self.path, key, f"no component '{c}' in {where}; components: {list(comps)}")
            v = comps[c].variables.get(var)
            if v is None:
                raise ScenarioError(self.path, key, f"FMU '{comps[c].source}' has no variable '{var}'")
            if v.causality not in ("parameter", "input"):
                raise ScenarioError(self.path, key, f"'{var}' is an {v.causality}; only parameters and inputs "
                                    "can be given values")
            fmi_value(self.path, key, v, val, what=f"{c}.{var} of {comps[c].source}", error=ScenarioError)
        for t, c, var, val in self.events():
            if c not in comps:
                if partial:
                    continue
                raise ScenarioError(self.path, f"faults/setpoints ({t:g} s)", f"no component '{c}'")
            v = comps[c].variables.get(var)
            if v is None:
                raise ScenarioError(self.path, f"faults ({t:g} s, {c})", f"FMU '{comps[c].source}' has no variable "
                                    f"'{var}'")
            if v.causality != "input":
                raise ScenarioError(self.path, f"faults ({t:g} s, {c}.{var})", f"'{var}' is an {v.causality}; "
                                    "events can only write inputs")
            fmi_value(self.path, f"faults ({t:g} s, {c}.{var})", v, val, error=ScenarioError)


def parse_param_option(text: str, option: str = "--param") -> tuple[str, str, Any]:
    """``COMP.VAR=VALUE`` (command line) -> (component, variable, value);
    VALUE is true/false, an integer or a number. A malformed one is a :class:`SpecError`
    naming the option."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise SpecError(option, text, "expected COMPONENT.VARIABLE=VALUE, e.g. plant.thr.slew=10")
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
        raise SpecError(option, text, f"value {rhs!r} is not true/false or a number") from None
    if not math.isfinite(v):
        raise SpecError(option, text, "value must be finite")
    return comp, var, v


def params_from_options(items: list[str] | None, option: str = "--param") -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for it in items or []:
        c, v, val = parse_param_option(it, option)
        out.setdefault(c, {})[v] = val
    return out


# ---------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------
# The ranges of what the scenario hands the FMUs (sea state, current, ...) are the FMUs' own,
# declared in their modelDescriptions and checked by Scenario.check_against. Checked here is what
# the scenario itself means: types, time order, the duration, a positive peak frequency or period
# and scale (model_omega0 divides by them), and directions in degrees.
_TOP = {"description", "duration", "seed", "interpretation", "system", "sea", "current", "initial", "rates",
        "setpoints", "faults", "parameters", "filter"}
_FIL = {"wave_omega0", "identify", "sea_state"}
SEA_STATES = ("any", "calm", "moderate", "high")  # mr_ekf wave_id.sea_state 0..3 (Table 1 bands)
_SEA = {"Hs": "m", "omega0": "rad/s", "Tp": "s", "gamma": "1", "direction_deg": "deg", "scale": "1", "enable": "bool"}
_CUR = {"speed": "m/s", "direction_deg": "deg"}
_INI = {"n": "m", "e": "m", "psi_deg": "deg"}


def _num(path, key, v, lo=None, hi=None, lo_open=False, unit="") -> float:
    return number(path, key, v, lo, hi, lo_open=lo_open, unit=unit, error=ScenarioError)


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
    return parse_scenario(read_toml(path, ScenarioError), path)


def _check_time_order(path, key: str, t: float, t_prev: float | None, what: str) -> None:
    """The one ordering rule of timed entries (setpoints and faults): listed in
    time order, never sorted silently (a list out of order is more likely a
    typo in a time than an intent). Entries at the same time are applied in
    the order listed."""
    if t_prev is not None and t < t_prev:
        raise ScenarioError(path, f"{key} time", f"{what} must be listed in time order ({t:g} s after {t_prev:g} s)")


def _value(path, key, v) -> Any:
    """An FMI value in a scenario: a finite number or true/false (its type and range are the FMU's)."""
    if isinstance(v, bool):
        return v
    if isinstance(v, (dict, list, str)) or not isinstance(v, (int, float)):
        raise ScenarioError(path, key, f"must be a number or true/false, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ScenarioError(path, key, f"must be finite, got {v!r}")
    return v


def parse_scenario(raw: dict, path: Path | str = "<scenario>") -> Scenario:
    path = Path(path)
    E = ScenarioError
    unknown_keys(path, "", raw, _TOP, error=E)
    duration = _num(path, "duration", required(path, raw, "duration", "simulated time, s", error=E), 0.0,
                    lo_open=True, unit="s")
    desc = string(path, "description", raw.get("description", ""), error=E)
    seed = integer(path, "seed", raw.get("seed", 1), 0, 2**31 - 1, error=E)
    interp = string(path, "interpretation", raw.get("interpretation", "froude"), INTERPRETATIONS, error=E)
    system = raw.get("system")
    if system is not None:
        string(path, "system", system, error=E)

    sea = dict(table(path, "sea", raw.get("sea", {}), error=E))
    unknown_keys(path, "sea.", sea, _SEA, error=E)
    if "omega0" in sea and "Tp" in sea:
        raise E(path, "sea.Tp", "give either sea.omega0 or sea.Tp, not both")
    for k, v in sea.items():
        if k == "enable":
            boolean(path, "sea.enable", v, error=E)
        elif k in ("omega0", "Tp", "scale"):
            sea[k] = _num(path, f"sea.{k}", v, 0.0, lo_open=True, unit=_SEA[k])
        elif k == "direction_deg":
            sea[k] = _num(path, f"sea.{k}", v, -360.0, 360.0, unit="deg")
        else:
            sea[k] = _num(path, f"sea.{k}", v, unit=_SEA[k])
    cur = dict(table(path, "current", raw.get("current", {}), error=E))
    unknown_keys(path, "current.", cur, _CUR, error=E)
    if "speed" in cur:
        cur["speed"] = _num(path, "current.speed", cur["speed"], unit="m/s")
    if "direction_deg" in cur:
        cur["direction_deg"] = _num(path, "current.direction_deg", cur["direction_deg"], -360.0, 360.0, unit="deg")
    ini = dict(table(path, "initial", raw.get("initial", {}), error=E))
    unknown_keys(path, "initial.", ini, _INI, error=E)
    for k in ("n", "e"):
        if k in ini:
            ini[k] = _num(path, f"initial.{k}", ini[k], unit="m")
    if "psi_deg" in ini and ini["psi_deg"] != "first-setpoint":
        ini["psi_deg"] = _num(path, "initial.psi_deg", ini["psi_deg"], -360.0, 360.0, unit="deg")
    fil = dict(table(path, "filter", raw.get("filter", {}), error=E))
    unknown_keys(path, "filter.", fil, _FIL, error=E)
    w = fil.get("wave_omega0", "sea")
    if w not in ("sea", "default", "first-guess", "class"):
        if isinstance(w, str):
            raise E(path, "filter.wave_omega0",
                    f"{w!r} is not one of ['sea', 'default', 'first-guess', 'class'] or a number")
        fil["wave_omega0"] = _num(path, "filter.wave_omega0", w, 0.0, lo_open=True, unit="rad/s")
    else:
        fil["wave_omega0"] = w
    boolean(path, "filter.identify", fil.get("identify", False), error=E)
    string(path, "filter.sea_state", fil.get("sea_state", "any"), SEA_STATES, error=E)
    if fil["wave_omega0"] == "class" and (fil.get("identify") is not True or fil.get("sea_state", "any") == "any"):
        raise E(path, "filter.wave_omega0", "'class' starts the identified wave model from the Table 1 class: it "
                "needs identify = true and sea_state one of ['calm', 'moderate', 'high']")
    rates = dict(table(path, "rates", raw.get("rates", {}), error=E))
    for k, v in rates.items():
        rates[k] = _num(path, f"rates.{k}", v, 0.0, duration, lo_open=True, unit="s")

    sps = raw.get("setpoints")
    if not isinstance(sps, list) or not sps:
        raise E(path, "setpoints", "missing or empty: a list of [time s, n m, e m, psi deg]")
    setpoints = []
    for i, sp in enumerate(sps):
        key = f"setpoints[{i}]"
        if not isinstance(sp, list) or len(sp) != 4:
            raise E(path, key, f"must be [time s, n m, e m, psi deg], got {sp!r}")
        t = _num(path, f"{key} time", sp[0], 0.0, unit="s")
        if t > duration:
            raise E(path, f"{key} time", f"{t:g} s is beyond the duration {duration:g} s")
        n = _num(path, f"{key} n", sp[1], unit="m")
        e = _num(path, f"{key} e", sp[2], unit="m")
        if sp[3] == "atan2(n,e)":
            # Table 2, Case 3: "arctan(n/e)" of the reference position (docs/PAPER.md#table-2)
            psi = math.atan2(n, e)
        else:
            psi = math.radians(_num(path, f"{key} psi", sp[3], -360.0, 360.0, unit="deg"))
        _check_time_order(path, key, t, setpoints[-1][0] if setpoints else None, "setpoints")
        if setpoints and t == setpoints[-1][0]:
            raise E(path, f"{key} time", f"setpoint times must increase: two setpoints at {t:g} s")
        setpoints.append((t, n, e, psi))
    if setpoints[0][0] != 0.0:
        raise E(path, "setpoints[0] time", "the first setpoint must be at t = 0 s")

    faults = []
    for i, f in enumerate(array(path, "faults", raw.get("faults", []), error=E)):
        key = f"faults[{i}]"
        if not isinstance(f, list) or len(f) != 4 or not isinstance(f[1], str) or not isinstance(f[2], str):
            raise E(path, key, f"must be [time s, component, variable, value], got {f!r}")
        t = _num(path, f"{key} time", f[0], 0.0, unit="s")
        if t > duration:
            raise E(path, f"{key} time", f"{t:g} s is beyond the duration {duration:g} s")
        _value(path, f"{key} value", f[3])
        _check_time_order(path, key, t, faults[-1][0] if faults else None, "faults")
        faults.append((t, f[1], f[2], f[3]))

    pars: dict[str, dict[str, Any]] = {}
    for comp, d in table(path, "parameters", raw.get("parameters", {}), error=E).items():
        d = table(path, f"parameters.{comp}", d, error=E)
        for k, v in d.items():
            _value(path, f"parameters.{comp}.{k}", v)
        pars[comp] = dict(d)
    return Scenario(path=path, name=path.stem, description=desc, duration=duration, seed=seed, interpretation=interp,
                    sea=sea, current=cur, initial=ini, rates=rates, setpoints=setpoints, faults=faults,
                    parameters=pars, system=system, filter=fil, raw=raw)


__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario", "resolve", "SCENARIO_DIR",
           "INTERPRETATIONS", "PLANT", "FILTER", "CONTROLLER"]
