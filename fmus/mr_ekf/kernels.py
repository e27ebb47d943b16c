"""The MR-EKF's step: measurement update with its innovation gate, then prediction (paper Sec. 3).

The one implementation of the filter's equations. :class:`.ekf.MrEkf` holds the state and
calls :func:`filter_step` once per filter step: compiled by numba where it is usable
(:mod:`..common.jit`), otherwise the same source runs as plain Python (``filter_step.py_func``).

Symbols (Fossen 2011, ch. 2; paper (2)-(9)): eta = [n, e, psi] (m, m, rad) earth-fixed,
nu = [u, v, r] (m/s, m/s, rad/s) body-fixed, tau = [X, Y, N] (N, N, N.m), R(psi) the rotation
of (2), M and D the mass and damping matrices of (8), T(alpha) the thruster configuration (6),
u the thrust per thruster (N), b the earth-fixed bias (N, N, N.m) with tau_env = +R(psi)^T b,
d the thruster disturbance (7) (N), xi the wave states of (4).

State x (n = 15 + nt entries, nt thrusters)::

    x = [xi (0:6), eta_LF (6:9), b (9:12), d (12:12+nt), nu_LF (12+nt:15+nt)]

Its low-frequency (LF) block z = x[6:] = [eta, b, d, nu] has nl = 9 + nt entries; the wave
block xi is linear and decoupled from it (its discretisation is constant, see :data:`MODEL`).

Data: the filter's constants are one record of :data:`MODEL`, its gate counters, statistics,
sample counters and failure flags one record of :data:`STATUS`; each is a 1-element numpy
structured array (``np.zeros(1, dtype)``), read in a kernel as ``r = arr[0]; r.field``. Where
the kernels are interpreted the caller passes the same buffers viewed as ``np.recarray`` (so
that ``arr[0].field`` works in plain Python); never a recarray to compiled code (slower to
unbox). Thruster fields have MAX_THRUSTERS entries, of which the first nt are used, so that the
types, hence the compiled code, are the same for every vessel.

Rules of this file: a kernel calls kernels of this file and shared kernel helpers
(``wrap_angle`` of fmus/common/geometry.py, :func:`..common.jit.helper`) and takes numpy
arrays, records and scalars, never lists. Entry-wise work
on matrices is written as loops: compiled, numpy's array expressions on these sizes (18 to 32)
cost 1.3 to 3.5 times as much (an allocation and a broadcasting loop each), while the matrix
products stay BLAS (np.dot).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.geometry import wrap_angle
from ..common.jit import njit
from ..common.vessel import MAX_THRUSTERS

#: Taylor degree 12 with scaling, blocks of 4 (:func:`expm_ps`): ||Z||_1 <= 0.5 after scaling
PS_THETA = 0.5
PS_COEF = np.array([[1.0 / math.factorial(4 * j + i) for i in range(4)] for j in range(3)])
#: Taylor degree 8 without scaling, blocks of 3 (:func:`expm_vl_rows`), while ||W||_inf <= 0.2
VL_THETA = 0.2
VL_COEF = np.array([[1.0 / math.factorial(3 * j + i) for i in range(3)] for j in range(3)])
#: indices of x: xi_6 (the heading's wave state), eta_LF, psi, b
I_XI6, I_ETA, I_PSI, I_B = 5, 6, 8, 9

_NT = MAX_THRUSTERS
#: the filter's constants (built by :meth:`.ekf.MrEkf._build_model`; rebuilt with the wave model)
MODEL = np.dtype([
    ("nt", "i8"),  # number of thrusters (1)
    ("dt", "f8"),  # filter period Ts of (11) (s)
    ("Minv", "f8", (3, 3)),  # M^-1 of (8) (1/kg, 1/kg, 1/(kg.m^2), off-diagonal mixed)
    ("D", "f8", (3, 3)),  # linear damping D of (8) (kg/s, kg/s, kg.m^2/s, off-diagonal mixed)
    ("MinvD", "f8", (3, 3)),  # M^-1 D (1/s, off-diagonal mixed)
    ("G_nu", "f8", (3, 3)),  # noise intensity of nu_dot: E_nu Q_nu E_nu^T, E_nu = M^-1 of (9) (m^2/s^3, rad^2/s^3)
    ("nonlinear", "i8"),  # 1: the Coriolis-centripetal and quadratic damping terms n(nu) in (8); 0: (8) as printed
    ("M_c", "f8", (3,)),  # M_11, M_22, (M_23 + M_32)/2 of C(nu) (kg, kg, kg.m)
    ("dnl", "f8", (3,)),  # quadratic damping X_uu, Y_vv (kg/m), N_rr (kg.m^2)
    ("thr_model", "i8"),  # 1: the commands reach the model through the thrusters' dynamics (actuators)
    ("thr_T", "f8"),  # thrust time constant of the first-order lag (s); 0: none
    ("thr_slew", "f8"),  # azimuth slew-rate limit (rad/s)
    ("thr_timing", "f8"),  # std of the instant a thrust command takes effect, relative to the filter's (s)
    ("q_b", "f8", (3,)),  # intensity Q_b of the bias random walk (3) (N^2/s, N^2/s, N^2.m^2/s)
    ("q_d", "f8", (_NT,)),  # intensity Q_d of the thruster-disturbance random walk (7) (N^2/s)
    ("p0_d", "f8", (_NT,)),  # initial variance of d, given again to a restored thruster (N^2)
    ("f_max", "f8", (_NT,)),  # thrust limit (N): u is clipped to +-f_max
    ("lx", "f8", (_NT,)),  # thruster position, body x (m)
    ("ly", "f8", (_NT,)),  # thruster position, body y (m)
    ("alpha0", "f8", (_NT,)),  # azimuth of a fixed thruster (rad)
    ("azimuth", "f8", (_NT,)),  # 1: azimuthing (alpha from the input), 0: fixed at alpha0
    ("Phi_w", "f8", (6, 6)),  # transition matrix of the wave block (4) over dt (1)
    ("Q_w", "f8", (6, 6)),  # discrete process noise of the wave block over dt (m^2, rad^2)
    ("R", "f8", (3,)),  # measurement noise variances, n, e, psi (m^2, m^2, rad^2)
    ("gate_pos", "f8"),  # chi-square gate on a position fix's NIS, 2 dof (1); 0 disables
    ("gate_head", "f8"),  # chi-square gate on a heading sample's NIS, 1 dof (1); 0 disables
    ("reacquire", "i8"),  # consecutive refusals after which a sensor is re-acquired (1); 0 never
], align=True)
#: what the filter carries from step to step besides x and P
STATUS = np.dtype([
    ("innov_n", "f8"),  # innovation of the last position fix, north, accepted or not (m)
    ("innov_e", "f8"),  # ... east (m)
    ("innov_psi", "f8"),  # innovation of the last heading sample, wrapped (rad)
    ("nis", "f8"),  # NIS of this step's accepted update, 0 if none (1)
    ("nis_dof", "i8"),  # channels in this step's accepted update, 0..3 (1)
    ("nis_pos", "f8"),  # NIS of the last position fix, the gate statistic (1)
    ("nis_head", "f8"),  # NIS of the last heading sample (1)
    ("pos_updates", "i8"),  # position updates done (1)
    ("head_updates", "i8"),  # heading updates done (1)
    ("pos_rejected", "i8"),  # position fixes refused by the gate (1)
    ("head_rejected", "i8"),  # heading samples refused by the gate (1)
    ("reacquired", "i8"),  # re-acquisitions after ``reacquire`` refusals in a row (1)
    ("pos_consec", "i8"),  # consecutive refusals of position (1)
    ("head_consec", "i8"),  # consecutive refusals of heading (1)
    ("last_pos_count", "i8"),  # position sample counter at the last step (1)
    ("last_head_count", "i8"),  # heading sample counter at the last step (1)
    ("failed", "i8", (_NT,)),  # 1: thruster known failed, its u and d removed from the model (1)
    ("f_thr", "f8", (_NT,)),  # thrust of the actuator model at the step's start (N)
    ("a_thr", "f8", (_NT,)),  # azimuth of the actuator model at the step's start (rad)
    ("tau_thr", "f8", (3,)),  # the model's thrust T(alpha) u over the last prediction, {b} (N, N, N.m)
], align=True)


# ---------------------------------------------------------------------------
# Matrix exponential
# ---------------------------------------------------------------------------
@njit
def expm_ps(Z):
    """exp(Z) by scaling and squaring with a degree-12 Taylor polynomial evaluated by
    Paterson-Stockmeyer, p(Z) = B0 + Z^4 (B1 + Z^4 B2), B_j = sum_i Z^i / (4j+i)!, i < 4
    (Moler & Van Loan 2003, "Nineteen dubious ways...", methods 1 and 3; Higham 2008,
    Functions of Matrices, sec. 4.4.3). After scaling ||Z||_1 <= 0.5, so the truncation
    error is below 0.5^13/13! e^0.5 ~ 3e-14 relative."""
    n = Z.shape[0]
    nrm = 0.0  # the 1-norm: largest column sum
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(Z[i, j])
        nrm = max(nrm, c)
    s = 0
    if nrm > PS_THETA:
        if not math.isfinite(nrm):
            raise OverflowError("cannot convert float infinity to integer")
        s = int(math.ceil(math.log2(nrm / PS_THETA)))
        Z = Z * (0.5 ** s)
    Z2 = np.dot(Z, Z)
    Z3 = np.dot(Z2, Z)
    Z4 = np.dot(Z2, Z2)
    B = np.empty((3, n, n))
    for j in range(3):
        c0, c1, c2, c3 = PS_COEF[j, 0], PS_COEF[j, 1], PS_COEF[j, 2], PS_COEF[j, 3]
        for i in range(n):
            for l in range(n):
                B[j, i, l] = c1 * Z[i, l] + c2 * Z2[i, l] + c3 * Z3[i, l]
            B[j, i, i] += c0
    E = np.dot(Z4, B[2])
    E += B[1]
    E = np.dot(Z4, E)
    E += B[0]
    for _ in range(s):
        E = np.dot(E, E)
    return E


@njit
def expm_vl_rows(W, r0):
    """Rows r0: of exp(W) for the filter's Van Loan matrix, kept transposed (W = Z^T, see
    :func:`van_loan_matrix`): the degree-8 Taylor polynomial by Paterson-Stockmeyer,
    p(W) = B0 + (B1 + B2 W^3) W^3 with B_j = sum_i W^i / (3j+i)!, i < 3, only rows r0: of the
    B_j entering the two last products, while theta = ||W||_inf <= 0.2; otherwise
    :func:`expm_ps` (||Z dt|| ~ 0.15 at Ts = 0.1 s).

    Error bound (Higham 2008, Thm 4.8; Moler & Van Loan 2003 eq. (1.5)):
    ||exp(W) - T_8(W)|| <= theta^9 / 9! / (1 - theta / 10) <= 1.5e-12 for theta <= 0.2. For
    the Van Loan block F12 = sum_k Y_k / k!, ||Y_k|| <= k ||G dt|| a^(k-1) with
    a = ||A dt|| <= theta, so its truncation error relative to ||G dt|| is <= a^8 / 8! e^a
    <= 8e-11: Q_D to 1e-10 relative per step at worst (tests/test_perf_fastpaths.py compares
    with scipy.linalg.expm). The products by BLAS (np.dot): at this size faster than loops,
    even ones that skip the matrix's zeros."""
    n = W.shape[0]
    nrm = 0.0  # the inf-norm of W (the 1-norm of Z): largest row sum
    for i in range(n):
        r = 0.0
        for j in range(n):
            r += abs(W[i, j])
        nrm = max(nrm, r)
    if nrm > VL_THETA:
        return expm_ps(W)[r0:].copy()
    W2 = np.dot(W, W)
    W3 = np.dot(W2, W)
    q = n - r0
    B = np.empty((3, q, n))
    for j in range(3):
        c0, c1, c2 = VL_COEF[j, 0], VL_COEF[j, 1], VL_COEF[j, 2]
        for i in range(q):
            for l in range(n):
                B[j, i, l] = c1 * W[r0 + i, l] + c2 * W2[r0 + i, l]
            B[j, i, r0 + i] += c0
    E = np.dot(B[2], W3)
    E += B[1]
    E = np.dot(E, W3)
    E += B[0]
    return E


