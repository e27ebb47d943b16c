"""The DNV-ST-0111 DP capability environment, and the static balance of the plant's own loads.

Environment: DNV-ST-0111 (Edition December 2021, "Assessment of station keeping capability of
dynamic positioning vessels") Table 2-1, the environment of each DP capability number on the
Beaufort scale. The standard's own text could not be read for this project; every number below
agrees in all 48 cells between two independent public transcriptions of it, which are named
where a number comes from:

* [A] the Python Level-1 implementation ``dp_capability/standard.py`` of the public repository
  WilliamBoland1/Prosjektoppgave_Collab (its notes say its formulas were checked against the PDF);
* [B] the C Level-1 implementation ``src/dpcap.c`` of the public repository valdesvj/dpcap47.pg5.

Table 2-1 ([A], [B]), FULL scale:

* the wind speed is the **upper limit of each Beaufort band** ([A]: "upper limit of the mean
  wind speed 10 m above sea level"; [B]: "upper limit, 10 min mean at 10 m"), the 10-minute mean
  at 10 m ([B]);
* Hs (m) and the peak period Tp (s) of a Pierson-Moskowitz sea ([3.3.3], [A] and [B]:
  Tp = 1.4049 Tz), the waves spread cos^2 about their mean direction ([3.3.3], [A], [B]);
* the current: 0.25, 0.50, then 0.75 m/s ([A], [B]), uniform over depth ([3.3.2], [A]);
* wind, waves and current coincident: all come from the same direction ([3.3.1], [A], [B]).

Between two numbers the environment is interpolated linearly in wind speed (Hs, Tp and current,
as [B] does for its limiting wind), so a search on the wind speed stays on the same scale.

What the plant needs beyond the table (time domain):

* **the wind's averaging period.** The plant's NPD gusts (wind.py (V1)) are defined about the
  1-hour mean U0, the table gives the 10-minute mean. The NPD (Froya) wind model relates them
  (ISO 19901-1:2015 and DNV-RP-C205 (2019) sec. 2.3.2, the NPD wind profile at z = 10 m):

      U(T) = U0 [1 - 0.41 I_u ln(T / T0)],   I_u = 0.06 (1 + 0.043 U0),   T0 = 3600 s     (E1)

  so U(600 s) = U0 (1 + 0.0441 (1 + 0.043 U0)): 20.7 m/s over 10 minutes is U0 = 19.2 m/s
  (:func:`mean_wind_1h`, the root of the quadratic);
* **the wave spectrum.** Pierson-Moskowitz is the plant's JONSWAP (waves.py (W2)) at peak
  enhancement gamma = 1 (its normalisation A_g = 1 - 0.287 ln gamma is then 1);
* **the spreading.** The plant's waves are long-crested (one direction). A cos^2 spreading
  D(d) = (2 / pi) cos^2 d, |d| <= pi / 2, about the mean direction changes the MEAN drift of the
  plant's (W5), whose force goes with cos and sin of the wave direction and whose moment with
  sin 2x the direction, by

      E[cos d] = 8 / (3 pi) = 0.849 (forces),   E[cos 2d] = 1 / 2 (moment)               (E2)

  (the sin d and sin 2d terms average to zero), which the analysis applies to the drift
  coefficients drift.cx, drift.cy and drift.cn. The first-order wave motion and the slow drift's
  time variation stay those of a long-crested sea (a directional wave model would be the
  plant's): the mean load is the standard's, the wave-frequency motion and the slow drift
  somewhat larger than in a spread sea.

Static balance of the plant's loads (the physical bound of the time domain, no factors): the
mean load tau_env at heading psi = 0,

    tau_env = tau_wind (wind.py (V3), the table's wind) + tau_drift (waves.py (W5), mean, with (E2))
              + tau_current (model.py (P1) at nu = 0: -D nu_r - D_nl(nu_r) nu_r - C_A(nu_r) nu_r,
                nu_r = -nu_c)                                                         (S1)

from the plant's own force models, held if the working thrusters can produce -tau_env without
losses (master.studies.capability.level1.plant_static_limit, the same balance as Level 1's). The
standard's own Level 1 (its load formulas, the 1.25 allowance, the thrust losses) is
:mod:`master.studies.capability.level1`.
"""
from __future__ import annotations

