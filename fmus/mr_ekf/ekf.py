"""Multirate extended Kalman wave filter (MR-EKF) on the DP model (9) of the paper.

Plain numpy/scipy, no FMI. Symbols (Fossen 2011, ch. 2):

* eta = [n, e, psi]: north (m), east (m), heading (rad) in the earth-fixed NED frame {n};
* nu = [u, v, r]: surge (m/s), sway (m/s), yaw rate (rad/s) in the body frame {b};
* tau = [X, Y, N]: body-frame force (N, N) and moment (N.m);
* LF / WF: low-frequency (manoeuvring) and first-order wave-frequency motion.

State (18 entries for CS3, paper says 21: docs/PAPER.md#eq-7, the count does not
add up for three thrusters; here d has one entry per thruster)::

    x = [xi (6), eta_LF (3), b (3), d (n_thrusters), nu_LF (3)]

Continuous model, paper (4), (7), (8), (9) as docs/PAPER.md reads them::

    xi_dot     = A_w xi + E_w w_w                                   (4)
    eta_LF_dot = R(psi) nu_LF                                       (2)
    b_dot      = w_b                                                (3)
    d_dot      = w_d                                                (7)
    nu_LF_dot  = M^-1 (-D nu_LF + T(alpha)(u + d) + R(psi)^T b + w_nu)   (8)/(9)
    eta_m      = eta_LF + C_w xi + w_eta                            (9), C_w picks xi_2, xi_4, xi_6

Deviation: the paper prints ``- R(psi)^T b`` in (8)/(9); the project-wide sign
convention (docs/INTERFACES.md) is tau_env = +R(psi)^T b, as in the text
below (3). b is an earth-fixed force bias (N, N, N.m).

Filter step (see :meth:`MrEkf.step`): measurement update at t with the
channels that delivered a new sample (multirate "delta functions", Benetazzo
et al. 2012; an innovation gate rejects outliers), then prediction to t + Ts
with the ZOH input u(t). Each prediction linearises (10) at the current
estimate and discretises (11) *exactly* by ZOH, via Van Loan's (1978)
augmented matrix exponential (A_c is singular, so the printed
A_c^-1 (A_D - I) B form is impossible).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import repeat
from operator import add, mul, neg

import numpy as np
import scipy.linalg as sla

from ..common.errors import InputError, ParameterError
from ..common.jit import enabled as _jit_enabled
from ..common.geometry import drot, rot, thruster_matrix, thruster_rows, wrap_angle
from ..common.vessel import VesselParams

DOFS = ("n", "e", "psi")
#: the compiled kernels (kernels.py), imported by the first filter on the compiled path, not at
#: this module's import: imported while a C host's pythonfmu runs the FMU's slave script, their
#: dispatchers crash that host at exit (measured, tests/test_conformance_c_host.py); imported later
#: they do not
_kernels = None
TWO_PI = 2.0 * math.pi
#: slots of the int pool's header (MrEkf._pack; kernels.H_LEN, the tests check that they are equal)
_H_LEN = 11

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
    eta_WF,i = xi_{2i} (C_w picks the 2nd state of each block, docs/PAPER.md#eq-4), i.e.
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
# Matrix exponential for small, well-scaled matrices
# ---------------------------------------------------------------------------
_PS_DEG = 12  # Taylor degree, evaluated by Paterson-Stockmeyer with blocks of 4
_PS_THETA = 0.5  # 1-norm after scaling; truncation error <= 0.5^13/13! e^0.5 ~ 3e-14
_PS_COEF = np.array([[1.0 / math.factorial(4 * j + i) for i in range(4)] for j in range(3)])


def expm_ps(Z: np.ndarray, buf: np.ndarray | None = None) -> np.ndarray:
    """exp(Z) by scaling and squaring with a degree-12 Taylor polynomial evaluated by
    Paterson-Stockmeyer (Moler & Van Loan 2003, "Nineteen dubious ways...", methods 1 and 3;
    Higham 2008, Functions of Matrices, sec. 4.4.3). After scaling ||Z||_1 <= 0.5, so the
    truncation error is below 3e-14 relative. Five matrix products instead of scipy's
    Pade machinery: it is the filter's hot path (tests compare it with scipy.linalg.expm).

    buf: optional scratch array of shape (4, n, n) whose [0] holds the identity (reused
    between calls to save allocations; per filter instance, so threads never share it)."""
    n = Z.shape[0]
    nrm = float(np.abs(Z).sum(axis=0).max())
    s = 0
    if nrm > _PS_THETA:
        s = int(math.ceil(math.log2(nrm / _PS_THETA)))
        Z = Z * (0.5 ** s)
    if buf is None:
        buf = np.empty((4, n, n))
        buf[0] = np.eye(n)
    buf[1] = Z
    np.matmul(Z, Z, out=buf[2])
    np.matmul(buf[2], Z, out=buf[3])
    Z4 = buf[2] @ buf[2]
    B = (_PS_COEF @ buf.reshape(4, n * n)).reshape(3, n, n)  # B_j = sum_i Z^i / (4j+i)!
    E = Z4 @ B[2]
    E += B[1]
    E = Z4 @ E
    E += B[0]
    for _ in range(s):
        E = E @ E
    return E


#: degree-8 Taylor for the filter's Van Loan matrix (expm_vl): used while ||Z||_1 <= 0.2
_VL_THETA = 0.2
_VL_COEF = np.array([[1.0 / math.factorial(3 * j + i) for i in range(3)] for j in range(3)])
_ONES = np.ones(64)  # row sums by one matrix-vector product


def expm_vl(Z: np.ndarray, buf: np.ndarray) -> np.ndarray:
    """exp(Z) for the filter's Van Loan matrix (||Z dt|| ~ 0.15 at Ts = 0.1 s): the degree-8
    Taylor polynomial, evaluated by Paterson-Stockmeyer with blocks of 3 (four matrix
    products instead of the five of :func:`expm_ps`), without scaling, while the 1-norm
    theta = ||Z||_1 <= 0.2; otherwise :func:`expm_ps`.

    Error bound (Higham 2008, Functions of Matrices, Thm 4.8 / Moler & Van Loan 2003 eq. (1.5),
    in the 1-norm): ||exp(Z) - T_8(Z)|| <= theta^9 / 9! / (1 - theta / 10)
    <= 1.5e-12 for theta <= 0.2. For the Van Loan block F12 = sum_k Y_k / k!,
    ||Y_k|| <= k ||G dt|| a^(k-1) with a = ||A dt|| <= theta, so its truncation error relative
    to ||G dt|| is <= a^8 / 8! e^a <= 8e-11: Q_D to 1e-10 relative per step at worst
    (docs/PERFORMANCE.md; tests/test_perf_fastpaths.py compares with scipy.linalg.expm).

    Computed as exp(Z^T)^T by :func:`_expm_vl_rows` (the filter's form; the fallback is
    expm_ps of Z^T). buf: scratch array (4, n, n) whose [0] holds the identity (as for expm_ps)."""
    buf[1] = Z.T
    return _expm_vl_rows(buf, 0).T


def _expm_vl_rows(buf: np.ndarray, r0: int) -> np.ndarray:
    """Rows r0: of exp(W) for W = buf[1], by :func:`expm_vl`'s method with the roles of rows and
    columns exchanged: the filter keeps its Van Loan matrix transposed, W = Z^T, so that the
    right half of exp(Z) it needs (F12 and F22) is the lower half of exp(W) = exp(Z)^T, rows
    of C-ordered arrays. Gate: ||W||_inf = ||Z||_1 <= theta (the bound of expm_vl holds in
    either norm). With the Horner order p(W) = B0 + (B1 + B2 W^3) W^3 (the B_j commute with
    W^3), only the wanted rows of B_j enter the two last products (n - r0 by n, not n by n).
    buf[1] is left as it is (the filter keeps its template there); the fallback expm_ps works
    on a copy."""
    W = buf[1]
    n = W.shape[0]
    if max(np.dot(np.abs(W, out=buf[3]), _ONES[:n]).tolist()) > _VL_THETA:  # the inf-norm of W
        return expm_ps(W.copy())[r0:]
    W2 = np.matmul(W, W, out=buf[2])
    W3 = W2 @ W
    # rows r0: of B_j = sum_i W^i / (3j+i)!, i < 3 (buf[:3, r0:] is one strided view)
    B = (_VL_COEF @ buf[:3, r0:].reshape(3, (n - r0) * n)).reshape(3, n - r0, n)
    E = B[2] @ W3
    E += B[1]
    E = E @ W3
    E += B[0]
    return E


def _inv_spd_l(S) -> list:
    """Inverse of a 1x1..3x3 symmetric positive definite matrix (the innovation covariance,
    given as nested lists), by the adjugate, as nested lists of floats: np.linalg.inv costs
    ~20 us of call overhead for such sizes. S >= R > 0, so it is well conditioned."""
    k = len(S)
    if k == 1:
        return [[1.0 / S[0][0]]]
    if k == 2:
        (a, b), (c, d) = S
        det = a * d - b * c
        return [[d / det, -b / det], [-c / det, a / det]]
    (a, b, c), (d, e, f), (g, h, i) = S
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    a01, a02, a12 = c * h - b * i, b * f - c * e, c * d - a * f
    a11, a21, a22 = a * i - c * g, b * g - a * h, a * e - b * d
    return [[A / det, a01 / det, a02 / det], [B / det, a11 / det, a12 / det], [C / det, a21 / det, a22 / det]]


def _inv_spd(S) -> np.ndarray:
    """:func:`_inv_spd_l` as an array."""
    return np.array(_inv_spd_l(S))


def _head_floats(v, n: int) -> list:
    """The first n entries of a 1-D input (thrust, azimuths) as plain floats; a list is
    converted entry by entry, anything else through numpy (its errors and shapes as before).
    Fewer than n entries give a shorter list (the caller refuses it)."""
    if type(v) is list:
        return list(map(float, v[:n]))
    a = np.asarray(v, float)[:n]
    return a.tolist() if a.ndim == 1 else []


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
    r_pos: np.ndarray = field(default_factory=lambda: np.full(2, R_POS_DEFAULT))  # m^2 (n, e)
    r_psi: float = R_PSI_DEFAULT  # rad^2
    eta0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m, m, rad
    nu0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, m/s, rad/s
    b0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N, N, N.m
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
        for name, arr in (("eta0", self.eta0), ("nu0", self.nu0), ("b0", self.b0)):
            a = np.asarray(arr, float)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ParameterError(f"'{name}' must be 3 finite numbers")
        for name, g in (("gate.pos", self.gate_pos), ("gate.head", self.gate_head)):
            if not (math.isfinite(g) and g >= 0):
                raise ParameterError(f"'{name}' = {g!r}: allowed range [0, +inf) (0 disables the gate)")
        if not (isinstance(self.gate_reacquire, (int, np.integer)) and self.gate_reacquire >= 0):
            raise ParameterError(f"'gate.reacquire' = {self.gate_reacquire!r}: allowed range [0, +inf) samples "
                                 "(0: never re-acquire)")
        return self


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
        self.nt = nt
        self.n = 15 + nt
        self.nl = 9 + nt  # LF block z = [eta, b, d, nu]
        self.i_eta, self.i_b, self.i_d, self.i_nu = 6, 9, 12, 12 + nt
        M = np.asarray(v.M, float)
        self.M = M
        self.D = np.asarray(v.D, float)
        self.Minv = np.linalg.inv(M)
        self.MinvD = self.Minv @ self.D
        self._Minv_l, self._D_l = self.Minv.tolist(), self.D.tolist()  # plain floats for _predict
        self.th_x, self.th_y = v.x, v.y
        self.f_max, self.azimuth, self.alpha0 = v.f_max, v.azimuth, v.alpha0
        self._az_l = np.asarray(v.azimuth, bool).tolist()  # plain copies for thrust_matrix
        self._alpha0_l = np.asarray(v.alpha0, float).tolist()
        self._th_x_l, self._th_y_l = np.asarray(v.x, float).tolist(), np.asarray(v.y, float).tolist()
        # measurement matrix H of (9): eta_m = eta_LF + C_w xi
        H = np.zeros((3, self.n))
        for j in range(3):
            H[j, self.i_eta + j] = 1.0
            H[j, 2 * j + 1] = 1.0
        self.H = H
        self.Ht = np.ascontiguousarray(H.T)
        self.Rdiag = np.array([p.r_pos[0], p.r_pos[1], p.r_psi])
        self.Rdiag_l = self.Rdiag.tolist()
        # row sets of H and R per channel combination: 0 heading only, 2 position, 3 both
        self._rowsets = {k: (np.ascontiguousarray(H[r]), self.Rdiag[r].copy())
                         for k, r in ((0, [2]), (2, [0, 1]), (3, [0, 1, 2]))}
        self._eye = np.eye(self.n)
        self._ones_nn = np.ones(self.n * self.n)  # the sum of P's entries by one dot (finiteness check)
        self._f_max_l = np.asarray(self.f_max, float).tolist()
        self._neg_f_max_l = [-c for c in self._f_max_l]
        # state
        x = np.zeros(self.n)
        x[6:9] = p.eta0
        x[8] = wrap_angle(float(x[8]))
        x[9:12] = p.b0
        x[self.i_nu:] = p.nu0
        self.x = x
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
        # multirate memories, counters and monitoring outputs
        self.last_pos_count = 0
        self.last_head_count = 0
        self.pos_updates = 0
        self.head_updates = 0
        self.pos_rejected = 0
        self.head_rejected = 0
        self.pos_consec = 0  # consecutive refusals (gate lock-out recovery)
        self.head_consec = 0
        self.reacquired = 0  # re-acquisitions after gate_reacquire refusals in a row
        self._innov_l = [0.0, 0.0, 0.0]  # the innovation as plain floats (see innov)
        self.nis = 0.0
        self.nis_dof = 0
        self.nis_pos = 0.0
        self.nis_head = 0.0
        self._set_wave(self.omega0, self.lam, self.sigma)
        #: the path of step(), chosen once: the compiled kernels (kernels.py) when numba is usable
        self._jit = _jit_enabled()
        if self._jit:
            _load_kernels()
        # constant arguments of kernels.filter_step (contiguous float arrays, see its slots)
        thr = np.array([self._f_max_l, self._th_x_l, self._th_y_l, self._alpha0_l,
                        [1.0 if z else 0.0 for z in self._az_l]])
        par = np.array(self.Rdiag_l + [float(p.gate_pos), float(p.gate_head)])
        #: (the float pool's constant sections, see _pack; the reacquire count is a scalar argument)
        self._kconst = (par, thr, np.ascontiguousarray(self.Minv), np.ascontiguousarray(self.D))
        self._reacquire = int(p.gate_reacquire)

    # -- wave model --------------------------------------------------------
    def _set_wave(self, omega0, lam, sigma) -> None:
        self.Aw, self.Ew = wave_matrices(omega0, lam, sigma)
        #: the wave model (4) in use as 9 plain floats, omega0 (rad/s), lambda (1), sigma per DOF
        #: (n, e, psi): a new list at every change of the model (never modified in place), so a
        #: reader may cache what it derives from it by the list's identity (the FMU's outputs)
        self.wave_params_l = (np.asarray(omega0, float).tolist() + np.asarray(lam, float).tolist()
                              + np.asarray(sigma, float).tolist())
        self._wave_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._wave_version = getattr(self, "_wave_version", -1) + 1
        self._tkey = None  # prediction templates must be rebuilt

    def wave_discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi_w, Qd_w) of the constant wave block, exact (Van Loan 1978), cached per dt."""
        c = self._wave_cache.get(dt)
        if c is None:
            G = self.Ew @ self.Ew.T  # Q_w = I (unit intensity)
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

    # -- model (9) and Jacobian (10) ---------------------------------------
    def thrust_matrix(self, alpha, failed=None) -> np.ndarray:
        """T(alpha) of (6) for the filter's thrusters; a failed thruster's column is zero
        (its u and d have no effect, documented in docs/fmus/mr_ekf_model.md).
        Fixed (non-azimuth) thrusters use their alpha0 whatever alpha says."""
        nt = self.nt
        al = np.asarray(alpha, float)[:nt].tolist()
        az, a0 = self._az_l, self._alpha0_l
        T = thruster_matrix([al[i] if az[i] else a0[i] for i in range(nt)], self._th_x_l, self._th_y_l)
        if failed is not None:
            fl = np.asarray(failed, bool)[:nt]
            if fl.any():  # T * 1 is T: only a failure changes the matrix
                T = T * (~fl)
        return T

    def _lf_parts(self, z, Teff, uu):
        """Continuous LF drift f_lf(z) and Jacobian A_lf = df_lf/dz for z = [eta, b, d, nu]."""
        nt, nl = self.nt, self.nl
        psi = z[2]
        R = rot(psi)
        dR = drot(psi)
        b = z[3:6]
        d = z[6:6 + nt]
        nu = z[nl - 3:]
        Minv = self.Minv
        MT = Minv @ Teff
        A = np.zeros((nl, nl))
        A[0:3, nl - 3:] = R  # d(R nu)/dnu
        A[0:3, 2] = dR @ nu  # d(R(psi) nu)/dpsi (docs/PAPER.md#eq-10)
        A[nl - 3:, 2] = Minv @ (dR.T @ b)  # d(M^-1 R(psi)^T b)/dpsi
        A[nl - 3:, 3:6] = Minv @ R.T  # tau_env = +R^T b
        A[nl - 3:, 6:6 + nt] = MT  # T (u + d), (7)
        A[nl - 3:, nl - 3:] = -self.MinvD
        f = np.zeros(nl)
        f[0:3] = R @ nu  # (2)
        f[nl - 3:] = MT @ (uu + d) + Minv @ (R.T @ b) - self.MinvD @ nu  # (8)
        return f, A

    def f_continuous(self, x, u, alpha, failed=None) -> np.ndarray:
        """Drift of model (9): x_dot = f(x, u) without noise. u: thrust (N) per thruster."""
        x = np.asarray(x, float)
        Teff = self.thrust_matrix(alpha, failed)
        f_lf, _ = self._lf_parts(x[6:], Teff, self._u_eff(u, failed))
        return np.r_[self.Aw @ x[:6], f_lf]

    def jacobian(self, x, u, alpha, failed=None) -> np.ndarray:
        """A_c = df/dx of (10), analytic, n x n."""
        x = np.asarray(x, float)
        Teff = self.thrust_matrix(alpha, failed)
        _, A_lf = self._lf_parts(x[6:], Teff, self._u_eff(u, failed))
        A = np.zeros((self.n, self.n))
        A[:6, :6] = self.Aw
        A[6:, 6:] = A_lf
        return A

    def process_noise(self, failed=None) -> np.ndarray:
        """Continuous process-noise intensity E Q E^T of (9) (n x n), Q = diag(Q_w=I, Q_b, Q_d, Q_nu)."""
        G = np.zeros((self.n, self.n))
        G[:6, :6] = self.Ew @ self.Ew.T
        G[6:, 6:] = self._lf_noise(failed)
        return G

    def _lf_noise(self, failed) -> np.ndarray:
        nt, nl = self.nt, self.nl
        G = np.zeros((nl, nl))
        G[3:6, 3:6] = np.diag(self.p.q_b)
        qd = self.p.q_d if failed is None else np.where(np.asarray(failed, bool)[:nt], 0.0, self.p.q_d)
        G[6:6 + nt, 6:6 + nt] = np.diag(qd)
        G[nl - 3:, nl - 3:] = self.Minv @ np.diag(self.p.q_nu) @ self.Minv.T  # E_nu = M^-1
        return G

    def _u_eff(self, u, failed) -> np.ndarray:
        """Commanded thrust clipped to +-f_max (what the plant can deliver); 0 if failed."""
        uu = np.clip(np.asarray(u, float)[: self.nt], -self.f_max, self.f_max)
        if failed is not None:
            uu = np.where(np.asarray(failed, bool)[: self.nt], 0.0, uu)
        return uu

    # -- discretisation (11) ------------------------------------------------
    def discretize_lf(self, z, Teff, uu, G_lf, dt):
        """Exact ZOH discretisation of the LF block linearised at z (10)-(11).

        Augment z with a constant 1 so the affine drift f(z0) becomes part of the state
        matrix, A_a = [[A, f], [0, 0]], G_a = diag(G, 0), and use Van Loan (1978):
        expm([[-A_a, G_a], [0, A_a^T]] dt) = [[., F12], [0, F22]], Phi_a = F22^T,
        Q_a = Phi_a F12. Then Phi_a = [[A_D, dz], [0, 1]] with dz = int_0^dt e^{A s} ds f(z0)
        (the step of the linearised model) and Q_D = Q_a[:nl, :nl]. One matrix exponential
        gives A_D, the predicted increment and Q_D; no A^-1 is needed.
        Returns (A_D, dz, Q_D)."""
        nl = self.nl
        m = nl + 1
        f, A = self._lf_parts(z, Teff, uu)
        Z = np.zeros((2 * m, 2 * m))
        Z[:nl, :nl] = -A
        Z[:nl, nl] = -f
        Z[:nl, m:m + nl] = G_lf
        Z[m:m + nl, m:m + nl] = A.T
        Z[m + nl, m:m + nl] = f
        Z *= dt
        F = expm_ps(Z)
        Phi_a = F[m:, m:].T
        Qa = Phi_a[:nl, :] @ F[:m, m:m + nl]
        return Phi_a[:nl, :nl], Phi_a[:nl, nl], 0.5 * (Qa + Qa.T)

    # -- the filter step ---------------------------------------------------
    def _prepare(self, Teff, G_lf, dt, key) -> None:
        """(Re)build the scratch templates holding everything constant over a run of
        predictions with the same failure mask, dt and wave model: the Van Loan matrix of
        :meth:`discretize_lf` with every entry that does not depend on the state (the noise
        block G dt, -M^-1 D, the constant entries of R(psi) and M^-1 R(psi)^T), the flat
        indices of the entries that do (written by :meth:`_predict` in one call) and of
        M^-1 T(alpha) (written by :meth:`_set_thrust`), and the constant parts of the full
        Phi^T and Q_D (the wave block)."""
        if key == self._tkey:
            return
        nt, nl, n = self.nt, self.nl, self.n
        m = nl + 1
        A = np.zeros((nl, nl))  # the state-independent part of A_lf, see _lf_parts
        A[nl - 3:, nl - 3:] = -self.MinvD
        A[2, nl - 1] = 1.0  # row 3 of R(psi): psi_dot = r, (2)
        A[nl - 3:, 5] = self.Minv[:, 2]  # column 3 of M^-1 R(psi)^T
        Z = np.zeros((2 * m, 2 * m))
        Z[:nl, :nl] = -dt * A
        Z[m:m + nl, m:m + nl] = dt * A.T
        Z[:nl, m:m + nl] = G_lf * dt
        # the state-dependent entries (i, j) of A_lf, in the order _predict computes them,
        # then the drift column f_lf: rows of eta (0, 1, 2) and nu (nl-3 .. nl-1)
        ij = [(0, nl - 3), (0, nl - 2), (1, nl - 3), (1, nl - 2), (0, 2), (1, 2)]
        ij += [(nl - 3 + i, 2) for i in range(3)] + [(nl - 3 + i, j) for i in range(3) for j in (3, 4)]
        fi = [0, 1, 2, nl - 3, nl - 2, nl - 1]
        w = 2 * m  # Z[i, j] = -dt a and Z[m + j, m + i] = dt a;  Z[i, nl] = -dt f_i, Z[m + nl, m + i] = dt f_i
        zidx = ([i * w + j for i, j in ij] + [i * w + nl for i in fi]
                + [(m + j) * w + m + i for i, j in ij] + [(m + nl) * w + m + i for i in fi])
        # then d nu_dot / d d = -dt M^-1 T(alpha), (7): row-major (i, j), then its transposed copy
        mt = [(nl - 3 + i, 6 + j) for i in range(3) for j in range(nt)]
        zidx += [i * w + j for i, j in mt] + [(m + j) * w + m + i for i, j in mt]
        # the template is kept transposed, W = Z^T (see _expm_vl_rows): Z[i, j] is W[j, i]
        self._widx = np.array([(k % w) * w + k // w for k in zidx])
        buf = np.empty((4, 2 * m, 2 * m))
        buf[0] = np.eye(2 * m)
        buf[1] = Z.T  # the Van Loan template lives in the exponential's scratch (no copy per step)
        Phi_w, Qd_w = self.wave_discrete(dt)
        Phi = np.zeros((n, n))
        Phi[:6, :6] = Phi_w
        Qf = np.zeros((n, n))
        Qf[:6, :6] = Qd_w
        self._pack(buf, Phi, Qf)
        self._dt = dt
        self._Minv_negdt_l = (-dt * self.Minv).tolist()
        self._Phi_w = Phi_w
        # Phi_w is three decoupled 2x2 blocks (one per DOF, exact zeros elsewhere): xi+ on floats
        blk = np.kron(np.eye(3), np.ones((2, 2))) != 0
        self._Phi_w_l = Phi_w.tolist() if not Phi_w[~blk].any() else None
        # ... and its 12 block entries flat, in the order _predict_l uses them
        Pl = self._Phi_w_l
        self._Phi_w_blk = (None if Pl is None else
                           [Pl[i][j] for k in (0, 2, 4) for i, j in ((k, k), (k, k + 1), (k + 1, k), (k + 1, k + 1))])
        self._set_thrust(Teff)
        self._tkey = key

    def _pack(self, buf, Phi, Qf) -> None:
        """Lay the compiled step's arrays out in two pools, one float64 (the kernel's constants of
        :attr:`_kconst`, the exponential's scratch ``buf`` holding the Van Loan template, the
        full ``Phi`` and ``Qf`` with their constant wave blocks) and one int64 (a header of
        offsets and sizes, slots :data:`.kernels.H_*`, then ``_widx``), so that
        :func:`.kernels.filter_step_pool` takes 2 arrays for these 8. ``_buf``, ``_Phi`` and
        ``_Qf`` become views of the float pool (the interpreted path works on them as before);
        :meth:`__setstate__` makes them anew for a copy (:meth:`_pool_views`). Called by
        :meth:`_prepare`, i.e. when the templates change, never per step."""
        parts = self._kconst + (buf, Phi, Qf)
        offs = np.cumsum([0] + [a.size for a in parts]).tolist()
        fp = np.empty(offs[-1])
        for a, o in zip(parts, offs):
            fp[o:o + a.size] = a.ravel()
        w = buf.shape[1]
        hdr = offs[:7] + [self.nt, w, self.n, _H_LEN]  # kernels.H_PAR .. H_WIDX
        self._fpool = fp
        self._ipool = np.array(hdr + self._widx.tolist(), dtype=np.int64)
        self._pool_views()

    def _pool_views(self) -> None:
        """``_buf``, ``_Phi``, ``_Qf`` as views of the float pool, by its header (see :meth:`_pack`)."""
        fp, h = self._fpool, self._ipool.tolist()[:_H_LEN]
        w, n = h[8], h[9]  # kernels.H_W, H_N; the sections at H_BUF, H_PHI, H_QF = 4, 5, 6
        self._buf = fp[h[4]:h[4] + 4 * w * w].reshape(4, w, w)
        self._Phi = fp[h[5]:h[5] + n * n].reshape(n, n)
        self._Qf = fp[h[6]:h[6] + n * n].reshape(n, n)

    def _set_thrust(self, Teff) -> None:
        """M^-1 T(alpha) for the Van Loan template (after _prepare; azimuths moved), written by
        the next prediction together with the state-dependent entries (one indexed call).
        Teff: T(alpha) as an array or as 3 lists of n_thrusters floats (rows X, Y, N)."""
        T_l = Teff.tolist() if isinstance(Teff, np.ndarray) else Teff
        cols = list(zip(*T_l))
        # -dt M^-1 T on plain floats (a 3x3 by 3 x n_thrusters product), row-major
        vals = [m0 * a + m1 * b + m2 * c for m0, m1, m2 in self._Minv_negdt_l for a, b, c in cols]
        vals += [*map(neg, vals)]
        self._mt_vals = vals
        self._T_l = T_l

    def _thrust_l(self, al, fll) -> list:
        """T(alpha) of (6) (:meth:`thrust_matrix`) as 3 lists of plain floats: column i is
        [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i], zero for a failed thruster."""
        if False in self._az_l:  # fixed thrusters keep alpha0
            al = [a if z else a0 for a, z, a0 in zip(al, self._az_l, self._alpha0_l)]
        T = list(thruster_rows(al, self._th_x_l, self._th_y_l))
        if True in fll:
            T = [[0.0 if f else v for v, f in zip(row, fll)] for row in T]
        return T

    def _predict(self, x, P, uu, dt):
        """:meth:`_predict_l` on arrays: x, uu arrays in, x+ as an array out."""
        xl, Pn = self._predict_l(np.asarray(x, float).tolist(), P, np.asarray(uu, float).tolist(), dt)
        return np.array(xl), Pn

    def _predict_l(self, xl, P, ul, dt):
        """One prediction over dt (after :meth:`_prepare`): nonlinear-consistent state step
        x+ = [Phi_w xi; z + int_0^dt e^{A s} ds f(z)] and P+ = Phi P Phi^T + Q_D, with A, Phi,
        Q_D from the exact ZOH/Van Loan discretisation of (10)-(11) (:meth:`discretize_lf`
        is the reference this fast path reproduces to round-off, tests/test_ekf_model.py).
        xl: the state as plain floats; ul: the thrust u (N) per thruster, clipped, 0 if failed.

        Only 21 entries of A_lf and f_lf depend on the state (psi, b, nu): they are computed
        on plain floats (the 3x3 products R(psi) nu, M^-1 R(psi)^T b, M^-1 tau) and written
        into the Van Loan template with one indexed assignment; the exponential is
        :func:`expm_vl` (degree-8 Taylor, error bound in docs/PERFORMANCE.md), of which only
        the right half (F12, F22) is formed."""
        nl = self.nl
        m = nl + 1
        nt = self.nt
        psi = xl[8]
        c, s = math.cos(psi), math.sin(psi)
        b0, b1, b2 = xl[9:12]
        n0, n1, n2 = xl[12 + nt:15 + nt]
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = self._Minv_l
        (d00, d01, d02), (d10, d11, d12), (d20, d21, d22) = self._D_l
        # tau = T (u + d) + R^T b - D nu, (7)-(8) with tau_env = +R^T b; nu_dot = M^-1 tau
        t0 = t1 = t2 = 0  # T (u + d), summed as sum() does
        for a0, a1, a2, ui, di in zip(*self._T_l, ul, xl[12:12 + nt]):
            v = ui + di
            t0 += a0 * v
            t1 += a1 * v
            t2 += a2 * v
        t0 += (c * b0 + s * b1) - (d00 * n0 + d01 * n1 + d02 * n2)
        t1 += (c * b1 - s * b0) - (d10 * n0 + d11 * n1 + d12 * n2)
        t2 += b2 - (d20 * n0 + d21 * n1 + d22 * n2)
        f3, f4, f5 = (m00 * t0 + m01 * t1 + m02 * t2, m10 * t0 + m11 * t1 + m12 * t2,
                      m20 * t0 + m21 * t1 + m22 * t2)
        w0, w1 = -s * b0 + c * b1, -c * b0 - s * b1  # R'(psi)^T b (its 3rd entry is 0)
        f0, f1 = c * n0 - s * n1, s * n0 + c * n1  # R(psi) nu, (2)
        a = [c, -s, s, c,  # R(psi), (2)
             -s * n0 - c * n1, c * n0 - s * n1,  # d(R nu)/dpsi = R'(psi) nu
             m00 * w0 + m01 * w1, m10 * w0 + m11 * w1, m20 * w0 + m21 * w1,  # M^-1 R'(psi)^T b
             m00 * c - m01 * s, m00 * s + m01 * c, m10 * c - m11 * s,  # M^-1 R(psi)^T, columns 1-2
             m10 * s + m11 * c, m20 * c - m21 * s, m20 * s + m21 * c,
             f0, f1, n2, f3, f4, f5]  # f_lf = [R nu, 0, 0, nu_dot]
        vals = [*map(mul, repeat(-dt), a)]  # -dt a (map: no Python frame per entry)
        vals += [*map(neg, vals)]
        buf = self._buf
        buf[1].put(self._widx, vals + self._mt_vals)
        F = _expm_vl_rows(buf, m)  # [F12^T, F22^T] = [F12^T, Phi_a], m x 2m
        Phi_a = F[:, m:]
        Phi, Qf = self._Phi, self._Qf
        Phi[6:, 6:] = Phi_a[:nl, :nl]
        np.matmul(Phi_a[:nl], F[:nl, :m].T, out=Qf[6:, 6:])  # Q_D = Phi_a F12 (Van Loan 1978)
        Pn = Phi @ P @ Phi.T
        Pn += Qf
        # xi+ = Phi_w xi (constant wave block); z+ = z + dz, dz = last column of Phi_a
        Pw = self._Phi_w_blk
        if Pw is None:  # not block-diagonal (never seen; kept general)
            xn = (self._Phi_w @ np.array(xl[:6])).tolist()
        else:  # per DOF k the 2x2 block of Phi_w on (xi_2k-1, xi_2k); e_ij = Phi_w[i, j]
            x0, x1, x2, x3, x4, x5 = xl[:6]
            e00, e01, e10, e11, e22, e23, e32, e33, e44, e45, e54, e55 = Pw
            xn = [e00 * x0 + e01 * x1, e10 * x0 + e11 * x1, e22 * x2 + e23 * x3, e32 * x2 + e33 * x3,
                  e44 * x4 + e45 * x5, e54 * x4 + e55 * x5]
        xn += map(add, xl[6:], Phi_a[:nl, nl].tolist())
        xn[8] = wrap_angle(xn[8])
        return xn, Pn

    def _update(self, xl, P, em, pos_new, head_new, st):
        """Measurement update with the channels that have a new sample (multirate delta
        functions: H_k = Delta_k H, docs/PAPER.md#multirate). Innovation gate: chi-square test per
        sensor on the *prior* S = H P H^T + R (so a grown P after a dropout widens it).
        Gate lock-out recovery: once a sensor has been refused ``gate_reacquire``
        times in a row, the filter, not the sensor, is presumed wrong (a lasting
        offset, not an outlier): the prior variance of the measured states is
        inflated by the squared innovation (P_ii += y_i^2, covariance inflation,
        cf. Simon 2006 sec. 7.4 on fading memory / divergence) and the sample is
        used. A single outlier is still refused; without this, an estimate that has
        drifted beyond the gate is never corrected again.
        xl: the state as plain floats; returns (x+ as plain floats, P+); the correction is
        :meth:`_correct` (its Joseph-form reference: :meth:`_correct_joseph`)."""
        # (9): predicted measurement eta_LF + C_w xi; heading innovation wrapped to (-pi, pi]
        y = [em[0] - xl[6] - xl[1], em[1] - xl[7] - xl[3], wrap_angle(em[2] - xl[8] - xl[5])]
        if pos_new:
            PHt = np.dot(P, self.Ht)
            S = np.dot(self.H, PHt).tolist()
            s22 = S[2][2]
        else:  # heading only: the 3rd column of P H^T, H_3 = e_psi + e_xi6 (9), and S_33
            PHt = None
            ph = P[:, 8] + P[:, 5]
            s22 = ph.item(8) + ph.item(5)
        Rd = self.Rdiag_l
        rows = []
        inflate = []  # (state index, innovation) of re-acquired channels
        innov = st["innov"]
        if pos_new:
            innov[:2] = y[:2]
            a, bb, d = S[0][0] + Rd[0], S[0][1], S[1][1] + Rd[1]
            det = a * d - bb * bb
            nis_p = (d * y[0] * y[0] - 2.0 * bb * y[0] * y[1] + a * y[1] * y[1]) / det
            st["nis_pos"] = nis_p
            # the first fix is never gated: the prior (eta0, P0) is a guess, not data
            if self.p.gate_pos <= 0 or nis_p <= self.p.gate_pos or st["pos_updates"] == 0:
                rows += [0, 1]
                st["pos_updates"] += 1
                st["pos_consec"] = 0
            elif 0 < self.p.gate_reacquire <= st["pos_consec"]:
                inflate = [(6, y[0]), (7, y[1])]
                rows += [0, 1]
                st["pos_updates"] += 1
                st["pos_consec"] = 0
                st["reacquired"] += 1
            else:
                st["pos_rejected"] += 1
                st["pos_consec"] += 1
        if head_new:
            innov[2] = y[2]
            nis_h = y[2] * y[2] / (s22 + Rd[2])
            st["nis_head"] = nis_h
            if self.p.gate_head <= 0 or nis_h <= self.p.gate_head or st["head_updates"] == 0:
                rows.append(2)
                st["head_updates"] += 1
                st["head_consec"] = 0
            elif 0 < self.p.gate_reacquire <= st["head_consec"]:
                inflate.append((8, y[2]))
                rows.append(2)
                st["head_updates"] += 1
                st["head_consec"] = 0
                st["reacquired"] += 1
            else:
                st["head_rejected"] += 1
                st["head_consec"] += 1
        st["nis"], st["nis_dof"] = 0.0, 0
        if not rows:
            return xl, P
        if inflate:
            P = P.copy()
            for j, yj in inflate:
                P[j, j] += yj * yj
            if PHt is None:
                ph = P[:, 8] + P[:, 5]
                s22 = ph.item(8) + ph.item(5)
            else:
                PHt = np.dot(P, self.Ht)
                S = np.dot(self.H, PHt).tolist()
        if PHt is None:
            return self._correct_head(xl, P, ph, s22, y, st)
        return self._correct(xl, P, PHt, S, rows, y, st)

    def _correct_head(self, xl, P, ph, s22, y, st):
        """:meth:`_correct` for the heading alone (rows [2]) from ph = P H_3^T (the 3rd column
        of P H^T) and s22 = H_3 P H_3^T: S = s22 + R_psi is a scalar, K = ph / S one column and
        K (P H^T)^T the outer product K ph^T, so no sums: the same floats as :meth:`_correct`
        (tests/test_perf_fastpaths.py compares the two bit for bit)."""
        si = 1.0 / (s22 + self.Rdiag_l[2])
        sy = 0.0 + si * y[2]  # S^-1 y, summed as _correct does
        st["nis"] = 0.0 + y[2] * sy
        st["nis_dof"] = 1
        xn = list(map(add, xl, (ph * sy).tolist()))  # x + K y, K y = P H^T (S^-1 y)
        xn[8] = wrap_angle(xn[8])
        return xn, P - np.multiply.outer(ph * si, ph)

    def _correct(self, xl, P, PHt, S, rows, y, st):
        """Kalman correction with the rows in use (0-1 position, 2 heading; always a
        contiguous range): K = P H^T S^-1, x+ = x + K y, P+ = P - K (P H^T)^T (= P - K S K^T).
        For the optimal gain this is the Joseph form (I-KH) P (I-KH)^T + K R K^T (Simon 2006,
        eq. 5.19) expanded: it equals P - K H P - P H^T K^T + K S K^T, and K S = P H^T. With
        the gain computed here the two agree to round-off (tests/test_perf_fastpaths.py
        compares with :meth:`_correct_joseph` at every update of a run); the step's
        0.5 (P + P^T) keeps P symmetric. 2 numpy calls for P+ instead of 7."""
        Rd = self.Rdiag_l
        r0, r1 = rows[0], rows[-1] + 1
        (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = S
        if r0 == 2:  # heading only
            Si = [[1.0 / (s22 + Rd[2])]]
        elif r1 == 2:  # position only
            Si = _inv_spd_l([[s00 + Rd[0], s01], [s10, s11 + Rd[1]]])
        else:
            Si = _inv_spd_l([[s00 + Rd[0], s01, s02], [s10, s11 + Rd[1], s12], [s20, s21, s22 + Rd[2]]])
        yr = y[r0:r1]
        Sy = []  # S^-1 y
        nis = 0.0
        for row, yi in zip(Si, yr):
            v = 0.0
            for a, b in zip(row, yr):
                v += a * b
            Sy.append(v)
            nis += yi * v
        st["nis"] = nis
        st["nis_dof"] = r1 - r0
        PHr = PHt[:, r0:r1]  # P H_k^T of the rows in use
        SD = []  # [S^-1, S^-1 y] row by row, flat (np.array of a flat list is the cheaper call)
        for row, v in zip(Si, Sy):
            SD += row
            SD.append(v)
        KD = np.dot(PHr, np.array(SD).reshape(r1 - r0, r1 - r0 + 1))  # [K, K y] = P H^T [S^-1, S^-1 y]
        xn = [a + b for a, b in zip(xl, KD[:, -1].tolist())]  # x + K y
        xn[8] = wrap_angle(xn[8])
        return xn, P - np.dot(KD[:, :-1], PHr.T)

    def _correct_joseph(self, xl, P, PHt, S, rows, y):
        """Reference for :meth:`_correct` (the filter's correction before the short form):
        Joseph-form covariance update (Simon 2006, eq. 5.19), valid for any gain."""
        Sr = [[S[i][j] + (self.Rdiag_l[i] if i == j else 0.0) for j in rows] for i in rows]
        Sinv = _inv_spd(Sr)
        yr = np.array([y[i] for i in rows])
        Hr, Rr = self._rowsets[len(rows) if rows[0] == 0 else 0]
        PHr = PHt[:, rows]
        K = PHr @ Sinv  # K = P H^T S^-1
        xn = np.asarray(xl, float) + K @ yr
        xn[8] = wrap_angle(float(xn[8]))
        IKH = self._eye - K @ Hr
        Pn = IKH @ P @ IKH.T
        Pn += (K * Rr) @ K.T  # Joseph form: (I-KH) P (I-KH)^T + K R K^T
        return xn, Pn

    def step(self, eta_m, pos_count: int, head_count: int, u, alpha, failed=None, h: float | None = None):
        """One communication step [t, t+h], h = k Ts (k >= 1, default h = Ts).

        1. Thruster-failure flags (known to the DP system) zero that thruster's u and d.
        2. Measurement update at t with eta_m(t) for the channels whose sample counter changed
           since the last step (multirate delta functions; innovation gate).
        3. k predictions of Ts with the ZOH input u(t), alpha(t).

        After the call the estimate is x_hat(t+h | measurements up to t): the outputs
        depend on the state only, there is no direct feedthrough. Atomic: all work is
        done on copies, committed at the end; an exception leaves the filter unchanged.
        The state is handled as plain floats within the step (numpy costs ~1 us per call on
        these 3-18 entry vectors), the covariance as an array."""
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
        if self._jit:  # steps 1-3 by the compiled kernel (kernels.filter_step)
            self._step_compiled(em, ul, al, fll, k, pos_count, head_count)
            return
        P = self.P  # never modified in place below (copied before any write)
        # 1. failure flags (_apply_failures)
        if fll != self._failed_l:
            fl, x, P = self._apply_failures(fll)
            xl = x.tolist()
        else:
            fl, xl = self.failed, self.x.tolist()
        st = dict(innov=self._innov_l.copy(), nis_pos=self.nis_pos, nis_head=self.nis_head,
                  pos_updates=self.pos_updates, head_updates=self.head_updates,
                  pos_rejected=self.pos_rejected, head_rejected=self.head_rejected,
                  pos_consec=self.pos_consec, head_consec=self.head_consec, reacquired=self.reacquired)
        pos_new = int(pos_count) != self.last_pos_count
        head_new = int(head_count) != self.last_head_count
        if pos_new or head_new:
            xl, P = self._update(xl, P, em, pos_new, head_new, st)
        else:
            st["nis"], st["nis_dof"] = 0.0, 0
        key = (fll, Ts, self._wave_version)
        if key != self._tkey:
            self._prepare(self._thrust_l(al, fll), self._lf_noise(fl), Ts, key)
            self._alpha_key = al
        elif al != self._alpha_key:  # azimuths moved: only the M^-1 T(alpha) block changes
            self._set_thrust(self._thrust_l(al, fll))
            self._alpha_key = al
        # what the plant can deliver: u clipped to +-f_max, 0 for a failed thruster
        if True in fll:
            uu = [0.0 if f else min(max(v, -c), c) for v, c, f in zip(ul, self._f_max_l, fll)]
        else:  # the same min(max(u, -f_max), f_max), by map
            uu = list(map(min, map(max, ul, self._neg_f_max_l), self._f_max_l))
        for _ in range(k):
            xl, P = self._predict_l(xl, P, uu, Ts)
        P = P + P.T
        P *= 0.5
        if not math.isfinite(sum(xl) + float(np.dot(P.ravel(), self._ones_nn))):
            raise FloatingPointError("filter state became non-finite; step refused, state kept")
        # commit
        self.x, self.P = np.array(xl), P
        if fl is not self.failed:
            self.failed, self._failed_l = fl, fll
        self.last_pos_count, self.last_head_count = int(pos_count), int(head_count)
        if pos_new or head_new:
            self._innov_l = st["innov"]
        self.nis, self.nis_dof = st["nis"], st["nis_dof"]
        self.nis_pos, self.nis_head = st["nis_pos"], st["nis_head"]
        self.pos_updates, self.head_updates = st["pos_updates"], st["head_updates"]
        self.pos_rejected, self.head_rejected = st["pos_rejected"], st["head_rejected"]
        self.pos_consec, self.head_consec, self.reacquired = st["pos_consec"], st["head_consec"], st["reacquired"]

    def _apply_failures(self, fll):
        """Step 1 of :meth:`step` when the failure flags fll changed: a newly failed thruster's
        d is set to 0 with zero variance (it has no effect any more); a restored one restarts
        from d = 0, P0.d. Returns (flags as an array, x, P), new arrays."""
        fl, x, P = np.array(fll, bool), self.x.copy(), self.P.copy()
        for i in np.flatnonzero(fl != self.failed):
            j = self.i_d + i
            x[j] = 0.0
            P[j, :] = 0.0
            P[:, j] = 0.0
            if not fl[i]:
                P[j, j] = self.p.p0_d[i]
        return fl, x, P

    def _step_compiled(self, em, ul, al, fll, k, pos_count, head_count):
        """:meth:`step` after its input checks, on the compiled path: steps 1-3 in one call of
        :func:`.kernels.filter_step` (the same equations as the interpreted path, which the
        tests compare it with; called as :func:`.kernels.filter_step_pool` on the pools of
        :meth:`_pack`), then the same commit. em, ul, al, fll: the checked inputs as
        plain floats and bools; k: the number of predictions of Ts."""
        Ts = self.p.Ts
        if fll != self._failed_l:
            fl, x, P = self._apply_failures(fll)
        else:
            fl, x, P = self.failed, self.x, self.P
        key = (fll, Ts, self._wave_version)
        if key != self._tkey:  # the templates of the prediction (rebuilt on the same occasions)
            self._prepare(self._thrust_l(al, fll), self._lf_noise(fl), Ts, key)
            self._alpha_key = al
        pos_new = int(pos_count) != self.last_pos_count
        head_new = int(head_count) != self.last_head_count
        xn, Pn = np.empty(self.n), np.empty((self.n, self.n))
        r = _kernels.filter_step_pool(self._fpool, self._ipool, x, P, xn, Pn, np.array(em + ul + al), fl,
                                      pos_new, head_new, k, self.pos_updates, self.head_updates,
                                      self.pos_rejected, self.head_rejected, self.pos_consec, self.head_consec,
                                      self.reacquired, *self._innov_l, self.nis_pos, self.nis_head, Ts,
                                      self._reacquire)
        if not r[0]:
            raise FloatingPointError("filter state became non-finite; step refused, state kept")
        # commit
        self.x, self.P = xn, Pn
        (_, self.pos_updates, self.head_updates, self.pos_rejected, self.head_rejected,
         self.pos_consec, self.head_consec, self.reacquired, i0, i1, i2, self.nis_pos, self.nis_head,
         self.nis, self.nis_dof) = r
        self._innov_l = [i0, i1, i2]
        if fl is not self.failed:
            self.failed, self._failed_l = fl, fll
        self.last_pos_count, self.last_head_count = int(pos_count), int(head_count)

    def __getstate__(self):
        """Pickling and deepcopy: the pool's views (:meth:`_pool_views`) are left out, the pool kept;
        a copied view would be an array of its own, no longer the pool's memory."""
        state = self.__dict__.copy()
        if "_fpool" in state:
            for a in ("_buf", "_Phi", "_Qf"):
                state.pop(a, None)
        return state

    def __setstate__(self, state):
        """Unpickling and deepcopy: a state saved where the kernels were compiled may be restored
        where they are not (numba missing or DPCOSIM_JIT=0): it then takes the interpreted path."""
        self.__dict__.update(state)
        if "_fpool" in state:  # the templates are views of the pool (_pack): of the copy's own pool
            self._pool_views()
        self._jit = bool(state.get("_jit", False)) and _jit_enabled()
        if self._jit:
            _load_kernels()

    # -- views ---------------------------------------------------------------
    @property
    def innov(self) -> np.ndarray:
        """Innovation of the last sample per channel (n m, e m, psi rad; accepted or not)."""
        return np.array(self._innov_l)

    @property
    def innov_l(self) -> list:
        """:attr:`innov` as plain floats (a copy; no array built)."""
        return list(self._innov_l)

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
