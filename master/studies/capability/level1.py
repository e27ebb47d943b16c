"""DNV-ST-0111 Level 1: the standard's static capability, with its own load formulas.

The standard's text could not be read for this project; every formula and constant below is
the one two independent public transcriptions of it agree on (named [A] and [B] as in
:mod:`master.studies.dnv`: [A] WilliamBoland1/Prosjektoppgave_Collab ``dp_capability/``, [B]
valdesvj/dpcap47.pg5 ``src/dpcap.c``), with the section numbers they give. Where only one says
something, it is named.

Frames. The standard's body frame has y to port and its yaw moment positive bow to port
([2.8.2], [A]); here, as in the plant ({b}, fmus/common/vessel.py), x is forward, y to
STARBOARD and N positive bow to starboard, so the standard's F_y and M_z change sign and its
lever arms stay. A direction is where the environment comes FROM, relative to the bow,
clockwise: 0 head, 90 from starboard ([2.8.2], [A], [B]); ``dir`` is that angle folded onto
[0, pi] (dir = d for d <= pi, 2 pi - d beyond, [A]). All FULL scale, SI (N, N.m, m, m/s).

Loads ([3.5]-[3.7], [A] and [B] identical), q = 1/2 rho V^2:

    wind    X = q_a A_F,wind (-0.7 cos d)          Y = -q_a A_L,wind (0.9 sin d)
            N = Y (x_L,air + 0.3 (1 - 2 dir/pi) Lpp)                                     (L1)
    current X = q_c B T (-0.07 cos d)              Y = -q_c A_L,current (0.6 sin d)
            N = Y (x_L,current + clip(0.4 (1 - 2 dir/pi), -0.2, 0.25) Lpp)               (L2)
    waves   X = q_w B 0.09 h1 h2 f(T_surge)        Y = -q_w Los (0.09 sin d) f(T_sway)
            N = Y (x_Los + (0.05 - 0.14 dir/pi) Los)                                     (L3)
            q_w = 1/2 rho_w g Hs^2, h1 = h1a + dir/pi (h1b - h1a), h1a = 0.8 bow^0.45 (bow angle
            in rad), h1b = 0.7 C_WLaft^2, h2 = 0.05 + 0.95 atan(1.45 (dir - 1.75)),
            T_surge = Tz / (0.9 Lpp^0.33), T_sway = Tz / (0.75 B^0.5), Tz = Tp / 1.4049,
            f(T') = 1 for T' < 1, T'^-3 exp(1 - T'^-3) otherwise

rho_a = 1.226 kg/m3 [3.5], rho_w = 1026 kg/m3 [3.6], g = 9.81 m/s2 ([A]: the standard gives no
value). The environment is Table 2-1's (master.studies.dnv), the three loads coincident [3.3.1].
The load to balance is the **dynamic allowance** 1.25 times their sum [3.2.2] ([A], [B]).

Thrust. Each thruster's nominal thrust T_nom is the plant's maximum thrust f_max at full scale
(f_max lambda^3 under Froude scaling): the plant's thrust has no losses, which is what [3.9.2]'s
"thrust with no wind, waves or current" is ([A]). Astern, a shaft-line propeller gives
T_nom eta_2,reversed of Table 3-3 (FPP open 0.9, FPP ducted 0.7, CPP open 0.65, CPP ducted 0.5,
[A], [B]); a tunnel gives the same both ways ([A]). The effective thrust is
T_nom beta_misc beta_vent [3.9.1], [3.9.5]:

* beta_misc = 0.9, the standard's fixed loss [3.9.3] ([A], [B]);
* beta_vent, the ventilation loss [3.9.4] ([A], [B] identical), where the thruster's propeller
  diameter D and its height z above the base line are given:

      beta_vent = Phi(2 (2 xi / D) - 1.5 sigma),   xi = T - z,
      sigma = 0.25 (A Hs min(T0, 1) + max(PLF - 1, 0)),   T0 = 0.64 Lpp^0.5 / Tz,
      A = 0.85 B_d C_x,  B_d = 1 + 0.38 |d|/pi (|d| <= pi/2), 1.38 - 0.38 |d|/pi (beyond),
      C_x = 1 (x >= 0), 1 + 0.4 x / Lpp (x < 0),   PLF = (T_nom / D^3)^0.5 / 15.2  (T_nom in N) (L4)

  with Phi the standard normal distribution and d the wave direction (folded onto [-pi, pi]).
  Without D and z the loss is not applied, and the output says so.

Not applied, and why: the rudder forces [3.10] (the plant has no rudders); the forbidden zones and
the flushing losses [3.11.2]-[3.11.5] (the plant's thrusters have no forbidden zones, and the
flushing sectors need propeller diameters neither vessel publishes).

Power [3.12] (where the spec gives it): each thruster draws P_B r^1.5 at a fraction r of its
nominal thrust (the thrust before losses over T_nom; [A]'s reading of [3.9.2] turned around), and
a power group (a switchboard) gives its thrusters 90 % of its available power, 10 % being kept
for the ship [3.12.3] ([A], [B]). r^1.5 enters the linear programme through its chords every 0.05,
which lie above it (the power is over-estimated by at most 0.2 % of P_B: conservative).

Balance (the allocation, [3.11.1] prescribes no method, [A]): the largest s >= 0 with
s tau_req attainable, tau_req = -1.25 sum(L1..L3), each working thruster's force in its set (an
azimuth's disc by its inscribed 64-gon, a fixed thruster's segment [-T_astern, T_ahead] along
alpha0), and the power rows; a linear programme (scipy HiGHS). Held: s >= 1.

Number ([2.2.2], [2.4.4], [A], [B]): the Table 2-1 conditions are tried from the lowest up; the
number is the one before the first that is not held (a higher one that happens to be held
does not count), 11 if all are, 0 if number 1 is not. The limiting wind is then found between
that number's wind and the next on the interpolated table (as [B]), by bisection.

Summary numbers [2.5] ([A], [B]): A = the lowest intact number within +-30 deg of the bow
(edges included), B = the lowest intact over 360 deg, C and D the same for the worst single
failure (the lowest over the failure cases at each direction [2.4.7]), written
"DP capability-L1(A, B, C, D)".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from master.studies import dnv

RHO_AIR = 1.226  # kg/m3, [3.5] ([A], [B])
RHO_WATER = 1026.0  # kg/m3, [3.6] ([A], [B])
G = 9.81  # m/s2, ([A]: the standard gives no value for g)
DYNAMIC_FACTOR = 1.25  # -, dynamic allowance on the environmental loads [3.2.2] ([A], [B])
BETA_MISC = 0.9  # -, fixed thrust loss [3.9.3] ([A], [B])
POWER_RESERVE = 0.10  # -, share of a group's power kept for the ship [3.12.3] ([A], [B])
#: Table 3-3, reversed thrust of a shaft-line propeller over its ahead thrust, by (pitch, ducted) ([A], [B])
ETA2_REVERSED = {("FPP", False): 0.9, ("FPP", True): 0.7, ("CPP", False): 0.65, ("CPP", True): 0.5}
K_V = (2.0, 1.5, 15.2, 0.85, 0.38)  # -, the ventilation coefficients k_V1..k_V5 of [3.9.4] ([A], [B])
BOW_SECTOR_DEG = 30.0  # deg, the bow sector of the summary numbers A and C [2.5] ([A], [B])
N_POLY = 64  # sides of the polygon inscribed in an azimuth's disc (the margin is within cos(pi/64) = 0.9988)
POWER_CHORD = 0.05  # -, the chords of r^1.5 every 0.05 of r
KINDS = ("azimuth", "tunnel", "shaft")


@dataclass(frozen=True)
class Hull:
    """The hull data of Table A-2 ([A], [B]), FULL scale (m, m2; x forward of Lpp/2)."""

    lpp: float
    breadth: float
    draught: float
    a_f_wind: float  # frontal projected wind area
    a_l_wind: float  # lateral projected wind area
    x_l_air: float  # centre of A_L,wind forward of Lpp/2
    a_l_current: float  # lateral underwater area
    x_l_current: float  # its centre forward of Lpp/2
    los: float  # length of the submerged hull
    x_los: float  # position of Los/2 forward of Lpp/2
    bow_angle_deg: float  # the bow angle of the waterline (Figure 3-2)
    c_wl_aft: float  # waterplane area coefficient aft of Lpp/2, A_WLaft / (Lpp/2 B), 0.85..1.15 ([A])


@dataclass(frozen=True)
class Thruster:
    """One thruster for Level 1, FULL scale, in the plant's {b} (y to starboard)."""

    x: float  # m
    y: float  # m
    kind: str  # "azimuth", "tunnel" or "shaft"
    t_ahead: float  # N, nominal thrust (along alpha0 for a fixed thruster; any direction for an azimuth)
    t_astern: float  # N, nominal thrust the other way (fixed thrusters)
    alpha0: float = 0.0  # rad, direction of a fixed thruster's positive thrust
    diameter: float | None = None  # m, propeller diameter (ventilation)
    z: float | None = None  # m, height of the propeller shaft above the base line (ventilation)
    power_kw: float | None = None  # kW, P_B: the power at the nominal thrust
    power_group: str | None = None


