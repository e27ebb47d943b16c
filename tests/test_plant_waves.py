"""Waves, drift and bias of the vessel plant against spectra, closed forms and physics."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from fmus.vessel_plant.model import VesselPlant
from fmus.common.errors import ParameterError
from tests.oracles import harmonic_sums
from fmus.vessel_plant.waves import HarmonicWaves, LinearWaveModel, hull_factors, jonswap, response_spectra

W0_FULL, HS_FULL, SCALE = 0.9, 1.0, 30.0
W0_MOD, HS_MOD = W0_FULL * math.sqrt(SCALE), HS_FULL / SCALE


def _quiet_waves(**kw):
    return {"drift.enable": False, "bias.enable": False, "nonlinear": False, "sea.dir": 0.0, **kw}


@pytest.mark.parametrize("gamma", [1.0, 2.0, 3.3, 5.0])
def test_jonswap_m0_is_hs2_over_16(gamma):
    """The normalised JONSWAP holds m0 = Hs^2/16 (definition of Hs) within 5 % (DNV A_gamma)."""
    m0, _ = quad(lambda w: float(jonswap(np.array([w]), 2.0, 0.8, gamma)[0]), 0.05, 40.0, limit=400)
    assert m0 == pytest.approx(2.0**2 / 16, rel=0.05)


POINT_BODY = {"rao.length": 0.0, "rao.beam": 0.0}


def test_plant_wave_motion_peak_and_variance():
    """eta_WF from the running plant, point body (head/following seas, psi = 0): the spectral peak
    is within 10 % of omega0 (model scale, Froude-scaled) and the variance within 10 % of Hs^2/16
    (the surface-particle displacement of Airy waves), over 3 seeds."""
    h = 0.1  # Nyquist 31 rad/s > band_hi * omega0 = 15 rad/s
    for seed in (1, 2, 3):
        p = VesselPlant(_quiet_waves(seed=seed, dt=0.1, **POINT_BODY))
        x = []
        for _ in range(int(600 / h)):
            p.step(h)
            x.append(p.output_dict()["eta_wf.n"])
        x = np.array(x)
        f, S = welch(x, fs=1 / h, nperseg=2048)
        w_peak = 2 * math.pi * f[np.argmax(S)]
        assert abs(w_peak - W0_MOD) < 0.10 * W0_MOD, (seed, w_peak)
        assert np.var(x) == pytest.approx(HS_MOD**2 / 16, rel=0.10), seed
        # the elevation output carries the same variance (rao.x = 1, long-wave limit)
        assert abs(p.output_dict()["eta_wf.e"]) < 1e-12 and abs(p.output_dict()["eta_wf.psi"]) < 1e-12


@pytest.mark.parametrize("beta_deg", [0.0, 30.0, 150.0, 89.0])
def test_hull_factors_against_quadrature_of_the_waterplane(beta_deg):
    """(W3a)-(W3b) are the waterplane integrals of the wave pressure over an L x B box, divided
    by their long-wave limits: checked by 2-D quadrature of
        F = (1/LB) int int exp(-i k (x cb + y sb)) dx dy                     (real by symmetry)
        G = int int (x sb - y cb) sin(k (x cb + y sb)) dx dy / (k cb sb LB (L^2 - B^2) / 12)."""
    L, B = 2.27, 0.4
    b = math.radians(beta_deg)
    cb, sb = math.cos(b), math.sin(b)
    x = np.linspace(-L / 2, L / 2, 801)[:, None]
    y = np.linspace(-B / 2, B / 2, 201)[None, :]
    for k in (0.05, 1.0, 2.5, 4.0, 9.0):
        ph = k * (x * cb + y * sb)
        F_q = np.trapezoid(np.trapezoid(np.cos(ph), y[0], axis=1), x[:, 0]) / (L * B)
        F, G = hull_factors(np.array([k]), cb, sb, L, B)
        assert F[0] == pytest.approx(F_q, abs=2e-5), k
        if abs(cb * sb) > 1e-3:
            num = np.trapezoid(np.trapezoid((x * sb - y * cb) * np.sin(ph), y[0], axis=1), x[:, 0])
            G_q = num / (k * cb * sb * L * B * (L * L - B * B) / 12.0)
            assert G[0] == pytest.approx(G_q, abs=2e-4), k


def test_hull_factors_limits_and_validation():
    """Long waves and a point body give F = G = 1; the first zero of F in head seas is at the
    wave length L (k L / 2 = pi); L <= B is refused by name."""
    F, G = hull_factors(np.array([1e-6, 1e-3]), 0.7, 0.7, 2.27, 0.4)
    np.testing.assert_allclose(F, 1.0, atol=1e-6)
    np.testing.assert_allclose(G, 1.0, atol=1e-6)
    F, G = hull_factors(np.array([0.5, 3.0, 10.0]), 0.3, 0.95, 0.0, 0.0)
    assert np.all(F == 1.0) and np.all(G == 1.0)
    F, _ = hull_factors(np.array([2 * math.pi / 2.27]), 1.0, 0.0, 2.27, 0.4)
    assert abs(F[0]) < 1e-12
    for L, B in ((0.4, 0.4), (0.3, 0.4), (0.0, 0.4)):
        with pytest.raises(ParameterError, match="rao.length"):
            VesselPlant({"rao.length": L, "rao.beam": B})


def test_finite_hull_motion_matches_its_response_spectra():
    """Default hull (CS3 waterplane): the simulated body-frame WF motion in bow-quartering seas has
    the variance of the analytic response spectra (W3a-W3b) within 15 % per DOF (3 seeds x 600 s),
    i.e. far below the point body's in surge and yaw; and the yaw spectrum rolls off: the fraction
    of yaw variance above 1.5 omega0 is below 5 % (point body: over 25 %)."""
    h, T = 0.1, 600.0
    b = math.radians(150.0)
    w = np.linspace(0.5 * W0_MOD, 3.0 * W0_MOD, 20001)
    tail = w > 1.5 * W0_MOD
    for hull, tail_bound in (({}, (0.0, 0.05)), (POINT_BODY, (0.25, 1.0))):
        p0 = VesselPlant(_quiet_waves(**{"sea.dir": b, **hull}))
        spectra = response_spectra(w, p0.hs, p0.w0, 3.3, b, p0.rao, *p0.hull)
        want = [np.trapezoid(S, w) for S in spectra]
        frac = np.trapezoid(spectra[2][tail], w[tail]) / want[2]
        assert tail_bound[0] < frac < tail_bound[1], (hull, frac)
        got = np.zeros(3)
        for seed in (1, 2, 3):
            p = VesselPlant(_quiet_waves(seed=seed, **{"sea.dir": b, **hull}))
            x = []
            for _ in range(int(T / h)):
                p.step(h)
                o = p.output_dict()
                x.append((o["eta_wf.n"], o["eta_wf.e"], o["eta_wf.psi"]))  # psi = 0: {b} = {n}
            got += np.var(np.array(x), axis=0) / 3
        for j in range(3):
            assert got[j] == pytest.approx(want[j], rel=0.15), (hull, j, got[j], want[j])
    # the hull averages the motion down in quartering seas at lambda_wave ~ L
    pt = response_spectra(w, p0.hs, p0.w0, 3.3, b, p0.rao, 0.0, 0.0)
    hl = response_spectra(w, p0.hs, p0.w0, 3.3, b, p0.rao, 2.27, 0.4)
    assert all(np.trapezoid(a, w) < 0.2 * np.trapezoid(c, w) for a, c in zip(hl, pt))


def test_harmonic_variance_many_seeds_and_unscaled_interpretation():
    """Without Froude scaling (Table 1 values used as they are) the peak is at 0.9 rad/s and
    the variance Hs^2/16 with Hs = 1 m; averaged over 5 seeds of 3000 s."""
    t = np.arange(0.0, 3000.0, 0.25)
    vars_ = []
    for seed in range(5):
        hw = HarmonicWaves(HS_FULL, W0_FULL, 3.3, 100, 0.5, 3.0, seed)
        x = np.concatenate([harmonic_sums(hw, t[i:i + 500])[1] for i in range(0, len(t), 500)])
        vars_.append(np.var(x))
        f, S = welch(x, fs=4.0, nperseg=4096)
        assert abs(2 * math.pi * f[np.argmax(S)] - W0_FULL) < 0.1 * W0_FULL
    assert np.mean(vars_) == pytest.approx(HS_FULL**2 / 16, rel=0.10)
    p = VesselPlant({"sea.froude": False})
    assert p.hs == HS_FULL and p.w0 == W0_FULL
    p = VesselPlant({"sea.Tp": 2 * math.pi / 0.8})
    assert p.w0 == pytest.approx(0.8 * math.sqrt(30.0))


def test_no_repeat_period():
    """Stratified random frequencies: the record does not repeat at the bin period 2 pi/d_omega."""
    hw = HarmonicWaves(HS_MOD, W0_MOD, 3.3, 100, 0.5, 3.0, 7)
    dw = 2.5 * W0_MOD / 100
    Tr = 2 * math.pi / dw
    t = np.linspace(0.0, 60.0, 1201)
    a, b = harmonic_sums(hw, t)[1], harmonic_sums(hw, t + Tr)[1]
    assert np.corrcoef(a, b)[0, 1] < 0.5


def test_wave_direction_and_rotation():
    """Beam seas at psi = 0 move the vessel east only; at psi = 90 deg the same sea is head-on
    in the body frame, i.e. pure surge, which points east in {n}: eta_WF.n stays 0."""
    p = VesselPlant(_quiet_waves(**{"sea.dir": math.pi / 2, "rao.psi": 0.5}))
    for _ in range(40):
        p.step(0.05)
        o = p.output_dict()
        assert abs(o["eta_wf.n"]) < 1e-12 and abs(o["eta_wf.psi"]) < 1e-12
    assert abs(o["eta_wf.e"]) > 0
    p = VesselPlant(_quiet_waves(**{"sea.dir": math.pi / 2, "eta0.psi": math.pi / 2}))
    for _ in range(40):
        p.step(0.05)
        assert abs(p.output_dict()["eta_wf.n"]) < 1e-12
    # quartering: yaw motion appears
    p = VesselPlant(_quiet_waves(**{"sea.dir": math.pi / 4}))
    ys = [p.step(0.05) and p.output_dict()["eta_wf.psi"] for _ in range(200)]
    assert np.std(ys) > 0


def test_linear_wave_model_exact_discretisation():
    """Exactness of the discretisation of (4): the stationary covariance of the continuous
    model (closed form: Var xi1 = lam sigma^2/w0, Var xi2 = lam w0 sigma^2, uncorrelated) is
    a fixed point of the discrete covariance recursion P = Ad P Ad' + Qd, at any step."""
    w, lam, sig = 5.0, 0.1, 0.02
    P = np.diag([lam * sig**2 / w, lam * w * sig**2])
    for dt in (0.01, 0.2, 1.0):
        lm = LinearWaveModel([w] * 3, [lam] * 3, [sig] * 3, dt, seed=0)
        a11, a12, a21, a22 = lm.ad[0]
        l11, l21, l22 = lm.ld[0]
        Ad = np.array([[a11, a12], [a21, a22]])
        L = np.array([[l11, 0.0], [l21, l22]])
        np.testing.assert_allclose(Ad @ P @ Ad.T + L @ L.T, P, rtol=1e-9, atol=1e-16)


