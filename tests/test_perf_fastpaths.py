"""The performance fast paths against the straightforward reference formulations kept in
the code (docs/PERFORMANCE.md, "Fast paths and their references"). Each fast path computes
the same quantity with fewer numpy calls; here it must agree with the reference to round-off
(or bit for bit where the operations are the same), on inputs that reach every branch."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.common.vessel import MAX_THRUSTERS
from fmus.vessel_plant.waves import HarmonicWaves, hull_factors
from tests.oracles import sin_theta


def _waves():
    return HarmonicWaves(0.03, 5.07, 3.3, 100, 0.5, 3.0, seed=3)


EPS = np.finfo(float).eps


def _hull_reference(hw, times, cbr, sbr, L, B):
    """hull_factors, then the plain weighted sums; with the amplitude sums sum_i W_i |sin theta_i|
    (W_i = a_i, and a_i k_i (L^2 + B^2) / (L^2 - B^2): |F| <= 1, |G| <= (L^2 + B^2) / (L^2 - B^2)), which
    scale the interpolant's error bound, and the reference's own rounding of g."""
    cbr, sbr = np.asarray(cbr, float)[:, None], np.asarray(sbr, float)[:, None]
    F, G = hull_factors(hw.k, cbr, sbr, L, B)
    sth = sin_theta(hw, times)
    disp = [float(np.sum(sth[j] * F[j] * hw.a)) for j in range(len(times))]
    slope = [float(np.sum(sth[j] * G[j] * hw.ak)) for j in range(len(times))]
    amp_d = np.sum(np.abs(sth) * hw.a, 1)
    amp_s = np.sum(np.abs(sth) * hw.ak, 1) * (L * L + B * B) / (L * L - B * B)
    u, v = 0.5 * L * hw.k * cbr, 0.5 * B * hw.k * sbr
    from fmus.vessel_plant.waves import _sinc_g

    su, _ = _sinc_g(u)
    sv, _ = _sinc_g(v)
    # the reference's own rounding of g = 3 (sinc - cos) / u^2 where it takes the closed form
    # (|u| >= 1e-2): sinc and cos rounded to eps each, so 6 eps / u^2 (the interpolant is built
    # on the series below |u| = 1, exact to a few ulps)
    err_gu = np.where(np.abs(u) >= 1e-2, 6.0 * EPS / np.maximum(u * u, 1e-300), 0.0)
    err_gv = np.where(np.abs(v) >= 1e-2, 6.0 * EPS / np.maximum(v * v, 1e-300), 0.0)
    err_s = np.sum(np.abs(sth * hw.ak) * (L * L * err_gu * np.abs(sv) + B * B * np.abs(su) * err_gv)
                   / (L * L - B * B), 1)
    return disp, slope, amp_d, amp_s, err_s


def _hull_motion(hw, times, cbr, sbr, L, B):
    """The finite hull's sums (W3a)-(W3b) by HullInterpolant.at (the window's coefficients and the
    kernels' hull_sum) at each time, sin theta_i from tests/oracles.py."""
    hi = hw.hull_interpolant(L, B)
    sth = sin_theta(hw, times)
    got = [hi.at(float(cbr[j]), float(sbr[j]), sth[j]) for j in range(len(times))]
    return [g[0] for g in got], [g[1] for g in got]


def _assert_hull_close(hw, got, times, cbr, sbr, L, B):
    """HullInterpolant.at against the reference, to the interpolant's bound (docstring
    of HullInterpolant): the truncation bound of the degree-p interpolant, the left-out terms
    (HULL_DROP) and the rounding, (n + 16 + 4 (p + 1)) eps (the factors at the points to a few ulps,
    the coefficients and the Chebyshev sum, the summation bound n eps of Higham 1993), all relative
    to the amplitude sum_i W_i |sin theta_i|; plus the reference's own rounding of g."""
    from fmus.vessel_plant.waves import HULL_DEGREE, HULL_DROP

    disp, slope, amp_d, amp_s, err_s = _hull_reference(hw, times, cbr, sbr, L, B)
    hi = hw.hull_interpolant(L, B)
    tol = hi.truncation_bound() + HULL_DROP + (hw.n + 16 + 4 * (HULL_DEGREE + 1)) * EPS
    for j in range(len(times)):
        assert abs(got[0][j] - disp[j]) <= tol * amp_d[j], (j, got[0][j], disp[j])
        assert abs(got[1][j] - slope[j]) <= tol * amp_s[j] + err_s[j], (j, got[1][j], slope[j])


