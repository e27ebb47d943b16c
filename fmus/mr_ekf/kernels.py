"""Compiled kernels of the MR-EKF step (:meth:`.ekf.MrEkf.step`), for numba.

The same equations as the interpreted path of :mod:`.ekf`, which stays the reference
(tests/test_ekf_jit.py runs both on the same inputs): ``filter_step`` is one call per
filter step: the measurement update with its innovation gate (:meth:`.ekf.MrEkf._update`,
``_correct``, ``_correct_head``), then k predictions (:meth:`.ekf.MrEkf._predict_l`:
the Van Loan template fill, the exponential of :func:`.ekf._expm_vl_rows`,
P+ = Phi P Phi^T + Q_D and the state increment), the symmetrisation of P and the
finiteness test; the filter calls it through ``filter_step_pool``, which takes its constant
and scratch arrays as views of two pools (fewer arrays to unbox per call). Without numba
(:mod:`..common.jit`) these are plain Python functions (correct, but slow: the filter then
takes its own interpreted path).

Rules of this file: a kernel calls only kernels of this file (the compiled cache is keyed
by this file's content alone), takes numpy arrays and scalars, never lists. The constants
below are copies of :mod:`.ekf`'s (the tests check that they are equal).

State layout as in :class:`.ekf.MrEkf` (n = 15 + nt): xi 0:6, eta_LF 6:9, b 9:12,
d 12:12+nt, nu_LF 12+nt:15+nt. LF block z = x[6:], nl = 9 + nt entries, m = nl + 1
with the augmented constant 1 of :meth:`.ekf.MrEkf.discretize_lf`.
"""
from __future__ import annotations

import math

import numpy as np

from ..common.jit import njit

TWO_PI = 2.0 * math.pi
#: Taylor degree 12 with scaling, blocks of 4 (:func:`.ekf.expm_ps`): ||Z||_1 <= 0.5 after scaling
PS_THETA = 0.5
PS_COEF = np.array([[1.0 / math.factorial(4 * j + i) for i in range(4)] for j in range(3)])
#: Taylor degree 8 without scaling, blocks of 3 (:func:`.ekf.expm_vl`), while ||W||_inf <= 0.2
VL_THETA = 0.2
VL_COEF = np.array([[1.0 / math.factorial(3 * j + i) for i in range(3)] for j in range(3)])
#: index of x
I_XI6, I_ETA, I_PSI, I_B = 5, 6, 8, 9
#: slots of the gate's counters (int64) in update: the MrEkf attributes of the same names
C_POS_UPDATES, C_HEAD_UPDATES, C_POS_REJECTED, C_HEAD_REJECTED = 0, 1, 2, 3
C_POS_CONSEC, C_HEAD_CONSEC, C_REACQUIRED = 4, 5, 6
#: ... and of its statistics (float64): innovation (n m, e m, psi rad), nis_pos, nis_head
F_INNOV, F_NIS_POS, F_NIS_HEAD = 0, 3, 4
#: slots of ``par``: R diagonal (m^2, m^2, rad^2), chi-square gates (0 disables)
P_R0, P_R1, P_R2, P_GATE_POS, P_GATE_HEAD = 0, 1, 2, 3, 4
#: rows of ``thr`` (one column per thruster): f_max (N), x (m), y (m), alpha0 (rad), azimuth (1/0)
T_FMAX, T_X, T_Y, T_ALPHA0, T_AZ = 0, 1, 2, 3, 4


@njit
def wrap_angle(a):
    """Wrap an angle to (-pi, pi] (fmus/common/geometry.py wrap_angle, the same operations)."""
    w = np.fmod(a + math.pi, TWO_PI)
    if w <= 0.0:
        w += TWO_PI
    return w - math.pi