@dataclass(frozen=True)
class Vessel:
    """A vessel for Level 1: the hull, the thrusters (1-based as in the plant), the power groups
    (name -> available kW; empty: no power limit)."""

    hull: Hull
    thrusters: tuple[Thruster, ...]
    power: dict = field(default_factory=dict)

    def factors(self) -> list[dict]:
        """Each factor of the method, named, with its value and whether it is applied."""
        vent = [i for i, t in enumerate(self.thrusters, 1) if t.diameter is not None and t.z is not None]
        out = [
            {"name": "dynamic allowance on the environmental loads", "ref": "[3.2.2]", "value": DYNAMIC_FACTOR,
             "applied": True},
            {"name": "beta_misc, fixed thrust loss", "ref": "[3.9.3]", "value": BETA_MISC, "applied": True},
            {"name": "beta_vent, ventilation loss", "ref": "[3.9.4]", "value": "per thruster and sea",
             "applied": bool(vent),
             "note": (f"thrusters {vent}" if vent else "no propeller diameter and depth given")},
            {"name": "reversed thrust of shaft-line propellers (Table 3-3)", "ref": "[3.9.2]",
             "value": "eta_2,reversed", "applied": any(t.kind == "shaft" for t in self.thrusters),
             "note": "" if any(t.kind == "shaft" for t in self.thrusters) else "no shaft-line propellers"},
            {"name": "power reserve", "ref": "[3.12.3]", "value": POWER_RESERVE, "applied": bool(self.power),
             "note": ("groups " + ", ".join(f"{k}: {v:g} kW" for k, v in self.power.items()) if self.power
                      else "no power plant given")},
            {"name": "rudders", "ref": "[3.10]", "applied": False, "note": "the plant has no rudders"},
            {"name": "forbidden zones and flushing losses", "ref": "[3.11.2]-[3.11.5]", "applied": False,
             "note": "no forbidden zones; the flushing sectors need propeller diameters"},
        ]
        return out


