"""A test oracle for the MR-EKF (fmus/mr_ekf/kernels.py): the same equations transcribed
independently, in plain numpy/scipy, readable rather than fast.

* the drift f(x, u) of model (9) and its Jacobian A_c = df/dx (10) over the full state, with
  (``nonlinear``) the Coriolis-centripetal matrix C(nu) of the total mass M (rigid body and
  added mass, Fossen 2011 eqs. (6.43)-(6.44)) and quadratic damping D_nl(nu) = diag(X_uu |u|,
  Y_vv |v|, N_rr |r|) in (8);
* the exact ZOH discretisation (11) of the linearised model by Van Loan (1978) on the full
  n-state system with ``scipy.linalg.expm``: Phi = expm(A_c dt), Q_D = int e^{A s} Q e^{A^T s} ds,
  and the state step x+ = x + int_0^dt e^{A s} ds f(x) by the augmented exponential
  expm([[A_c, f], [0, 0]] dt);
* (``thr_model``) the thrusters' response to the commands over each filter period: the mean
  thrust of a first-order lag and T(alpha) at the mean azimuth of a slew-limited turn, the
  thrusters' states advanced to the period's end;
* the measurement update with the multirate "delta functions" (rows of H of the channels with
  a new sample), the chi-square innovation gate, re-acquisition by covariance inflation, and
  the Joseph-form covariance update (I-KH) P (I-KH)^T + K R K^T (Simon 2006, eq. 5.19), valid
  for any gain.

:class:`ReferenceFilter` runs these on the state of an :class:`fmus.mr_ekf.ekf.MrEkf` (built
from the same parameters), so that tests compare the two step by step.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import scipy.linalg as sla

from fmus.mr_ekf.ekf import MrEkf, wave_matrices


def _wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def _rot(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _drot(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])


class ReferenceModel:
    """Model (9) of a filter's parameters: f, A_c, E Q E^T, H, R, the discretisation."""

    def __init__(self, params):
        p = params.validate()
        v = p.vessel
        self.p = p
        self.nt = nt = v.n_thrusters
        self.n = 15 + nt
        self.M = np.asarray(v.M, float)
        self.D = np.asarray(v.D, float)
        self.lx, self.ly = np.asarray(v.x, float), np.asarray(v.y, float)
        self.f_max = np.asarray(v.f_max, float)
        self.azimuth, self.alpha0 = np.asarray(v.azimuth, bool), np.asarray(v.alpha0, float)
        self.set_wave(p.omega0, p.lam, p.sigma)
        H = np.zeros((3, self.n))
        for j in range(3):
            H[j, 6 + j] = 1.0  # eta_LF
            H[j, 2 * j + 1] = 1.0  # C_w: xi_2, xi_4, xi_6
        self.H = H
        self.R = np.diag([p.r_pos[0], p.r_pos[1], p.r_psi])

    def set_wave(self, omega0, lam, sigma):
        self.Aw, self.Ew = wave_matrices(omega0, lam, sigma)

    def thrust_matrix(self, alpha, failed):
        """T(alpha) of (6), zero columns for failed thrusters, alpha0 for fixed ones."""
        a = np.where(self.azimuth, np.asarray(alpha, float)[:self.nt], self.alpha0)
        T = np.vstack([np.cos(a), np.sin(a), self.lx * np.sin(a) - self.ly * np.cos(a)])
        return T * ~np.asarray(failed, bool)[:self.nt]

    def u_eff(self, u, failed):
        """u clipped to +-f_max, 0 for a failed thruster (``self``: anything with f_max and nt)."""
        uu = np.clip(np.asarray(u, float)[:self.nt], -self.f_max, self.f_max)
        return np.where(np.asarray(failed, bool)[:self.nt], 0.0, uu)

    def coriolis(self, nu):
        """C(nu) of M = M_RB + M_A, 3 DOF (skew-symmetric; a23 = a32 taken as the symmetric part)."""
        u, v, r = nu
        M = self.M
        m23 = 0.5 * (M[1, 2] + M[2, 1])
        c13 = -(M[1, 1] * v + m23 * r)
        return np.array([[0.0, 0.0, c13], [0.0, 0.0, M[0, 0] * u], [-c13, -M[0, 0] * u, 0.0]])

    def hull(self, nu):
        """(C(nu) + D_nl(nu)) nu, and its Jacobian, 0 unless ``nonlinear``."""
        if not self.p.nonlinear:
            return np.zeros(3), np.zeros((3, 3))
        nu = np.asarray(nu, float)
        C = self.coriolis(nu)
        Dnl = np.diag(self.p.dnl * np.abs(nu))
        J = C + 2.0 * Dnl  # d(D_nl nu)/dnu = 2 D_nl(nu); d(C nu)/dnu = C + sum_k dC/dnu_k nu e_k^T
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            J[:, k] += (self.coriolis(e) - self.coriolis(np.zeros(3))) @ nu  # C is linear in nu
        return (C + Dnl) @ nu, J

    def f(self, x, u, alpha, failed):
        """x_dot of (9) without noise, tau_env = +R(psi)^T b."""
        nt = self.nt
        xi, eta, b, d, nu = x[:6], x[6:9], x[9:12], x[12:12 + nt], x[12 + nt:]
        R = _rot(eta[2])
        T = self.thrust_matrix(alpha, failed)
        tau = T @ (self.u_eff(u, failed) + d) + R.T @ b - self.D @ nu - self.hull(nu)[0]
        return np.concatenate([self.Aw @ xi, R @ nu, np.zeros(3 + nt), np.linalg.solve(self.M, tau)])

    def jacobian(self, x, u, alpha, failed):
        """A_c = df/dx of (10), analytic."""
        nt, n = self.nt, self.n
        i_nu = 12 + nt
        psi, b, nu = x[8], x[9:12], x[i_nu:]
        Mi = np.linalg.inv(self.M)
        A = np.zeros((n, n))
        A[:6, :6] = self.Aw
        A[6:9, i_nu:] = _rot(psi)
        A[6:9, 8] = _drot(psi) @ nu
        A[i_nu:, 8] = Mi @ _drot(psi).T @ b
        A[i_nu:, 9:12] = Mi @ _rot(psi).T
        A[i_nu:, 12:12 + nt] = Mi @ self.thrust_matrix(alpha, failed)
        A[i_nu:, i_nu:] = -Mi @ (self.D + self.hull(nu)[1])
        return A

    def noise(self, failed, dtau=None):
        """E Q E^T of (9): Q = diag(Q_w = I, Q_b, Q_d, Q_nu(t)), E_w of (4), E_nu = M^-1, with the
        manoeuvre's Q_nu(t) = diag(Q_nu) + s_t^2 tau_dot tau_dot^T Ts, tau_dot = dtau / Ts (the
        thrust's change over a period), s_t = thr_timing; dtau None: diag(Q_nu)."""
        nt, p = self.nt, self.p
        G = np.zeros((self.n, self.n))
        G[:6, :6] = self.Ew @ self.Ew.T
        G[9:12, 9:12] = np.diag(p.q_b)
        G[12:12 + nt, 12:12 + nt] = np.diag(np.where(np.asarray(failed, bool)[:nt], 0.0, p.q_d))
        Mi = np.linalg.inv(self.M)
        Qnu = np.diag(p.q_nu)
        if dtau is not None:
            tau_dot = np.asarray(dtau, float) / p.Ts
            Qnu = Qnu + p.thr_timing ** 2 * np.outer(tau_dot, tau_dot) * p.Ts
        G[12 + nt:, 12 + nt:] = Mi @ Qnu @ Mi.T
        return G

    def discretise(self, x, u, alpha, failed, dt, dtau=None):
        """(x+, Phi, Q_D): the exact solution over dt of (9) linearised at x with the ZOH
        input, and the exact discretisation (11) of its covariance, by scipy's expm."""
        n = self.n
        A = self.jacobian(x, u, alpha, failed)
        G = self.noise(failed, dtau)
        F = sla.expm(np.block([[-A, G], [np.zeros((n, n)), A.T]]) * dt)  # Van Loan (1978)
        Phi = F[n:, n:].T
        Qd = Phi @ F[:n, n:]
        Aa = np.zeros((n + 1, n + 1))  # [[A, f], [0, 0]]: x+ - x = int_0^dt e^{A s} ds f(x)
        Aa[:n, :n] = A
        Aa[:n, n] = self.f(x, u, alpha, failed)
        xn = x + sla.expm(Aa * dt)[:n, n]
        xn[8] = _wrap(xn[8])
        return xn, Phi, 0.5 * (Qd + Qd.T)