# ---------------------------------------------------------------------------
# Prediction: (9) linearised (10), discretised exactly (11)
# ---------------------------------------------------------------------------
@njit
def thrust_matrix(md, alpha, failed):
    """T(alpha) of (6), 3 x nt: column i = [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i], a
    fixed thruster at its alpha0, a failed thruster's column zero (its u and d have no effect)."""
    nt = md.nt
    T = np.zeros((3, nt))
    for i in range(nt):
        if not failed[i]:
            a = alpha[i] if md.azimuth[i] != 0.0 else md.alpha0[i]
            c, s = math.cos(a), math.sin(a)
            T[0, i], T[1, i], T[2, i] = c, s, md.lx[i] * s - md.ly[i] * c
    return T


@njit
def hull_forces(md, u, v, r):
    """n(nu) = C(nu) nu + d_nl(nu) (N, N, N.m), the terms of the plant's truth model that the
    paper's (1) neglects under "low-speed manoeuvring", and its Jacobian dn/dnu (3 x 3).

    Coriolis-centripetal with the added-mass (Munk) terms, C(nu) = C_RB(nu) + C_A(nu) for
    M = M_RB + M_A (Fossen 2011, eqs. (6.43)-(6.44), 3 DOF, linear-velocity-independent C_RB,
    M_A with a23 = a32): with m_11 = M_11, m_22 = M_22, m_23 = (M_23 + M_32)/2 the rigid-body
    mass and centre of gravity cancel,
        C(nu) nu = [-m_22 v r - m_23 r^2,  m_11 u r,  (m_22 - m_11) u v + m_23 u r],
    the last term being the Munk moment; quadratic (cross-flow) damping (Fossen 2011 sec. 6.4)
        d_nl(nu) = [X_uu |u| u,  Y_vv |v| v,  N_rr |r| r]."""
    m11, m22, m23 = md.M_c[0], md.M_c[1], md.M_c[2]
    Xuu, Yvv, Nrr = md.dnl[0], md.dnl[1], md.dnl[2]
    h = (-m22 * v * r - m23 * r * r + Xuu * abs(u) * u,
         m11 * u * r + Yvv * abs(v) * v,
         (m22 - m11) * u * v + m23 * u * r + Nrr * abs(r) * r)
    N = np.empty((3, 3))
    N[0, 0], N[0, 1], N[0, 2] = 2.0 * Xuu * abs(u), -m22 * r, -m22 * v - 2.0 * m23 * r
    N[1, 0], N[1, 1], N[1, 2] = m11 * r, 2.0 * Yvv * abs(v), m11 * u
    N[2, 0], N[2, 1], N[2, 2] = (m22 - m11) * v + m23 * r, (m22 - m11) * u, m23 * u + 2.0 * Nrr * abs(r)
    return h, N


