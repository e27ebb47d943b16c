"""An independent in-process truth simulator of model (9), used by the MR-EKF tests.

It shares only the *parameters* with the filter (EkfParams, and the thruster geometry
function of fmus.common.geometry), not the filter's code:

* wave states xi: exact discretisation at the filter period, Phi_w = expm(A_w Ts) and
  Q_w,d = P_inf - Phi_w P_inf Phi_w^T (exact for a stationary LTI process; P_inf from the
  Lyapunov equation), written here from (4) independently of ekf.wave_matrices;
* eta_LF, nu_LF, b, d: stochastic Heun scheme (strong order 1 for additive noise,
  Kloeden & Platen 1992) with substeps Ts/ns on the nonlinear model
  nu_dot = M^-1(-D nu + T(alpha)(u+d) + R(psi)^T b + w_nu), eta_dot = R(psi) nu,
  b_dot = w_b, d_dot = w_d; noise intensities as the filter's Q;
* measurements eta_m = eta_LF + C_w xi + N(0, R) at integer-tick sensor rates;
* a simple PD "DP controller" on the true LF state keeps the vessel near the origin
  (its output u is the filter's thrust input, held over each Ts: ZOH as in the paper).

Vectorised over `runs` independent Monte Carlo realisations.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg as sla

from fmus.common.geometry import thruster_matrix, wrap_angle
from fmus.mr_ekf.ekf import EkfParams, MrEkf

ALPHA_FIXED = np.array([0.6, -0.6, math.pi / 2])  # rad: a fixed, full-rank thruster layout


class Truth:
    def __init__(self, p: EkfParams, runs: int, seed: int, ns: int = 2, x0_mean=None):
        p = p.validate()
        self.p, self.runs, self.ns = p, runs, ns
        self.rng = np.random.default_rng(seed)
        v = p.vessel
        self.nt = v.n_thrusters
        self.M, self.D = np.asarray(v.M, float), np.asarray(v.D, float)
        self.Minv = np.linalg.inv(self.M)
        self.T = thruster_matrix(ALPHA_FIXED[: self.nt], v.x, v.y)
        self.f_max = v.f_max
        self.T_pinv = np.linalg.pinv(self.T)
        Ts = p.Ts
        # --- wave model (4), independently written
        Aw = np.zeros((6, 6))
        Gw = np.zeros((6, 6))
        for i in range(3):
            w0, lm, sg = p.omega0[i], p.lam[i], p.sigma[i]
            Aw[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[0.0, 1.0], [-w0 * w0, -2 * lm * w0]]
            Gw[2 * i + 1, 2 * i + 1] = (2 * lm * w0 * sg) ** 2
        self.Pinf = sla.solve_continuous_lyapunov(Aw, -Gw)
        self.Phi_w = sla.expm(Aw * Ts)
        Qw = self.Pinf - self.Phi_w @ self.Pinf @ self.Phi_w.T
        self.Lw = np.linalg.cholesky(0.5 * (Qw + Qw.T) + 1e-30 * np.eye(6))
        # --- initial state ~ N(mean, P0): the filter's prior
        nt = self.nt
        mean = np.zeros(15 + nt) if x0_mean is None else np.asarray(x0_mean, float)
        sd = np.r_[np.sqrt(p.p0_eta), np.sqrt(p.p0_b), np.sqrt(p.p0_d), np.sqrt(p.p0_nu)]
        r = self.rng
        self.xi = r.standard_normal((runs, 6)) @ np.linalg.cholesky(self.Pinf + 1e-30 * np.eye(6)).T + mean[:6]
        lf = mean[6:] + sd * r.standard_normal((runs, 9 + nt))
        self.eta, self.b = lf[:, 0:3], lf[:, 3:6]
        self.d, self.nu = lf[:, 6:6 + nt], lf[:, 6 + nt:]
        self.sq_b = np.sqrt(p.q_b)
        self.sq_d = np.sqrt(p.q_d)
        self.sq_nu = np.sqrt(p.q_nu)
        self.eta_ref = np.zeros(3)

    # the nonlinear LF drift, vectorised over runs
    def _drift(self, eta, nu, b, d, u):
        psi = eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        deta = np.empty_like(eta)
        deta[:, 0] = c * nu[:, 0] - s * nu[:, 1]  # (2): eta_dot = R(psi) nu
        deta[:, 1] = s * nu[:, 0] + c * nu[:, 1]
        deta[:, 2] = nu[:, 2]
        tau = (u + d) @ self.T.T - nu @ self.D.T  # T (u + d) - D nu
        tau[:, 0] += c * b[:, 0] + s * b[:, 1]  # + R(psi)^T b (tau_env, earth-fixed b)
        tau[:, 1] += -s * b[:, 0] + c * b[:, 1]
        tau[:, 2] += b[:, 2]
        return deta, tau @ self.Minv.T

    def control(self) -> np.ndarray:
        """PD on the true LF state, pseudo-inverse allocation, clipped: u (runs, nt)."""
        e = self.eta - self.eta_ref
        e[:, 2] = (e[:, 2] + math.pi) % (2 * math.pi) - math.pi
        psi = self.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        eb = np.stack([c * e[:, 0] + s * e[:, 1], -s * e[:, 0] + c * e[:, 1], e[:, 2]], axis=1)
        tau = -eb * np.array([3.0, 5.0, 5.0]) - self.nu * np.array([25.0, 40.0, 20.0])
        u = tau @ self.T_pinv.T
        return np.clip(u, -self.f_max, self.f_max)

    def measure(self):
        """eta_m = eta_LF + C_w xi + w_eta, (9)."""
        p = self.p
        sd = np.sqrt([p.r_pos[0], p.r_pos[1], p.r_psi])
        m = self.eta + self.xi[:, [1, 3, 5]] + sd * self.rng.standard_normal((self.runs, 3))
        m[:, 2] = (m[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return m

    def advance(self, u):
        """Propagate every run over one filter period Ts with u held (ZOH)."""
        r = self.rng
        runs, nt = self.runs, self.nt
        self.xi = self.xi @ self.Phi_w.T + r.standard_normal((runs, 6)) @ self.Lw.T
        dt = self.p.Ts / self.ns
        sq = math.sqrt(dt)
        for _ in range(self.ns):
            wb = self.sq_b * sq * r.standard_normal((runs, 3))
            wd = self.sq_d * sq * r.standard_normal((runs, nt))
            wn = (self.sq_nu * sq * r.standard_normal((runs, 3))) @ self.Minv.T
            e0, n0, b0, d0 = self.eta, self.nu, self.b, self.d
            de1, dn1 = self._drift(e0, n0, b0, d0, u)
            e1, n1, b1, d1 = e0 + de1 * dt, n0 + dn1 * dt + wn, b0 + wb, d0 + wd
            de2, dn2 = self._drift(e1, n1, b1, d1, u)
            self.eta = e0 + 0.5 * (de1 + de2) * dt
            self.nu = n0 + 0.5 * (dn1 + dn2) * dt + wn
            self.b, self.d = b1, d1

    def state(self, k: int) -> np.ndarray:
        """Full state of run k in the filter's layout [xi, eta, b, d, nu]."""
        return np.concatenate((self.xi[k], self.eta[k], self.b[k], self.d[k], self.nu[k]))