import math
#: DNV-ST-0111 Table 2-1 ([A], [B]): (number, wind m/s (10-min mean at 10 m, upper limit of the
#: Beaufort band), Hs m, Tp s, current m/s), FULL scale
DNV_TABLE: list[tuple[int, float, float, float, float]] = [
    (0, 0.0, 0.0, 0.0, 0.0),
    (1, 1.5, 0.1, 3.5, 0.25),
    (2, 3.4, 0.4, 4.5, 0.50),
    (3, 5.4, 0.8, 5.5, 0.75),
    (4, 7.9, 1.3, 6.5, 0.75),
    (5, 10.7, 2.1, 7.5, 0.75),
    (6, 13.8, 3.1, 8.5, 0.75),
    (7, 17.1, 4.2, 9.0, 0.75),
    (8, 20.7, 5.7, 10.0, 0.75),
    (9, 24.4, 7.4, 10.5, 0.75),
    (10, 28.4, 9.5, 11.5, 0.75),
    (11, 32.6, 12.1, 12.0, 0.75),
]
#: -, peak enhancement of the plant's JONSWAP (W2) for the standard's Pierson-Moskowitz sea ([3.3.3])
JONSWAP_GAMMA = 1.0
TP_OVER_TZ = 1.4049  # -, Pierson-Moskowitz Tp / Tz ([3.3.3], [A], [B])
TABLE_AVERAGING_S = 600.0  # s, the table's wind is the 10-minute mean ([B])
NPD_T0_S = 3600.0  # s, the NPD gust spectrum's mean wind is the 1-hour mean (wind.py (V1))
#: (E2): the mean drift of a cos^2 spread sea over that of a long-crested one: forces, moment
SPREAD_FORCE = 8.0 / (3.0 * math.pi)
SPREAD_MOMENT = 0.5
MAX_NUMBER = DNV_TABLE[-1][0]


def wind_of(number: int) -> float:
    """Wind speed (m/s, full scale) of a DP capability number."""
    if not 0 <= int(number) <= MAX_NUMBER:
        raise ValueError(f"DP capability number {number!r} outside 0..{MAX_NUMBER}")
    return DNV_TABLE[int(number)][1]


def number_of(wind: float) -> int:
    """The highest DP capability number whose wind speed is <= ``wind`` (m/s)."""
    n = 0
    for row in DNV_TABLE:
        if row[1] <= wind + 1e-9:
            n = row[0]
    return n


def environment(wind: float) -> dict[str, float]:
    """Hs (m), Tp (s), current (m/s) at wind speed ``wind`` (m/s, the table's 10-minute mean),
    full scale: Table 2-1, linearly interpolated in wind speed between numbers."""
    if not (0.0 <= wind <= DNV_TABLE[-1][1] + 1e-9):
        raise ValueError(f"wind speed {wind!r} m/s outside the DNV-ST-0111 table 0..{DNV_TABLE[-1][1]} m/s")
    for lo, hi in zip(DNV_TABLE, DNV_TABLE[1:]):
        if wind <= hi[1] + 1e-12:
            w = (wind - lo[1]) / (hi[1] - lo[1])
            hs, tp, vc = (lo[k] + w * (hi[k] - lo[k]) for k in (2, 3, 4))
            if lo[0] == 0:  # from calm to number 1: keep number 1's period (Tp 0 has no meaning)
                tp = hi[3]
            return {"wind": float(wind), "Hs": hs, "Tp": tp, "current": vc}
    raise AssertionError("unreachable")


def mean_wind_1h(u_10min: float) -> float:
    """The 1-hour mean wind speed U0 (m/s) whose 10-minute mean is ``u_10min`` (m/s), at 10 m,
    eq. (E1): the root of 0.41 * 0.06 * 0.043 L U0^2 + (1 + 0.41 * 0.06 L) U0 - u_10min = 0,
    L = ln(T0 / T)."""
    if u_10min < 0.0 or not math.isfinite(u_10min):
        raise ValueError(f"wind speed {u_10min!r} m/s must be finite and >= 0")
    ln = math.log(NPD_T0_S / TABLE_AVERAGING_S)
    a, b = 0.41 * 0.06 * 0.043 * ln, 1.0 + 0.41 * 0.06 * ln
    return (-b + math.sqrt(b * b + 4.0 * a * u_10min)) / (2.0 * a)