def fold(d: float) -> float:
    """``dir`` of (L1)-(L3): the direction (rad, in [0, 2 pi)) folded onto [0, pi] ([A])."""
    d = d % (2.0 * math.pi)
    return d if d <= math.pi else 2.0 * math.pi - d


def wind_load(h: Hull, wind: float, direction_deg: float) -> tuple[float, float, float]:
    """(X N, Y N, N N.m) in {b} of the wind, eq. (L1) [3.5]."""
    d = math.radians(direction_deg % 360.0)
    q = 0.5 * RHO_AIR * wind * wind
    x = q * h.a_f_wind * (-0.7 * math.cos(d))
    y = -q * h.a_l_wind * (0.9 * math.sin(d))
    return x, y, y * (h.x_l_air + 0.3 * (1.0 - 2.0 * fold(d) / math.pi) * h.lpp)


def current_load(h: Hull, current: float, direction_deg: float) -> tuple[float, float, float]:
    """(X N, Y N, N N.m) in {b} of the current, eq. (L2) [3.6]."""
    d = math.radians(direction_deg % 360.0)
    q = 0.5 * RHO_WATER * current * current
    x = q * h.breadth * h.draught * (-0.07 * math.cos(d))
    y = -q * h.a_l_current * (0.6 * math.sin(d))
    lever = min(max(0.4 * (1.0 - 2.0 * fold(d) / math.pi), -0.2), 0.25)
    return x, y, y * (h.x_l_current + lever * h.lpp)


def _period_factor(t: float) -> float:
    """f(T') of (L3)."""
    if t < 1.0:
        return 1.0
    t3 = t**-3
    return t3 * math.exp(1.0 - t3)