# ---------------------------------------------------------------------------
# Matrix exponential (.ekf.expm_ps, .ekf._expm_vl_rows)
# ---------------------------------------------------------------------------
@njit
def expm_ps(Z):
    """exp(Z): scaling and squaring, degree-12 Taylor by Paterson-Stockmeyer (:func:`.ekf.expm_ps`;
    Moler & Van Loan 2003 methods 1 and 3, Higham 2008 sec. 4.4.3); ||Z||_1 <= 0.5 after
    scaling, truncation error below 3e-14 relative."""
    n = Z.shape[0]
    nrm = 0.0  # 1-norm: largest column sum
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(Z[i, j])
        nrm = max(nrm, c)
    s = 0
    if nrm > PS_THETA:
        if not math.isfinite(nrm):  # as int(math.ceil(inf)) in the interpreted path
            raise OverflowError("cannot convert float infinity to integer")
        s = int(math.ceil(math.log2(nrm / PS_THETA)))
        Z = Z * (0.5 ** s)
    Z2 = np.dot(Z, Z)
    Z3 = np.dot(Z2, Z)
    Z4 = np.dot(Z2, Z2)
    B = np.empty((3, n, n))  # B_j = sum_i Z^i / (4j+i)!, i < 4
    for j in range(3):
        c0, c1, c2, c3 = PS_COEF[j, 0], PS_COEF[j, 1], PS_COEF[j, 2], PS_COEF[j, 3]
        for i in range(n):
            for q in range(n):
                B[j, i, q] = c1 * Z[i, q] + c2 * Z2[i, q] + c3 * Z3[i, q]
            B[j, i, i] += c0
    E = np.dot(Z4, B[2])  # E = B0 + Z4 (B1 + Z4 B2)
    E += B[1]
    E = np.dot(Z4, E)
    E += B[0]
    for _ in range(s):
        E = np.dot(E, E)
    return E


@njit
def expm_vl_rows(W, r0, W2, W3):
    """Rows r0: of exp(W) (:func:`.ekf._expm_vl_rows`): the degree-8 Taylor polynomial by
    Paterson-Stockmeyer, p(W) = B0 + (B1 + B2 W^3) W^3 with B_j = sum_i W^i / (3j+i)!, i < 3,
    only rows r0: of the B_j entering the two last products, while theta = ||W||_inf <= 0.2
    (error bound theta^9 / 9! / (1 - theta/10) <= 1.5e-12, Higham 2008 Thm 4.8, see
    :func:`.ekf.expm_vl`); otherwise :func:`expm_ps`. W2, W3: scratch (n x n) for W^2, W^3.
    The products by BLAS (np.dot): at n = 26 faster than loops, even ones that skip the
    template's zeros (about 87 % of it), whether by a test per entry or over index arrays of
    its fixed pattern built once (8 times fewer multiply-adds, no fewer instructions; measured,
    docs/PERFORMANCE.md#kernels)."""
    n = W.shape[0]
    nrm = 0.0  # inf-norm: largest row sum
    for i in range(n):
        r = 0.0
        for j in range(n):
            r += abs(W[i, j])
        nrm = max(nrm, r)
    if nrm > VL_THETA:
        return expm_ps(W)[r0:].copy()
    np.dot(W, W, W2)
    np.dot(W2, W, W3)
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
# Prediction (.ekf.MrEkf._predict_l, _set_thrust, _thrust_l)
# ---------------------------------------------------------------------------
@njit
def thrust_terms(alpha, failed, thr, Minv, dt, T, MT):
    """T(alpha) of (6) into T (3 x nt): column i [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i],
    a fixed thruster at its alpha0, zero for a failed one; and -dt M^-1 T(alpha) into MT
    (3 x nt), the d nu_dot / d d block of (10) by (7), summed as :meth:`.ekf.MrEkf._set_thrust`."""
    nt = T.shape[1]
    for i in range(nt):
        a = alpha[i] if thr[T_AZ, i] != 0.0 else thr[T_ALPHA0, i]
        if failed[i]:
            T[0, i] = T[1, i] = T[2, i] = 0.0
        else:
            c, s = math.cos(a), math.sin(a)
            T[0, i], T[1, i], T[2, i] = c, s, thr[T_X, i] * s - thr[T_Y, i] * c
    for r in range(3):
        m0, m1, m2 = -dt * Minv[r, 0], -dt * Minv[r, 1], -dt * Minv[r, 2]
        for i in range(nt):
            MT[r, i] = m0 * T[0, i] + m1 * T[1, i] + m2 * T[2, i]


