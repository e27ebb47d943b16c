"""DTVSC law (paper Section 4) on the nominal discrete model (15).

Independent expectations: F and G by direct quadrature of (13) (not the
augmented exponential of the code); the existence condition (22) and the
band behaviour derived in docs/PAPER.md#eq-27; the internal dynamics of (23)
identified from closed-loop data and compared with the roots chosen in (24).
"""
from __future__ import annotations

import cmath
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad_vec
from scipy.linalg import expm

from fmus.common.errors import ParameterError
from fmus.common.vessel import CS3_D, CS3_M, VesselParams
from fmus.dtvsc.control_model import discretize
from fmus.dtvsc.controller import DtvscController, DtvscParams
from fmus.dtvsc.law import law_dof
from fmus.common.reference import ReferenceParams

TS = 0.1


class SlidingModeLaw:
    """The law of fmus/dtvsc/law.py (law_dof in each DOF, as the controller's kernel calls it)
    stepped on its own, with the memory the controller keeps (Delta nu(k-1), Delta nu(k-2),
    tau*_n(k-1)) and no anti-windup (nothing is unmet here)."""

    def __init__(self, F, lambda1, lambda2, theta, rho):
        self.F, self.l1, self.l2, self.theta, self.rho = (np.asarray(v, float) for v in (F, lambda1, lambda2, theta,
                                                                                          rho))
        self.started = False
        self.dnu1 = self.dnu2 = self.tau_n1 = np.zeros(3)

    def step(self, nu, nu_star):
        nu, nu_star = np.asarray(nu, float), np.asarray(nu_star, float)
        dnu, F_nu = nu - nu_star, self.F @ nu
        s, tau_eq, tau_n = np.array([law_dof(self.started, dnu[i], self.dnu1[i], self.dnu2[i], self.tau_n1[i],
                                             nu_star[i], F_nu[i], self.l1[i], self.l2[i], self.theta[i], self.rho[i])
                                     for i in range(3)]).T
        self.dnu2 = self.dnu1 if self.started else dnu
        self.dnu1, self.tau_n1, self.started = dnu, tau_n, True
        return SimpleNamespace(s=s, tau_eq=tau_eq, tau_n=tau_n, tau_star=tau_eq + tau_n, dnu=dnu)  # (25)


def fg_by_quadrature(M, D, Ts):
    A = -np.linalg.solve(M, D)
    F = expm(A * Ts)
    G, _ = quad_vec(lambda s: expm(A * s) @ np.linalg.inv(M), 0.0, Ts, epsabs=1e-14, epsrel=1e-12)
    return F, G


def test_control_model_matches_quadrature_of_13():
    F, G = discretize(CS3_M, CS3_D, TS)
    Fq, Gq = fg_by_quadrature(CS3_M, CS3_D, TS)
    np.testing.assert_allclose(F, Fq, rtol=0, atol=1e-13)
    np.testing.assert_allclose(G, Gq, rtol=1e-10, atol=1e-15)
    # closed form for invertible A: G = A^-1 (F - I) M^-1
    A = -np.linalg.solve(CS3_M, CS3_D)
    np.testing.assert_allclose(G, np.linalg.solve(A, F - np.eye(3)) @ np.linalg.inv(CS3_M), rtol=1e-9)