class ReferenceFilter:
    """The MR-EKF step (update with gate, then k predictions) on the oracle's equations, from
    the state of ``f`` (an MrEkf) at construction; ``step`` takes MrEkf.step's arguments."""

    def __init__(self, f: MrEkf):
        self.m = ReferenceModel(copy.deepcopy(f.p))
        self.m.set_wave(f.omega0, f.lam, f.sigma)
        self.x, self.P = f.x.copy(), f.P.copy()
        self.failed = np.asarray(f.failed, bool).copy()
        keys = ("pos_updates", "head_updates", "pos_rejected", "head_rejected", "pos_consec", "head_consec",
                "reacquired", "last_pos_count", "last_head_count", "nis", "nis_dof", "nis_pos", "nis_head")
        self.s = {k: getattr(f, k) for k in keys}
        self.innov = list(f.innov_l)
        st = f._status[0]
        self.f_thr, self.a_thr = st["f_thr"][:f.nt].copy(), st["a_thr"][:f.nt].copy()
        self.tau_thr = st["tau_thr"].copy()  # the thrust force of the previous prediction (N, N, N.m)

    def _actuators(self, u, alpha, fl, dt):
        """(mean thrust, mean azimuth) of each thruster over dt; the states advance to dt."""
        p, m = self.m.p, self.m
        fc = m.u_eff(u, fl)
        e = math.exp(-dt / p.thr_T) if p.thr_T > 0 else 0.0
        f_mean = fc + (self.f_thr - fc) * (p.thr_T / dt * (1.0 - e) if p.thr_T > 0 else 0.0)
        self.f_thr = np.where(fl, 0.0, fc + (self.f_thr - fc) * e)
        a_mean = m.alpha0.copy()
        for i in np.flatnonzero(m.azimuth & ~fl):
            D = _wrap(float(alpha[i]) - self.a_thr[i])
            t_reach = abs(D) / p.thr_slew
            if t_reach <= dt:  # int_0^dt alpha = a0 dt + D (dt - t_reach / 2)
                a_mean[i] = self.a_thr[i] + D * (dt - 0.5 * t_reach) / dt
                self.a_thr[i] = _wrap(self.a_thr[i] + D)
            else:  # still turning at dt: the mean is half way
                a_mean[i] = self.a_thr[i] + math.copysign(p.thr_slew * dt, D) / 2.0
                self.a_thr[i] = _wrap(self.a_thr[i] + math.copysign(p.thr_slew * dt, D))
        for i in np.flatnonzero(fl & m.azimuth):
            a_mean[i] = self.a_thr[i]
        return f_mean, a_mean

    def _gate(self, nis, threshold, which):
        """(use, inflate) for one sensor ('pos' or 'head'), its counters updated."""
        s, reacq = self.s, self.m.p.gate_reacquire
        if threshold <= 0 or nis <= threshold or s[f"{which}_updates"] == 0:
            inflate = False
        elif 0 < reacq <= s[f"{which}_consec"]:
            inflate = True
            s["reacquired"] += 1
        else:
            s[f"{which}_rejected"] += 1
            s[f"{which}_consec"] += 1
            return False, False
        s[f"{which}_updates"] += 1
        s[f"{which}_consec"] = 0
        return True, inflate

    def step(self, eta_m, pos_count, head_count, u, alpha, failed=None, h=None):
        m, p, s = self.m, self.m.p, self.s
        nt = m.nt
        fl = np.zeros(nt, bool) if failed is None else np.asarray(failed, bool).reshape(-1)[:nt]
        x, P = self.x.copy(), self.P.copy()
        for i in np.flatnonzero(fl != self.failed):  # failure flags that changed
            j = 12 + i
            x[j] = 0.0
            P[j, :] = P[:, j] = 0.0
            if not fl[i]:
                P[j, j] = p.p0_d[i]
        pos_new, head_new = int(pos_count) != s["last_pos_count"], int(head_count) != s["last_head_count"]
        s["last_pos_count"], s["last_head_count"] = int(pos_count), int(head_count)
        s["nis"], s["nis_dof"] = 0.0, 0
        if pos_new or head_new:
            y = np.asarray(eta_m, float) - m.H @ x
            y[2] = _wrap(float(y[2]))
            S = m.H @ P @ m.H.T + m.R
            rows, inflate = [], []
            if pos_new:
                self.innov[:2] = y[:2].tolist()
                s["nis_pos"] = float(y[:2] @ np.linalg.solve(S[:2, :2], y[:2]))
                use, infl = self._gate(s["nis_pos"], p.gate_pos, "pos")
                rows += [0, 1] if use else []
                inflate += [0, 1] if infl else []
            if head_new:
                self.innov[2] = float(y[2])
                s["nis_head"] = float(y[2] ** 2 / S[2, 2])
                use, infl = self._gate(s["nis_head"], p.gate_head, "head")
                rows += [2] if use else []
                inflate += [2] if infl else []
            for r in inflate:  # re-acquisition: the prior variance of the measured state inflated
                P[6 + r, 6 + r] += y[r] ** 2
            if rows:
                Hk, Rk = m.H[rows], m.R[np.ix_(rows, rows)]  # H_k = Delta_k H
                Sk = Hk @ P @ Hk.T + Rk
                K = P @ Hk.T @ np.linalg.inv(Sk)
                yk = y[rows]
                s["nis"], s["nis_dof"] = float(yk @ np.linalg.solve(Sk, yk)), len(rows)
                x = x + K @ yk
                x[8] = _wrap(float(x[8]))
                IKH = np.eye(m.n) - K @ Hk
                P = IKH @ P @ IKH.T + K @ Rk @ K.T
        k = 1 if h is None else int(round(h / p.Ts))
        for _ in range(k):
            ui, ai = u, alpha
            if p.thr_model:
                ui, ai = self._actuators(u, alpha, fl, p.Ts)
            tau = m.thrust_matrix(ai, fl) @ m.u_eff(ui, fl)
            dtau, self.tau_thr = tau - self.tau_thr, tau
            x, Phi, Qd = m.discretise(x, ui, ai, fl, p.Ts, dtau)
            P = Phi @ P @ Phi.T + Qd
        self.x, self.P, self.failed = x, 0.5 * (P + P.T), fl