# ----------------------------------------------------------------------------- static balance (S1)
def sea_parameters(plant_params: dict, wind: float, direction_from_deg: float, spreading: bool = True) -> dict:
    """The plant parameters of the table's sea at ``wind`` (m/s) from ``direction_from_deg``
    (deg, relative to the bow, vessel at psi = 0): Hs, Tp, the Pierson-Moskowitz gamma, the
    direction, and with ``spreading`` the drift coefficients of (E2)."""
    env = environment(wind)
    p = {"sea.Hs": env["Hs"], "sea.Tp": env["Tp"] if env["Hs"] > 0 else 0.0, "sea.gamma": JONSWAP_GAMMA,
         "sea.dir": math.radians((direction_from_deg + 180.0) % 360.0)}
    if spreading:
        p.update({"drift.cx": plant_params["drift.cx"] * SPREAD_FORCE, "drift.cy": plant_params["drift.cy"] * SPREAD_FORCE,
                  "drift.cn": plant_params["drift.cn"] * SPREAD_MOMENT})
    return p


def _plant_params(plant_params: dict, wind: float, direction_from_deg: float, spreading: bool = True) -> dict:
    """Plant parameter dict for the steady environment at ``wind`` (m/s, the table's wind as a
    steady wind) coming FROM ``direction_from_deg`` relative to the bow (vessel at psi = 0)."""
    p = dict(plant_params)
    p.update(sea_parameters(plant_params, wind, direction_from_deg, spreading))
    p.update({"wind.speed": float(wind), "wind.dir": p["sea.dir"], "wind.gust": False, "bias.enable": False})
    return p


def mean_load(plant_params: dict, wind: float, direction_from_deg: float,
              spreading: bool = True) -> tuple[float, float, float]:
    """Mean environmental load tau_env (N, N, N.m, model scale, {b}, psi = 0), eq. (S1)."""
    from fmus.vessel_plant.model import VesselPlant

    p = _plant_params(plant_params, wind, direction_from_deg, spreading)
    plant = VesselPlant(p)
    X, Y, N = plant._tau_env(0.0, 1.0, (0.0, 0.0, 0.0))  # mean drift (W5), F0fac = 1
    if plant.wind.active:
        wx, wy, wn = plant.wind.force(plant.wind.u_m**2, 1.0, 0.0)  # (V3) at the mean speed
        X, Y, N = X + wx, Y + wy, N + wn
    lam = float(p["sea.scale"]) if p["sea.froude"] else 1.0
    vc = environment(wind)["current"] / math.sqrt(lam)  # m/s, model scale
    towards = float(p["sea.dir"])
    ur, vr = -vc * math.cos(towards), -vc * math.sin(towards)  # nu_r = -nu_c at nu = 0, psi = 0
    d = [float(x) for x in plant.D.ravel()]  # kg/s, ...: D of the truth model, row by row
    X -= d[0] * ur + d[1] * vr
    Y -= d[3] * ur + d[4] * vr
    N -= d[6] * ur + d[7] * vr
    if plant.nonlinear:  # model.py (P1): quadratic cross-flow and the Munk moment of C_A at r = 0
        _mrb, _xg, a11, a22, _a23, xuu, yvv, _nrr = plant._nl
        X -= xuu * abs(ur) * ur
        Y -= yvv * abs(vr) * vr
        N -= (a22 - a11) * ur * vr
    return float(X), float(Y), float(N)


def thrusters_of(plant_params: dict) -> list[tuple]:
    """(x m, y m, f_max N, azimuth, alpha0 rad) of the plant's thrusters."""
    from fmus.common.vessel import VesselParams

    vp = VesselParams.from_fmi(plant_params)
    return [(t.x, t.y, t.f_max, bool(t.azimuth), t.alpha0) for t in vp.thrusters]


__all__ = ["DNV_TABLE", "JONSWAP_GAMMA", "TP_OVER_TZ", "SPREAD_FORCE", "SPREAD_MOMENT", "MAX_NUMBER", "wind_of",
           "number_of", "environment", "mean_wind_1h", "sea_parameters", "mean_load", "thrusters_of"]
