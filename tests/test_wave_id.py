"""Wave-model identification (Fossen & Perez 2009), phase 1: offline.

Independent expectations used here:
* an exact (Van Loan) discretisation of the 2nd-order wave model (4), written in
  this file, driven by white noise of known intensity q: the true omega0, lambda,
  sigma are the simulation's own parameters, and the PSD normalisation follows
  from the closed-form variance q lambda omega0 sigma^2 / pi * pi / pi ... (see
  test_normalisation);
* a sum-of-harmonics JONSWAP generator written in this file; the "true" 2nd-order
  parameters of a JONSWAP sea are Fossen's approximation of the *analytic*
  spectrum (omega0 = peak, sigma = sqrt(max S), lambda by least squares), computed
  here by a brute-force grid search, not by the code under test.

Statistics: a single 219 s window (20 min full scale, Froude 1:30) holds only
~30 independent cycles of a lambda = 0.1 sea; the sampling spread of lambda
from one window is then ~20-26 % (1 sd, measured by benchmarks/bench_wave_id.py),
so a single window meets all three tolerances in only 47 % (2nd-order output) to
87 % (JONSWAP) of cases. The tests therefore check (a) the median over 10
independent 219 s windows against the tolerances TOL (bias), and (b) 3-window
records (657 s): omega0 every time, all three tolerances in a binomially justified
majority of seeds (rates measured by the benchmark, stated at each assertion).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.common.errors import ParameterError
from fmus.mr_ekf import wave_id as W
from master.studies.wave_id_study import SQ30, WINDOW, fossen_reference, gen_jonswap, jonswap, sim_second_order

TOL = {"omega0": 0.05, "lam": 0.25, "sigma": 0.15}
FS_POS = 5.0  # Hz, position fix rate (the plant's default pos.rate)


def rel(fit, ref):
    return {"omega0": fit.omega0 / ref[0] - 1, "lam": fit.lam / ref[1] - 1, "sigma": fit.sigma / ref[2] - 1}


def within(errs):
    return all(abs(errs[k]) <= TOL[k] for k in TOL)


# ----------------------------------------------------------------- basics
def test_psd_formula_matches_transfer_function_and_closed_form_variance():
    w0, lam, sig = 5.0, 0.12, 0.02
    w = np.linspace(0.01, 60, 200001)
    s = 1j * w
    h = 2 * lam * w0 * sig * s / (s ** 2 + 2 * lam * w0 * s + w0 ** 2)
    np.testing.assert_allclose(W.wave_psd(w, w0, lam, sig), np.abs(h) ** 2, rtol=1e-12)
    assert W.wave_psd(np.array([w0]), w0, lam, sig)[0] == pytest.approx(sig ** 2, rel=1e-12)
    # numerical integral vs pi lam w0 sig^2 (tail beyond 60 rad/s ~ K^2/60 added analytically)
    num = np.trapezoid(W.wave_psd(w, w0, lam, sig), w) + (2 * lam * w0 * sig) ** 2 / 60
    assert num == pytest.approx(W.wave_variance(w0, lam, sig), rel=2e-3)


def test_second_order_approximation_of_jonswap_matches_fossen():
    """Fossen 2011 quotes lambda ~ 0.1017 for gamma = 3.3; our grid-search reference agrees."""
    w0 = 0.9 * SQ30
    ref = fossen_reference(0.03, w0)
    w = np.linspace(0.2 * w0, 5 * w0, 40001)
    got = W.second_order_approximation(w, jonswap(w, 0.03, w0))
    assert ref[1] == pytest.approx(0.1017, abs=0.002)
    np.testing.assert_allclose(got, ref, rtol=2e-3)


def test_band_froude_scaling():
    lo, hi = W.sea_state_band("moderate", 30.0)
    assert (lo, hi) == pytest.approx((0.74 * SQ30, 1.11 * SQ30))
    assert W.sea_state_band("calm", 1.0) == pytest.approx((1.11, 1.8))
    with pytest.raises(ParameterError, match="sea_state"):
        W.sea_state_band("storm")
    with pytest.raises(ParameterError, match="scale"):
        W.sea_state_band("calm", -1)


def test_normalisation_unit_intensity_noise():
    """h(s) driven by unit-intensity white noise: variance lambda omega0 sigma^2 (Lyapunov,
    independent), one-sided rad/s Welch PSD = P/pi, so the fitted Fossen sigma is
    sigma/sqrt(pi), and sigma_for_intensity(.., q=1) gives sigma back."""
    w0, lam, sig = 0.9 * SQ30, 0.1, 0.01
    y, var = sim_second_order(w0, lam, sig, FS_POS, 3 * WINDOW, 1.0, 0.0, seed=11)
    assert var == pytest.approx(lam * w0 * sig ** 2, rel=1e-9)  # closed form vs Lyapunov
    # per-rad/s scaling (Parseval) on white noise of known variance: flat PSD var/(pi fs)
    wn = 2e-3 * np.random.default_rng(0).standard_normal(20000)
    om, Gw = W.welch_psd_rad(wn, FS_POS, 256)
    assert np.trapezoid(Gw, om) == pytest.approx(4e-6, rel=0.03)
    assert np.median(Gw) == pytest.approx(4e-6 / (math.pi * FS_POS), rel=0.05)
    omega, G = W.welch_psd_rad(y, FS_POS, 256)
    band = (omega > 0.7 * w0) & (omega < 1.3 * w0)
    ratio = np.trapezoid(G[band], omega[band]) / np.trapezoid(W.wave_psd(omega[band], w0, lam, sig), omega[band])
    assert ratio == pytest.approx(1 / math.pi, rel=0.15)
    fit = W.identify_dof(y, FS_POS, W.IdConfig(sea_state="moderate"), "n")
    assert fit.ok, fit.reason
    assert fit.sigma == pytest.approx(sig / math.sqrt(math.pi), rel=TOL["sigma"])
    assert W.sigma_for_intensity(fit.sigma, 1.0) == pytest.approx(sig, rel=TOL["sigma"])


# ----------------------------------------------------------------- accuracy
MODEL_CASES = [  # (sea state, omega0 full scale, lambda, sigma, noise sd) model scale sigma
    ("calm", 1.45, 0.1, 0.002, 0.1e-3),
    ("moderate", 0.9, 0.1, 0.01, 0.5e-3),
    ("moderate", 1.0, 0.2, 0.01, 0.5e-3),
]


@pytest.mark.parametrize("sea,w0f,lam,sig,noise", MODEL_CASES)
def test_second_order_model_output(sea, w0f, lam, sig, noise):
    w0 = w0f * SQ30
    ref = (w0, lam, sig)
    cfg = W.IdConfig(sea_state=sea)
    # (a) median of 10 single windows
    errs = []
    for seed in range(10):
        y, _ = sim_second_order(w0, lam, sig, FS_POS, WINDOW, math.pi, noise ** 2, seed)
        f = W.identify_dof(y, FS_POS, cfg)
        assert f.ok, f.reason
        errs.append(rel(f, ref))
    med = {k: float(np.median([e[k] for e in errs])) for k in TOL}
    assert within(med), med
    # (b) 3-window records (657 s): omega0 always within 5 %; all three tolerances met by at
    # least 4 of 6 seeds (measured rate 83 % -> P(>= 4 of 6) = 0.93 for arbitrary seeds)
    met = 0
    for seed in range(100, 106):
        y, _ = sim_second_order(w0, lam, sig, FS_POS, 3 * WINDOW, math.pi, noise ** 2, seed)
        f = W.identify_dof(y, FS_POS, cfg)
        assert f.ok, f.reason
        e = rel(f, ref)
        assert abs(e["omega0"]) <= TOL["omega0"], e
        met += within(e)
    assert met >= 4, met


JONSWAP_CASES = [  # (sea state, omega0 full, Hs full (m), noise sd (m, model scale))
    ("calm", 1.45, 0.08, 0.1e-3),
    ("calm", 1.25, 0.1, 0.1e-3),
    ("moderate", 0.9, 1.0, 0.5e-3),
    ("moderate", 1.0, 1.5, 0.5e-3),
]


@pytest.mark.parametrize("sea,w0f,Hsf,noise", JONSWAP_CASES)
def test_jonswap_sum_of_harmonics(sea, w0f, Hsf, noise):
    w0, Hs = w0f * SQ30, Hsf / 30.0
    ref = fossen_reference(Hs, w0)
    cfg = W.IdConfig(sea_state=sea)
    errs = []
    for seed in range(10):
        x = gen_jonswap(Hs, w0, FS_POS, WINDOW, seed, noise)
        f = W.identify_dof(x, FS_POS, cfg)
        assert f.ok, f.reason
        errs.append(rel(f, ref))
    med = {k: float(np.median([e[k] for e in errs])) for k in TOL}
    assert within(med), med
    # 3-window records: measured rate of meeting all tolerances 97 % -> at least 5 of 6
    met = 0
    for seed in range(100, 106):
        x = gen_jonswap(Hs, w0, FS_POS, 3 * WINDOW, seed, noise)
        f = W.identify_dof(x, FS_POS, cfg)
        assert f.ok, f.reason
        e = rel(f, ref)
        assert abs(e["omega0"]) <= TOL["omega0"], e
        met += within(e)
    assert met >= 5, met


def test_heading_dof_with_lf_drift_and_wrap():
    """psi at 10 Hz around +-pi (wraps), a slow LF swing of 0.1 rad at 60 s period and a
    linear drift on top of the wave motion: detrending removes them, unwrap handles the
    2 pi jumps."""
    w0, Hs, g = 0.9 * SQ30, 1.0 / 30, 0.5  # 0.5 rad/m yaw "RAO"
    fs = 10.0
    x = gen_jonswap(Hs, w0, fs, 3 * WINDOW, 7, 0.2e-3, gain=g)
    t = np.arange(x.size) / fs
    psi = math.pi - 0.02 + x + 0.1 * np.sin(2 * math.pi * t / 60) + 1e-4 * t
    psi = (psi + math.pi) % (2 * math.pi) - math.pi
    assert np.ptp(psi) > 6  # it really wraps
    out = W.identify({"psi": (t, psi)}, W.IdConfig(sea_state="moderate"))
    f = out["psi"]
    assert f.ok, f.reason
    e = rel(f, fossen_reference(Hs, w0, gain=g))
    assert within(e), e


def test_confidence_intervals_cover_the_truth():
    """95 % half-widths from the Jacobian (sandwich): over 20 windows of the model's own
    output, omega0 and lambda lie inside their interval in at least 80 % of cases, and
    the intervals are not absurdly wide (each below the tolerance TOL x 2)."""
    w0, lam, sig = 0.95 * SQ30, 0.1, 0.01
    cov_w, cov_l = 0, 0
    for seed in range(20):
        y, _ = sim_second_order(w0, lam, sig, FS_POS, WINDOW, math.pi, 0.25e-6, 200 + seed)
        f = W.identify_dof(y, FS_POS)
        assert f.ok, f.reason
        cov_w += abs(f.omega0 - w0) <= f.ci95["omega0"]
        cov_l += abs(f.lam - lam) <= f.ci95["lam"]
        assert f.ci95["omega0"] < 2 * TOL["omega0"] * w0
    assert cov_w >= 16 and cov_l >= 16, (cov_w, cov_l)


# ----------------------------------------------------------------- refusals
def test_white_noise_is_refused_no_peak():
    rng = np.random.default_rng(3)
    for seed in range(5):
        y = 1e-3 * np.random.default_rng(seed).standard_normal(int(WINDOW * FS_POS))
        f = W.identify_dof(y, FS_POS, W.IdConfig(sea_state="moderate"))
        assert not f.ok
        assert "no clear peak" in f.reason
    # coloured LF noise only (random walk: no wave peak either) -> refused as well
    y = np.cumsum(1e-3 * rng.standard_normal(int(WINDOW * FS_POS)))
    f = W.identify_dof(y, FS_POS, W.IdConfig(sea_state="any"))
    assert not f.ok


def test_peak_outside_band_is_refused():
    """A calm-sea peak (1.45 rad/s full scale) analysed as 'moderate' -> refused naming the
    band; the same data as 'calm' is accepted."""
    w0 = 1.45 * SQ30
    x = gen_jonswap(0.08 / 30, w0, FS_POS, WINDOW, 5, 0.1e-3)
    f = W.identify_dof(x, FS_POS, W.IdConfig(sea_state="moderate"))
    assert not f.ok
    assert "outside the moderate band" in f.reason and "Table 1" in f.reason
    assert f.omega0 == pytest.approx(w0, rel=0.05)  # the fit itself is reported
    assert W.identify_dof(x, FS_POS, W.IdConfig(sea_state="calm")).ok
    # unscaled Table 1 (scale = 1) on model-scale data: also outside
    f1 = W.identify_dof(x, FS_POS, W.IdConfig(sea_state="any", scale=1.0))
    assert not f1.ok


def test_short_window_and_gaps_and_bad_config_refused():
    y, _ = sim_second_order(5.0, 0.1, 0.01, FS_POS, 10.0, math.pi, 0.0, 1)
    f = W.identify_dof(y, FS_POS)
    assert not f.ok and "too short" in f.reason
    t = np.arange(int(WINDOW * FS_POS)) / FS_POS
    y, _ = sim_second_order(5.0, 0.1, 0.01, FS_POS, WINDOW, math.pi, 0.0, 1)
    keep = (t < 50) | (t > 70)  # a 20 s dropout = 9 % of the window
    out = W.identify({"n": (t[keep], y[keep])})
    assert not out["n"].ok and "missing" in out["n"].reason
    y2 = y.copy()
    y2[10] = np.nan
    assert "non-finite" in W.identify_dof(y2, FS_POS).reason
    with pytest.raises(ParameterError, match="wave_id.band_margin"):
        W.IdConfig(band_margin=2.0).validate()
    with pytest.raises(ParameterError, match="wave_id.weighting"):
        W.IdConfig(weighting="cubic").validate()
    # Nyquist too low for the calm band (1 Hz position fixes)
    y3, _ = sim_second_order(8.0, 0.1, 0.01, 1.0, 600, math.pi, 0.0, 1)
    assert "Nyquist" in W.identify_dof(y3, 1.0, W.IdConfig(sea_state="calm")).reason


# ----------------------------------------------------------------- Q_w
def test_qw_from_prediction_errors():
    """Covariance matching of prediction errors (paper Sec. 2.2) on the model's own output
    with intensity q = pi (Fossen's unit noise) and known r: recovers q within 10 % with the
    true (omega0, lambda, sigma), and within 30 % with the identified ones."""
    w0, lam, sig, r = 0.9 * SQ30, 0.1, 0.01, (0.5e-3) ** 2
    qs, qfit = [], []
    for seed in range(4):
        y, _ = sim_second_order(w0, lam, sig, FS_POS, WINDOW, math.pi, r, 300 + seed)
        q, _ = W.estimate_qw(W.detrend_lf(y, FS_POS, w0 / 6), FS_POS, w0, lam, sig, r)
        qs.append(q)
        f = W.identify_dof(y, FS_POS)
        assert f.ok
        qfit.append(W.qw_from_fit(y, f)[0])
    assert np.mean(qs) == pytest.approx(math.pi, rel=0.10)
    assert np.median(qfit) == pytest.approx(math.pi, rel=0.30)
    # q scales with the true intensity: 4x the intensity -> 4x the estimate
    y, _ = sim_second_order(w0, lam, sig, FS_POS, WINDOW, 4 * math.pi, r, 300)
    q4, _ = W.estimate_qw(W.detrend_lf(y, FS_POS, w0 / 6), FS_POS, w0, lam, sig, r)
    assert q4 / qs[0] == pytest.approx(4.0, rel=0.15)


def _plant_record(sea_kw, seed, noise, n_comp, T):
    """eta_m.n of the running plant at its 5 Hz position fixes: point body in head seas at
    psi = 0, so eta_WF.n is the Airy surface-particle displacement, whose spectrum is the
    plant's JONSWAP (W2) on its component band; drift and bias off."""
    from fmus.vessel_plant.model import VesselPlant
    p = VesselPlant({"seed": seed, "sea.dir": 0.0, "rao.length": 0.0, "rao.beam": 0.0, "drift.enable": False,
                     "bias.enable": False, "pos.std": noise, "wave.n_comp": n_comp, **sea_kw})
    xs, last = [], p.output_dict()["pos.count"]
    while p.t < T - 1e-9:
        p.step(0.2)
        o = p.output_dict()
        if o["pos.count"] != last:
            xs.append(o["eta_m.n"])
            last = o["pos.count"]
    return np.array(xs)


@pytest.mark.parametrize("sea,w0f,Hsf,noise", [JONSWAP_CASES[0], JONSWAP_CASES[2]])
def test_wave_motion_of_the_plant(sea, w0f, Hsf, noise):
    """Wave identification on the plant's own synthetic wave motion (known JONSWAP Hs, omega0, gamma 3.3),
    3-window records, 6 seeds each. With 1000 components the rule of the sum-of-harmonics test
    holds (at least 5 of 6 meet all tolerances). With the plant's default 100 components the
    peak is sampled by only a few components, so lambda scatters more (measured 5 of 6);
    omega0 is still always within 5 % and the medians within all tolerances."""
    ref = fossen_reference(Hsf / 30.0, w0f * SQ30)
    cfg = W.IdConfig(sea_state=sea)
    for n_comp, need in ((1000, 5), (100, 4)):
        errs = []
        for seed in range(6):
            x = _plant_record({"sea.Hs": Hsf, "sea.omega0": w0f}, seed, noise, n_comp, 3 * WINDOW)
            f = W.identify_dof(x, FS_POS, cfg)
            assert f.ok, (n_comp, seed, f.reason)
            e = rel(f, ref)
            assert abs(e["omega0"]) <= TOL["omega0"], (n_comp, seed, e)
            errs.append(e)
        assert sum(within(e) for e in errs) >= need, (n_comp, errs)
        med = {k: float(np.median([e[k] for e in errs])) for k in TOL}
        assert within(med), (n_comp, med)
