"""Multirate extended Kalman wave filter (MR-EKF) on the DP model (9) of the paper.

Plain numpy/scipy, no FMI. Symbols (Fossen 2011, ch. 2):

* eta = [n, e, psi]: north (m), east (m), heading (rad) in the earth-fixed NED frame {n};
* nu = [u, v, r]: surge (m/s), sway (m/s), yaw rate (rad/s) in the body frame {b};
* tau = [X, Y, N]: body-frame force (N, N) and moment (N.m);
* LF / WF: low-frequency (manoeuvring) and first-order wave-frequency motion.

State (18 entries for CS3; the paper's 21 does not add up for three thrusters: here d has
one entry per thruster)::

    x = [xi (6), eta_LF (3), b (3), d (n_thrusters), nu_LF (3)]

Continuous model, paper (4), (7), (8), (9)::

    xi_dot     = A_w xi + E_w w_w                                   (4)
    eta_LF_dot = R(psi) nu_LF                                       (2)
    b_dot      = w_b                                                (3)
    d_dot      = w_d                                                (7)
    nu_LF_dot  = M^-1 (-D nu_LF + T(alpha)(u + d) + R(psi)^T b + w_nu)   (8)/(9)
    eta_m      = eta_LF + C_w xi + w_eta                            (9), C_w picks xi_2, xi_4, xi_6

Deviation: the paper prints ``- R(psi)^T b`` in (8)/(9); the project-wide sign
convention (docs/INTERFACES.md) is tau_env = +R(psi)^T b, as in the text
below (3). b is an earth-fixed force bias (N, N, N.m).

This module holds the parameters, the state and the constant wave block; the step's
equations (measurement update with the innovation gate, prediction with the exact
discretisation (10)-(11)) are :mod:`.kernels`, compiled by numba where it is usable and
plain Python otherwise (see :meth:`MrEkf.step`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..common.errors import InputError, ParameterError
from ..common.jit import bound as _jit_bound
from ..common.jit import enabled as _jit_enabled
from ..common.geometry import wrap_angle
from ..common.variables import UNITS
from ..common.vessel import CS3_BEAM, CS3_LENGTH, CS3_M, CS3_THRUSTERS, MAX_THRUSTERS, VesselParams

DOFS = ("n", "e", "psi")
#: the kernels (kernels.py), imported by the first filter, not at this module's import: their
#: compiled dispatchers, created while a C host's pythonfmu runs the FMU's slave script, crash
#: that host at exit (measured, tests/test_conformance_c_host.py); created later they do not
_kernels = None

# ---------------------------------------------------------------------------
# Defaults (model scale, CS3 1:30). See docs/fmus/mr_ekf_model.md for the reasoning.
# ---------------------------------------------------------------------------
FROUDE_SCALE = 30.0
#: rad/s. Table 1 "moderate" sea, full scale w0 in [0.74, 1.11] rad/s; mid value 0.9 rad/s
#: Froude-scaled to model scale: w0_model = w0_full * sqrt(30) = 4.93 rad/s (T0 = 1.27 s).
OMEGA0_DEFAULT = 0.9 * math.sqrt(FROUDE_SCALE)
#: relative damping of the wave model (4); Fossen 2011 sec. 10.2 uses lambda ~ 0.1 for a
#: linear approximation of a JONSWAP spectrum.
LAMBDA_DEFAULT = 0.1
#: wave intensity sigma of (4) per DOF (m s^0.5, m s^0.5, rad s^0.5) for unit-intensity white
#: w_w (Q_w = 1, see wave_matrices). The stationary std of eta_WF is sigma sqrt(lambda omega0)
#: = 0.0070 m, 0.0070 m, 0.0070 rad (0.40 deg). Same defaults as the plant's linear wave mode
#: (fmus/vessel_plant, wf_lin.sigma.*), so that mode matches the filter's model out of the box.
#: Plausibility at 1:30: moderate Hs ~ 1 m / 30 = 0.033 m gives a wave-elevation std Hs/4 ~
#: 0.008 m; at T0 = 1.27 s the wave length (2.5 m) is ~ L, so surge/sway respond with O(1).
SIGMA_DEFAULT = (0.01, 0.01, 0.01)
WF_STD_DEFAULT = tuple(s * math.sqrt(LAMBDA_DEFAULT * OMEGA0_DEFAULT) for s in SIGMA_DEFAULT)

#: the hull terms the paper's (1) neglects (kernels.hull_forces), as in the plant's truth model:
#: quadratic (cross-flow) damping, Fossen 2011 sec. 6.4 / Faltinsen 1990 ch. 9,
#: X_uu = 1/2 rho C_x B T, Y_vv = 1/2 rho C_y L T, N_rr = 1/2 rho C_y T L^4/32, with CS3's
#: L = 2.27 m, B = 0.4 m (paper Sec. 5), an assumed draft T = 0.13 m, fresh tank water
#: rho = 1000 kg/m^3, C_x = 0.5, C_y = 1.0: the plant's defaults (fmus/vessel_plant/params.py;
#: tests/test_ekf_model.py checks that they are equal)
CS3_DRAFT, RHO_TANK = 0.13, 1000.0  # m, kg/m^3
DNL_DEFAULT = (0.5 * RHO_TANK * 0.5 * CS3_BEAM * CS3_DRAFT,  # X_uu, kg/m
               0.5 * RHO_TANK * 1.0 * CS3_LENGTH * CS3_DRAFT,  # Y_vv, kg/m
               0.5 * RHO_TANK * 1.0 * CS3_DRAFT * CS3_LENGTH ** 4 / 32.0)  # N_rr, kg.m^2
#: the thrusters' dynamics of the actuator model (kernels.actuators), the plant's defaults
#: (fmus/vessel_plant/params.py thr.T, thr.slew: assumptions, ~1.6 s full scale Froude-scaled, and
#: 60 deg/s at model scale)
THR_T_DEFAULT = 0.3  # s
THR_SLEW_DEFAULT = math.radians(60.0)  # rad/s
#: std of the instant a thrust command takes effect relative to the filter's (s), for the
#: manoeuvre's process noise (kernels.manoeuvre_g): one plant step of the paper system (0.05 s,
#: half the filter period), by which its Gauss-Seidel master hands the plant each new command
#: before the filter (measured: the plant's delivered thrust equals the filter's actuator model
#: 0.05 s later, docs/fmus/mr_ekf_model.md); a property of the host's schedule, not of the vessel
THR_TIMING_DEFAULT = 0.05  # s
Q_B_DEFAULT = (1e-3, 1e-3, 1e-4)  # N^2/s, N^2/s, N^2.m^2/s: bias random walk (3)
Q_D_DEFAULT = 1e-5  # N^2/s per thruster: 100x below Q_b so that b takes common forces
Q_NU_DEFAULT = (1e-2, 1e-2, 1e-3)  # N^2.s, N^2.s, N^2.m^2.s: unmodelled force w_nu (8)
R_POS_DEFAULT = 0.01 ** 2  # m^2: position fix std 0.01 m at model scale
R_PSI_DEFAULT = math.radians(0.2) ** 2  # rad^2: heading std 0.2 deg
P0_ETA_DEFAULT = (1.0, 1.0, 0.1)  # m^2, m^2, rad^2
P0_NU_DEFAULT = (0.01, 0.01, 1e-3)  # m^2/s^2, m^2/s^2, rad^2/s^2
P0_B_DEFAULT = (4.0, 4.0, 1.0)  # N^2, N^2, N^2.m^2
P0_D_DEFAULT = 0.25  # N^2 per thruster
#: chi-square gates at false-rejection probability 1e-5: chi2.ppf(1 - 1e-5, 2) and (.., 1)
GATE_POS_DEFAULT = 23.025850929940457
GATE_HEAD_DEFAULT = 19.511420964666268
#: consecutive refusals after which a sensor is re-acquired (gate lock-out recovery):
#: 10 samples = 2 s of position at 5 Hz, 1 s of heading at 10 Hz
GATE_REACQUIRE_DEFAULT = 10


_ENTRY = None  # the compiled filter_step's entry point (_bind_step)


def _bind_step(views, x, P, failed):
    """The compiled ``filter_step``'s machine-code entry point (:func:`..common.jit.bound`), which
    skips numba's typing of its 12 arguments at every step (three of them records, which its
    dispatcher types in Python). Every step of every filter passes arguments of the same numba
    types: the MODEL and two STATUS records (this package's dtypes), C-contiguous float64 state,
    covariance, output and input arrays (:func:`_state_arrays`, ``np.empty``, ``np.array`` of
    floats), the bool failure flags and three ints; so one entry point serves them all."""
    global _ENTRY
    _ENTRY = _jit_bound(_kernels.filter_step, (*views, x, P, np.empty_like(x), np.empty_like(P),
                                               np.zeros(3), failed, 0, 0, 1))
    return _ENTRY


def _state_arrays(x, P, n: int):
    """The state x (n) and covariance P (n x n) as C-contiguous float64 arrays (the same values;
    the arrays themselves where they are), as the compiled step takes them."""
    x, P = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(P, dtype=np.float64)
    if x.shape != (n,) or P.shape != (n, n):
        raise InputError(f"filter state x {x.shape} and covariance P {P.shape}: need ({n},) and ({n}, {n})")
    return x, P


def _load_kernels() -> None:
    global _kernels
    if _kernels is None:
        from . import kernels

        _kernels = kernels


# ---------------------------------------------------------------------------
# Wave model (4)
# ---------------------------------------------------------------------------
def wave_matrices(omega0, lam, sigma) -> tuple[np.ndarray, np.ndarray]:
    """A_w (6x6) and E_w (6x3) of paper (4), K_w = 2 lambda omega0 sigma.

    Per DOF i, xi_{2i-1}_dot = xi_{2i}, xi_{2i}_dot = -w0^2 xi_{2i-1} - 2 lambda w0 xi_{2i} + K_w w,
    eta_WF,i = xi_{2i} (C_w picks the 2nd state of each block; the printed C_w of (4) has four
    rows, xi_2, xi_4, xi_5, xi_6, for three outputs), i.e.
    h(s) = K_w s / (s^2 + 2 lambda w0 s + w0^2) (Fossen 2011, eq. 10.50). With unit-intensity
    white noise w_w (Q_w = I), the stationary variance of eta_WF,i is lambda w0 sigma^2.
    """
    w0, lm, sg = (np.asarray(a, float).reshape(3) for a in (omega0, lam, sigma))
    Aw = np.zeros((6, 6))
    Ew = np.zeros((6, 3))
    for i in range(3):
        Aw[2 * i, 2 * i + 1] = 1.0
        Aw[2 * i + 1, 2 * i] = -w0[i] ** 2
        Aw[2 * i + 1, 2 * i + 1] = -2.0 * lm[i] * w0[i]
        Ew[2 * i + 1, i] = 2.0 * lm[i] * w0[i] * sg[i]
    return Aw, Ew


def wave_stationary_cov(omega0, lam, sigma) -> np.ndarray:
    """Stationary covariance of xi: A_w P + P A_w^T + E_w E_w^T = 0 (Lyapunov)."""
    Aw, Ew = wave_matrices(omega0, lam, sigma)
    P = sla.solve_continuous_lyapunov(Aw, -Ew @ Ew.T)
    return 0.5 * (P + P.T)


def check_wave(omega0, lam, sigma) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate wave parameters per DOF (n, e, psi); ParameterError names the parameter."""
    out = []
    for name, arr, lo, lo_incl, hi in (
        ("wave.omega0", omega0, 0.0, False, 100.0),
        ("wave.lambda", lam, 0.0, False, 5.0),
        ("wave.sigma", sigma, 0.0, True, 10.0),
    ):
        a = np.asarray(arr, float)
        if a.shape != (3,):
            raise ParameterError(f"'{name}' must have 3 entries (n, e, psi), got shape {a.shape}")
        for k, v in enumerate(a.tolist()):
            ok = math.isfinite(v) and (v >= lo if lo_incl else v > lo) and v <= hi
            if not ok:
                br = "[" if lo_incl else "("
                raise ParameterError(f"'{name}.{DOFS[k]}' = {v!r}: allowed range {br}{lo:g}, {hi:g}]")
        out.append(a.copy())
    return tuple(out)


# ---------------------------------------------------------------------------
# Vessel scale of the defaults
# ---------------------------------------------------------------------------
def vessel_scale(vessel: VesselParams) -> tuple[float, float]:
    """(k_m, k_L): the force and length scales of a vessel relative to CS3, from its own
    parameters. k_m = installed thrust / CS3's 53.8 N, the rule of ``dpcosim vessel-id``
    (master/studies/vessel_id.py: the forces a DP system handles scale with what its thrusters
    can push); k_L from the yaw radius of gyration, which grows with the length in geometric
    similarity: k_L = sqrt((M_33 / M_11) / (M_33 / M_11 of CS3)), exactly L / 2.27 m for a
    hull of the same (Bis) form as CS3's stand-in (fmus/common/vessel.py)."""
    k_m = float(np.sum(vessel.f_max)) / sum(t[2] for t in CS3_THRUSTERS)
    M = np.asarray(vessel.M, float)
    k_L = math.sqrt((M[2, 2] / M[0, 0]) / (CS3_M[2, 2] / CS3_M[0, 0]))
    return k_m, k_L


def froude_factor(unit: str | None, k_m: float, k_L: float) -> float:
    """The factor by which a quantity in ``unit`` (a key of fmus.common.variables.UNITS) scales
    under Froude similarity with mass scale k_m and length scale k_L: time as sqrt(k_L), so
    kg^a m^b s^c as k_m^a k_L^b k_L^(c/2); radians do not scale (Fossen 2011 sec. 6.1; the rule
    of ``dpcosim vessel-id``)."""
    ex = UNITS.get(unit or "1", {})
    return k_m ** ex.get("kg", 0) * k_L ** ex.get("m", 0) * math.sqrt(k_L) ** ex.get("s", 0)


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------
def _vec(v, n, name):
    a = np.asarray(v, float).reshape(-1)
    if a.size == 1 and n > 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ParameterError(f"'{name}' must have {n} entries, got {a.size}")
    return a


@dataclass
class EkfParams:
    """All filter parameters (model scale, SI). Defaults: see module constants and the doc."""

    vessel: VesselParams = field(default_factory=VesselParams)
    Ts: float = 0.1  # s, filter period (paper Section 3), independent of sensor rates
    omega0: np.ndarray = field(default_factory=lambda: np.full(3, OMEGA0_DEFAULT))  # rad/s
    lam: np.ndarray = field(default_factory=lambda: np.full(3, LAMBDA_DEFAULT))  # 1
    sigma: np.ndarray = field(default_factory=lambda: np.array(SIGMA_DEFAULT))  # m s^0.5, m s^0.5, rad s^0.5
    q_b: np.ndarray = field(default_factory=lambda: np.array(Q_B_DEFAULT))  # N^2/s, N^2/s, N^2 m^2/s
    q_d: np.ndarray | float = Q_D_DEFAULT  # N^2/s per thruster
    q_nu: np.ndarray = field(default_factory=lambda: np.array(Q_NU_DEFAULT))  # N^2 s, N^2 s, N^2 m^2 s
    nonlinear: bool = True  # the Coriolis-centripetal and quadratic damping terms n(nu) in (8)
    dnl: np.ndarray = field(default_factory=lambda: np.array(DNL_DEFAULT))  # X_uu kg/m, Y_vv kg/m, N_rr kg.m^2
    thr_model: bool = True  # the commands act through the thrusters' dynamics (kernels.actuators)
    thr_T: float = THR_T_DEFAULT  # s, thrust time constant
    thr_slew: float = THR_SLEW_DEFAULT  # rad/s, azimuth slew-rate limit
    thr_timing: float = THR_TIMING_DEFAULT  # s, std of when a thrust command takes effect (Q_nu(t))
    r_pos: np.ndarray = field(default_factory=lambda: np.full(2, R_POS_DEFAULT))  # m^2 (n, e)
    r_psi: float = R_PSI_DEFAULT  # rad^2
    eta0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m, m, rad
    nu0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, m/s, rad/s
    b0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N, N, N.m
    d0: np.ndarray | float = 0.0  # N per thruster: initial estimate of the thruster disturbance d
    p0_eta: np.ndarray = field(default_factory=lambda: np.array(P0_ETA_DEFAULT))  # m^2, m^2, rad^2
    p0_nu: np.ndarray = field(default_factory=lambda: np.array(P0_NU_DEFAULT))  # m^2/s^2, .., rad^2/s^2
    p0_b: np.ndarray = field(default_factory=lambda: np.array(P0_B_DEFAULT))  # N^2, N^2, N^2 m^2
    p0_d: np.ndarray | float = P0_D_DEFAULT  # N^2 per thruster
    gate_pos: float = GATE_POS_DEFAULT  # chi-square threshold, 2 dof; 0 disables
    gate_head: float = GATE_HEAD_DEFAULT  # chi-square threshold, 1 dof; 0 disables
    gate_reacquire: int = GATE_REACQUIRE_DEFAULT  # consecutive refusals before re-acquisition; 0 never

    def validate(self) -> "EkfParams":
        self.vessel.validate()
        nt = self.vessel.n_thrusters
        if not (math.isfinite(self.Ts) and 1e-4 <= self.Ts <= 10.0):
            raise ParameterError(f"'Ts' = {self.Ts!r} s: allowed range [0.0001, 10] s")
        self.omega0, self.lam, self.sigma = check_wave(self.omega0, self.lam, self.sigma)
        self.q_d = _vec(self.q_d, nt, "Q.d")
        self.p0_d = _vec(self.p0_d, nt, "P0.d")
        self.d0 = _vec(self.d0, nt, "d0")
        self.r_pos = _vec(self.r_pos, 2, "R.pos")
        for name, arr, keys, strict in (
            ("Q.b", self.q_b, DOFS, False),
            ("Q.d", self.q_d, [f"[{i + 1}]" for i in range(nt)], False),
            ("Q.nu", self.q_nu, ("u", "v", "r"), False),
            ("R", np.r_[self.r_pos, self.r_psi], DOFS, True),
            ("P0.eta", self.p0_eta, DOFS, True),
            ("P0.nu", self.p0_nu, ("u", "v", "r"), True),
            ("P0.b", self.p0_b, DOFS, True),
            ("P0.d", self.p0_d, [f"[{i + 1}]" for i in range(nt)], True),
        ):
            a = np.asarray(arr, float).reshape(-1)
            for k, v in enumerate(a.tolist()):
                sep = "" if keys[k].startswith("[") else "."
                nm = f"{name}{sep}{keys[k]}"
                if not math.isfinite(v) or v < 0 or (strict and v == 0):
                    rng = "(0, +inf)" if strict else "[0, +inf)"
                    why = "a covariance must be positive definite" if strict else "a noise intensity must be >= 0"
                    raise ParameterError(f"'{nm}' = {v!r}: allowed range {rng} ({why})")
        self.dnl = np.asarray(self.dnl, float).reshape(-1)
        for k, (name, unit) in enumerate((("X_uu", "kg/m"), ("Y_vv", "kg/m"), ("N_rr", "kg.m2"))):
            v = float(self.dnl[k]) if self.dnl.size == 3 else math.nan
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"'dnl.{name}' = {v!r} {unit}: allowed range [0, +inf) (damping dissipates "
                                     "energy)")
        if not (math.isfinite(self.thr_T) and 0.0 <= self.thr_T <= 100.0):
            raise ParameterError(f"'thr.T' = {self.thr_T!r} s: allowed range [0, 100] s")
        if not (math.isfinite(self.thr_slew) and 1e-3 <= self.thr_slew <= 1000.0):
            raise ParameterError(f"'thr.slew' = {self.thr_slew!r} rad/s: allowed range [0.001, 1000] rad/s")
        if not (math.isfinite(self.thr_timing) and 0.0 <= self.thr_timing <= 10.0):
            raise ParameterError(f"'thr.timing' = {self.thr_timing!r} s: allowed range [0, 10] s")
        for name, arr in (("eta0", self.eta0), ("nu0", self.nu0), ("b0", self.b0), ("d0", self.d0)):
            a = np.asarray(arr, float)
            if a.shape != ((nt,) if name == "d0" else (3,)) or not np.all(np.isfinite(a)):
                raise ParameterError(f"'{name}' must be {nt if name == 'd0' else 3} finite numbers")
        for name, g in (("gate.pos", self.gate_pos), ("gate.head", self.gate_head)):
            if not (math.isfinite(g) and g >= 0):
                raise ParameterError(f"'{name}' = {g!r}: allowed range [0, +inf) (0 disables the gate)")
        if not (isinstance(self.gate_reacquire, (int, np.integer)) and self.gate_reacquire >= 0):
            raise ParameterError(f"'gate.reacquire' = {self.gate_reacquire!r}: allowed range [0, +inf) samples "
                                 "(0: never re-acquire)")
        return self