def test_control_model_with_singular_damping():
    """D = 0 (no damping): F = I and G = Ts M^-1 exactly; no inverse of A needed."""
    F, G = discretize(CS3_M, np.zeros((3, 3)), TS)
    np.testing.assert_allclose(F, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(G, TS * np.linalg.inv(CS3_M), rtol=1e-12)


# -------------------------------------------------------------- strategies
def roots_strategy():
    """Admissible (24): two real roots in (-0.95, 0.95) or a complex pair of modulus < 0.95."""
    real = st.tuples(st.floats(-0.95, 0.95), st.floats(-0.95, 0.95)).map(lambda r: (complex(r[0]), complex(r[1])))
    cplx = st.tuples(st.floats(0.0, 0.95), st.floats(0.05, math.pi - 0.05)).map(
        lambda p: (cmath.rect(p[0], p[1]), cmath.rect(p[0], -p[1])))
    return st.one_of(real, cplx)


def lambdas(roots3):
    l1 = [float(-(a + b).real) for a, b in roots3]
    l2 = [float((a * b).real) for a, b in roots3]
    return l1, l2


@settings(max_examples=60, deadline=None)
@given(roots=st.tuples(roots_strategy(), roots_strategy(), roots_strategy()),
       theta=st.tuples(*[st.floats(-0.95, 0.95)] * 3),
       rho=st.tuples(*[st.floats(1e-3, 0.05)] * 3),
       star_frac=st.floats(0.0, 0.5),
       seed=st.integers(0, 2**31 - 1))
def test_dsmec_22_outside_the_band(roots, theta, rho, star_frac, seed):
    """(22): with every disturbance |delta_i| <= rho_i (model uncertainty +
    bounded disturbance + the reference change bounded by rho*, (28)),
    |s_i(k+1)| < |s_i(k)| whenever |s_i(k)| > rho_i."""
    rng = np.random.default_rng(seed)
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    l1, l2 = lambdas(roots)
    rho = np.array(rho)
    rho_star = star_frac * rho  # reference-change share of the band, (20)
    w_max = rho - rho_star  # model uncertainty + disturbances share
    law = SlidingModeLaw(F, l1, l2, theta, rho)
    nu = rng.uniform(-1, 1, 3) * 0.5  # far outside the band
    nu_star = rng.uniform(-1, 1, 3) * 0.05
    s_hist = []
    for k in range(80):
        out = law.step(nu, nu_star)
        s_hist.append(out.s)
        # adversarial disturbance: often at the bound with either sign
        pick = rng.integers(3, size=3)
        w = np.where(pick == 0, w_max, np.where(pick == 1, -w_max, rng.uniform(-1, 1, 3) * w_max))
        nu = F @ nu + out.tau_star + w  # (15), nominal F plus bounded delta
        nu_star = nu_star + rng.uniform(-1, 1, 3) * rho_star  # |nu*(k+1) - nu*(k)| <= rho*
    s = np.array(s_hist)
    checked = 0
    for k in range(len(s) - 1):
        for i in range(3):
            if abs(s[k, i]) > rho[i] * (1 + 1e-9) + 1e-12:
                checked += 1
                assert abs(s[k + 1, i]) < abs(s[k, i]), (k, i, s[k, i], s[k + 1, i], rho[i])
    assert checked >= 3  # the property was exercised (s started outside the band)


@settings(max_examples=40, deadline=None)
@given(roots=st.tuples(roots_strategy(), roots_strategy(), roots_strategy()),
       theta=st.tuples(*[st.floats(-0.95, 0.95)] * 3),
       frac=st.tuples(*[st.floats(-0.99, 0.99)] * 3),
       seed=st.integers(0, 2**31 - 1))
def test_inside_band_constant_disturbance(roots, theta, frac, seed):
    """(27) inside the band, tau_n(k) = tau_n(k-1) - s(k): once |s| <= rho,
    s stays in the band, and a constant disturbance is cancelled one step
    late: s(k+1) = delta(k) - delta(k-1) = 0."""
    rng = np.random.default_rng(seed)
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    l1, l2 = lambdas(roots)
    rho = np.array([0.01, 0.008, 0.012])
    w = np.array(frac) * rho  # constant, within the band
    law = SlidingModeLaw(F, l1, l2, theta, rho)
    nu = rng.uniform(-0.2, 0.2, 3)
    nu_star = rng.uniform(-0.05, 0.05, 3)
    S = []
    for _ in range(200):
        out = law.step(nu, nu_star)
        S.append(out.s)
        nu = F @ nu + out.tau_star + w
    S = np.abs(np.array(S))
    for i in range(3):
        inside = np.nonzero(S[:, i] <= rho[i])[0]
        assert len(inside), "s never reached the band"
        k0 = inside[0]
        assert np.all(S[k0:, i] <= rho[i] + 1e-12)
        # s(k0) = tau_n(k0-1) + delta needs a previous sample: from k0 = 0 (start
        # in the band, tau_n(0) = 0) the cancellation shows one sample later
        k1 = max(k0 + 1, 2)
        assert np.all(S[k1:, i] <= 1e-12 * (1 + np.max(np.abs(nu)))), S[k0:k0 + 4, i]


def test_run_off_mechanism_when_disturbance_exceeds_band():
    """A constant disturbance delta > rho traps s outside the
    band at s* = (delta - theta rho)/(1 - theta) (why the integral bound must be
    counted in rho). With delta <= rho s enters the band."""
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    rho, theta = 0.01, 0.5
    for delta, trapped in ((0.03, True), (0.0099, False)):
        law = SlidingModeLaw(F, [-1.0] * 3, [0.21] * 3, [theta] * 3, [rho] * 3)
        nu = np.array([0.2, 0.2, 0.2])
        for _ in range(200):
            out = law.step(nu, np.zeros(3))
            nu = F @ nu + out.tau_star + delta
        if trapped:
            np.testing.assert_allclose(out.s, (delta - theta * rho) / (1 - theta), rtol=1e-9)
        else:
            assert np.all(np.abs(out.s) <= rho)


@settings(max_examples=30, deadline=None)
@given(roots=st.tuples(roots_strategy(), roots_strategy(), roots_strategy()))
def test_internal_dynamics_follow_roots_24(roots):
    """On s = 0 the velocity error obeys the recursion whose characteristic
    polynomial is (24). Identify an AR(2) model from closed-loop data on the
    independent (15) and compare its roots with the chosen ones."""
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    l1, l2 = lambdas(roots)
    law = SlidingModeLaw(F, l1, l2, [0.0] * 3, [0.0] * 3)
    nu = np.array([0.1, -0.07, 0.05])
    dnu = []
    for k in range(14):
        out = law.step(nu, np.zeros(3))
        dnu.append(out.dnu)
        nu = F @ nu + out.tau_star
    dnu = np.array(dnu)
    for i in range(3):
        y = dnu[3:, i]
        X = np.column_stack([dnu[2:-1, i], dnu[1:-2, i]])
        if np.linalg.norm(y) < 1e-9 * 0.1 or np.linalg.cond(X) > 1e8:
            continue  # decayed at once (roots near 0) or rank-deficient data: nothing to identify
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        assert abs(c[0] - (-l1[i])) < 1e-5 and abs(c[1] - (-l2[i])) < 1e-5, (c, l1[i], l2[i])


@pytest.mark.parametrize("r1,r2", [(0.9, 0.3), (0.7, -0.2), (0.5, 0.45)])
def test_decay_rate_equals_dominant_root(r1, r2):
    """|Delta nu(k)| decays like max|root|^k (slope of log|Delta nu| vs k)."""
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    l1, l2 = [-(r1 + r2)] * 3, [r1 * r2] * 3
    law = SlidingModeLaw(F, l1, l2, [0.0] * 3, [0.0] * 3)
    nu = np.array([0.1, -0.07, 0.05])
    mags = []
    for k in range(45):
        out = law.step(nu, np.zeros(3))
        mags.append(np.abs(out.dnu))
        nu = F @ nu + out.tau_star
    mags = np.array(mags)
    ks = np.arange(20, 40)
    for i in range(3):
        slope = np.polyfit(ks, np.log(mags[ks, i]), 1)[0]
        assert slope == pytest.approx(math.log(max(abs(r1), abs(r2))), rel=0.01)


# ------------------------------------------------------------- rejection
def _make(**kw):
    return DtvscController(DtvscParams(**kw))


@pytest.mark.parametrize("kw,name", [
    (dict(lambda1=(-1.6, -1.6, -1.6), lambda2=(1.2, 0.64, 0.64)), "lambda2.u"),  # |roots| > 1
    (dict(lambda1=(0.0, 0.0, 0.0), lambda2=(0.64, 1.0, 0.64)), "lambda2.v"),  # on the circle
    (dict(lambda1=(-1.6, -1.6, -2.5), lambda2=(0.64, 0.64, 0.9)), "lambda1.r"),  # real root > 1
    (dict(lambda1=(-1.6, -1.6, 2.0), lambda2=(0.64, 0.64, 1.0 - 1e-12)), "lambda1.r"),  # root at -1
    (dict(theta=(1.0, 0.5, 0.5)), "theta.u"),
    (dict(theta=(0.5, -1.2, 0.5)), "theta.v"),
    (dict(rho_margin=(0.0, 0.0, -1.0)), "rho.r"),
    (dict(Ts=0.0), "Ts"),
    (dict(Ts=-0.1), "Ts"),
    (dict(vessel=VesselParams(M=np.diag([84.6, -1.0, 49.4]))), "M[2,2]"),
    (dict(vessel=VesselParams(M=np.array([[84.6, 0, 0], [0, 1.0, 20.0], [0, 20.0, 1.0]]))), "'M'"),
    (dict(b_max=(3.0, -1.0, 1.0)), "unc.b_max.e"),
    (dict(ref=ReferenceParams(V=(0.1, 0.0, 0.1))), "V.v"),
])
def test_invalid_designs_are_refused_with_the_parameter_named(kw, name):
    with pytest.raises(ParameterError) as ei:
        _make(**kw)
    assert name in str(ei.value)


def test_boundary_design_inside_circle_is_accepted():
    c = _make(lambda1=(0.0, 0.0, 0.0), lambda2=(0.99, -0.99, 0.0), theta=(0.99, -0.99, 0.0))
    assert np.all(c.rho > 0)


def test_outside_band_approach_keeps_the_side_of_the_surface():
    """With sign(s) in (27) (docs/PAPER.md#eq-27) and 0 < theta < 1, s approaches the
    band from its own side: s(k+1) = theta (s(k) - rho sign s(k)) keeps the sign
    of s(k), no alternation. (The printed law without sign(s) also satisfies
    the magnitude condition (22), but flips the sign of s for s < 0, i.e.
    chatters across the surface; tested here is what distinguishes them.)"""
    F, _ = fg_by_quadrature(CS3_M, CS3_D, TS)
    rho = np.array([0.01, 0.01, 0.01])
    law = SlidingModeLaw(F, [-1.0] * 3, [0.21] * 3, [0.6] * 3, rho)
    nu = np.array([0.3, -0.3, -0.2])
    prev = None
    for _ in range(30):
        out = law.step(nu, np.zeros(3))
        if prev is not None:
            outside = np.abs(prev) > rho
            assert np.all(np.sign(out.s[outside]) == np.sign(prev[outside]))
            np.testing.assert_allclose(out.s[outside], 0.6 * (prev - rho * np.sign(prev))[outside], rtol=1e-9,
                                       atol=1e-15)
        prev = out.s
        nu = F @ nu + out.tau_star
