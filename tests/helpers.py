"""Helpers that several test modules import (and the benchmarks with them).

Wave-identification truth, written independently of :mod:`fmus.mr_ekf.wave_id` (the code
under test):

* an exact (Van Loan) discretisation of the 2nd-order wave model (Fossen 2011 eq. 8.121,
  the paper's (4)) driven by white noise of known intensity (:func:`sim_second_order`);
* the JONSWAP spectrum and a sum-of-harmonics JONSWAP sea (:func:`jonswap`,
  :func:`gen_jonswap`);
* the "true" 2nd-order parameters of a spectrum by Fossen's approximation (Fossen 2011
  Sec. 8.2.4: omega0 = peak, sigma = sqrt(max S), lambda by least squares), computed by
  brute-force grid search (:func:`fossen_reference`, :func:`fossen_grid`), and by least
  squares of all three parameters (:func:`fossen_ls`).

Units: rad/s, m, s; model scale (Froude 1:30) unless named full scale.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg, optimize

SQ30 = math.sqrt(30.0)  # Froude time scale factor at 1:30
WINDOW = 1200.0 / SQ30  # s, 20 min full scale: one identification window


def sim_second_order(w0, lam, sig, fs, T, q, r, seed):
    """Exact discretisation of h(s) = K s/(s^2 + 2 lam w0 s + w0^2), K = 2 lam w0 sig,
    driven by white noise of intensity q; stationary start; plus white noise var r."""
    rng = np.random.default_rng(seed)
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * lam * w0]])
    E = np.array([[0.0], [2 * lam * w0 * sig]])
    h = 1.0 / fs
    # Van Loan: expm([[-A, q E E'], [0, A']] h)
    Z = np.block([[-A, q * E @ E.T], [np.zeros((2, 2)), A.T]])
    F = linalg.expm(Z * h)
    Ad = F[2:, 2:].T
    Qd = Ad @ F[:2, 2:]
    Qd = 0.5 * (Qd + Qd.T)
    Pinf = linalg.solve_continuous_lyapunov(A, -q * E @ E.T)
    L = np.linalg.cholesky(Qd + 1e-30 * np.eye(2))
    x = np.linalg.cholesky(Pinf + 1e-30 * np.eye(2)) @ rng.standard_normal(2)
    n = int(round(T * fs))
    y = np.empty(n)
    noise = rng.standard_normal((n, 2))
    for k in range(n):
        y[k] = x[1]
        x = Ad @ x + L @ noise[k]
    return y + math.sqrt(r) * rng.standard_normal(n), Pinf[1, 1]


def jonswap(w, Hs, w0, gamma=3.3):
    """JONSWAP, one-sided per rad/s (MSS waveSpectrum form: alpha = 5/16 Hs^2 w0^4 / g^2,
    spectral width 0.07 / 0.09), normalised by (1 - 0.287 ln gamma) so that Hs holds
    (Goda). Peak exactly at w0."""
    w = np.asarray(w, float)
    s = np.where(w <= w0, 0.07, 0.09)
    Y = np.exp(-((w - w0) ** 2) / (2 * s ** 2 * w0 ** 2))
    return 5 / 16 * Hs ** 2 * w0 ** 4 * w ** -5.0 * np.exp(-1.25 * (w0 / w) ** 4) * gamma ** Y * (1 - 0.287 * math.log(gamma))


def gen_jonswap(Hs, w0, fs, T, seed, noise_sd, gain=1.0, N=1500):
    """Sum of N harmonics, amplitudes sqrt(2 S dw), random phases, frequencies drawn
    uniformly inside each bin (no periodicity). gain is an RAO-like constant."""
    rng = np.random.default_rng(seed)
    edges = np.linspace(0.3 * w0, 5.0 * w0, N + 1)
    dw = np.diff(edges)
    w = edges[:-1] + dw * rng.random(N)
    a = gain * np.sqrt(2 * jonswap(w, Hs, w0) * dw)
    ph = rng.uniform(0, 2 * np.pi, N)
    t = np.arange(int(round(T * fs))) / fs
    x = np.zeros_like(t)
    for i in range(0, N, 500):
        x += (a[i:i + 500, None] * np.cos(w[i:i + 500, None] * t[None, :] + ph[i:i + 500, None])).sum(0)
    return x + noise_sd * rng.standard_normal(t.size)


def fossen_reference(Hs, w0, gain=1.0):
    """Fossen 2011 Sec. 8.2.4 on the analytic curve, by brute force (independent of
    wave_id): omega0 = argmax S on a fine grid, sigma = sqrt(max S), lambda = grid
    minimiser of the squared error."""
    w = np.linspace(0.2 * w0, 5 * w0, 40001)
    S = gain ** 2 * jonswap(w, Hs, w0)
    i = int(np.argmax(S))
    wp, sig = w[i], math.sqrt(S[i])
    lams = np.linspace(0.03, 0.4, 3701)
    err = [np.sum((S - 4 * (l * wp * sig) ** 2 * w ** 2 / ((wp ** 2 - w ** 2) ** 2 + 4 * (l * wp * w) ** 2)) ** 2) for l in lams]
    return wp, float(lams[int(np.argmin(err))]), sig


def fossen_grid(w, S):
    """Fossen 2011 Sec. 8.2.4 on a sampled spectrum S(w) (one-sided, per rad/s): omega0 = the
    grid's argmax, sigma = sqrt(max S), lambda minimising the squared error, by grid search in
    two passes (steps of 0.01 on [0.02, 1], then of 1e-4 around the best). Returns
    (omega0 rad/s, lambda, sigma)."""
    w, S = np.asarray(w, float), np.asarray(S, float)
    i = int(np.argmax(S))
    wp, sig = float(w[i]), math.sqrt(float(S[i]))

    def best(lams):
        err = [np.sum((S - 4 * (l * wp * sig) ** 2 * w ** 2 / ((wp ** 2 - w ** 2) ** 2 + 4 * (l * wp * w) ** 2)) ** 2)
               for l in lams]
        return float(lams[int(np.argmin(err))])

    lam = best(np.linspace(0.02, 1.0, 99))
    lam = best(np.linspace(max(0.02, lam - 0.01), lam + 0.01, 201))
    return wp, lam, sig


def fossen_ls(w, S):
    """The 2nd-order spectrum P(omega) = 4 (l w0 s)^2 w^2 / ((w0^2 - w^2)^2 + 4 (l w0 w)^2)
    closest to S in least squares, all three parameters free (Fossen and Perez's fitting
    criterion; for a JONSWAP-shaped S within 1-3 % of :func:`fossen_grid`'s). Started from
    :func:`fossen_grid`. Returns (omega0 rad/s, lambda, sigma)."""
    w, S = np.asarray(w, float), np.asarray(S, float)
    w0, lam, sig = fossen_grid(w, S)
    smax = float(S.max())

    def r(p):
        return (4 * (p[1] * p[0] * p[2]) ** 2 * w ** 2
                / ((p[0] ** 2 - w ** 2) ** 2 + 4 * (p[1] * p[0] * w) ** 2) - S) / smax

    res = optimize.least_squares(r, [w0, lam, sig], bounds=([1e-6, 1e-4, 0.0], [np.inf, 5.0, np.inf]),
                                 x_scale="jac", xtol=1e-12, ftol=1e-12)
    return float(res.x[0]), float(res.x[1]), float(res.x[2])
