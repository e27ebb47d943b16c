"""The process noise that follows the manoeuvre, Q_nu(t) = diag(Q_nu) + (s_t^2 / Ts) dtau dtau^T
(fmus/mr_ekf/kernels.py ``manoeuvre_g``, ``thr.timing`` = s_t), compiled and as plain Python.

Independent expectations: the force error of a thrust taken at an instant offset by delta is, for
a thrust ramp, exactly delta tau_dot over the whole period (the mean of tau(t + delta) - tau(t)),
so delta = +-s_t gives the covariance s_t^2 tau_dot tau_dot^T; a white force of intensity Q has a
period mean of covariance Q / Ts. Properties: the constant Q_nu at constant thrust, growth with
the square of the thrust's change, rank one, and a filter that is not changed at all where the
thrust does not change.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from fmus.common.errors import ParameterError
from fmus.mr_ekf import kernels as K
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from tests.ekf_reference import kernel_records

S_T = 0.05  # s


def _g(f, dtau, compiled):
    k, md = kernel_records(f, compiled)
    return k(K.manoeuvre_g)(md, None if dtau is None else np.asarray(dtau, float))


@pytest.mark.parametrize("compiled", [False, True])
def test_manoeuvre_noise_is_the_covariance_of_a_timing_error_on_a_thrust_ramp(compiled):
    f = MrEkf(EkfParams(thr_timing=S_T))
    Ts = f.p.Ts
    tau_dot = np.array([2.0, -1.5, 0.8])  # N/s, N/s, N.m/s: a ramp tau(t) = tau_dot t
    t = np.linspace(0.0, Ts, 201)
    errs = []
    for delta in (S_T, -S_T):  # mean over the period of tau(t + delta) - tau(t), by the trapezoid rule
        e = np.outer(t + delta, tau_dot) - np.outer(t, tau_dot)
        errs.append(np.trapezoid(e, t, axis=0) / Ts)
    cov = np.mean([np.outer(e, e) for e in errs], axis=0)  # E[delta^2] = S_T^2
    Q = np.diag(f.p.q_nu) + cov * Ts  # the white force whose period mean has that covariance
    Mi = np.linalg.inv(f.M)
    G = _g(f, tau_dot * Ts, compiled)  # dtau: the thrust's change over one period
    np.testing.assert_allclose(G, Mi @ Q @ Mi.T, rtol=1e-10, atol=0.0)


@pytest.mark.parametrize("compiled", [False, True])
def test_manoeuvre_noise_is_the_constant_q_nu_at_constant_thrust_and_grows_with_the_change(compiled):
    f = MrEkf(EkfParams(thr_timing=S_T))
    G0 = f._model[0]["G_nu"]
    for dtau in (None, np.zeros(3)):
        assert np.array_equal(_g(f, dtau, compiled), G0)
    off = MrEkf(EkfParams(thr_timing=0.0))
    assert np.array_equal(_g(off, [1.0, 2.0, 3.0], compiled), off._model[0]["G_nu"])
    d = np.array([0.3, -0.1, 0.2])
    inc1, inc2 = _g(f, d, compiled) - G0, _g(f, 2.0 * d, compiled) - G0
    np.testing.assert_allclose(inc2, 4.0 * inc1, rtol=1e-10)  # the square of the change
    w = np.linalg.eigvalsh(inc1)
    assert w[-1] > 0.0 and np.all(np.abs(w[:2]) <= 1e-12 * w[-1])  # rank one, positive semidefinite


def _steps(f, u_of_k, n=20):
    for k in range(n):
        f.step([0.0, 0.0, 0.0], k // 2, k, u_of_k(k), [0.0, 0.0, 0.0])
    return f


@pytest.mark.parametrize("jit_path", [True, False])
def test_filter_with_timing_noise_is_unchanged_at_rest_and_less_certain_in_a_manoeuvre(jit_path):
    """At zero thrust (dtau = 0 at every prediction) the filter is bit-identical to one with
    thr.timing = 0; with a thrust ramp its nu_LF covariance is larger."""
    a, b = MrEkf(EkfParams(thr_timing=S_T)), MrEkf(EkfParams(thr_timing=0.0))
    for f in (a, b):
        f._jit = f._jit and jit_path
    a2, b2 = copy.deepcopy(a), copy.deepcopy(b)
    _steps(a, lambda k: [0.0, 0.0, 0.0])
    _steps(b, lambda k: [0.0, 0.0, 0.0])
    assert np.array_equal(a.P, b.P) and np.array_equal(a.x, b.x)
    ramp = lambda k: [0.5 * k, -0.5 * k, 0.3 * k]  # noqa: E731 (N per step)
    _steps(a2, ramp)
    _steps(b2, ramp)
    i = a2.i_nu
    assert np.all(np.diag(a2.P)[i:] > np.diag(b2.P)[i:])


def test_thr_timing_out_of_range_is_refused_with_its_name():
    for v in (-0.01, float("nan"), 11.0):
        with pytest.raises(ParameterError, match=r"thr\.timing.*\[0, 10\] s"):
            MrEkf(EkfParams(thr_timing=v))