@njit
def predict(x, P, uu, T, MT, Minv, D, dt, W, W2, W3, widx, Phi, Qf):
    """One prediction over dt: x+ = [Phi_w xi; z + int_0^dt e^{A s} ds f(z)] and
    P+ = Phi P Phi^T + Q_D, Phi and Q_D by the exact ZOH / Van Loan (1978) discretisation
    of (10)-(11) linearised at x (:meth:`.ekf.MrEkf._predict_l`, whose template W = Z^T,
    flat indices widx and constant blocks of Phi and Qf come from :meth:`.ekf.MrEkf._prepare`).
    uu: thrust u (N) per thruster, clipped, 0 if failed. Returns (x+, P+), new arrays; W's
    state entries and the LF blocks of Phi and Qf are overwritten (scratch, as there)."""
    n = x.shape[0]
    nt = T.shape[1]
    nl = n - 6
    m = nl + 1
    w = 2 * m
    i_nu = 12 + nt
    psi = x[I_PSI]
    c, s = math.cos(psi), math.sin(psi)
    b0, b1, b2 = x[I_B], x[I_B + 1], x[I_B + 2]
    n0, n1, n2 = x[i_nu], x[i_nu + 1], x[i_nu + 2]
    # tau = T (u + d) + R^T b - D nu, (7)-(8) with tau_env = +R^T b; nu_dot = M^-1 tau
    t0 = t1 = t2 = 0.0
    for i in range(nt):
        v = uu[i] + x[12 + i]
        t0 += T[0, i] * v
        t1 += T[1, i] * v
        t2 += T[2, i] * v
    t0 += (c * b0 + s * b1) - (D[0, 0] * n0 + D[0, 1] * n1 + D[0, 2] * n2)
    t1 += (c * b1 - s * b0) - (D[1, 0] * n0 + D[1, 1] * n1 + D[1, 2] * n2)
    t2 += b2 - (D[2, 0] * n0 + D[2, 1] * n1 + D[2, 2] * n2)
    m00, m01, m02 = Minv[0, 0], Minv[0, 1], Minv[0, 2]
    m10, m11, m12 = Minv[1, 0], Minv[1, 1], Minv[1, 2]
    m20, m21, m22 = Minv[2, 0], Minv[2, 1], Minv[2, 2]
    f3, f4, f5 = (m00 * t0 + m01 * t1 + m02 * t2, m10 * t0 + m11 * t1 + m12 * t2,
                  m20 * t0 + m21 * t1 + m22 * t2)
    w0, w1 = -s * b0 + c * b1, -c * b0 - s * b1  # R'(psi)^T b (its 3rd entry is 0)
    f0, f1 = c * n0 - s * n1, s * n0 + c * n1  # R(psi) nu, (2)
    a = (c, -s, s, c,  # R(psi), (2)
         -s * n0 - c * n1, c * n0 - s * n1,  # d(R nu)/dpsi = R'(psi) nu
         m00 * w0 + m01 * w1, m10 * w0 + m11 * w1, m20 * w0 + m21 * w1,  # M^-1 R'(psi)^T b
         m00 * c - m01 * s, m00 * s + m01 * c, m10 * c - m11 * s,  # M^-1 R(psi)^T, columns 1-2
         m10 * s + m11 * c, m20 * c - m21 * s, m20 * s + m21 * c,
         f0, f1, n2, f3, f4, f5)  # f_lf = [R nu, 0, 0, nu_dot]
    # the template's state entries: -dt a, then their transposed copies dt a, then -+dt M^-1 T
    na = len(a)
    q = 0
    for v in a:
        k = widx[q]
        W[k // w, k % w] = -dt * v
        k = widx[na + q]
        W[k // w, k % w] = -(-dt * v)
        q += 1
    nmt = 3 * nt
    o = 2 * na
    q = 0
    for r in range(3):
        for i in range(nt):
            k = widx[o + q]
            W[k // w, k % w] = MT[r, i]
            k = widx[o + nmt + q]
            W[k // w, k % w] = -MT[r, i]
            q += 1
    F = expm_vl_rows(W, m, W2, W3)  # [F12^T, F22^T] = [F12^T, Phi_a], m x 2m
    Phi[6:, 6:] = F[:nl, m:m + nl]
    # Q_D = Phi_a F12 (Van Loan 1978), F12 = (rows :nl of F[:, :m])^T
    Qf[6:, 6:] = np.dot(np.ascontiguousarray(F[:nl, m:]), np.ascontiguousarray(F[:nl, :m]).T)
    Pn = np.dot(np.dot(Phi, P), Phi.T)
    Pn += Qf
    xn = np.empty(n)
    for i in range(6):  # xi+ = Phi_w xi (the constant wave block)
        v = 0.0
        for j in range(6):
            v += Phi[i, j] * x[j]
        xn[i] = v
    for i in range(nl):  # z+ = z + dz, dz = last column of Phi_a
        xn[6 + i] = x[6 + i] + F[i, m + nl]
    xn[I_PSI] = wrap_angle(xn[I_PSI])
    return xn, Pn


# ---------------------------------------------------------------------------
# Measurement update (.ekf.MrEkf._update, _correct, _correct_head)
# ---------------------------------------------------------------------------
@njit
def pht(P):
    """P H^T (n x 3) and S = H P H^T (3 x 3) for H of (9), eta_m = eta_LF + C_w xi: row j of H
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
def s_inverse(S, r0, r1, par):
    """S^-1 for the rows r0:r1 in use, S = H P H^T + R (1x1 to 3x3, symmetric positive definite
    since S >= R > 0), by the adjugate as :func:`.ekf._inv_spd_l`."""
    q = r1 - r0
    Si = np.empty((q, q))
    if q == 1:  # the heading alone (r0 = 2)
        Si[0, 0] = 1.0 / (S[2, 2] + par[P_R2])
    elif q == 2:  # position
        a, b, c, d = S[0, 0] + par[P_R0], S[0, 1], S[1, 0], S[1, 1] + par[P_R1]
        det = a * d - b * c
        Si[0, 0], Si[0, 1], Si[1, 0], Si[1, 1] = d / det, -b / det, -c / det, a / det
    else:
        a, b, c = S[0, 0] + par[P_R0], S[0, 1], S[0, 2]
        d, e, f = S[1, 0], S[1, 1] + par[P_R1], S[1, 2]
        g, h, i = S[2, 0], S[2, 1], S[2, 2] + par[P_R2]
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * A + b * B + c * C
        a01, a02, a12 = c * h - b * i, b * f - c * e, c * d - a * f
        a11, a21, a22 = a * i - c * g, b * g - a * h, a * e - b * d
        Si[0, 0], Si[0, 1], Si[0, 2] = A / det, a01 / det, a02 / det
        Si[1, 0], Si[1, 1], Si[1, 2] = B / det, a11 / det, a12 / det
        Si[2, 0], Si[2, 1], Si[2, 2] = C / det, a21 / det, a22 / det
    return Si


@njit
def correct(x, P, PHt, S, r0, r1, y, par):
    """Kalman correction with the rows r0:r1 of H (0-1 position, 2 heading):
    K = P H^T S^-1, x+ = x + K y, P+ = P - K (P H^T)^T, the Joseph form for the optimal gain
    (Simon 2006 eq. 5.19; :meth:`.ekf.MrEkf._correct`). Returns (x+, P+, nis, its dof)."""
    n = x.shape[0]
    q = r1 - r0
    Si = s_inverse(S, r0, r1, par)
    Sy = np.empty(q)  # S^-1 y
    nis = 0.0
    for i in range(q):
        v = 0.0
        for j in range(q):
            v += Si[i, j] * y[r0 + j]
        Sy[i] = v
        nis += y[r0 + i] * v
    # [K, K y] = P H^T [S^-1, S^-1 y] with the rows in use; x + K y; P - K (P H^T)^T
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
    xn[I_PSI] = wrap_angle(xn[I_PSI])
    Pn = np.empty((n, n))
    for i in range(n):
        for l in range(n):
            v = 0.0
            for j in range(q):
                v += K[i, j] * PHt[l, r0 + j]
            Pn[i, l] = P[i, l] - v
    return xn, Pn, nis, q


@njit
def correct_head(x, P, ph, s22, y2, par):
    """:func:`correct` for the heading alone from ph = P H_3^T (the 3rd column of P H^T) and
    s22 = H_3 P H_3^T: K = ph / S, K (P H^T)^T = K ph^T (:meth:`.ekf.MrEkf._correct_head`)."""
    n = x.shape[0]
    si = 1.0 / (s22 + par[P_R2])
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
def gate(nis, threshold, reacquire, cnt, i_updates, i_rejected, i_consec):
    """The innovation gate of one sensor (:meth:`.ekf.MrEkf._update`), its counters (slots of
    cnt) updated: returns (use the sample, inflate the prior first). Used when its NIS is
    within the chi-square threshold (0 disables the gate) or it is the sensor's first sample
    (the prior is a guess, not data); after ``reacquire`` consecutive refusals (0: never)
    the filter, not the sensor, is presumed wrong: re-acquired with inflation."""
    inflate = False
    if threshold <= 0 or nis <= threshold or cnt[i_updates] == 0:
        pass
    elif 0 < reacquire <= cnt[i_consec]:
        inflate = True
        cnt[C_REACQUIRED] += 1
    else:
        cnt[i_rejected] += 1
        cnt[i_consec] += 1
        return False, False
    cnt[i_updates] += 1
    cnt[i_consec] = 0
    return True, inflate


@njit
def update(x, P, em, pos_new, head_new, par, reacquire, cnt, fst):
    """Measurement update at t with the channels that have a new sample (multirate delta
    functions, H_k = Delta_k H) and the innovation gate of :meth:`.ekf.MrEkf._update`: a
    chi-square test per sensor on the prior S = H P H^T + R, re-acquisition by covariance
    inflation (P_ii += y_i^2, Simon 2006 sec. 7.4) after ``reacquire`` refusals in a row.
    cnt, fst: the gate's counters and statistics (slots C_*, F_*), updated in place.
    Returns (x+, P+, nis, its dof); x and P are not modified."""
    # (9): predicted measurement eta_LF + C_w xi; heading innovation wrapped to (-pi, pi]
    y = np.empty(3)
    y[0] = em[0] - x[I_ETA] - x[1]
    y[1] = em[1] - x[I_ETA + 1] - x[3]
    y[2] = wrap_angle(em[2] - x[I_PSI] - x[I_XI6])
    if pos_new:
        PHt, S = pht(P)
        s22 = S[2, 2]
    else:  # heading only: the 3rd column of P H^T, H_3 = e_psi + e_xi6 (9), and S_33
        ph = P[:, I_PSI] + P[:, I_XI6]
        s22 = ph[I_PSI] + ph[I_XI6]
    use_pos = use_head = inflate_pos = inflate_head = False
    if pos_new:
        fst[F_INNOV], fst[F_INNOV + 1] = y[0], y[1]
        a, bb, d = S[0, 0] + par[P_R0], S[0, 1], S[1, 1] + par[P_R1]
        det = a * d - bb * bb
        nis_p = (d * y[0] * y[0] - 2.0 * bb * y[0] * y[1] + a * y[1] * y[1]) / det
        fst[F_NIS_POS] = nis_p
        use_pos, inflate_pos = gate(nis_p, par[P_GATE_POS], reacquire, cnt, C_POS_UPDATES, C_POS_REJECTED,
                                    C_POS_CONSEC)
    if head_new:
        fst[F_INNOV + 2] = y[2]
        nis_h = y[2] * y[2] / (s22 + par[P_R2])
        fst[F_NIS_HEAD] = nis_h
        use_head, inflate_head = gate(nis_h, par[P_GATE_HEAD], reacquire, cnt, C_HEAD_UPDATES, C_HEAD_REJECTED,
                                      C_HEAD_CONSEC)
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
        return correct_head(x, P, ph, s22, y[2], par)
    return correct(x, P, PHt, S, 0 if use_pos else 2, 3 if use_head else 2, y, par)


# ---------------------------------------------------------------------------
# The step (.ekf.MrEkf.step after its input checks)
# ---------------------------------------------------------------------------
@njit
def filter_step(x, P, x_out, P_out, inp, failed, pos_new, head_new, k,
                pos_updates, head_updates, pos_rejected, head_rejected, pos_consec, head_consec, reacquired,
                innov0, innov1, innov2, nis_pos, nis_head,
                buf, widx, Phi, Qf, dt, par, reacquire, thr, Minv, D):
    """Steps 2-3 of :meth:`.ekf.MrEkf.step`: the measurement update (if a channel has a new
    sample), k predictions of dt with the ZOH input, P := (P + P^T) / 2, and the finiteness
    test. inp: eta_m (m, m, rad), u (N) and alpha (rad) per thruster, checked finite;
    failed: bool per thruster, already applied to x and P; then the gate's counters and
    statistics before the step (the MrEkf attributes of the same names).

    x+ and P+ are written into x_out and P_out, arrays of the caller (numpy's memory: an array
    allocated by numba's runtime and kept by the model would be freed after numba at the exit
    of a C host, which crashes it). Returns (finite, the seven counters, the innovation (3),
    nis_pos, nis_head, nis, nis_dof) in the order of the arguments; x, P are not modified, the
    scratch buf[1:] (the Van Loan template's state entries), Phi and Qf are."""
    nt = failed.shape[0]
    cnt = np.array([pos_updates, head_updates, pos_rejected, head_rejected, pos_consec, head_consec, reacquired])
    fst = np.array([innov0, innov1, innov2, nis_pos, nis_head])
    nis, nis_dof = 0.0, 0
    if pos_new or head_new:
        x, P, nis, nis_dof = update(x, P, inp[0:3], pos_new, head_new, par, reacquire, cnt, fst)
    T = np.empty((3, nt))
    MT = np.empty((3, nt))
    thrust_terms(inp[3 + nt:3 + 2 * nt], failed, thr, Minv, dt, T, MT)
    # what the plant can deliver: u clipped to +-f_max, 0 for a failed thruster
    uu = np.empty(nt)
    for i in range(nt):
        cap = thr[T_FMAX, i]
        uu[i] = 0.0 if failed[i] else min(max(inp[3 + i], -cap), cap)
    W, W2, W3 = buf[1], buf[2], buf[3]
    for _ in range(k):
        x, P = predict(x, P, uu, T, MT, Minv, D, dt, W, W2, W3, widx, Phi, Qf)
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
    return (math.isfinite(tot), cnt[0], cnt[1], cnt[2], cnt[3], cnt[4], cnt[5], cnt[6],
            fst[0], fst[1], fst[2], fst[3], fst[4], nis, nis_dof)


# ---------------------------------------------------------------------------
# The step on the model's pool (.ekf.MrEkf._pack): fewer arrays to unbox per call
# ---------------------------------------------------------------------------
#: slots of the int pool's header: the offsets in the float pool of par, thr, Minv, D, the
#: exponential's scratch buf, Phi and Qf, then nt, the Van Loan size w = 2 m, n, and the
#: offset of widx in the int pool itself (the flat indices of the template's state entries)
H_PAR, H_THR, H_MINV, H_D, H_BUF, H_PHI, H_QF, H_NT, H_W, H_N, H_WIDX = range(11)
H_LEN = 11


@njit
def filter_step_pool(fp, ip, x, P, x_out, P_out, inp, failed, pos_new, head_new, k,
                     pos_updates, head_updates, pos_rejected, head_rejected, pos_consec, head_consec, reacquired,
                     innov0, innov1, innov2, nis_pos, nis_head, dt, reacquire):
    """:func:`filter_step` with its constant and scratch arrays taken as views of two pools, a
    float one (fp: par, thr, Minv, D, buf, Phi, Qf) and an int one (ip: the header H_*, then
    widx), laid out by :meth:`.ekf.MrEkf._pack`: numba unboxes each array argument of a call
    (about 0.2 us each, docs/PERFORMANCE.md#kernels), so 8 arrays instead of 14.
    The same arithmetic (filter_step itself, on the same values); the same result."""
    nt, w, n = ip[H_NT], ip[H_W], ip[H_N]
    o = ip[H_THR]
    thr = fp[o:o + 5 * nt].reshape((5, nt))
    o = ip[H_MINV]
    Minv = fp[o:o + 9].reshape((3, 3))
    o = ip[H_D]
    D = fp[o:o + 9].reshape((3, 3))
    o = ip[H_BUF]
    buf = fp[o:o + 4 * w * w].reshape((4, w, w))
    o = ip[H_PHI]
    Phi = fp[o:o + n * n].reshape((n, n))
    o = ip[H_QF]
    Qf = fp[o:o + n * n].reshape((n, n))
    o = ip[H_PAR]
    return filter_step(x, P, x_out, P_out, inp, failed, pos_new, head_new, k,
                       pos_updates, head_updates, pos_rejected, head_rejected, pos_consec, head_consec, reacquired,
                       innov0, innov1, innov2, nis_pos, nis_head,
                       buf, ip[ip[H_WIDX]:], Phi, Qf, dt, fp[o:o + 5], reacquire, thr, Minv, D)