def test_linear_wave_model_stationary_variance():
    """Simulated variance of eta_WF = lam w0 sigma^2 within 10 % (8 seeds x 1000 s), also at a
    coarse step (w0 dt = 1), which only an exact discretisation achieves; spectral peak ~ w0."""
    for dt in (0.05, 0.2):
        var = np.zeros(3)
        n = int(1000 / dt)
        for seed in range(8):
            lm = LinearWaveModel([W0_MOD, 2.0, 7.0], [0.1, 0.2, 0.05], [0.02, 0.01, 0.005], dt, seed=seed)
            x = lm.x
            ys = np.empty((n, 3))
            for j in range(n):
                x = lm.advance(j, x)
                ys[j] = (x[1], x[3], x[5])
            var += ys.var(axis=0) / 8
        expect = np.array(lm.stationary_std()) ** 2
        np.testing.assert_allclose(var, expect, rtol=0.10)
        np.testing.assert_allclose(expect, [0.1 * W0_MOD * 0.02**2, 0.2 * 2.0 * 0.01**2, 0.05 * 7 * 0.005**2])
    f, S = welch(ys[:, 2], fs=1 / dt, nperseg=512)
    assert abs(2 * math.pi * f[np.argmax(S)] - 7.0) < 0.1 * 7.0