@njit
def actuators(md, st, u_cmd, alpha_cmd, failed, T, uu):
    """The thrusters' response over one filter period dt to the commands held over it, as the
    plant's thrusters respond (fmus/vessel_plant/thrusters.py (T1)-(T2)): thrust
    f(s) = f_c + (f(0) - f_c) e^{-s/T_f}, f_c the command clipped to +-f_max (first-order lag,
    Sorensen 2011 ch. 12); azimuth alpha(s) = alpha(0) + sign(D) min(|D|, w_max s), D the
    command's offset the short way round (slew-rate limit); a fixed thruster at alpha0, a
    failed one without thrust. For the ZOH prediction of (11), uu gets the mean thrust over the
    step and T (3 x nt) T(alpha) of (6) at the mean azimuth; the actuator states f_thr, a_thr
    of st advance to the step's end."""
    dt, Tf, w = md.dt, md.thr_T, md.thr_slew
    e = math.exp(-dt / Tf) if Tf > 0.0 else 0.0
    lag = Tf / dt * (1.0 - e)  # the mean of e^{-s/T_f} over [0, dt]
    for i in range(md.nt):
        if failed[i]:
            st.f_thr[i] = 0.0
            uu[i] = 0.0
            T[0, i] = T[1, i] = T[2, i] = 0.0
            continue
        fc = min(max(u_cmd[i], -md.f_max[i]), md.f_max[i])
        f0 = st.f_thr[i]
        st.f_thr[i] = fc + (f0 - fc) * e
        uu[i] = fc + (f0 - fc) * lag
        if md.azimuth[i] != 0.0:
            a0 = st.a_thr[i]
            D = wrap_angle(alpha_cmd[i] - a0)
            sg = 1.0 if D >= 0.0 else -1.0
            ad = abs(D)
            if ad <= w * dt:  # reached at s = |D| / w within the step
                mean = (0.5 * ad * ad / w + ad * (dt - ad / w)) / dt
                st.a_thr[i] = wrap_angle(a0 + D)
            else:
                mean = 0.5 * w * dt
                st.a_thr[i] = wrap_angle(a0 + sg * w * dt)
            a = a0 + sg * mean
        else:
            a = md.alpha0[i]
        c, s = math.cos(a), math.sin(a)
        T[0, i], T[1, i], T[2, i] = c, s, md.lx[i] * s - md.ly[i] * c