@pytest.mark.parametrize("psis", [[0.1], [0.3, -2.0], [math.radians(60.0) + 1e-4, 0.2]])
def test_hull_motion_is_hull_factors_and_the_weighted_sums(psis):
    """(W3a)-(W3b) by the interpolant = hull_factors, then sum_i sin(theta_i) a_i F_i and
    sum_i sin(theta_i) a_i k_i G_i, to the interpolant's bound, also when a component's
    argument is small enough for the series (beta_r near 90 deg)."""
    hw = _waves()
    L, B = 2.27, 0.4
    beta = math.radians(150.0)
    times = [12.3 + 0.05 * i for i in range(len(psis))]
    cp, sp = np.cos(psis), np.sin(psis)
    cbr = math.cos(beta) * cp + math.sin(beta) * sp
    sbr = math.sin(beta) * cp - math.cos(beta) * sp
    got = _hull_motion(hw, times, np.atleast_1d(cbr), np.atleast_1d(sbr), L, B)
    _assert_hull_close(hw, got, times, cbr, sbr, L, B)


@pytest.mark.parametrize("sbr", [0.0, 1e-300, -1e-5, 2e-3, -0.02, 0.03, 0.5])
def test_hull_motion_small_arguments(sbr):
    """The head sea of Case 1 (beta_r near 180 deg, v = (B/2) k sin beta_r small for the long
    waves and not for the short ones), also a zero or tiny argument, and the same on the u row
    (beta_r near 90 deg): the reference to the interpolant's bound. One node (the plant's step,
    sin theta from the phase) and three nodes (angle addition)."""
    hw = _waves()
    L, B = 2.27, 0.4
    for times in ([40.0], [40.0, 40.025, 40.05]):
        sb = [sbr * (1.0 + 0.1 * j) for j in range(len(times))]
        cbr = [-math.sqrt(1.0 - v * v) for v in sb]  # a direction: cos^2 + sin^2 = 1 (the interpolant takes its angle)
        _assert_hull_close(hw, _hull_motion(hw, times, cbr, sb, L, B), times, cbr, sb, L, B)
        _assert_hull_close(hw, _hull_motion(hw, times, sb, cbr, L, B), times, sb, cbr, L, B)
    # a zero beam: every v is 0
    _assert_hull_close(hw, _hull_motion(hw, [40.0], [0.6], [0.8], L, 0.0), [40.0], [0.6], [0.8], L, 0.0)


def test_hull_interpolant_over_all_directions_and_its_bound():
    """HullInterpolant against hull_factors on the series (_sinc_g_series) over random beta_r in
    (-pi, pi] and near 180 deg, for Case 1's and Case 2's seas: within its bound; the truncation
    bound itself below 1.2e-17 (kappa_max w = HULL_KAPPA_W, degree HULL_DEGREE); and a function of
    beta_r alone: a fresh interpolant gives the same doubles as one that has visited many windows."""
    from fmus.vessel_plant.waves import HULL_DEGREE, HULL_DROP, HullInterpolant, _sinc_g_series

    L, B = 2.27, 0.4
    rng = np.random.default_rng(12)
    for hw in (HarmonicWaves(1.0 / 600.0, 7.97, 3.3, 100, 0.5, 3.0, seed=1), _waves()):
        hi = HullInterpolant(hw.k, hw.a, hw.ak, L, B)
        assert hi.truncation_bound() <= 1.2e-17
        tol = hi.truncation_bound() + HULL_DROP + (hw.n + 16 + 4 * (HULL_DEGREE + 1)) * EPS
        amp_s_w = hw.ak * (L * L + B * B) / (L * L - B * B)
        brs = np.concatenate([rng.uniform(-math.pi, math.pi, 300), math.pi + rng.uniform(-0.03, 0.03, 100)])
        probes = []
        for br in brs:
            c, s = math.cos(br), math.sin(br)
            sth = np.sin(rng.uniform(0.0, 2.0 * math.pi, hw.n))
            d, sl = hi.at(c, s, sth)
            F, G = hull_factors(hw.k, c, s, L, B, _sinc_g_series)
            assert abs(d - float(np.sum(hw.a * F * sth))) <= tol * float(np.sum(hw.a * np.abs(sth)))
            assert abs(sl - float(np.sum(hw.ak * G * sth))) <= tol * float(np.sum(amp_s_w * np.abs(sth)))
            probes.append((c, s, sth, d, sl))
        fresh = HullInterpolant(hw.k, hw.a, hw.ak, L, B)
        for c, s, sth, d, sl in probes[::-37]:
            assert fresh.at(c, s, sth) == (d, sl)