def _head_floats(v, n: int) -> list:
    """The first n entries of a 1-D input (thrust, azimuths) as plain floats; a list is
    converted entry by entry, anything else through numpy (its errors and shapes as before).
    Fewer than n entries give a shorter list (the caller refuses it)."""
    if type(v) is list:
        return list(map(float, v[:n]))
    a = np.asarray(v, float)[:n]
    return a.tolist() if a.ndim == 1 else []


# ---------------------------------------------------------------------------
# The filter
# ---------------------------------------------------------------------------
class MrEkf:
    """Multirate EKF on model (9). Deep-copyable (FMU state) and atomic per step.

    Index layout of x (n = 15 + n_thrusters): xi 0:6, eta_LF 6:9, b 9:12,
    d 12:12+nt, nu_LF 12+nt:15+nt.
    """

    def __init__(self, params: EkfParams | None = None):
        p = (params or EkfParams()).validate()
        self.p = p
        v = p.vessel
        nt = v.n_thrusters
        if nt > MAX_THRUSTERS:
            raise ParameterError(f"'n_thrusters' = {nt}: allowed range [1, {MAX_THRUSTERS}]")
        self.nt = nt
        self.n = 15 + nt
        self.nl = 9 + nt  # LF block z = [eta, b, d, nu]
        self.i_eta, self.i_b, self.i_d, self.i_nu = 6, 9, 12, 12 + nt
        self.M = np.asarray(v.M, float)
        self.D = np.asarray(v.D, float)
        self.Minv = np.linalg.inv(self.M)
        self.f_max = v.f_max
        # measurement matrix H of (9): eta_m = eta_LF + C_w xi (the kernels use its pattern)
        H = np.zeros((3, self.n))
        for j in range(3):
            H[j, self.i_eta + j] = 1.0
            H[j, 2 * j + 1] = 1.0
        self.H = H
        self.Rdiag = np.array([p.r_pos[0], p.r_pos[1], p.r_psi])  # m^2, m^2, rad^2
        # state
        x = np.zeros(self.n)
        x[6:9] = p.eta0
        x[8] = wrap_angle(float(x[8]))
        x[9:12] = p.b0
        x[12:12 + nt] = p.d0
        x[self.i_nu:] = p.nu0
        self.omega0, self.lam, self.sigma = p.omega0.copy(), p.lam.copy(), p.sigma.copy()
        P = np.zeros((self.n, self.n))
        P[:6, :6] = wave_stationary_cov(self.omega0, self.lam, self.sigma)
        P[6:9, 6:9] = np.diag(p.p0_eta)
        P[9:12, 9:12] = np.diag(p.p0_b)
        P[12:12 + nt, 12:12 + nt] = np.diag(p.p0_d)
        P[self.i_nu:, self.i_nu:] = np.diag(p.p0_nu)
        self.P = P
        self.failed = np.zeros(nt, dtype=bool)
        self._failed_l = self.failed.tolist()
        #: the path of step(), chosen once: the compiled kernels when numba is usable, else the
        #: same kernels as plain Python (on np.recarray views of the records)
        self._jit = _jit_enabled()
        _load_kernels()
        self.x = x
        self._status = np.zeros(1, _kernels.STATUS)
        # the actuator model starts as the plant's thrusters: no thrust, azimuths forward, fixed ones at alpha0
        self._status[0]["a_thr"][:nt] = [0.0 if az else wrap_angle(float(a0)) for az, a0 in
                                         zip(np.asarray(v.azimuth, bool), np.asarray(v.alpha0, float))]
        self._status_next = self._status.copy()  # the kernel's output buffer (swapped on success)
        self._status_l = self._status.tolist()[0]
        self._set_wave(self.omega0, self.lam, self.sigma)

    # -- the kernels' records --------------------------------------------------
    def _build_model(self) -> None:
        """The :data:`.kernels.MODEL` record: the vessel, the noise model, the gates and the
        discretised wave block for dt = Ts (rebuilt with the wave model)."""
        p, v, nt = self.p, self.p.vessel, self.nt
        md = np.zeros(1, _kernels.MODEL)
        r = md[0]
        r["nt"], r["dt"] = nt, p.Ts
        r["Minv"], r["D"] = self.Minv, self.D
        r["MinvD"] = self.Minv @ self.D
        r["G_nu"] = self.Minv @ np.diag(p.q_nu) @ self.Minv.T  # E_nu Q_nu E_nu^T, E_nu = M^-1 (9)
        r["nonlinear"] = 1 if p.nonlinear else 0
        r["M_c"] = [self.M[0, 0], self.M[1, 1], 0.5 * (self.M[1, 2] + self.M[2, 1])]
        r["dnl"] = p.dnl
        r["thr_model"], r["thr_T"], r["thr_slew"] = (1 if p.thr_model else 0), p.thr_T, p.thr_slew
        r["thr_timing"] = p.thr_timing
        r["q_b"] = p.q_b
        for name, vals in (("q_d", p.q_d), ("p0_d", p.p0_d), ("f_max", v.f_max), ("lx", v.x), ("ly", v.y),
                           ("alpha0", v.alpha0), ("azimuth", np.asarray(v.azimuth, float))):
            r[name][:nt] = vals
        r["Phi_w"], r["Q_w"] = self.wave_discrete(p.Ts)
        r["R"] = self.Rdiag
        r["gate_pos"], r["gate_head"], r["reacquire"] = p.gate_pos, p.gate_head, p.gate_reacquire
        self._model = md

    def _views(self):
        """(model, status, status_next) as the kernel takes them: the records themselves for
        compiled code, np.recarray views of them for plain Python (whose records have attribute
        access)."""
        if self._jit:
            return self._model, self._status, self._status_next
        return (self._model.view(np.recarray), self._status.view(np.recarray),
                self._status_next.view(np.recarray))

    # -- wave model --------------------------------------------------------
    def _set_wave(self, omega0, lam, sigma) -> None:
        self.Aw, self.Ew = wave_matrices(omega0, lam, sigma)
        #: the wave model (4) in use as 9 plain floats, omega0 (rad/s), lambda (1), sigma per DOF
        #: (n, e, psi): a new list at every change of the model (never modified in place), so a
        #: reader may cache what it derives from it by the list's identity (the FMU's outputs)
        self.wave_params_l = (np.asarray(omega0, float).tolist() + np.asarray(lam, float).tolist()
                              + np.asarray(sigma, float).tolist())
        self._wave_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._build_model()

    def wave_discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi_w, Qd_w) of the constant wave block over dt, exact by Van Loan (1978):
        expm([[-A_w, E_w E_w^T], [0, A_w^T]] dt) = [[., F12], [0, F22]], Phi_w = F22^T,
        Qd_w = Phi_w F12 (Q_w = I, unit intensity). Cached per dt."""
        c = self._wave_cache.get(dt)
        if c is None:
            G = self.Ew @ self.Ew.T
            Z = np.block([[-self.Aw, G], [np.zeros((6, 6)), self.Aw.T]]) * dt
            F = sla.expm(Z)
            # C-contiguous copies: a transposed view would deep-copy/pickle into another memory
            # layout, and BLAS may then round differently (FMU state must be bit-identical).
            Phi = np.ascontiguousarray(F[6:, 6:].T)
            Qd = Phi @ F[:6, 6:]
            c = (Phi, np.ascontiguousarray(0.5 * (Qd + Qd.T)))
            self._wave_cache[dt] = c
        return c

    def set_wave_model(self, omega0, lam, sigma) -> None:
        """Change the wave model (4) on the fly, per DOF (n, e, psi):
        omega0 (rad/s), lam (1), sigma (m s^0.5, m s^0.5, rad s^0.5).

        The state estimate and covariance are kept unchanged, so eta_hat, nu_hat, b_hat,
        eta_wf_hat do not jump; only A_w, E_w and their discretisation are re-derived
        (effective from the next prediction)."""
        w0, lm, sg = check_wave(omega0, lam, sigma)
        self.omega0, self.lam, self.sigma = w0, lm, sg
        self._set_wave(w0, lm, sg)

    # -- the filter step ---------------------------------------------------
    def step(self, eta_m, pos_count: int, head_count: int, u, alpha, failed=None, h: float | None = None):
        """One communication step [t, t+h], h = k Ts (k >= 1, default h = Ts).

        1. Thruster-failure flags (known to the DP system) zero that thruster's u and d.
        2. Measurement update at t with eta_m(t) for the channels whose sample counter changed
           since the last step (multirate delta functions; innovation gate).
        3. k predictions of Ts with the ZOH input u(t), alpha(t).

        The equations: :func:`.kernels.filter_step`. After the call the estimate is
        x_hat(t+h | measurements up to t): the outputs depend on the state only, there is no
        direct feedthrough. Atomic: the kernel works on copies, committed at the end; an
        exception leaves the filter unchanged."""
        Ts = self.p.Ts
        nt = self.nt
        if h is None:
            k = 1
        else:
            h = float(h)
            k = int(round(h / Ts))
            if k < 1 or abs(k * Ts - h) > 1e-9 * max(1.0, h):
                raise InputError(f"communication step h = {h!r} s must be a whole multiple (>= 1) of Ts = {Ts!r} s")
        em = list(map(float, eta_m))
        if len(em) != 3 or not all(map(math.isfinite, em)):
            raise InputError(f"'eta_m' = {em!r} must be 3 finite numbers (n m, e m, psi rad)")
        ul = _head_floats(u, nt)
        al = _head_floats(alpha, nt)
        if len(ul) != nt or len(al) != nt or not all(map(math.isfinite, ul + al)):
            raise InputError(f"'thrust_cmd'/'alpha_cmd' must be {nt} finite numbers (N, rad)")
        if failed is None:
            fll = [False] * nt
        elif type(failed) is list and len(failed) >= nt:
            fll = list(map(bool, failed[:nt]))
        else:
            fll = np.array(failed, bool).reshape(-1)[:nt].tolist()
        fl = self.failed if fll == self._failed_l else np.array(fll, bool)
        xn, Pn = np.empty(self.n), np.empty((self.n, self.n))
        x, P = self.x, self.P
        if self._jit:
            if x is not getattr(self, "_x_made", None) or P is not getattr(self, "_P_made", None):
                x, P = _state_arrays(x, P, self.n)  # set from outside: as the kernel's entry point takes them
            kern = _ENTRY or _bind_step(self._views(), x, P, fl)
        else:
            kern = _kernels.filter_step.py_func
        if not kern(*self._views(), x, P, xn, Pn, np.array(em + ul + al), fl, int(pos_count), int(head_count), k):
            raise FloatingPointError("filter state became non-finite; step refused, state kept")
        # commit
        self.x, self.P = xn, Pn
        self._x_made, self._P_made = xn, Pn  # the kernel's own arrays: of the entry point's types
        self._status, self._status_next = self._status_next, self._status
        self._status_l = self._status.tolist()[0]
        if fl is not self.failed:
            self.failed, self._failed_l = fl, fll

    def __setstate__(self, state):
        """Unpickling and deepcopy: a state saved where the kernels were compiled may be restored
        where they are not (numba missing or DPCOSIM_JIT=0): it then takes the interpreted path."""
        self.__dict__.update(state)
        self._jit = bool(state.get("_jit", False)) and _jit_enabled()
        _load_kernels()

    # -- views ---------------------------------------------------------------
    @property
    def status_l(self) -> tuple:
        """The :data:`.kernels.STATUS` record after the last step as plain Python values, in its
        field order: innovation (n m, e m, psi rad), nis, nis_dof, nis_pos, nis_head, then the
        counters pos_updates, head_updates, pos_rejected, head_rejected, reacquired, ...
        (one tuple, read by the FMU's outputs)."""
        return self._status_l

    innov_l = property(lambda self: list(self._status_l[0:3]),
                       doc="Innovation of the last sample per channel (n m, e m, psi rad; accepted or not).")
    nis = property(lambda self: self._status_l[3], doc="NIS of the last step's accepted update (0 if none).")
    nis_dof = property(lambda self: self._status_l[4], doc="Channels in the last step's accepted update.")
    nis_pos = property(lambda self: self._status_l[5], doc="NIS of the last position fix (the gate statistic).")
    nis_head = property(lambda self: self._status_l[6], doc="NIS of the last heading sample.")
    pos_updates = property(lambda self: self._status_l[7], doc="Position updates done.")
    head_updates = property(lambda self: self._status_l[8], doc="Heading updates done.")
    pos_rejected = property(lambda self: self._status_l[9], doc="Position fixes refused by the gate.")
    head_rejected = property(lambda self: self._status_l[10], doc="Heading samples refused by the gate.")
    reacquired = property(lambda self: self._status_l[11], doc="Gate re-acquisitions.")
    pos_consec = property(lambda self: self._status_l[12], doc="Consecutive refusals of position fixes.")
    head_consec = property(lambda self: self._status_l[13], doc="Consecutive refusals of heading samples.")
    last_pos_count = property(lambda self: self._status_l[14], doc="Position sample counter at the last step.")
    last_head_count = property(lambda self: self._status_l[15], doc="Heading sample counter at the last step.")

    @property
    def innov(self) -> np.ndarray:
        """Innovation of the last sample per channel (n m, e m, psi rad; accepted or not)."""
        return np.array(self._status_l[0:3])

    @property
    def eta_hat(self) -> np.ndarray:
        return self.x[6:9].copy()

    @property
    def nu_hat(self) -> np.ndarray:
        return self.x[self.i_nu:].copy()

    @property
    def b_hat(self) -> np.ndarray:
        return self.x[9:12].copy()

    @property
    def d_hat(self) -> np.ndarray:
        return self.x[12:12 + self.nt].copy()

    @property
    def eta_wf_hat(self) -> np.ndarray:
        return self.x[[1, 3, 5]].copy()

    @property
    def xi_hat(self) -> np.ndarray:
        return self.x[:6].copy()