@njit
def thrust_force(md, T, uu):
    """The model's thrust force T(alpha) u of (6)-(7) in {b} (N, N, N.m), u without d."""
    tau = np.zeros(3)
    for i in range(md.nt):
        for k in range(3):
            tau[k] += T[k, i] * uu[i]
    return tau


@njit
def manoeuvre_g(md, dtau):
    """G_nu(t) = M^-1 Q_nu(t) M^-T, the intensity of nu_dot's noise in (9) (m^2/s^3, .., rad^2/s^3),
    with the process noise of the unmodelled force w_nu of (8) that follows the manoeuvre

        Q_nu(t) = diag(Q_nu) + (s_t^2 / dt) dtau dtau^T   (N^2.s, .., N^2.m^2.s)

    s_t = md.thr_timing (s): the thrust force the vessel receives is the model's tau(t) taken at
    an instant offset by delta, E[delta^2] = s_t^2, from the filter's (the host's schedule: a
    plant that takes a new command before the filter's next step, as a Gauss-Seidel master with
    a plant stepping twice per filter period does one plant step early). To first order the
    force error is delta tau_dot (Taylor), of covariance s_t^2 tau_dot tau_dot^T (rank one: every
    DOF of tau is shifted by the same delta), over one filter period a held error whose white
    noise equivalent intensity is that covariance times dt (the discretised white force of
    intensity q has the mean-force variance q / dt over dt); tau_dot = dtau / dt, dtau the change
    of the model's thrust force since the previous prediction. Fictitious process noise for a
    modelling error (Simon 2006, sec. 5.5), of the size of the error. At constant thrust (dtau =
    0, or dtau None) it is the constant Q_nu: md.G_nu."""
    G = md.G_nu.copy()
    if dtau is None:
        return G
    if md.thr_timing == 0.0:
        return G
    Mi = md.Minv
    c = md.thr_timing * md.thr_timing / md.dt
    a = np.empty(3)  # M^-1 dtau
    for k in range(3):
        a[k] = Mi[k, 0] * dtau[0] + Mi[k, 1] * dtau[1] + Mi[k, 2] * dtau[2]
    for k in range(3):
        for j in range(3):
            G[k, j] += c * a[k] * a[j]
    return G


@njit
def set_entry(W, m, i, j, v, dt):
    """Entry A_a[i, j] = v of the augmented LF matrix into the Van Loan matrix W = Z^T,
    Z = [[-A_a, G_a], [0, A_a^T]] dt: Z[i, j] = -dt v and Z[m + j, m + i] = dt v."""
    W[j, i] = -dt * v
    W[m + i, m + j] = -(-dt * v)