@pytest.mark.parametrize("u", [0.0, 1e-300, 1e-5, 9.99e-3, 1e-2, 0.1, 0.5, 0.999, 1.0, 1.5, 3.0, 30.0])
def test_sinc_g_series_is_sinc_and_g_to_rounding(u):
    """_sinc_g_series (the interpolant's factors) against sin u / u and 3 (sin u - u cos u) / u^3
    evaluated exactly (rational arithmetic on the double u, the sine and cosine series to 150 terms):
    within 4 eps by the series (|u| < 1, first term left out below 1 / 21! = 2e-20), within 8 eps by
    the closed forms (|u| >= 1, g loses at most 6 eps / u^2)."""
    from fractions import Fraction

    from fmus.vessel_plant.waves import _sinc_g_series

    for x in (u, -u):
        sinc_got, g_got = (float(r[0]) for r in _sinc_g_series(np.array([x])))
        v = Fraction(x)
        sin_v = sum(Fraction((-1) ** m) * v ** (2 * m + 1) / math.factorial(2 * m + 1) for m in range(150))
        cos_v = sum(Fraction((-1) ** m) * v ** (2 * m) / math.factorial(2 * m) for m in range(150))
        sinc = sin_v / v if v else Fraction(1)
        g = 3 * (sin_v - v * cos_v) / v**3 if v else Fraction(1)
        tol = (4 if abs(x) < 1.0 else 8) * EPS
        assert abs(sinc_got - float(sinc)) <= tol, (x, sinc_got, float(sinc))
        assert abs(g_got - float(g)) <= tol, (x, g_got, float(g))


# ---------------------------------------------------------------------------
# geometry and allocation
# ---------------------------------------------------------------------------
def test_thruster_matrix_plain_floats_equal_the_array_formula():
    """T(alpha) of (6) on plain floats is the array formula vstack(cos a, sin a, x sin a - y cos a),
    bit for bit, for any angles (math.cos/sin and np.cos/sin give the same doubles here)."""
    from fmus.common.geometry import thruster_matrix

    rng = np.random.default_rng(5)
    for n in (1, 3, 6):
        for _ in range(200):
            a = rng.uniform(-10.0, 10.0, n)
            x, y = rng.normal(size=n), rng.normal(size=n)
            ref = np.vstack([np.cos(a), np.sin(a), x * np.sin(a) - y * np.cos(a)])
            assert np.array_equal(thruster_matrix(a, x, y), ref)
            assert np.array_equal(thruster_matrix(list(a), list(x), list(y)), ref)


def test_stage_one_allocation_is_the_weighted_pseudo_inverse_in_closed_form():
    """When nothing saturates, allocate() returns the closed form of stage 1: the extended
    thrust z = f_max * pinv(B diag(f_max)) tau, thrust |F_i| signed within 90 deg of the
    previous angle and alpha = atan2(F_y, F_x) (Fossen 2011 (12.245)); stage 1 is reported."""
    from fmus.common.allocation import AllocatorConfig, ThrustAllocator
    from fmus.common.geometry import thruster_matrix, wrap_angle
    from fmus.common.vessel import VesselParams

    vp = VesselParams()
    al = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0))
    B = np.vstack([np.array([[1.0, 0.0, -yi], [0.0, 1.0, xi]]) for xi, yi in zip(vp.x, vp.y)]).T
    cap = np.repeat(vp.f_max, 2)
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(300):
        tau = rng.uniform(-1.0, 1.0, 3) * np.array([8.0, 8.0, 3.0])
        prev = rng.uniform(-math.pi, math.pi, 3)
        z = cap * (np.linalg.pinv(B * cap) @ tau)
        F = z.reshape(3, 2)
        if np.any(np.hypot(F[:, 0], F[:, 1]) > vp.f_max):
            continue  # saturates: not stage 1
        res = al.allocate(tau, np.zeros(3, bool), prev)
        hits += 1
        assert res.stage == 1 and res.feasible
        for i in range(3):
            a = math.atan2(F[i, 1], F[i, 0])
            mag = math.hypot(F[i, 0], F[i, 1])
            if abs(wrap_angle(a - prev[i])) > 0.5 * math.pi:
                a, mag = wrap_angle(a + math.pi), -mag
            assert res.alpha[i] == pytest.approx(a, abs=1e-12)
            assert res.thrust[i] == pytest.approx(mag, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(thruster_matrix(res.alpha, vp.x, vp.y) @ res.thrust, tau, atol=1e-10)
        np.testing.assert_allclose(res.tau_unmet, tau - res.tau_ach, atol=0)
    assert hits > 100


def test_allocation_cache_per_failure_pattern_is_a_fresh_allocation():
    """The structures cached per failure pattern give what a fresh allocator gives, as the
    pattern changes back and forth (also all failed), bit for bit."""
    from fmus.common.allocation import AllocatorConfig, ThrustAllocator
    from fmus.common.vessel import VesselParams

    vp = VesselParams()
    cfg = AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0, slew_step=0.1)
    kept = ThrustAllocator(cfg)
    rng = np.random.default_rng(9)
    prev = vp.alpha0.copy()
    for _ in range(200):
        failed = rng.random(3) < 0.4
        tau = rng.uniform(-1.0, 1.0, 3) * np.array([20.0, 20.0, 8.0])
        r1 = kept.allocate(tau, failed, prev)
        r2 = ThrustAllocator(cfg).allocate(tau, failed, prev)
        for f in ("thrust", "alpha", "tau_ach", "tau_unmet"):
            assert np.array_equal(getattr(r1, f), getattr(r2, f))
        assert (r1.feasible, r1.stage) == (r2.feasible, r2.stage)
        assert np.all(r1.thrust[failed] == 0.0)
        prev = r1.alpha