def wave_drift_load(h: Hull, hs: float, tp: float, direction_deg: float) -> tuple[float, float, float]:
    """(X N, Y N, N N.m) in {b} of the mean wave drift, eq. (L3) [3.7]; 0 in calm water."""
    if hs <= 0.0:
        return 0.0, 0.0, 0.0
    d = math.radians(direction_deg % 360.0)
    fd = fold(d)
    q = 0.5 * RHO_WATER * G * hs * hs
    tz = tp / dnv.TP_OVER_TZ
    h1a = 0.8 * math.radians(h.bow_angle_deg) ** 0.45
    h1b = 0.7 * h.c_wl_aft**2
    h1 = h1a + fd / math.pi * (h1b - h1a)
    h2 = 0.05 + 0.95 * math.atan(1.45 * (fd - 1.75))
    x = q * h.breadth * 0.09 * h1 * h2 * _period_factor(tz / (0.9 * h.lpp**0.33))
    y = -q * h.los * (0.09 * math.sin(d)) * _period_factor(tz / (0.75 * math.sqrt(h.breadth)))
    return x, y, y * (h.x_los + (0.05 - 0.14 * fd / math.pi) * h.los)


def loads(h: Hull, wind: float, direction_deg: float) -> dict:
    """The three loads of the Table 2-1 environment at ``wind`` (m/s) and the load the thrusters
    must balance, tau_req = -1.25 (wind + current + waves) (N, N, N.m, {b})."""
    env = dnv.environment(wind)
    w = wind_load(h, env["wind"], direction_deg)
    c = current_load(h, env["current"], direction_deg)
    s = wave_drift_load(h, env["Hs"], env["Tp"], direction_deg)
    total = tuple(a + b + e for a, b, e in zip(w, c, s))
    return {"wind": w, "current": c, "waves": s, "total": total,
            "required": tuple(-DYNAMIC_FACTOR * x for x in total), "environment": env}


def ventilation_factor(t: Thruster, h: Hull, hs: float, tp: float, direction_deg: float, t_nom: float) -> float:
    """beta_vent of (L4) [3.9.4] for a thruster of nominal thrust ``t_nom`` (N) in this direction;
    1 where the thruster's diameter and depth are not given."""
    if t.diameter is None or t.z is None or t_nom <= 0.0:
        return 1.0
    from scipy.special import ndtr

    kv1, kv2, kv3, kv4, kv5 = K_V
    ad = abs(math.remainder(math.radians(direction_deg), 2.0 * math.pi))  # |d| in [0, pi]
    b = 1.0 + kv5 * ad / math.pi if ad <= 0.5 * math.pi else 1.0 + kv5 - kv5 * ad / math.pi
    c = 1.0 if t.x >= 0.0 else 1.0 + 0.4 * t.x / h.lpp
    plf = math.sqrt(t_nom / t.diameter**3) / kv3
    waves = 0.0
    if hs > 0.0:
        t0 = 0.64 * math.sqrt(h.lpp) / (tp / dnv.TP_OVER_TZ)
        waves = kv4 * b * c * hs * min(t0, 1.0)
    sigma = 0.25 * (waves + max(plf - 1.0, 0.0))
    xi = h.draught - t.z
    return float(ndtr(kv1 * 2.0 * xi / t.diameter - kv2 * sigma))


def effective_thrust(t: Thruster, h: Hull | None, wind: float, direction_deg: float,
                     losses: bool = True) -> tuple[float, float]:
    """(ahead N, astern N) effective thrust [3.9.1]: nominal x beta_misc x beta_vent; with
    ``losses`` false the nominal thrust itself (the plant's own balance, which has no losses)."""
    if not losses:
        return t.t_ahead, t.t_astern
    env = dnv.environment(wind)
    out = []
    for t_nom in (t.t_ahead, t.t_astern):
        out.append(t_nom * BETA_MISC * ventilation_factor(t, h, env["Hs"], env["Tp"], direction_deg, t_nom))
    return out[0], out[1]