@njit
def van_loan_matrix(md, x, T, uu, failed, dtau=None):
    """The Van Loan (1978) matrix of the LF block linearised at x, transposed: W = Z^T with
    Z = [[-A_a, G_a], [0, A_a^T]] dt, 2m x 2m, m = nl + 1.

    z = [eta, b, d, nu] is augmented with a constant 1 so that the affine drift f(z) is part of
    the state matrix: A_a = [[A, f], [0, 0]], G_a = diag(G, 0), where

    * f = [R(psi) nu, 0, 0, nu_dot] of (2), (3), (7), (8) with
      nu_dot = M^-1 (T(alpha) (u + d) + R(psi)^T b - D nu - n(nu)), n(nu) = C(nu) nu + d_nl(nu)
      (:func:`hull_forces`; 0 with md.nonlinear = 0, (8) as printed);
    * A = df/dz, the Jacobian (10): d(R nu)/dpsi = R'(psi) nu, d(R nu)/dnu = R(psi),
      dnu_dot/dpsi = M^-1 R'(psi)^T b, dnu_dot/db = M^-1 R(psi)^T, dnu_dot/dd = M^-1 T(alpha),
      dnu_dot/dnu = -M^-1 (D + dn/dnu);
    * G = E Q E^T of (9) on z: diag(Q_b, Q_d, M^-1 Q_nu(t) M^-T), Q_d,i = 0 for a failed thruster,
      Q_nu(t) = diag(Q_nu) + (thr_timing^2 / dt) dtau dtau^T: the force error of a thrust that
      takes effect thr_timing earlier or later than the model's (:func:`manoeuvre_g`).

    x: the state; T: T(alpha); uu: thrust u (N) per thruster, clipped, 0 if failed; dtau: the
    change of the model's thrust force T(alpha) u (N, N, N.m, {b}) since the previous prediction
    (None: 0, the constant Q_nu)."""
    nt = md.nt
    nl = 9 + nt
    m = nl + 1
    dt = md.dt
    W = np.zeros((2 * m, 2 * m))
    Mi, MD = md.Minv, md.MinvD
    psi = x[I_PSI]
    c, s = math.cos(psi), math.sin(psi)
    b0, b1, b2 = x[I_B], x[I_B + 1], x[I_B + 2]
    i_nu = 12 + nt
    n0, n1, n2 = x[i_nu], x[i_nu + 1], x[i_nu + 2]
    j_nu = nl - 3  # nu's index in z
    # tau = T (u + d) + R^T b - D nu, (7)-(8) with tau_env = +R^T b; nu_dot = M^-1 tau
    D = md.D
    t0 = t1 = t2 = 0.0
    for i in range(nt):
        v = uu[i] + x[12 + i]
        t0 += T[0, i] * v
        t1 += T[1, i] * v
        t2 += T[2, i] * v
    t0 += (c * b0 + s * b1) - (D[0, 0] * n0 + D[0, 1] * n1 + D[0, 2] * n2)
    t1 += (c * b1 - s * b0) - (D[1, 0] * n0 + D[1, 1] * n1 + D[1, 2] * n2)
    t2 += b2 - (D[2, 0] * n0 + D[2, 1] * n1 + D[2, 2] * n2)
    MN = np.zeros((3, 3))  # M^-1 dn/dnu
    if md.nonlinear:
        h, N = hull_forces(md, n0, n1, n2)
        t0 -= h[0]
        t1 -= h[1]
        t2 -= h[2]
        for k in range(3):
            for j in range(3):
                MN[k, j] = Mi[k, 0] * N[0, j] + Mi[k, 1] * N[1, j] + Mi[k, 2] * N[2, j]
    # f: eta_dot = R(psi) nu (2), b_dot = d_dot = 0, nu_dot; the augmented column of A_a
    f = (c * n0 - s * n1, s * n0 + c * n1, n2,
         Mi[0, 0] * t0 + Mi[0, 1] * t1 + Mi[0, 2] * t2,
         Mi[1, 0] * t0 + Mi[1, 1] * t1 + Mi[1, 2] * t2,
         Mi[2, 0] * t0 + Mi[2, 1] * t1 + Mi[2, 2] * t2)
    for k in range(3):
        set_entry(W, m, k, nl, f[k], dt)
        set_entry(W, m, j_nu + k, nl, f[3 + k], dt)
    # d(R nu)/dnu = R(psi): rows eta, columns nu
    set_entry(W, m, 0, j_nu, c, dt)
    set_entry(W, m, 0, j_nu + 1, -s, dt)
    set_entry(W, m, 1, j_nu, s, dt)
    set_entry(W, m, 1, j_nu + 1, c, dt)
    set_entry(W, m, 2, j_nu + 2, 1.0, dt)
    # d(R nu)/dpsi = R'(psi) nu (its 3rd entry is 0)
    set_entry(W, m, 0, 2, -s * n0 - c * n1, dt)
    set_entry(W, m, 1, 2, c * n0 - s * n1, dt)
    # d nu_dot/dpsi = M^-1 R'(psi)^T b; R'(psi)^T b = [w0, w1, 0]
    w0, w1 = -s * b0 + c * b1, -c * b0 - s * b1
    for k in range(3):
        set_entry(W, m, j_nu + k, 2, Mi[k, 0] * w0 + Mi[k, 1] * w1, dt)
        # d nu_dot/db = M^-1 R(psi)^T: columns b_n, b_e, b_psi
        set_entry(W, m, j_nu + k, 3, Mi[k, 0] * c - Mi[k, 1] * s, dt)
        set_entry(W, m, j_nu + k, 4, Mi[k, 0] * s + Mi[k, 1] * c, dt)
        set_entry(W, m, j_nu + k, 5, Mi[k, 2], dt)
        # d nu_dot/dnu = -M^-1 (D + dn/dnu)
        for j in range(3):
            set_entry(W, m, j_nu + k, j_nu + j, -(MD[k, j] + MN[k, j]) if md.nonlinear else -MD[k, j], dt)
    # d nu_dot/dd = M^-1 T(alpha), (7), summed as -dt M^-1 T
    for k in range(3):
        m0, m1, m2 = -dt * Mi[k, 0], -dt * Mi[k, 1], -dt * Mi[k, 2]
        for i in range(nt):
            v = m0 * T[0, i] + m1 * T[1, i] + m2 * T[2, i]  # -dt (M^-1 T)[k, i]
            W[6 + i, j_nu + k] = v
            W[m + j_nu + k, m + 6 + i] = -v
    # G dt: Z[i, m + j] = G[i, j] dt is W[m + j, i]
    G = manoeuvre_g(md, dtau)
    for k in range(3):
        W[m + 3 + k, 3 + k] = md.q_b[k] * dt
        for j in range(3):
            W[m + j_nu + j, j_nu + k] = G[k, j] * dt
    for i in range(nt):
        W[m + 6 + i, 6 + i] = (0.0 if failed[i] else md.q_d[i]) * dt
    return W