def run(p: EkfParams, duration: float, runs: int = 1, seed: int = 0, pos_every: int = 2, head_every: int = 1,
        pos_dropout=None, outlier=None, record_every: int = 1, offset=None):
    """Closed-loop run of truth + one MrEkf per realisation. Sensor rates are integer ticks of
    Ts (pos_every=2 -> 5 Hz at Ts=0.1). pos_dropout=(t0, t1): no position samples in [t0, t1).
    outlier=(t, dn): add dn (m) to the north of the position fix at t.
    offset=(t, dn): add dn (m) to the north of every position fix from t on (a lasting datum shift).
    Returns a dict of arrays (time axis first). The truth is model (9) as printed, the thrust
    acting as commanded: the filter's model is made the same (nonlinear, thr_model off)."""
    p = dataclasses.replace(p, nonlinear=False, thr_model=False)
    truth = Truth(p, runs, seed)
    filters = [MrEkf(p) for _ in range(runs)]
    for f in filters:  # the filter starts at the prior mean (zeros)
        assert np.all(f.x == 0.0)
    n_steps = int(round(duration / p.Ts))
    nt = truth.nt
    pc = np.zeros(runs, int)
    hc = np.zeros(runs, int)
    eta_m = np.zeros((runs, 3))
    out = {k: [] for k in ("t", "err", "nees", "P_diag", "eta_hat", "eta_m", "eta_lf", "eta_wf", "nis", "nis_dof",
                            "pos_new", "eta_lf_m")}
    for kk in range(n_steps):
        t = kk * p.Ts
        m = truth.measure()
        pos_new = kk % pos_every == 0 and not (pos_dropout and pos_dropout[0] <= t < pos_dropout[1])
        head_new = kk % head_every == 0
        if pos_new:
            eta_m[:, :2] = m[:, :2]
            if outlier and abs(t - outlier[0]) < 1e-9:
                eta_m[:, 0] += outlier[1]
            if offset and t >= offset[0] - 1e-9:
                eta_m[:, 0] += offset[1]
            pc += 1
        if head_new:
            eta_m[:, 2] = m[:, 2]
            hc += 1
        u = truth.control()
        rec_m = kk % record_every == 0
        if rec_m:
            out["eta_m"].append(eta_m.copy())
            out["eta_lf_m"].append(truth.eta.copy())
            out["pos_new"].append(pos_new)
        nis = np.zeros(runs)
        dof = np.zeros(runs, int)
        for k, f in enumerate(filters):
            f.step(eta_m[k], pc[k], hc[k], u[k], ALPHA_FIXED[:nt], None, p.Ts)
            nis[k], dof[k] = f.nis, f.nis_dof
        out["nis"].append(nis)
        out["nis_dof"].append(dof)
        truth.advance(u)
        if rec_m:
            errs, nees, pd = [], [], []
            for k, f in enumerate(filters):
                e = truth.state(k) - f.x
                e[8] = wrap_angle(float(e[8]))
                errs.append(e)
                nees.append(float(e @ np.linalg.solve(f.P, e)))
                pd.append(np.diag(f.P).copy())
            out["t"].append(t + p.Ts)
            out["err"].append(np.array(errs))
            out["nees"].append(np.array(nees))
            out["P_diag"].append(np.array(pd))
            out["eta_hat"].append(np.array([f.x[6:9] for f in filters]))
            out["eta_lf"].append(truth.eta.copy())
            out["eta_wf"].append(truth.xi[:, [1, 3, 5]].copy())
    res = {k: np.array(v) for k, v in out.items()}
    res["filters"] = filters
    return res