def margin(v: Vessel, tau_req: Sequence[float], wind: float, direction_deg: float,
           failed: Sequence[int] = (), losses: bool = True) -> float:
    """The largest s >= 0 with s tau_req attainable by the working thrusters within their
    effective thrust (the nominal one without ``losses``) and the power groups (the balance of the
    module docstring); inf for a zero load, 0.0 if no multiple of tau_req but 0 is attainable.
    The programme is solved in units of the largest thrust F and the largest thruster arm L
    (forces / F, moments / (F L)), so that a full-scale vessel's 1e5 N and 1e8 N.m stay well
    conditioned."""
    from scipy.optimize import linprog

    tau = np.asarray(tau_req, float)
    if not np.any(tau):
        return math.inf
    failed = {int(i) for i in failed}
    work = [(i, t) for i, t in enumerate(v.thrusters, 1) if i not in failed]
    if not work:
        return 0.0
    f_ref = max(max(t.t_ahead, t.t_astern) for _, t in work) or 1.0
    l_ref = max([abs(t.x) for _, t in work] + [abs(t.y) for _, t in work] + [1e-9]) or 1.0
    tau_s = np.array([tau[0] / f_ref, tau[1] / f_ref, tau[2] / (f_ref * l_ref)])
    power = bool(v.power) and any(t.power_kw for _, t in work)
    # variables (in units of f_ref): per azimuth (fx, fy), per fixed thruster f; with power, per thruster r
    # then p; last s
    cols: list[np.ndarray] = []
    blocks = []
    nv = 0
    for i, t in work:
        ahead, astern = effective_thrust(t, v.hull, wind, direction_deg, losses)
        x, y = t.x / l_ref, t.y / l_ref
        if t.kind == "azimuth":
            cols += [np.array([1.0, 0.0, -y]), np.array([0.0, 1.0, x])]
            blocks.append((t, nv, 2, ahead / f_ref, astern / f_ref))
            nv += 2
        else:
            c, s_ = math.cos(t.alpha0), math.sin(t.alpha0)
            cols.append(np.array([c, s_, x * s_ - y * c]))
            blocks.append((t, nv, 1, ahead / f_ref, astern / f_ref))
            nv += 1
    if power:
        r0, p0 = nv, nv + len(blocks)
        nv += 2 * len(blocks)
    ns = nv
    nv += 1
    a_ub, b_ub = [], []
    bounds: list[tuple] = [(None, None)] * nv
    ang = 2.0 * math.pi * np.arange(N_POLY) / N_POLY
    inscribed = math.cos(math.pi / N_POLY)
    for k, (t, j, width, ahead, astern) in enumerate(blocks):
        if width == 2:
            for th in ang:  # the inscribed polygon's faces: conservative
                row = np.zeros(nv)
                row[j], row[j + 1] = math.cos(th), math.sin(th)
                a_ub.append(row)
                b_ub.append(ahead * inscribed)
        else:
            bounds[j] = (-astern, ahead)
        if power:
            # r >= |f| / (beta T_nom): the thrust before losses over the nominal; the polygon's faces over cos(pi/n)
            n_ahead, n_astern = t.t_ahead / f_ref, t.t_astern / f_ref
            beta_ahead = ahead / n_ahead if n_ahead > 0 else 1.0
            beta_astern = astern / n_astern if n_astern > 0 else 1.0
            if width == 2:
                for th in ang:
                    row = np.zeros(nv)
                    row[j] = math.cos(th) / (beta_ahead * n_ahead * inscribed)
                    row[j + 1] = math.sin(th) / (beta_ahead * n_ahead * inscribed)
                    row[r0 + k] = -1.0
                    a_ub.append(row)
                    b_ub.append(0.0)
            else:
                for sign, tn, be in ((1.0, n_ahead, beta_ahead), (-1.0, n_astern, beta_astern)):
                    if tn > 0:
                        row = np.zeros(nv)
                        row[j], row[r0 + k] = sign / (be * tn), -1.0
                        a_ub.append(row)
                        b_ub.append(0.0)
            bounds[r0 + k] = (0.0, 1.0)
            for a in np.arange(0.0, 1.0, POWER_CHORD):  # p >= the chord of r^1.5 on [a, a + step]
                b_ = a + POWER_CHORD
                slope = (b_**1.5 - a**1.5) / POWER_CHORD
                row = np.zeros(nv)
                row[r0 + k], row[p0 + k] = slope, -1.0
                a_ub.append(row)
                b_ub.append(slope * a - a**1.5)
            bounds[p0 + k] = (0.0, None)
    if power:
        for g, avail in v.power.items():
            row = np.zeros(nv)
            for k, (t, *_r) in enumerate(blocks):
                if t.power_group == g and t.power_kw:
                    row[p0 + k] = t.power_kw / avail
            if np.any(row):
                a_ub.append(row)
                b_ub.append(1.0 - POWER_RESERVE)
    bounds[ns] = (0.0, 1e6)
    a_eq = np.zeros((3, nv))
    for j, c in enumerate(cols):
        a_eq[:, j] = c
    a_eq[:, ns] = -tau_s
    cost = np.zeros(nv)
    cost[ns] = -1.0
    res = linprog(cost, A_ub=np.array(a_ub) if a_ub else None, b_ub=np.array(b_ub) if b_ub else None,
                  A_eq=a_eq, b_eq=np.zeros(3), bounds=bounds, method="highs")
    if res.status != 0:  # s = 0 is always feasible: any other outcome is the solver's, and is said
        raise RuntimeError(f"Level-1 balance: linprog failed ({res.message}) for tau_req = {tuple(tau)}")
    return float(res.x[ns])