def test_linear_wave_mode_in_plant():
    """wave.mode = 2: the plant's eta_WF is the model (4) state xi2 at the grid knots."""
    prm = _quiet_waves(**{"wave.mode": 2, "seed": 5, "dt": 0.01})
    p = VesselPlant(prm)
    ref = LinearWaveModel([p.params[f"wf_lin.omega0.{k}"] for k in "n e psi".split()],
                          [p.params[f"wf_lin.lambda.{k}"] for k in "n e psi".split()],
                          [p.params[f"wf_lin.sigma.{k}"] for k in "n e psi".split()], p.dt, 5)
    x = ref.x
    for j in range(100):
        x = ref.advance(j, x)
        if (j + 1) % 5 == 0:
            p.step(0.05)
            o = p.output_dict()
            assert [o["eta_wf.n"], o["eta_wf.e"]] == pytest.approx([x[1], x[3]], abs=1e-15)


def test_drift_scales_with_hs_squared_and_direction():
    """Mean drift (slow variation off) ~ Hs^2, along the propagation direction."""
    def tau_env(hs, beta):
        p = VesselPlant({"drift.slow": False, "wave.mode": 0, "sea.Hs": hs, "sea.dir": beta,
                         "drift.frequency_dependent": False})  # the short-wave coefficients (W5) alone
        o = p.output_dict()
        return np.array([o["tau_env.X"], o["tau_env.Y"], o["tau_env.N"]])

    a, b = tau_env(1.0, 0.0), tau_env(2.0, 0.0)
    assert a[0] > 0 and abs(a[1]) < 1e-12 and abs(a[2]) < 1e-12
    np.testing.assert_allclose(b, 4 * a, rtol=1e-12, atol=1e-15)
    c = tau_env(1.0, math.pi / 2)
    assert c[1] > 0 and abs(c[0]) < 1e-12
    # magnitude: rho g m0 c L per the reflecting-wall estimate (W5), m0 ~ Hs^2/16
    m0 = (1.0 / 30) ** 2 / 16
    assert c[1] == pytest.approx(1000 * 9.81 * m0 * 0.5 * 2.27, rel=0.1)
    d = tau_env(1.0, 3 * math.pi / 4)  # waves towards port-aft... turn the hull to beam seas
    assert d[2] > 0


