"""The reference velocity of fmus/common/reference.py against the paper's
(18)-(21) (properties, hypothesis) and the capability rule (R1)-(R4)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fmus.common.errors import ParameterError
from fmus.common.geometry import rot, wrap_angle
from fmus.common.reference import (CAPABILITY_FRACTION, MODE_DIRECT, MODE_PREFILTER, ReferenceGenerator,
                                   ReferenceParams, capability, derive_bounds)
from fmus.common.vessel import VesselParams

pos3 = st.tuples(*[st.floats(1e-3, 1.0)] * 3)
VP = VesselParams()
CAP = capability(VP.x, VP.y, VP.f_max, VP.azimuth, VP.alpha0)  # CS3, once


@settings(max_examples=80, deadline=None)
@given(K=pos3, V=pos3, rho=pos3, mode=st.sampled_from([MODE_DIRECT, MODE_PREFILTER]), seed=st.integers(0, 2**31 - 1))
def test_bounds_20_21_hold_at_every_sample(K, V, rho, mode, seed):
    """Any K, V, rho*, setpoint jumps and a randomly moving vessel: |nu*_i| <= V_i (21)
    and |nu*_i(k+1) - nu*_i(k)| <= rho*_i (20), in both forms, from the first sample
    (nu*(-1) = 0: the vessel starts at rest)."""
    rng = np.random.default_rng(seed)
    p = ReferenceParams(mode=mode, derive=False, Kp=K, V=V, rho_star=tuple(0.1 * r for r in rho))
    g = ReferenceGenerator(p)
    eta, star, prev = np.zeros(3), np.zeros(3), np.zeros(3)
    for k in range(300):
        if k % 60 == 0:
            star = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)])
        eta = eta + rng.normal(0, 0.05, 3)
        _, _, nu = g.step(eta, star)
        assert np.all(np.abs(nu) <= np.array(p.V) * (1 + 1e-12))  # (21)
        assert np.all(np.abs(nu - prev) <= np.array(p.rho_star) * (1 + 1e-12) + 1e-15)  # (20)
        prev = nu


@settings(max_examples=80, deadline=None)
@given(K=pos3, psi=st.floats(-math.pi, math.pi), d=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3, 3)),
       seed=st.integers(0, 2**31 - 1))
def test_direct_form_is_inverse_kinematics_of_18_when_unbounded(K, psi, d, seed):
    """Bounds far away: nu* = R(psi)^T K Delta eta exactly, with Delta eta = eta* - eta_hat (18),
    the heading error wrapped (the short way), and eta_d = eta* (no trajectory state)."""
    p = ReferenceParams(mode=MODE_DIRECT, derive=False, Kp=K, V=(1e6,) * 3, rho_star=(1e6,) * 3)
    g = ReferenceGenerator(p)
    eta = np.random.default_rng(seed).uniform(-3, 3, 3)
    eta[2] = psi
    star = eta + np.array(d)
    eta_d, eta_d_dot, nu = g.step(eta, star)
    de = star - eta
    de[2] = wrap_angle(de[2])
    np.testing.assert_allclose(nu, rot(psi).T @ (np.array(K) * de), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(eta_d[:2], star[:2], atol=0)
    assert wrap_angle(eta_d[2] - star[2]) == pytest.approx(0.0, abs=1e-12)
    assert np.all(eta_d_dot == 0.0)


@settings(max_examples=40, deadline=None)
@given(dist=st.floats(0.05, 3.0), dof=st.integers(0, 2), f=st.floats(0.02, 1.0))  # yaw: < pi, else the short way
def test_capability_rule_brakes_without_overshoot(dist, dof, f):
    """With K, V, rho* from (R1)-(R4) and a vessel that follows nu* exactly (eta_dot = nu*,
    psi = 0 for the translations), a move of any length approaches the setpoint
    monotonically (no overshoot), and once nu* has peaked the (20) limiter does not bind:
    the braking K nu* demanded in the linear region stays within a = rho*/Ts (R4)."""
    K, V, rs = derive_bounds(VP.M, VP.D, CAP, 0.1, f)
    g = ReferenceGenerator(ReferenceParams(mode=MODE_DIRECT, derive=False, Kp=tuple(K), V=tuple(V), rho_star=tuple(rs)))
    eta, star = np.zeros(3), np.zeros(3)
    star[dof] = dist
    prev, peaked = 0.0, False
    for _ in range(int((dist / V[dof] + 15.0 / K[dof]) / 0.1) + 100):  # saturated leg, then 15 time constants
        _, _, nu = g.step(eta, star)
        eta = eta + 0.1 * nu  # psi stays 0 for translations; for yaw R(psi)^T leaves r alone
        e = star[dof] - eta[dof]
        assert e >= -1e-12 * dist  # never past the setpoint
        if nu[dof] < prev:
            peaked = True
        if peaked:
            assert prev - nu[dof] < rs[dof] * (1 - 1e-9)  # braking below the (20) bound
        prev = nu[dof]
    assert star[dof] - eta[dof] < 1e-3 * dist


def test_capability_closed_forms():
    """CS3: every thruster forward, zero moment (y symmetric, bow on the centre line): surge
    = 21.9 + 21.9 + 10 N. A single azimuth at the origin: f_max in surge and sway, no yaw.
    Two fixed tunnels at x = -1, +1 m (10 N each): sway 20 N, yaw 20 N.m, no surge."""
    vp = VesselParams()
    cap = capability(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0)
    assert cap[0] == pytest.approx(53.8, rel=1e-9)
    assert 20.0 < cap[1] < 30.0 and 10.0 < cap[2] < 30.0
    one = capability([0.0], [0.0], [5.0], [True], [0.0])
    np.testing.assert_allclose(one, [5.0, 5.0, 0.0], atol=1e-6)
    tun = capability([-1.0, 1.0], [0.0, 0.0], [10.0, 10.0], [False, False], [math.pi / 2, math.pi / 2])
    np.testing.assert_allclose(tun, [0.0, 20.0, 20.0], atol=1e-6)
    with pytest.raises(ParameterError, match="surge"):
        derive_bounds(np.eye(3), np.eye(3), tun, 0.1)


def test_capability_is_achievable_by_the_allocation():
    """The pure-sway capability is a force the project's thrust allocation (an independent
    solver) delivers, and 3 % more is not (polygon of the discs over-estimates < 0.02 %)."""
    from fmus.common.allocation import AllocatorConfig, ThrustAllocator

    vp = VesselParams()
    cap = capability(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0)
    al = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0, reversible=True))
    for i in range(3):
        tau = np.zeros(3)
        tau[i] = cap[i] * 0.999
        assert al.allocate(tau, np.zeros(3, bool), vp.alpha0.copy()).feasible, i
        tau[i] = cap[i] * 1.03
        assert not al.allocate(tau, np.zeros(3, bool), vp.alpha0.copy()).feasible, i


def test_defaults_are_the_rule_for_cs3():
    """The FMI start values of ref.Kp.*, V.*, rho_star.* (ReferenceParams defaults) are the
    rule (R1)-(R4) for the CS3 defaults at Ts = 0.1 s and f = 0.1 (to the printed digits),
    and the controller resolves them the same way."""
    from fmus.dtvsc.controller import DtvscController

    vp = VesselParams()
    K, V, rs = derive_bounds(vp.M, vp.D, capability(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0), 0.1,
                             CAPABILITY_FRACTION)
    p = ReferenceParams()
    np.testing.assert_allclose(p.Kp, K, rtol=1e-3)
    np.testing.assert_allclose(p.V, V, rtol=1e-3)
    np.testing.assert_allclose(p.rho_star, rs, rtol=1e-3)
    np.testing.assert_allclose(np.diag(vp.D) / np.diag(vp.M), K, rtol=1e-12)  # (R4)
    np.testing.assert_allclose(K * V, rs / 0.1, rtol=1e-12)  # braking K V = a
    c = DtvscController()
    np.testing.assert_allclose(c.p.ref.V, V, rtol=1e-12)


def test_bad_reference_parameters_are_named():
    for kw, name in ((dict(mode=3), "ref.mode"), (dict(start=3), "ref.start"),
                     (dict(capability_fraction=0.0), "ref.capability_fraction"),
                     (dict(eta0=(0.0, math.nan, 0.0)), "ref.eta0.e")):
        with pytest.raises(ParameterError, match=name.replace(".", r"\.")):
            ReferenceParams(**kw).validate()