def plant_vessel(plant_params: dict) -> Vessel:
    """The plant's own thrusters (model scale, no losses, reversible at f_max) as a Level-1 vessel,
    for the static balance of the plant's loads (master.studies.dnv (S1)); its hull is not used."""
    thr = tuple(Thruster(x=x, y=y, kind="azimuth" if az else "tunnel", t_ahead=f, t_astern=f, alpha0=a0)
                for x, y, f, az, a0 in dnv.thrusters_of(plant_params))
    return Vessel(hull=None, thrusters=thr)  # type: ignore[arg-type]


def plant_static_limit(plant_params: dict, direction_deg: float, failed: Sequence[int] = (),
                       spreading: bool = True, tol: float = 0.05) -> float:
    """The largest wind speed (m/s, full scale, on the table's scale) at which the working plant
    thrusters balance the plant's own mean load (S1) without factors or losses, by bisection to
    ``tol``; the table's top speed if they do there. The physical bound of the time domain."""
    v = plant_vessel(plant_params)

    def ok(w: float) -> bool:
        tau = dnv.mean_load(plant_params, w, direction_deg, spreading)
        return margin(v, [-x for x in tau], w, direction_deg, failed, losses=False) >= 1.0

    top = dnv.DNV_TABLE[-1][1]
    if ok(top):
        return top
    lo, hi = 0.0, top
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def held(v: Vessel, wind: float, direction_deg: float, failed: Sequence[int] = ()) -> tuple[bool, float]:
    """(held, margin s) of the Table 2-1 environment at ``wind`` from ``direction_deg``."""
    s = margin(v, loads(v.hull, wind, direction_deg)["required"], wind, direction_deg, failed)
    return s >= 1.0 - 1e-9, s


def number(v: Vessel, direction_deg: float, failed: Sequence[int] = (), tol: float = 0.05) -> dict:
    """The Level-1 DP capability number from the lowest condition up [2.4.4], the limiting wind
    between it and the next (bisection to ``tol`` m/s on the interpolated table), and the margin
    (s) of every condition tried."""
    margins = []
    n = dnv.MAX_NUMBER
    for row in dnv.DNV_TABLE[1:]:
        ok, s = held(v, row[1], direction_deg, failed)
        margins.append(s)
        if not ok:
            n = row[0] - 1
            break
    if n >= dnv.MAX_NUMBER:
        return {"number": n, "limit_wind_mps": dnv.wind_of(n), "capped": True, "margins": margins}
    lo, hi = dnv.wind_of(n), dnv.wind_of(n + 1)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if held(v, mid, direction_deg, failed)[0]:
            lo = mid
        else:
            hi = mid
    return {"number": n, "limit_wind_mps": lo, "capped": False, "margins": margins}


def summary_numbers(directions: Sequence[float], intact: Sequence[int], worst: Sequence[int] | None) -> dict:
    """(A, B, C, D) of [2.5]: the lowest number within +-30 deg of the bow (edges included) and
    over 360 deg, intact (A, B) and of the worst single failure (C, D; None without failure cases)."""
    bow = [i for i, d in enumerate(directions) if abs(math.remainder(d, 360.0)) <= BOW_SECTOR_DEG + 1e-9]
    out = {"A": min((intact[i] for i in bow), default=None), "B": min(intact) if intact else None,
           "C": None, "D": None}
    if worst is not None:
        out["C"] = min((worst[i] for i in bow), default=None)
        out["D"] = min(worst) if worst else None
    return out


def notation(level: int, s: dict) -> str:
    """``DP capability-L<level>(A, B, C, D)``, NA for a number that does not exist ([2.5])."""
    f = ", ".join("NA" if s[k] is None else str(s[k]) for k in "ABCD")
    return f"DP capability-L{level}({f})"


__all__ = ["Hull", "Thruster", "Vessel", "wind_load", "current_load", "wave_drift_load", "loads",
           "ventilation_factor", "effective_thrust", "margin", "plant_vessel", "plant_static_limit", "held", "number", "summary_numbers", "notation",
           "DYNAMIC_FACTOR", "BETA_MISC", "POWER_RESERVE", "ETA2_REVERSED"]