def test_slow_drift_mean_equals_mean_drift():
    """The slowly varying drift A(t)^2/<A^2> averages to the mean drift (long record)."""
    hw = HarmonicWaves(HS_MOD, W0_MOD, 3.3, 100, 0.5, 3.0, 3)
    t = np.arange(0.0, 4000.0, 0.1)
    S = np.concatenate([harmonic_sums(hw, t[i:i + 1000]) for i in range(0, len(t), 1000)], axis=1)
    fac = (S[0] ** 2 + S[1] ** 2) / hw.a2_mean
    assert np.mean(fac) == pytest.approx(1.0, rel=0.05)
    assert np.std(fac) > 0.3  # it does vary (wave groups)
    # and it is slow: its spectrum lies below the wave band
    f, P = welch(fac - fac.mean(), fs=10.0, nperseg=8192)
    assert 2 * math.pi * f[np.argmax(P)] < 0.5 * W0_MOD


def test_bias_random_walk_and_sign_convention():
    """b' = w_b (3): 1 s increments have variance q * 1 s; tau_env = +R(psi)^T b."""
    q = 0.04
    p = VesselPlant({"bias.enable": True, "bias.q.n": q, "bias.q.e": q, "bias.q.psi": q / 4, "wave.mode": 0,
                     "drift.enable": False, "dt": 0.1, "eta0.psi": 0.7, "bias.b0.n": 1.0, "nonlinear": False})
    bs, te, psis = [], [], []
    for _ in range(2000):
        p.step(1.0)
        o = p.output_dict()
        bs.append([o["b.n"], o["b.e"], o["b.psi"]])
        te.append([o["tau_env.X"], o["tau_env.Y"], o["tau_env.N"]])
        psis.append(o["eta_lf.psi"])
    bs = np.array(bs)
    inc = np.diff(bs, axis=0)
    np.testing.assert_allclose(inc.std(axis=0), np.sqrt([q, q, q / 4]), rtol=0.10)
    assert abs(inc.mean(axis=0)).max() < 4 * math.sqrt(q / 2000)
    k = -1
    c, s = math.cos(psis[k]), math.sin(psis[k])
    assert te[k] == pytest.approx([c * bs[k, 0] + s * bs[k, 1], -s * bs[k, 0] + c * bs[k, 1], bs[k, 2]], abs=1e-12)


