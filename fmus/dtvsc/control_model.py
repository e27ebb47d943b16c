"""Discrete control model of the paper, eqs. (13)-(15).

Continuous low-frequency model (1): M nu_dot + D nu = tau (body frame {b}),
with nu = [u, v, r] (m/s, m/s, rad/s) and tau = [X, Y, N] (N, N, N.m).
With a zero-order hold over the sample time Ts (s), (13) gives

    nu(k+1) = F nu(k) + G tau(k) + G_b(k) + G_d(k),
    F = expm(-M^-1 D Ts),      G = int_0^Ts expm(-M^-1 D s) M^-1 ds.

F and G are computed together from the augmented matrix exponential
(Van Loan 1978; docs/PAPER.md#eq-11):

    expm([[A, B], [0, 0]] Ts) = [[F, G], [0, I]],  A = -M^-1 D, B = M^-1,

which needs no inverse of A (A may be singular when D has a zero row).
tau*(k) = G tau(k) of (14) is a velocity increment (m/s, m/s, rad/s); the
force to allocate is tau = G^-1 tau* (docs/PAPER.md#eq-13-14).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..common.delay import discretize  # noqa: F401  (13), shared with dp_pid's feedback predictor


def damping_uncertainty_bound(M: np.ndarray, D: np.ndarray, Ts: float, rel: float) -> np.ndarray:
    """Elementwise bound Delta F of (16) when the true M^-1 D lies within a
    relative factor (1 +- rel) of the nominal one: max over the two extreme
    scalings (F is monotone in the scaling for each entry to first order;
    the midpoint is also checked). Dimensionless, 3x3, >= 0."""
    F0, _ = discretize(M, D, Ts)
    A = -np.linalg.solve(np.asarray(M, float), np.asarray(D, float))
    out = np.zeros((3, 3))
    for c in (1.0 - rel, 1.0 - 0.5 * rel, 1.0 + 0.5 * rel, 1.0 + rel):
        out = np.maximum(out, np.abs(expm(A * c * Ts) - F0))
    return out
