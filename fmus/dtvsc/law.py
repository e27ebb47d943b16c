"""Discrete-time variable structure (sliding mode) law of the paper, Section
4.4, eqs. (22)-(27), on the control model (15) in velocity-increment units.

Notation: nu = [u, v, r] (m/s, m/s, rad/s), nu* the reference velocity,
Delta nu(k) = nu(k) - nu*(k) (19); tau* a velocity increment (m/s, m/s,
rad/s) as in (14); all per DOF i in {u, v, r}.

* Sliding surface (23): s(k) = Delta nu(k) + L1 Delta nu(k-1) + L2 Delta nu(k-2),
  L1 = diag(lambda1), L2 = diag(lambda2). On s = 0 the internal dynamics is
  Delta nu(k) = -lambda1 Delta nu(k-1) - lambda2 Delta nu(k-2), with the
  characteristic polynomial z^2 + lambda1 z + lambda2 of (24).
* Design check (24) (docs/PAPER.md#eq-23-24): both roots strictly inside the unit
  circle for every DOF; |theta_i| < 1; rho_i >= 0. Violations raise
  ParameterError naming the parameter.
* Equivalent control (26), as docs/PAPER.md#eq-26 derives it from s(k+1) = 0
  with (15) and the nominal F (the printed first term nu_LF(k) is a typo):
      tau*_eq(k) = nu*(k) - F nu(k) - L1 Delta nu(k) - L2 Delta nu(k-1).
  nu*(k) is used in place of the unknown nu*(k+1); the difference is the
  one-step reference change, bounded by rho* (20), which is why rho* is in
  the band (28). Then s(k+1) = tau*_n(k) + delta(k), where delta collects
  Delta F nu, G_b, G_d, nu*(k) - nu*(k+1) and any other unmodelled term.
* Discontinuous term (27), with sign(s_i) outside the band (docs/PAPER.md#eq-27;
  the printed law lacks it):
      tau*_n,i(k) = theta_i sign(s_i(k)) (|s_i(k)| - rho_i)   if |s_i(k)| > rho_i
      tau*_n,i(k) = tau*_n,i(k-1) - s_i(k)                      if |s_i(k)| <= rho_i.
  With |delta_i| <= rho_i: |s_i(k+1)| <= |theta_i| (|s_i| - rho_i) + rho_i < |s_i|
  outside the band, which is DSMEC (22); inside, s(k+1) = delta(k) - delta(k-1):
  a constant disturbance is cancelled one step late.
* Start-up (not in the paper): at the first sample the history Delta nu(k-1),
  Delta nu(k-2) is set to Delta nu(0) (as if in steady state), so s(0) =
  (1 + lambda1 + lambda2) Delta nu(0); a zero history would instead make the
  surface demand Delta nu(1) = -lambda1 Delta nu(0), an initial growth when
  lambda1 < 0. If s(0) is inside the band, tau*_n(0) = 0 (the in-band
  recursion has no disturbance estimate yet; taking tau*_n(-1) = 0 instead
  would give s(1) = delta(0) - s(0), up to 2 rho, out of the band).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.errors import ParameterError
from ..common.jit import helper

DOF = ("u", "v", "r")


def check_design(lambda1, lambda2, theta, rho=None) -> None:
    """Design checks of (24), (27) and (28); ParameterError names the parameter."""
    for i, d in enumerate(DOF):
        l1, l2, th = float(lambda1[i]), float(lambda2[i]), float(theta[i])
        for name, val in ((f"lambda1.{d}", l1), (f"lambda2.{d}", l2), (f"theta.{d}", th)):
            if not math.isfinite(val):
                raise ParameterError(f"'{name}' = {val!r}: must be finite")
        roots = np.roots([1.0, l1, l2])
        rmax = float(np.max(np.abs(roots)))
        if rmax >= 1.0:
            raise ParameterError(
                f"'lambda1.{d}' = {l1:g}, 'lambda2.{d}' = {l2:g}: the roots of z^2 + lambda1 z + lambda2 "
                f"have |z| = {rmax:.6g}; (24) requires both strictly inside the unit circle "
                f"(|lambda2| < 1 and |lambda1| < 1 + lambda2)"
            )
        if not abs(th) < 1.0:
            raise ParameterError(f"'theta.{d}' = {th:g}: (27) requires |theta| < 1, allowed range (-1, 1)")
        if rho is not None:
            r = float(rho[i])
            if not (math.isfinite(r) and r >= 0.0):
                raise ParameterError(
                    f"'rho.{d}' = {r!r}: the band (28) must be >= 0 (check 'rho_margin.{d}' and the "
                    f"uncertainty bounds 'unc.*')"
                )


@helper
def law_dof(started, dnu, dnu1, dnu2, tau_n1, nu_star, F_nu, lambda1, lambda2, theta, rho):
    """The law (23)-(27) in one DOF at sample k (module doc): Delta nu(k) = ``dnu``, Delta nu(k-1)
    = ``dnu1``, Delta nu(k-2) = ``dnu2``, tau*_n(k-1) = ``tau_n1`` (used when ``started``; at
    the first sample the history is Delta nu(0) and tau*_n(-1) = s(0)), nu*(k) = ``nu_star``,
    (F nu(k))_i = ``F_nu``. Returns (s(k), tau*_eq(k), tau*_n(k)); tau*(k) = tau*_eq + tau*_n (25)."""
    if not started:
        dnu1 = dnu2 = dnu
    s = dnu + lambda1 * dnu1 + lambda2 * dnu2  # (23)
    tau_eq = nu_star - F_nu - lambda1 * dnu - lambda2 * dnu1  # (26)
    if abs(s) > rho:  # (27) outside the band, with sign(s)
        tau_n = theta * (1.0 if s > 0.0 else -1.0) * (abs(s) - rho)
    else:  # inside: tau*_n(k-1) - s(k)
        tau_n = (tau_n1 if started else s) - s
    return s, tau_eq, tau_n