def test_stochastic_processes_are_functions_of_time_only():
    """Bias and linear-wave realisations at common instants do not depend on how the run is
    cut (h = 0.05 on the grid, h = 0.07 off the grid): counter-based streams."""
    prm = {"wave.mode": 2, "bias.enable": True, "bias.q.n": 0.1, "seed": 8, "dt": 0.01}

    def at_common(h):
        p = VesselPlant(prm)
        rec = {}
        for i in range(1, int(round(7.0 / h)) + 1):
            p.step(h, [3.0, 3.0, 0.0])
            t = round(i * h, 9)
            if abs(t / 0.35 - round(t / 0.35)) < 1e-9:
                o = p.output_dict()
                rec[round(t / 0.35)] = (o["b.n"], o["b.e"], o["eta_wf.n"], o["eta_wf.psi"])
        return rec

    a, b = at_common(0.05), at_common(0.07)
    assert a.keys() == b.keys() and len(a) == 20
    for k in a:
        assert a[k] == pytest.approx(b[k], abs=1e-12)


@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "interpreted"])
@pytest.mark.parametrize("mode", [1, 2])
def test_ramp_in_covers_the_wave_motion(mode, jit):
    """env.ramp = T_r (P5) with env.ramp_wf (the default): eta_WF is min(1, t/T_r) times the motion the
    same sea gives without it, in eta_wf, eta and the sensors, while the low-frequency motion (which
    eta_WF does not drive) and the sea surface are unchanged; env.ramp_wf = false keeps it at full
    strength. Compared against the same plant with env.ramp_wf = false (same seed, same sea)."""
    T = 2.0
    prm = {"wave.mode": mode, "seed": 3, "env.ramp": T, "drift.enable": True}
    assert VesselPlant(prm).params["env.ramp_wf"] is True  # the default covers the motion
    a, b = VesselPlant(prm, jit=jit), VesselPlant({**prm, "env.ramp_wf": False}, jit=jit)
    oa, ob = a.output_dict(), b.output_dict()
    assert [oa[f"eta_wf.{k}"] for k in ("n", "e", "psi")] == [0.0, 0.0, 0.0]  # t = 0: no wave motion yet
    assert abs(ob["eta_wf.n"]) + abs(ob["eta_wf.e"]) > 0.0
    grew = 0.0
    for i in range(15):  # steps of 0.2 s (a position and a heading sample at each step's end) to 3 s
        a.step(0.2)
        b.step(0.2)
        oa, ob = a.output_dict(), b.output_dict()
        t = a.t
        rf = min(1.0, t / T)
        for k in ("n", "e", "psi"):
            assert oa[f"eta_lf.{k}"] == ob[f"eta_lf.{k}"]
            assert oa[f"eta_wf.{k}"] == pytest.approx(rf * ob[f"eta_wf.{k}"], rel=1e-12, abs=1e-300)
        for k in ("n", "e"):  # the sensors see eta_LF + the ramped eta_WF, with the same noise
            assert oa[f"eta_m.{k}"] - oa[f"eta.{k}"] == pytest.approx(ob[f"eta_m.{k}"] - ob[f"eta.{k}"], abs=1e-12)
            assert oa[f"eta.{k}"] == pytest.approx(oa[f"eta_lf.{k}"] + oa[f"eta_wf.{k}"], abs=1e-15)
        assert oa["wave.zeta"] == ob["wave.zeta"]
        if t < T:
            grew = max(grew, abs(ob["eta_wf.n"] - oa["eta_wf.n"]))
        else:
            assert oa["eta_wf.n"] == ob["eta_wf.n"] and oa["eta_m.psi"] == ob["eta_m.psi"]
    assert grew > 1e-6  # the ramp did change the motion before T_r


def test_without_a_ramp_the_wave_motion_switch_changes_nothing():
    """env.ramp = 0: env.ramp_wf has no effect; the outputs are bit-identical."""
    a, b = VesselPlant({"seed": 4}), VesselPlant({"seed": 4, "env.ramp_wf": False})
    for _ in range(5):
        a.step(0.2)
        b.step(0.2)
        assert a.output_dict() == b.output_dict()