@njit
def predict(md, x, P, T, uu, failed, dtau=None):
    """One prediction over dt: x+ = [Phi_w xi; z + int_0^dt e^{A s} ds f(z)] and
    P+ = Phi P Phi^T + Q_D, i.e. the exact ZOH solution of (9) linearised at x (10) and its
    exact discretisation (11). (11)'s B_D = A_c^-1 (A_D - I) B is impossible (A_c is singular:
    eta, b, d integrate), so Van Loan (1978): exp(Z) = [[., F12], [0, F22]] with
    Phi_a = F22^T = [[A_D, dz], [0, 1]] and Q_a = Phi_a F12, whose upper left block is Q_D.
    One exponential gives A_D, the increment dz and Q_D. The wave block (constant) is
    md.Phi_w, md.Q_w. dtau: the change of the model's thrust force since the previous prediction
    (:func:`van_loan_matrix`; None: the constant Q_nu). Returns (x+, P+), new arrays."""
    n = x.shape[0]
    nl = n - 6
    m = nl + 1
    F = expm_vl_rows(van_loan_matrix(md, x, T, uu, failed, dtau), m)  # [F12^T, F22^T] = [F12^T, Phi_a], m x 2m
    Phi = np.zeros((n, n))
    Phi[:6, :6] = md.Phi_w
    Phi[6:, 6:] = F[:nl, m:m + nl]
    Q = np.zeros((n, n))
    Q[:6, :6] = md.Q_w
    Q[6:, 6:] = np.dot(np.ascontiguousarray(F[:nl, m:]), np.ascontiguousarray(F[:nl, :m]).T)  # Phi_a F12
    Pn = np.dot(np.dot(Phi, P), Phi.T)
    Pn += Q
    xn = np.empty(n)
    Pw = md.Phi_w
    for i in range(6):  # xi+ = Phi_w xi
        v = 0.0
        for j in range(6):
            v += Pw[i, j] * x[j]
        xn[i] = v
    for i in range(nl):  # z+ = z + dz, dz the last column of Phi_a
        xn[6 + i] = x[6 + i] + F[i, m + nl]
    xn[I_PSI] = wrap_angle(xn[I_PSI])
    return xn, Pn


# ---------------------------------------------------------------------------
# Measurement update: (9) at the channels with a new sample, innovation gate
# ---------------------------------------------------------------------------
@njit
def pht(P):
    """P H^T (n x 3) and H P H^T (3 x 3) for H of (9), eta_m = eta_LF + C_w xi: row j of H
    has a 1 at eta_j (6 + j) and at xi_2j (2j + 1), so each entry is a sum of two."""
    n = P.shape[0]
    PHt = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            PHt[i, j] = P[i, 2 * j + 1] + P[i, I_ETA + j]
    S = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            S[i, j] = PHt[2 * i + 1, j] + PHt[I_ETA + i, j]
    return PHt, S


@njit
def s_inverse(md, S, r0, r1):
    """S^-1 for the rows r0:r1 in use, S = H P H^T + R (1x1 to 3x3, symmetric positive definite
    since S >= R > 0, well conditioned), by the adjugate."""
    R = md.R
    q = r1 - r0
    Si = np.empty((q, q))
    if q == 1:  # the heading alone (r0 = 2)
        Si[0, 0] = 1.0 / (S[2, 2] + R[2])
    elif q == 2:  # position
        a, b, c, d = S[0, 0] + R[0], S[0, 1], S[1, 0], S[1, 1] + R[1]
        det = a * d - b * c
        Si[0, 0], Si[0, 1], Si[1, 0], Si[1, 1] = d / det, -b / det, -c / det, a / det
    else:
        a, b, c = S[0, 0] + R[0], S[0, 1], S[0, 2]
        d, e, f = S[1, 0], S[1, 1] + R[1], S[1, 2]
        g, h, i = S[2, 0], S[2, 1], S[2, 2] + R[2]
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * A + b * B + c * C
        a01, a02, a12 = c * h - b * i, b * f - c * e, c * d - a * f
        a11, a21, a22 = a * i - c * g, b * g - a * h, a * e - b * d
        Si[0, 0], Si[0, 1], Si[0, 2] = A / det, a01 / det, a02 / det
        Si[1, 0], Si[1, 1], Si[1, 2] = B / det, a11 / det, a12 / det
        Si[2, 0], Si[2, 1], Si[2, 2] = C / det, a21 / det, a22 / det
    return Si