# ---------------------------------------------------------------------------
# filter: the degree-8 Taylor of the Van Loan matrix (a round-off-level change), the short-form
# correction, T(alpha); each kernel compiled (where numba is usable) and as plain Python
# ---------------------------------------------------------------------------
def _van_loan(rng, m, a_norm, g_scale):
    """A Van Loan matrix [[-A, G], [0, A^T]] with ||A||_1 = ||A||_inf-ish ~ a_norm, G = G^T >= 0."""
    A = rng.standard_normal((m, m))
    A *= a_norm / max(np.abs(A).sum(axis=0).max(), np.abs(A).sum(axis=1).max())
    L = rng.standard_normal((m, m)) * g_scale
    Z = np.zeros((2 * m, 2 * m))
    Z[:m, :m] = -A
    Z[:m, m:] = L @ L.T
    Z[m:, m:] = A.T
    return Z


_BOTH = pytest.mark.parametrize("plain", [False, True], ids=["default_path", "interpreted"])


def _kernel(fn, plain):
    return fn.py_func if plain else fn


@_BOTH
@pytest.mark.parametrize("seed", range(6))
def test_expm_vl_within_its_truncation_bound_of_scipy(seed, plain):
    """kernels.expm_vl_rows (degree 8, no scaling, ||Z||_1 <= 0.2; all rows: r0 = 0) against
    scipy.linalg.expm: the whole matrix within theta^9/9!/(1 - theta/10) in the 1-norm (plus
    round-off), and the Van Loan block F12 within a^8/8! e^a relative to ||G dt||, the bounds in
    its docstring. It computes exp(W) for W = Z^T, exp(Z)^T."""
    import scipy.linalg as sla

    from fmus.mr_ekf import kernels as K

    rng = np.random.default_rng(seed)
    m = 13
    Z = _van_loan(rng, m, 0.19 * (0.5 + 0.5 * rng.random()), 1e-3)
    theta = float(np.abs(Z).sum(axis=0).max())
    assert theta <= K.VL_THETA
    got, ref = _kernel(K.expm_vl_rows, plain)(np.ascontiguousarray(Z.T), 0).T, sla.expm(Z)
    bound = theta ** 9 / math.factorial(9) / (1 - theta / 10)
    assert np.abs(got - ref).sum(axis=0).max() <= bound + 1e-14
    a = max(np.abs(Z[:m, :m]).sum(axis=0).max(), np.abs(Z[m:, m:]).sum(axis=0).max())
    g = np.abs(Z[:m, m:]).sum(axis=0).max()
    err12 = np.abs(got[:m, m:] - ref[:m, m:]).sum(axis=0).max()
    assert err12 <= g * (a ** 8 / math.factorial(8) * math.exp(a)) + 1e-15 * g


@_BOTH
def test_expm_vl_above_its_threshold_is_expm_ps(plain):
    """Above ||Z||_1 = 0.2 the degree-8 polynomial is not accurate enough: expm_vl_rows falls
    back to the scaled degree-12 expm_ps, bit for bit."""
    from fmus.mr_ekf import kernels as K

    W = np.ascontiguousarray(_van_loan(np.random.default_rng(1), 13, 0.8, 1e-3).T)
    assert np.array_equal(_kernel(K.expm_vl_rows, plain)(W, 0), _kernel(K.expm_ps, plain)(W))
    assert np.array_equal(_kernel(K.expm_vl_rows, plain)(W, 13), _kernel(K.expm_ps, plain)(W)[13:])