# ---------------------------------------------------------------------------
# the product's kernels, taken apart for the tests (interpreted unless asked otherwise)
# ---------------------------------------------------------------------------
def kernel_records(f: MrEkf, compiled: bool = False):
    """(a map from a kernel to the form called: itself or its plain-Python source, the model
    record as that form takes it). compiled: the filter's own path, which is the plain one
    where the kernels are not compiled (DPCOSIM_JIT=0, no numba)."""
    if compiled and f._jit:
        return (lambda fn: fn), f._model[0]
    return (lambda fn: fn.py_func), f._model.view(np.recarray)[0]


def kernel_linearisation(f: MrEkf, x, u, alpha, failed, compiled: bool = False):
    """(A, f, G) of the LF block z = x[6:] as kernels.van_loan_matrix writes them into the Van
    Loan matrix W = Z^T, Z = [[-A_a, G_a], [0, A_a^T]] dt, A_a = [[A, f], [0, 0]]: read back
    from W, whose structure is checked on the way (every entry of W accounted for)."""
    from fmus.mr_ekf import kernels as K

    k, md = kernel_records(f, compiled)
    fl = np.asarray(failed, bool)[:f.nt]
    T = k(K.thrust_matrix)(md, np.asarray(alpha, float)[:f.nt], fl)
    uu = ReferenceModel.u_eff(f, u, fl)
    W = k(K.van_loan_matrix)(md, np.asarray(x, float), T, uu, fl)
    nl, dt = f.nl, f.p.Ts
    m = nl + 1
    Aa_neg = W[:m, :m].T / dt  # -A_a
    A, fx = -Aa_neg[:nl, :nl], -Aa_neg[:nl, nl]
    G = W[m:m + nl, :nl].T / dt
    assert np.all(W[:m, :m].T[nl] == 0.0)  # the augmented row of A_a is zero
    assert np.array_equal(W[m:, m:], -W[:m, :m].T)  # Z's lower right block is A_a^T dt
    assert np.all(W[:m, m:] == 0.0) and np.all(W[m:, :m][:, nl] == 0.0) and np.all(W[m + nl, :m] == 0.0)
    return A, fx, G