@njit
def correct(md, x, P, PHt, S, r0, r1, y):
    """Kalman correction with the rows r0:r1 of H (0-1 position, 2 heading):
    K = P H^T S^-1, x+ = x + K y, P+ = P - K (P H^T)^T. For the optimal gain this is the Joseph
    form (I-KH) P (I-KH)^T + K R K^T (Simon 2006, eq. 5.19) expanded: it equals
    P - K H P - P H^T K^T + K S K^T, and K S = P H^T (tests/ekf_reference.py has the Joseph
    form). Returns (x+, P+, nis, its dof)."""
    q = r1 - r0
    Si = s_inverse(md, S, r0, r1)
    Sy = np.empty(q)  # S^-1 y
    nis = 0.0
    for i in range(q):
        v = 0.0
        for j in range(q):
            v += Si[i, j] * y[r0 + j]
        Sy[i] = v
        nis += y[r0 + i] * v
    # [K, K y] = P H^T [S^-1, S^-1 y] with the rows in use; x + K y; P - K (P H^T)^T
    n = x.shape[0]
    K = np.empty((n, q))
    xn = np.empty(n)
    for i in range(n):
        ky = 0.0
        for col in range(q):
            v = 0.0
            for j in range(q):
                v += PHt[i, r0 + j] * Si[j, col]
            K[i, col] = v
            ky += PHt[i, r0 + col] * Sy[col]
        xn[i] = x[i] + ky
    Pn = np.empty((n, n))
    for i in range(n):
        for l in range(n):
            v = 0.0
            for j in range(q):
                v += K[i, j] * PHt[l, r0 + j]
            Pn[i, l] = P[i, l] - v
    xn[I_PSI] = wrap_angle(xn[I_PSI])
    return xn, Pn, nis, q


@njit
def correct_head(md, x, P, ph, s22, y2):
    """:func:`correct` for the heading alone from ph = P H_3^T (the 3rd column of P H^T) and
    s22 = H_3 P H_3^T: S = s22 + R_psi is a scalar, K = ph / S, K (P H^T)^T = K ph^T."""
    n = x.shape[0]
    si = 1.0 / (s22 + md.R[2])
    sy = si * y2  # S^-1 y
    xn = np.empty(n)
    Pn = np.empty((n, n))
    for i in range(n):
        xn[i] = x[i] + ph[i] * sy  # x + K y, K y = P H^T (S^-1 y)
        ki = ph[i] * si
        for j in range(n):
            Pn[i, j] = P[i, j] - ki * ph[j]
    xn[I_PSI] = wrap_angle(xn[I_PSI])
    return xn, Pn, y2 * sy, 1


@njit
def gate(st, nis, threshold, reacquire, head):
    """The innovation gate of one sensor (position, or heading if ``head``), its counters in the
    status record st updated: returns (use the sample, inflate the prior first). A sample is
    used when its NIS is within the chi-square threshold (0 disables the gate) or it is the
    sensor's first (the prior eta0, P0 is a guess, not data); after ``reacquire`` consecutive
    refusals (0: never) the filter, not the sensor, is presumed wrong (a lasting offset, not an
    outlier): the sample is used after covariance inflation (Simon 2006, sec. 7.4)."""
    updates = st.head_updates if head else st.pos_updates
    consec = st.head_consec if head else st.pos_consec
    inflate = False
    if threshold <= 0 or nis <= threshold or updates == 0:
        pass
    elif 0 < reacquire <= consec:
        inflate = True
        st.reacquired += 1
    else:
        if head:
            st.head_rejected += 1
            st.head_consec += 1
        else:
            st.pos_rejected += 1
            st.pos_consec += 1
        return False, False
    if head:
        st.head_updates += 1
        st.head_consec = 0
    else:
        st.pos_updates += 1
        st.pos_consec = 0
    return True, inflate


@njit
def update(md, st, x, P, eta_m, pos_new, head_new):
    """Measurement update at t with the channels that have a new sample: the multirate "delta
    functions" H_k = Delta_k H (Benetazzo et al. 2012), position rows (n, e) and/or the heading
    row. Innovation gate: a chi-square test per sensor on the *prior* S = H P H^T + R (so a P
    grown by a dropout widens it); re-acquisition inflates the prior variance of the measured
    states by the squared innovation (P_ii += y_i^2) and uses the sample. The status record st
    (counters, innovation, NIS) is updated in place. Returns (x+, P+, nis, its dof); x and P
    are not modified."""
    # (9): predicted measurement eta_LF + C_w xi; heading innovation wrapped to (-pi, pi]
    y = np.empty(3)
    y[0] = eta_m[0] - x[I_ETA] - x[1]
    y[1] = eta_m[1] - x[I_ETA + 1] - x[3]
    y[2] = wrap_angle(eta_m[2] - x[I_PSI] - x[I_XI6])
    R = md.R
    if pos_new:
        PHt, S = pht(P)
        s22 = S[2, 2]
    else:  # heading only: the 3rd column of P H^T, H_3 = e_psi + e_xi6 (9), and S_33
        ph = P[:, I_PSI] + P[:, I_XI6]
        s22 = ph[I_PSI] + ph[I_XI6]
    use_pos = use_head = inflate_pos = inflate_head = False
    if pos_new:
        st.innov_n, st.innov_e = y[0], y[1]
        a, bb, d = S[0, 0] + R[0], S[0, 1], S[1, 1] + R[1]
        det = a * d - bb * bb
        st.nis_pos = (d * y[0] * y[0] - 2.0 * bb * y[0] * y[1] + a * y[1] * y[1]) / det
        use_pos, inflate_pos = gate(st, st.nis_pos, md.gate_pos, md.reacquire, False)
    if head_new:
        st.innov_psi = y[2]
        st.nis_head = y[2] * y[2] / (s22 + R[2])
        use_head, inflate_head = gate(st, st.nis_head, md.gate_head, md.reacquire, True)
    if not (use_pos or use_head):
        return x, P, 0.0, 0
    if inflate_pos or inflate_head:  # re-acquisition: the prior variance inflated, S anew
        P = P.copy()
        if inflate_pos:
            P[I_ETA, I_ETA] += y[0] * y[0]
            P[I_ETA + 1, I_ETA + 1] += y[1] * y[1]
        if inflate_head:
            P[I_PSI, I_PSI] += y[2] * y[2]
        if pos_new:
            PHt, S = pht(P)
        else:
            ph = P[:, I_PSI] + P[:, I_XI6]
            s22 = ph[I_PSI] + ph[I_XI6]
    if not pos_new:
        return correct_head(md, x, P, ph, s22, y[2])
    return correct(md, x, P, PHt, S, 0 if use_pos else 2, 3 if use_head else 2, y)