@_BOTH
def test_filter_run_with_the_fast_prediction_follows_the_reference_discretisation(plain):
    """200 filter steps, a measurement every other step; each prediction-only step is checked
    against the oracle's exact discretisation (tests/ekf_reference.py: scipy's expm on the full
    state, with the manoeuvre's process noise of each step's thrust change) from the same prior: state and covariance to 1e-10 relative per step, far below what
    would move an ISE."""
    from fmus.mr_ekf.ekf import EkfParams, MrEkf
    from tests.ekf_reference import ReferenceModel

    f = MrEkf(EkfParams(thr_model=False))  # the commands as the prediction's input, as discretise takes them
    f._jit = f._jit and not plain
    ref = ReferenceModel(f.p)
    rng = np.random.default_rng(4)
    alpha = np.array([0.3, -1.2, 2.0])
    fl = np.zeros(3, bool)
    tau_prev = np.zeros(3)  # the thrust force of the previous prediction (none before the first)
    for k in range(200 if not plain else 60):
        u = rng.uniform(-3.0, 3.0, 3)
        x, P = f.x.copy(), f.P.copy()
        cnt = (k + 1) // 2
        new_sample = cnt != f.last_pos_count
        f.step([0.01 * k, -0.02 * k, 0.001 * k], cnt, cnt, u, alpha)
        tau = ref.thrust_matrix(alpha, fl) @ u  # the manoeuvre noise's dtau (Q_nu(t), thr.timing)
        dtau, tau_prev = tau - tau_prev, tau
        if new_sample:  # measurement update, then prediction: not checked here
            continue
        xr, Phi, Qd = ref.discretise(x, u, alpha, fl, f.p.Ts, dtau)  # no new sample: the step is the prediction
        np.testing.assert_allclose(f.x, xr, rtol=1e-10, atol=1e-13)
        Pr = Phi @ P @ Phi.T + Qd
        np.testing.assert_allclose(f.P, 0.5 * (Pr + Pr.T), rtol=1e-10, atol=1e-10 * np.abs(Pr).max())


