"""Wind: mean wind plus gusts, and the wind force on the hull above water
(plain numpy/Python floats, no FMI).

Gusts (NPD spectrum, ISO 19901-1:2015 sec. 6.2 / DNV-RP-C205 (2019) sec. 2.3.6;
Fossen 2011 sec. 8.1.2), FULL scale:

    S(f) = 320 (U0/10)^2 (z/10)^0.45 / (1 + f~^n)^(5/(3 n))        (m^2/s^2 per Hz)   (V1)
    f~ = 172 f (z/10)^(2/3) (U0/10)^-0.75,   n = 0.468

U0 (m/s) the 1-hour mean wind speed at 10 m, z (m) the height, f (Hz). The wind speed
at the vessel is a harmonic sum (as the waves' (W1)):

    U(t) = U0 + sum_i b_i cos(2 pi f_i t + phi_i),   b_i = sqrt(2 S(f_i) df_i)          (V2)

with ``wind.n_comp`` components, one random frequency per logarithmically spaced bin of
[wind.f_lo, wind.f_hi] (stratified, no repeat period) and random phases, all drawn
from the plant seed (counter-based stream STREAM_WIND). The gusts are along the mean
direction (longitudinal turbulence only, as the NPD spectrum).

Force (Fossen 2011 sec. 8.1.1, eqs. 8.22-8.24; vessel at rest, V_rw = U, which DP speeds
of a few cm/s justify against wind speeds of m/s):

    X_w = 1/2 rho_a U^2 C_X(gamma) A_F,   Y_w = 1/2 rho_a U^2 C_Y(gamma) A_L,
    N_w = 1/2 rho_a U^2 C_N(gamma) A_L L_oa                                          (V3)

gamma = -atan2(v_rw, u_rw) the angle of attack of the relative wind, (u_rw, v_rw) =
-(U cos(beta_w - psi), U sin(beta_w - psi)) for a wind travelling towards beta_w in
{n}: gamma = 0 wind from ahead, +90 deg from port (pushing to starboard). Coefficients
of Blendermann (1994) "Parameter identification of wind loads on ships", J. Wind Eng.
Ind. Aerodyn. 51, as implemented in MSS ``blendermann94.m`` (Fossen 2011 eqs. 8.27-8.30):

    C_X = -CD_l,AF cos(gamma) / den,   C_Y = CD_t sin(gamma) / den,
    C_N = [s_L/L_oa - 0.18 (gamma - pi/2)] C_Y,                                     (V4)
    den = 1 - delta/2 (1 - CD_l/CD_t) sin^2(2 gamma),   CD_l = CD_l,AF A_F / A_L

with CD_l,AF the bow value for |gamma| <= 90 deg and the stern value beyond; (V4) is
written for 0 <= gamma <= pi and made odd in gamma (port/starboard symmetry of the
hull above water). Defaults (params.py): Blendermann's "offshore supply vessel" row.

Froude scaling (model scale 1:lambda with sea.froude): speeds / sqrt(lambda), times and
periods / sqrt(lambda) (frequencies x sqrt(lambda)), areas / lambda^2, lengths /
lambda; the force then scales with lambda^-3 as the hydrodynamic forces do (the same
air density at both scales).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.errors import ParameterError
from ..common.jit import helper
from . import rng as _rng

NPD_N = 0.468  # -, NPD spectrum exponent (V1)

#: the wind's constants at model scale, a kernel record (fmus/common/jit.py), nested in the plant's
WIND = np.dtype([
    ("on", "?"),  # wind.speed > 0
    ("cos_beta", "f8"), ("sin_beta", "f8"),  # 1: the direction the wind travels towards, in {n}
    ("u_mean", "f8"),  # m/s: U0, model scale
    ("k", "f8", (3,)),  # kg/m, kg/m, kg: 1/2 rho_a A_F, 1/2 rho_a A_L, 1/2 rho_a A_L L_oa of (V3), model scale
    ("cd_t", "f8"), ("cd_l_bow", "f8"), ("cd_l_stern", "f8"), ("delta", "f8"),  # 1: Blendermann's (V4)
    ("a_f", "f8"), ("a_l", "f8"),  # m2: frontal and lateral area (their ratio enters (V4))
    ("s_l", "f8"), ("l_oa", "f8"),  # m: centroid of A_L forward of midships, length overall
], align=True)


def npd_spectrum(f, u10: float, z: float = 10.0) -> np.ndarray:
    """NPD (ISO 19901-1) gust spectrum S(f) (m^2/s^2 per Hz), eq. (V1); f in Hz,
    u10 the 1-hour mean wind speed at 10 m (m/s), z the height (m)."""
    f = np.asarray(f, dtype=float)
    if u10 <= 0.0:
        return np.zeros_like(f)
    ft = 172.0 * f * (z / 10.0) ** (2.0 / 3.0) * (u10 / 10.0) ** -0.75
    return 320.0 * (u10 / 10.0) ** 2 * (z / 10.0) ** 0.45 / (1.0 + ft**NPD_N) ** (5.0 / (3.0 * NPD_N))


def blendermann(gamma: float, cd_t: float, cd_l_bow: float, cd_l_stern: float, delta: float, a_f: float,
                a_l: float, s_l: float, l_oa: float) -> tuple[float, float, float]:
    """Wind coefficients (C_X, C_Y, C_N) at the angle of attack gamma (rad), eq. (V4)."""
    return blendermann_coefficients(math.remainder(gamma, 2.0 * math.pi), cd_t, cd_l_bow, cd_l_stern, delta, a_f,
                                    a_l, s_l, l_oa)


@helper(error_model="numpy")
def blendermann_coefficients(g, cd_t, cd_l_bow, cd_l_stern, delta, a_f, a_l, s_l, l_oa):
    """(C_X, C_Y, C_N) of (V4) at the angle of attack g in [-pi, pi] (rad)."""
    sgn = -1.0 if g < 0.0 else 1.0
    ga = abs(g)
    cd_l_af = cd_l_bow if ga <= 0.5 * math.pi else cd_l_stern
    cd_l = cd_l_af * a_f / a_l
    s2 = math.sin(2.0 * ga)
    den = 1.0 - 0.5 * delta * (1.0 - cd_l / cd_t) * s2 * s2
    cx = -cd_l_af * math.cos(ga) / den
    cy = cd_t * math.sin(ga) / den
    cn = (s_l / l_oa - 0.18 * (ga - 0.5 * math.pi)) * cy
    return cx, sgn * cy, sgn * cn


class Wind:
    """Mean wind + NPD gusts (V1)-(V2) and the force (V3)-(V4), at model scale.

    ``p``: the plant parameter dict (params.py names). Inactive (``active`` False)
    when wind.speed = 0."""

    def __init__(self, p: dict, seed: int):
        lam = float(p["sea.scale"]) if p["sea.froude"] else 1.0
        self.u_full = float(p["wind.speed"])
        self.active = self.u_full > 0.0
        sq = math.sqrt(lam)
        self.beta = float(p["wind.dir"])  # rad, direction the wind travels towards, {n}
        self.cb, self.sb = math.cos(self.beta), math.sin(self.beta)
        a_f, a_l = float(p["wind.A_F"]), float(p["wind.A_L"])
        l_oa, s_l = float(p["wind.L_oa"]), float(p["wind.s_L"])
        if a_f <= 0.0 or a_l <= 0.0 or l_oa <= 0.0:
            raise ParameterError(f"'wind.A_F' = {a_f:g} m2, 'wind.A_L' = {a_l:g} m2, 'wind.L_oa' = {l_oa:g} m: "
                                 "all must be > 0")
        if p["wind.f_hi"] <= p["wind.f_lo"]:
            raise ParameterError(f"'wind.f_hi' = {p['wind.f_hi']:g} Hz must be > 'wind.f_lo' = {p['wind.f_lo']:g} Hz")
        self.coef = (float(p["wind.CD_t"]), float(p["wind.CD_l_bow"]), float(p["wind.CD_l_stern"]),
                     float(p["wind.delta"]), a_f, a_l, s_l, l_oa)
        rho_a = float(p["rho_air"])
        # model-scale constants of (V3): q = 1/2 rho_a U_m^2 times A_F, A_L, A_L L_oa (model scale)
        self.k = (0.5 * rho_a * a_f / lam**2, 0.5 * rho_a * a_l / lam**2, 0.5 * rho_a * a_l * l_oa / lam**3)
        self.u_m = self.u_full / sq  # m/s, model-scale mean
        self.gust = bool(p["wind.gust"]) and self.active
        n = int(p["wind.n_comp"])
        if self.gust:
            g = _rng.generator(seed, _rng.STREAM_WIND)
            edges = np.geomspace(float(p["wind.f_lo"]), float(p["wind.f_hi"]), n + 1)  # Hz, full scale
            f = edges[:-1] * (edges[1:] / edges[:-1]) ** g.random(n)  # stratified in log f
            self.phi = g.random(n) * 2.0 * math.pi  # rad
            self.b = np.sqrt(2.0 * npd_spectrum(f, self.u_full, float(p["wind.z"])) * np.diff(edges)) / sq  # m/s, model
            self.w = 2.0 * math.pi * f * sq  # rad/s, model scale
        else:
            self.phi = self.b = self.w = np.zeros(0)

    def record_values(self) -> dict:
        """The fields of the :data:`WIND` record."""
        cd_t, cd_l_bow, cd_l_stern, delta, a_f, a_l, s_l, l_oa = self.coef
        return {"on": self.active, "cos_beta": self.cb, "sin_beta": self.sb, "u_mean": self.u_m, "k": self.k,
                "cd_t": cd_t, "cd_l_bow": cd_l_bow, "cd_l_stern": cd_l_stern, "delta": delta, "a_f": a_f, "a_l": a_l,
                "s_l": s_l, "l_oa": l_oa}

    def gust_table(self) -> np.ndarray:
        """The gust components (3 x n: omega rad/s, phi rad, b m/s; model scale) of (V2)."""
        return np.vstack((self.w, self.phi, self.b)) if self.gust else np.zeros((3, 0))

    def speed(self, times) -> np.ndarray:
        """Wind speed U(t) (m/s, model scale) at model-scale times (s), eq. (V2): :func:`wind_speed`."""
        rec, gusts = self._record(), self.gust_table()
        return np.array([wind_speed(rec, gusts, float(t)) for t in np.asarray(times, float).ravel()]).reshape(
            np.shape(times))

    def force(self, u2: float, cpsi: float, spsi: float) -> tuple[float, float, float]:
        """(X, Y, N) in {b} (N, N, N.m, model scale), eq. (V3), at squared speed u2 and
        heading psi given by its cosine and sine: :func:`wind_force`."""
        return wind_force(self._record(), u2, cpsi, spsi)

    def _record(self):
        from ..common import jit

        if getattr(self, "_rec", None) is None:
            self._rec = jit.fields(jit.record(WIND, False, self.record_values()))
        return self._rec


@helper(error_model="numpy")
def wind_speed(w, gusts, t):
    """U(t) (m/s, model scale) of (V2): the mean plus the gust components (gusts: 3 x n, omega rad/s,
    phi rad, b m/s) at time t (s); w a :data:`WIND` record."""
    u = w.u_mean
    if gusts.shape[1] > 0:
        u = u + np.dot(np.cos(gusts[0] * t + gusts[1]), gusts[2])
    return u


@helper(error_model="numpy")
def wind_force(w, u2, cpsi, spsi):
    """(X, Y, N) in {b} (N, N, N.m, model scale) of (V3) at squared speed u2 (m2/s2) and heading psi
    given by its cosine and sine; w a :data:`WIND` record."""
    cr = w.cos_beta * cpsi + w.sin_beta * spsi  # cos(beta_w - psi)
    sr = w.sin_beta * cpsi - w.cos_beta * spsi  # sin(beta_w - psi)
    gamma = -math.atan2(-sr, -cr)  # in [-pi, pi]
    cx, cy, cn = blendermann_coefficients(gamma, w.cd_t, w.cd_l_bow, w.cd_l_stern, w.delta, w.a_f, w.a_l, w.s_l,
                                          w.l_oa)
    return w.k[0] * u2 * cx, w.k[1] * u2 * cy, w.k[2] * u2 * cn