# ---------------------------------------------------------------------------
# The step
# ---------------------------------------------------------------------------
@njit
def apply_failures(md, st, x, P, failed):
    """Thruster-failure flags (known to the DP system) that changed since the last step: a newly
    failed thruster's d is set to 0 with zero variance (it has no effect any more); a restored
    one restarts from d = 0 with variance P0.d. Returns (x, P), copies if anything changed."""
    changed = False
    for i in range(md.nt):
        f = 1 if failed[i] else 0
        if f != st.failed[i]:
            if not changed:
                x, P = x.copy(), P.copy()
                changed = True
            j = 12 + i
            x[j] = 0.0
            P[j, :] = 0.0
            P[:, j] = 0.0
            if f == 0:
                P[j, j] = md.p0_d[i]
            st.failed[i] = f
    return x, P


@njit
def thrust_change(md, st, T, uu):
    """dtau of :func:`manoeuvre_g`: the model's thrust force over this prediction minus the one
    over the previous prediction (N, N, N.m, {b}); st.tau_thr becomes this one."""
    tau = thrust_force(md, T, uu)
    dtau = np.empty(3)
    for k in range(3):
        dtau[k] = tau[k] - st.tau_thr[k]
        st.tau_thr[k] = tau[k]
    return dtau


@njit
def filter_step(model, status, status_out, x, P, x_out, P_out, inp, failed, pos_count, head_count, k):
    """One filter step [t, t + k dt] (:meth:`.ekf.MrEkf.step` after its input checks):

    1. thruster-failure flags (:func:`apply_failures`);
    2. measurement update at t with the channels whose sample counter changed since the last
       step (:func:`update`);
    3. k predictions of dt with the ZOH input u(t), alpha(t), u clipped to +-f_max and 0 for a
       failed thruster (:func:`predict`); with md.thr_model, through the thrusters' dynamics
       (:func:`actuators`, per prediction); then P := (P + P^T) / 2.

    model: a :data:`MODEL` record; status: the :data:`STATUS` record before the step, status_out
    the one after it (a second buffer of the caller, which it keeps only if the step succeeds:
    copying a structured array in numpy costs several microseconds); inp: eta_m (m, m, rad), then
    u (N) and alpha (rad) per thruster, finite; failed: bool per thruster; pos_count,
    head_count: the sensors' sample counters; k >= 1. x+ and P+ are written into x_out and P_out,
    arrays of the caller (numpy's memory: an array allocated by numba's runtime and kept by the
    model would be freed after numba at the exit of a C host, which crashes it); x, P and status
    are not modified. Returns whether x+ and P+ are finite."""
    status_out[0] = status[0]
    md = model[0]
    st = status_out[0]
    nt = md.nt
    x, P = apply_failures(md, st, x, P, failed)
    pos_new = pos_count != st.last_pos_count
    head_new = head_count != st.last_head_count
    st.last_pos_count, st.last_head_count = pos_count, head_count
    st.nis, st.nis_dof = 0.0, 0
    if pos_new or head_new:
        x, P, st.nis, st.nis_dof = update(md, st, x, P, inp[0:3], pos_new, head_new)
    uu = np.empty(nt)  # what the plant can deliver: u clipped to +-f_max, 0 for a failed thruster
    if md.thr_model:
        T = np.empty((3, nt))
        for _ in range(k):
            actuators(md, st, inp[3:3 + nt], inp[3 + nt:3 + 2 * nt], failed, T, uu)
            x, P = predict(md, x, P, T, uu, failed, thrust_change(md, st, T, uu))
    else:
        T = thrust_matrix(md, inp[3 + nt:3 + 2 * nt], failed)
        for i in range(nt):
            uu[i] = 0.0 if failed[i] else min(max(inp[3 + i], -md.f_max[i]), md.f_max[i])
        for _ in range(k):
            x, P = predict(md, x, P, T, uu, failed, thrust_change(md, st, T, uu))
    n = x.shape[0]
    tot = 0.0
    for i in range(n):
        x_out[i] = x[i]
        tot += x[i]
    for i in range(n):
        for j in range(n):
            v = (P[i, j] + P[j, i]) * 0.5
            P_out[i, j] = v
            tot += v
    return math.isfinite(tot)