@_BOTH
def test_short_form_correction_equals_the_joseph_form_along_a_run(plain):
    """The measurement correction P - K (P H^T)^T (kernels.correct) against the Joseph form
    (I-KH) P (I-KH)^T + K R K^T (Simon 2006, eq. 5.19), written here in numpy, from the same
    prior at every update of a 300-step run: the first fix from the large P0 (where the short
    form cancels most), position + heading, heading only, position only. The same matrices to
    round-off; and the heading alone from the 3rd column of P H^T only (correct_head, the
    step's path) is correct with rows [2], the same floats."""
    from fmus.common.geometry import wrap_angle
    from fmus.mr_ekf import kernels as K
    from fmus.mr_ekf.ekf import MrEkf
    from tests.ekf_reference import kernel_records

    f = MrEkf()
    k, md = kernel_records(f, compiled=not plain)
    rng = np.random.default_rng(8)
    alpha = np.array([0.3, -1.2, 2.0])
    R = np.diag(f.Rdiag)
    for j in range(300 if not plain else 60):
        eta_m = [0.3 + 0.01 * rng.standard_normal(), -0.2 + 0.01 * rng.standard_normal(), 0.05]
        x, P = f.x.copy(), f.P.copy()
        y = np.array([eta_m[0] - x[6] - x[1], eta_m[1] - x[7] - x[3], wrap_angle(eta_m[2] - x[8] - x[5])])
        PHt, S = k(K.pht)(P)
        np.testing.assert_allclose(PHt, P @ f.H.T, rtol=1e-15)
        for r0, r1 in ((0, 3), (2, 3), (0, 2)):
            xa, Pa, nis, dof = k(K.correct)(md, x, P, PHt, S, r0, r1, y)
            H, Rr, yr = f.H[r0:r1], R[r0:r1, r0:r1], y[r0:r1]
            Sr = H @ P @ H.T + Rr
            Kg = P @ H.T @ np.linalg.inv(Sr)
            xb = x + Kg @ yr
            xb[8] = wrap_angle(float(xb[8]))
            IKH = np.eye(f.n) - Kg @ H
            Pb = IKH @ P @ IKH.T + Kg @ Rr @ Kg.T
            np.testing.assert_allclose(xa, xb, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(Pa, Pb, rtol=0, atol=1e-12 * np.abs(P).max())
            np.testing.assert_allclose(np.diag(Pa), np.diag(Pb), rtol=1e-9)
            assert dof == r1 - r0 and nis == pytest.approx(float(yr @ np.linalg.solve(Sr, yr)), rel=1e-10)
        xa, Pa, nis_a, _ = k(K.correct)(md, x, P, PHt, S, 2, 3, y)
        xh, Ph, nis_h, _ = k(K.correct_head)(md, x, P, P[:, 8] + P[:, 5], S[2, 2], y[2])
        assert np.array_equal(xh, xa) and np.array_equal(Ph, Pa) and nis_h == nis_a
        f.step(eta_m, (j + 2) // 2, j + 1, rng.uniform(-3.0, 3.0, 3), alpha)


@_BOTH
def test_thrust_matrix_kernel_is_the_array_formula(plain):
    """kernels.thrust_matrix is fmus.common.geometry.thruster_matrix (6) bit for bit: azimuths, a
    fixed thruster at its alpha0 and failed thrusters' zero columns."""
    from fmus.common.geometry import thruster_matrix
    from fmus.common.vessel import Thruster, VesselParams
    from fmus.mr_ekf import kernels as K
    from fmus.mr_ekf.ekf import EkfParams, MrEkf
    from tests.ekf_reference import kernel_records

    v = VesselParams(thrusters=[Thruster(-0.8, 0.1, 20.0, True, 0.0), Thruster(-0.8, -0.1, 20.0, True, 0.0),
                                Thruster(0.6, 0.0, 10.0, False, 1.3)])  # a fixed bow thruster at 1.3 rad
    rng = np.random.default_rng(3)
    for f in (MrEkf(), MrEkf(EkfParams(vessel=v))):
        k, md = kernel_records(f, compiled=not plain)
        az, a0 = f.p.vessel.azimuth, f.p.vessel.alpha0
        for _ in range(100):
            al = rng.uniform(-4.0, 4.0, 3)
            fl = rng.random(3) < 0.3
            want = thruster_matrix(np.where(az, al, a0), f.p.vessel.x, f.p.vessel.y) * ~fl
            assert np.array_equal(k(K.thrust_matrix)(md, al, fl), want)


def test_filter_step_takes_lists_and_arrays_alike():
    """The adapter passes lists (converted entry by entry), the tests arrays (through numpy):
    the same state after the same steps."""
    from fmus.mr_ekf.ekf import MrEkf

    a, b = MrEkf(), MrEkf()
    rng = np.random.default_rng(6)
    for k in range(20):
        u, al = rng.uniform(-3, 3, 5), rng.uniform(-3, 3, 5)  # longer than n_thrusters, as from FMI
        fl = [0.0, 1.0 if k > 10 else 0.0, 0.0, 0.0, 0.0]
        eta = [0.01 * k, 0.0, 0.1]
        a.step(eta, k // 2, k, u.tolist(), al.tolist(), fl)
        b.step(np.array(eta), k // 2, k, u, al, np.array(fl))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


# ---------------------------------------------------------------------------
# MR-EKF adapter: the wave model's outputs and the tunable-parameter check, cached per model
# ---------------------------------------------------------------------------
def _ekf_fmu(**params):
    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.helpers import inprocess_adapter

    return inprocess_adapter(MrEkfFmu, "ekf", **params)


def _ekf_fmu_step(f, idx, k):
    f.set_real([idx["eta_m.n"], idx["eta_m.psi"], idx["thrust_cmd[1]"]],
               [0.02 * math.sin(0.7 * k), 0.01 * math.sin(0.2 * k), 2.0 + math.sin(0.1 * k)])
    f.set_integer([idx["pos.count"], idx["head.count"]], [k // 2 + 1, k + 1])
    assert f.do_step(0.1 * k, 0.1)


def test_filter_fmu_wave_outputs_and_tunable_check_follow_every_change_of_the_wave_model():
    """The outputs' wave model (cached by the identity of the model's wave_params_l) equal the
    reference _wave_id_values after a tunable set, an FMU-state restore to another wave model
    and a direct set_wave_model, with the same types; a tunable set still reaches the model."""
    from fmus.mr_ekf.fmu import _wave_id_values

    f, idx = _ekf_fmu()
    names = [f._vars[i].name for i in f._out_vrs]
    tail = names.index("wave_id.runs")

    def check():
        outs = f._outputs()
        want = _wave_id_values(f.wave_id, f.model)
        assert outs[tail:] == want and list(map(type, outs[tail:])) == list(map(type, want))
        m = f.model
        assert m.wave_params_l == m.omega0.tolist() + m.lam.tolist() + m.sigma.tolist()
        assert [f._v[i] for i in f._wave_vrs] == m.wave_params_l  # the parameters show the model

    for k in range(5):
        _ekf_fmu_step(f, idx, k)
    check()
    saved = f._get_fmu_state()
    f.set_real([idx["wave.omega0.e"], idx["wave.sigma.psi"]], [3.0, 0.02])
    _ekf_fmu_step(f, idx, 5)
    assert f.model.omega0[1] == 3.0 and f.model.sigma[2] == 0.02
    check()
    f._set_fmu_state(saved)  # the former wave model, in a new model object
    assert f.model.omega0[1] != 3.0
    _ekf_fmu_step(f, idx, 5)
    assert f.model.omega0[1] != 3.0  # the restored parameters agree with the restored model
    check()
    f.model.set_wave_model([4.0, 4.1, 4.2], [0.2, 0.2, 0.2], [0.01, 0.01, 0.01])  # as wave_id does
    for i, val in zip(f._wave_vrs, f.model.wave_params_l):  # as _wave_id_step does
        f._v[i] = val
    _ekf_fmu_step(f, idx, 6)
    check()
    f._v[idx["wave.lambda.n"]] = 0.3  # a host's set between steps is seen at the next step
    _ekf_fmu_step(f, idx, 7)
    assert f.model.lam[0] == 0.3
    check()


def _ekf_output_reference(f) -> list:
    """The filter FMU's outputs by name from the model's public views (reference for the
    concatenation of MrEkfFmu._outputs)."""
    from fmus.mr_ekf.fmu import _wave_id_values

    m = f.model
    dg = m.P.diagonal()
    val = {}
    for k, d in enumerate(("n", "e", "psi")):
        val[f"eta_hat.{d}"], val[f"eta_wf_hat.{d}"] = float(m.eta_hat[k]), float(m.eta_wf_hat[k])
        val[f"b_hat.{d}"], val[f"innov.{d}"] = float(m.b_hat[k]), float(m.innov[k])
        val[f"P.eta.{d}"] = float(dg[6 + k])
    for k, d in enumerate(("u", "v", "r")):
        val[f"nu_hat.{d}"], val[f"P.nu.{d}"] = float(m.nu_hat[k]), float(dg[m.i_nu + k])
    for i in range(MAX_THRUSTERS):
        val[f"d_hat[{i + 1}]"] = float(m.d_hat[i]) if i < m.nt else 0.0
    val.update({"nis": m.nis, "nis.dof": m.nis_dof, "nis.pos": m.nis_pos, "nis.head": m.nis_head,
                "P.trace": float(dg.sum()), "pos.updates": m.pos_updates, "head.updates": m.head_updates,
                "pos.rejected": m.pos_rejected, "head.rejected": m.head_rejected, "gate.reacquired": m.reacquired})
    names = [f._vars[i].name for i in f._out_vrs]
    tail = names.index("wave_id.runs")
    return [val[n] for n in names[:tail]] + _wave_id_values(f.wave_id, f.model)


@pytest.mark.parametrize("nt", [3, 1])
def test_filter_fmu_outputs_equal_the_model_by_name(nt):
    """MrEkfFmu._outputs (slices of one x.tolist(), d padded to MAX_THRUSTERS) against the
    model's views by output name, values and types, after steps and a thruster failure."""
    f, idx = _ekf_fmu(n_thrusters=nt)
    for k in range(6):
        _ekf_fmu_step(f, idx, k)
        outs = f._outputs()
        want = _ekf_output_reference(f)
        assert outs == want and list(map(type, outs)) == list(map(type, want)), k
    f._v[idx["thruster_failed[1]"]] = True
    _ekf_fmu_step(f, idx, 6)
    outs = f._outputs()
    assert outs == _ekf_output_reference(f) and outs[12] == 0.0  # d_hat[1] of the failed thruster


def test_wave_identifier_due_and_window_trim_equal_the_plain_formulation():
    """WaveIdentifier.due tests the time since the last run before the record (the same verdict
    as the plain schedule: long enough, then start-up every retry, the first full window, then
    every interval), and observe trims from the oldest sample only; both against the plain
    formulation along a record with a dropout, a heading turn and identifications."""
    from fmus.mr_ekf.wave_id import IdConfig, LoopConfig, WaveIdentifier

    def trim_reference(w, t):  # observe's former trim: scan from the first sample
        t0 = t - w.cfg.window
        for ts, cols in ((w.tp, (w.n, w.e)), (w.th, (w.psi,))):
            k = 0
            while k < len(ts) and ts[k] < t0 - 1e-9:
                k += 1
            for _ in range(k):  # the window's deques: drop the first k samples
                ts.popleft()
                for c in cols:
                    c.popleft()

    idc = IdConfig(min_window=5.0, min_periods=5.0)  # min_record 10.8 s
    cfg = LoopConfig(interval=30.0, window=20.0, retry=3.0, heading_threshold=0.1, id=idc)
    need = idc.min_record
    w, ref = WaveIdentifier(cfg), WaveIdentifier(cfg)  # ref: records untrimmed, then the former trim
    big = LoopConfig(interval=30.0, window=1e6, retry=3.0, heading_threshold=0.1, id=idc)
    verdicts = set()
    last_full = False
    for k in range(900):
        t = 0.1 * k
        pos_new, head_new = k % 2 == 0 and not 200 <= k < 260, not 400 <= k < 420
        psi = 0.0 if t < 50.0 else 0.3
        eta = [0.01 * math.sin(t), 0.0, psi]
        w.observe(t, eta, pos_new, head_new)
        ref.cfg = big  # record as observe does, with a window that trims nothing ...
        WaveIdentifier.observe(ref, t, eta, pos_new, head_new)
        ref.cfg = cfg
        trim_reference(ref, t)  # ... then the former trim
        assert [list(a) for a in (w.tp, w.n, w.e, w.th, w.psi)] == [list(a) for a in (ref.tp, ref.n, ref.e, ref.th,
                                                                                      ref.psi)], k
        chans = [ts for ts in (w.tp, w.th) if len(ts) > 1]
        enough = bool(chans) and all((ts[-1] - ts[0]) * len(ts) / (len(ts) - 1) >= need - 1e-9 for ts in chans)
        full = any(len(ts) > 1 and (ts[-1] - ts[0]) * (1.0 + 1.5 / (len(ts) - 1)) >= w.cfg.window - 1e-9
                   for ts in (w.tp, w.th))
        since = math.inf if w.last_id is None else t - w.last_id
        if not enough or since < 3.0 - 1e-9:
            want = False
        elif full:
            want = not last_full or since >= 30.0 - 1e-9
        else:
            want = since >= 3.0 - 1e-9
        got = w.due(t)
        assert got is want, (k, got, want)
        verdicts.add((full, got))
        if got:  # as step() does after an identification
            w.last_id, w._last_full, last_full = t, full, full
        if w.t_start == t and k:  # a heading change restarted the record
            last_full = w._last_full = False
    assert verdicts == {(False, False), (False, True), (True, False), (True, True)}
    assert w.heading_triggers == 1


# ---------------------------------------------------------------------------
# allocation: stage 1's residual test
# ---------------------------------------------------------------------------
def test_residual_bound_skips_only_a_test_that_passes():
    """Where ThrustAllocator._residual_bound gives b > 0 (three or two working azimuths),
    stage 1's residual test passes for every tau with |tau_i| < b, from 1e-300 N to near b,
    and where the working thrusters cannot meet every tau (one azimuth) it gives 0.0;
    allocate_floats with the bound gives what it gives with the test always made."""
    import itertools

    from fmus.common.allocation import AllocatorConfig, ThrustAllocator
    from fmus.common.vessel import VesselParams

    vp = VesselParams()
    a = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0, slew_step=0.1))
    rng = np.random.default_rng(22)
    s0, s1, s2 = a._scale_l
    for failed in itertools.product([False, True], repeat=3):
        hit = a._pattern(list(failed))
        Bs, P, big = hit[3], hit[4], hit[10]
        assert (big > 0.0) == (sum(failed) <= 1), failed
        if big == 0.0:
            continue
        for k in range(3000):
            scale = 10.0 ** rng.uniform(-300, math.log10(big) - 1e-9)
            t0, t1, t2 = (rng.uniform(-1.0, 1.0, 3) * scale * (rng.random(3) < 0.8)).tolist()
            y = P.dot([t0, t1, t2])
            r0, r1, r2 = Bs.dot(y).tolist()
            a0, a1, a2 = abs(t0 / s0), abs(t1 / s1), abs(t2 / s2)
            tol_r = 1e-12 * (1.0 + max(a0, a1, a2))
            assert abs((r0 - t0) / s0) <= tol_r and abs((r1 - t1) / s1) <= tol_r and abs((r2 - t2) / s2) <= tol_r
    b = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0, slew_step=0.1))
    pattern = b._pattern
    b._pattern = lambda failed: pattern(failed)[:10] + (0.0,)  # no bound: the test is always made
    prev = vp.alpha0.tolist()
    for k in range(500):
        failed = (rng.random(3) < 0.2).tolist()
        tau = (rng.uniform(-1.0, 1.0, 3) * np.array([30.0, 30.0, 12.0])).tolist()
        got, want = a.allocate_floats(tau, failed, prev), b.allocate_floats(tau, failed, prev)
        assert repr(got) == repr(want)
        prev = got[1]
