"""Loop delay: the zero-order-hold control model (13) and a feedback predictor
that compensates samples of delay between the filter and the thrusters.

Why: with an FMI master that couples FMUs as a Jacobi scheme does (libcosim's
``fixed_step_algorithm``, most SSP tools), a controller stepping over [t, t+Ts)
reads the filter's estimate at t, published by the filter's previous step,
instead of the estimate at t+Ts that a Gauss-Seidel chain (plant -> filter ->
controller) hands it. Its command acts from t+Ts either way, so under Jacobi
the feedback is one sample older than the time the command acts at
(docs/MASTER.md, "Time and scheduling"; docs/TOOLS.md, "Loop delay").

:class:`FeedbackPredictor` moves the feedback (eta_hat, nu_hat) forward over
``samples`` controller samples with the control model and the commands the
controller itself issued for those samples (a Smith predictor on the discrete
model; Astrom & Wittenmark, Computer-Controlled Systems, 3rd ed., sec. 5.9):

    nu(k+1)  = F nu(k) + G tau(k)                               paper (13), ZOH
    eta(k+1) = eta(k) + Ts R(psi(k) + Ts r(k)/2) (nu(k) + nu(k+1)) / 2
                                                   paper (2), trapezoid in nu

with tau(k) the achieved generalized force of the command issued ``samples``
steps ago, then of the later ones (oldest first). Bias and disturbance are
left out, as in (15): they are slow against Ts.
``samples = 0`` passes the feedback through unchanged.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from . import jit
from .errors import ParameterError
from .jit import helper

MAX_PREDICT_SAMPLES = 4  # s / Ts: more than this is no longer a small delay to bridge

#: the predictor's constants, a kernel record (fmus/common/jit.py)
PREDICTOR = np.dtype([
    ("samples", "i8"),  # samples of delay predicted over (0: none)
    ("Ts", "f8"),  # s
    ("F", "f8", (3, 3)),  # 1: F of (13)
    ("G", "f8", (3, 3)),  # m/(s N): G of (13) (per N, N, N.m)
], align=True)

#: the 3-vectors a matrix product works on (matvec3), a kernel record
VEC3 = np.dtype([("v", "f8", (3,)), ("r", "f8", (3,))], align=True)


@helper
def matvec3(A, x0, x1, x2, w):
    """The 3x3 matrix A times (x0, x1, x2), by np.dot (BLAS dgemv, as ndarray.dot in Python: the
    same doubles compiled and interpreted); w: a record with 3-vectors v and r (work)."""
    v, r = w.v, w.r
    v[0], v[1], v[2] = x0, x1, x2
    np.dot(A, v, r)
    return r[0], r[1], r[2]


@helper
def predict(pr, hist, h0, h1, h2, u0, u1, u2, w):
    """(eta, nu) = ((h0, h1, h2) m, m, rad; (u0, u1, u2) m/s, m/s, rad/s) moved forward over
    pr.samples samples (module doc): nu(k+1) = F nu(k) + G tau(k) (13), eta by the trapezoid in
    nu of (2), tau(k) the rows of hist (N, N, N.m; oldest first). w: work (matvec3)."""
    Ts = pr.Ts
    for q in range(pr.samples):
        a0, a1, a2 = matvec3(pr.F, u0, u1, u2, w)
        b0, b1, b2 = matvec3(pr.G, hist[q, 0], hist[q, 1], hist[q, 2], w)
        v0, v1, v2 = a0 + b0, a1 + b1, a2 + b2
        psi = h2 + 0.5 * Ts * u2
        cp, sp = math.cos(psi), math.sin(psi)
        m0, m1, m2 = 0.5 * (u0 + v0), 0.5 * (u1 + v1), 0.5 * (u2 + v2)
        h0, h1, h2 = h0 + Ts * (cp * m0 - sp * m1), h1 + Ts * (sp * m0 + cp * m1), h2 + Ts * m2
        u0, u1, u2 = v0, v1, v2
    return h0, h1, h2, u0, u1, u2


def discretize(M: np.ndarray, D: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, G) of paper (13) for the low-frequency model M nu_dot + D nu = tau (1):
    F = expm(-M^-1 D Ts), G = int_0^Ts expm(-M^-1 D s) M^-1 ds, both from one
    augmented exponential expm([[A, B], [0, 0]] Ts) = [[F, G], [0, I]]
    (Van Loan 1978), which needs no inverse of A = -M^-1 D. M in kg, kg.m,
    kg.m2; D in kg/s, ...; Ts in s. F is dimensionless, G maps N -> m/s."""
    if not (np.isfinite(Ts) and Ts > 0.0):
        raise ParameterError(f"'Ts' = {Ts!r} s: the controller sample time must be finite and > 0")
    M = np.asarray(M, float)
    D = np.asarray(D, float)
    Minv = np.linalg.inv(M)
    aug = np.zeros((6, 6))
    aug[:3, :3] = -Minv @ D * Ts
    aug[:3, 3:] = Minv * Ts
    E = expm(aug)
    return E[:3, :3].copy(), E[:3, 3:].copy()


class FeedbackPredictor:
    """Predict (eta, nu) ``samples`` controller samples ahead (module doc) in Python (the PID
    controller, tests): :func:`predict` on its own records.

    State: the achieved generalized forces of the last ``samples`` commands
    (N, N, N.m, body frame), zero before the first. Deep-copyable."""

    def __init__(self, M, D, Ts: float, samples: int, name: str = "delay.predict"):
        if not (isinstance(samples, (int, np.integer)) and 0 <= samples <= MAX_PREDICT_SAMPLES):
            raise ParameterError(f"'{name}' = {samples!r}: allowed range [0, {MAX_PREDICT_SAMPLES}] samples")
        self.samples = int(samples)
        self.Ts = float(Ts)
        self.F, self.G = discretize(M, D, Ts)
        self._pr = jit.fields(jit.record(PREDICTOR, False, self.record_values()))
        self._w = jit.fields(jit.record(VEC3, False))
        self.hist = np.zeros((MAX_PREDICT_SAMPLES, 3))  # N, N, N.m: oldest first, the first `samples` rows

    def record_values(self) -> dict:
        """The fields of the :data:`PREDICTOR` record."""
        return {"samples": self.samples, "Ts": self.Ts, "F": self.F, "G": self.G}

    @property
    def tau_hist(self) -> list:
        """The achieved forces of the last ``samples`` commands, oldest first."""
        return [row.copy() for row in self.hist[:self.samples]]

    def predict(self, eta, nu) -> tuple[np.ndarray, np.ndarray]:
        """(eta, nu) moved forward over the delay; inputs unchanged if samples == 0."""
        h0, h1, h2 = (float(v) for v in eta)
        u0, u1, u2 = (float(v) for v in nu)
        out = predict(self._pr, self.hist, h0, h1, h2, u0, u1, u2, self._w)
        return np.array(out[:3]), np.array(out[3:])

    def commit(self, tau_ach) -> None:
        """Record the achieved force of the command just issued."""
        if self.samples:
            self.hist[:self.samples - 1] = self.hist[1:self.samples]
            self.hist[self.samples - 1] = np.asarray(tau_ach, float)
