"""Wave-model identification in the loop.

Case 2 conditions (moderate sea, Table 1, Froude-scaled 1:30), in-process plant
(fmus.vessel_plant, JONSWAP harmonic waves) and MR-EKF (fmus.mr_ekf.ekf), open loop:
no thrust, and the second-order drift and the bias random walk of the plant are
switched off, so the vessel holds its heading and the sea state seen by the sensors
is stationary (with drift on and no DP control the hull turns by ~60 deg in 219 s,
which changes the encounter angle: that is the heading trigger's business, tested
separately). Position fixes 5 Hz with 1 mm noise (optical tracking as in MCLab; with the
plant's DGPS-class default of 1 cm the wave motion of this sea is below the noise, see
test_default_sensor_noise_is_not_identifiable_and_nothing_is_misfitted).

"Correctly tuned" filter: the 2nd-order approximation (Fossen 2011 Sec. 8.2.4) of the
plant's *analytic* response spectra per DOF (``waves.response_spectra``, eqs. W3-W3b:
surge/sway (rao cos/sin beta F)^2 S(w), yaw (rao_psi sin 2 beta k G)^2 S(w), with the
finite-hull factors F and G of CS3's waterplane), S the JONSWAP of the plant on its
component band [0.5, 3] w0; omega0 is the response spectrum's peak and lambda is found
by grid search (tests/helpers.py), independent of wave_id.

Schedule expectations are derived here from the configuration (IdConfig.min_record = 25
periods of the band's lower edge, LoopConfig.retry, window, interval), not copied from a run.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from benchmarks.wave_id_study import H, POS_STD, make_plant, plant_reference, run_case2, wave_content_db
from fmus.mr_ekf import wave_id as W
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from fmus.vessel_plant import model as plant_mod
from tests.helpers import Fmu, assert_config_refused

TEN_MIN = 600.0 / math.sqrt(30.0)  # s, 10 min full scale at 1:30


@pytest.fixture(scope="module")
def case2_run():
    return run_case2(seed=5)


def test_identification_starts_within_minutes_and_holds_after_a_full_window(case2_run):
    """The first identification runs once 25 periods of the moderate band's lower edge are
    recorded (not after a 20 min window) and every DOF is identified within 10 min full scale;
    the fit on the first full window (20 min full scale) is within 10 % of the response peak."""
    r = case2_run
    runs = r["runs"]
    need = 25 * 2 * math.pi / (0.74 * math.sqrt(30.0))  # s: 25 periods of the band's lower edge
    assert runs[0][0] == pytest.approx(need, abs=2 * H)
    assert need < 0.5 * TEN_MIN
    first = r["wid"].first_identified
    assert all(t <= TEN_MIN for t in first), first
    retry = W.RETRY_FULL / math.sqrt(30.0)  # s, 1 min full scale
    full = [x for x in runs if x[0] >= W.INTERVAL_DEFAULT - 1e-6]
    # the first full window at once, but no closer than one retry to the start-up run before it
    assert full and W.INTERVAL_DEFAULT - 1e-6 <= full[0][0] <= W.INTERVAL_DEFAULT + retry + 2 * H
    _, fits, w_after, _ = full[0]
    for i, d in enumerate(("n", "e", "psi")):
        assert fits[d].ok, fits[d].reason
        assert abs(w_after[i] / r["w_true"][i] - 1) <= 0.10, (d, w_after[i], r["w_true"][i])
    # start-up every retry (1 min full scale, to the next step) until the window is full, then
    # the paper's interval
    t_runs = np.array([x[0] for x in runs])
    gaps = np.diff(t_runs[t_runs <= full[0][0] + 1e-6])
    assert np.all((gaps >= retry - 1e-6) & (gaps <= retry + 1.5 * H)), gaps
    later = t_runs[t_runs > full[0][0] + 1e-6]
    np.testing.assert_allclose(later, full[0][0] + W.INTERVAL_DEFAULT * np.arange(1, later.size + 1), atol=1.5 * H)
    assert len(t_runs) == len(gaps) + 1 + later.size


def test_update_has_no_jump_in_the_estimates(case2_run):
    assert all(same for *_, same in case2_run["runs"])


def test_lf_wave_content_within_3db_of_the_tuned_filter(case2_run):
    for d, (db_id, db_bad) in zip(("n", "e", "psi"), wave_content_db(case2_run)):
        assert db_id <= 3.0, (d, db_id)
        # the identified filter is clearly better than the mistuned one it started as:
        # the test can fail (measured over seeds 1, 2, 5: better by 2.6-4.9 dB)
        assert db_bad > db_id + 1.5, (d, db_id, db_bad)


def test_default_sensor_noise_is_not_identifiable_and_nothing_is_misfitted():
    """With the plant's default 1 cm position noise the surge and sway wave motion of this sea
    (Hs 1 m full scale at 1:30, bow-quartering) is below the noise (its std from the analytic
    response spectrum: well below 1 cm): reported not identifiable (status, log), the model's
    omega0 kept, and its sigma lowered at most, never raised. Yaw is what the 0.2 deg gyro
    can see."""
    pl = make_plant(seed=3, pos_std=0.01)
    w = np.linspace(0.5 * pl.w0, 3 * pl.w0, 4001)
    from fmus.vessel_plant import waves as waves_mod
    S = waves_mod.response_spectra(w, pl.hs, pl.w0, 3.3, pl.beta, pl.rao, *pl.hull)
    std_e = math.sqrt(np.trapezoid(S[1], w))
    assert std_e < 0.5 * 0.01  # the truth: sway wave motion below half the noise
    wid = W.WaveIdentifier(W.LoopConfig(), noise_var={"n": 1e-4, "e": 1e-4, "psi": pl.params["head.std"] ** 2})
    ekf = MrEkf(EkfParams(r_pos=np.full(2, 1e-4)))
    w_before, s_before = ekf.omega0.copy(), ekf.sigma.copy()
    lp = lh = 0
    while pl.t < TEN_MIN:
        d = pl.output_dict()
        wid.step(pl.t, [d["eta_m.n"], d["eta_m.e"], d["eta_m.psi"]], d["pos.count"] != lp,
                 d["head.count"] != lh, ekf)
        lp, lh = d["pos.count"], d["head.count"]
        pl.step(H)
    assert wid.runs >= 3
    assert wid.status[1] == W.STATUS_NOT_IDENTIFIABLE and not wid.last["e"].identifiable
    assert wid.snr[1] < 1.0
    assert ekf.omega0[1] == w_before[1] and ekf.sigma[1] <= s_before[1]
    assert any("wave model e kept: not identifiable" in m for m in wid.log)


# ----------------------------------------------------------------- schedule and triggers
def _sim_wave(w0, lam, sig, fs, T, seed):
    """Exact discretisation of (4), unit intensity (the filter's convention)."""
    from scipy import linalg
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * lam * w0]])
    E = np.array([[0.0], [2 * lam * w0 * sig]])
    F = linalg.expm(np.block([[-A, E @ E.T], [np.zeros((2, 2)), A.T]]) / fs)
    Ad = F[2:, 2:].T
    Qd = Ad @ F[:2, 2:]
    L = np.linalg.cholesky(0.5 * (Qd + Qd.T))
    rng = np.random.default_rng(seed)
    x = np.zeros(2)
    y = np.empty(int(T * fs))
    for k in range(y.size):
        y[k] = x[1]
        x = Ad @ x + L @ rng.standard_normal(2)
    return y


def _feed(wid, ekf, t_end, psi_of_t, fs=10.0, seed=0):
    """Wave motion of model (4) in n and e (omega0 5.0 and 5.2 rad/s: the moderate band at 1:30,
    lambda 0.1, std 14 mm) with 1 mm white noise, at 10 Hz (positions on every other sample)."""
    rng = np.random.default_rng(seed)
    n_wave = _sim_wave(5.0, 0.1, 0.02, fs, t_end, seed + 1)
    e_wave = _sim_wave(5.2, 0.1, 0.02, fs, t_end, seed + 2)
    fits_at = []
    for k in range(n_wave.size):
        t = k / fs
        em = [n_wave[k] + 1e-3 * rng.standard_normal(), e_wave[k] + 1e-3 * rng.standard_normal(), psi_of_t(t)]
        if wid.step(t, em, k % 2 == 0, True, ekf) is not None:
            fits_at.append(t)
    return fits_at


class _WaveModel:
    """The wave model of an MR-EKF: what the identifier reads and sets."""

    def __init__(self, omega0, lam, sigma):
        self.set_wave_model(omega0, lam, sigma)

    def set_wave_model(self, omega0, lam, sigma):
        self.omega0, self.lam, self.sigma = (np.array(a, float) for a in (omega0, lam, sigma))


def test_schedule_start_up_interval_and_heading_change():
    """From min_record on, every retry s until the window is full; the first full window at once
    (no closer than retry to the run before); then every interval. A 20 deg turn restarts the
    record: the next run comes min_record after the turn, and the model identified before it is
    kept until then."""
    cfg = W.LoopConfig(interval=100.0, window=80.0, retry=10.0, heading_threshold=math.radians(10),
                       id=W.IdConfig(sea_state="moderate"))
    need = cfg.id.min_record
    assert need == pytest.approx(25 * 2 * math.pi / (0.74 * math.sqrt(30)))
    wid = W.WaveIdentifier(cfg)
    at = _feed(wid, None, 240.0, lambda t: math.radians(3) * math.sin(0.05 * t))
    expect = [need + 10.0 * k for k in range(5) if need + 10.0 * k < 80.0]
    expect += [expect[-1] + 10.0]  # the full window, one retry after the last start-up run
    expect += [expect[-1] + 100.0 * k for k in (1, 2) if expect[-1] + 100.0 * k < 240.0]
    assert at == pytest.approx(expect, abs=0.35)
    assert wid.heading_triggers == 0

    turn = 150.0
    wm = _WaveModel([4.0] * 3, [0.1] * 3, [0.01] * 3)
    wid2 = W.WaveIdentifier(cfg)
    psi = lambda t: math.radians(3) * math.sin(0.05 * t) + (math.radians(20) if t >= turn else 0.0)  # noqa: E731
    at2 = _feed(wid2, wm, 260.0, psi)
    assert wid2.heading_triggers == 1
    # the trigger averages the heading over 5 periods of the band's lower edge: it fires once the
    # average has moved 10 deg (with the 3 deg wander), within that time after the 20 deg step
    t_avg = W.HEADING_AVG_PERIODS * 2 * math.pi / cfg.id.band[0]
    restart = wid2.t_start
    assert turn < restart <= turn + t_avg
    after = [t for t in at2 if t >= turn]
    assert after[0] == pytest.approx(restart + need, abs=0.35)
    assert np.diff(after[:3]) == pytest.approx([10.0, 10.0], abs=0.35)
    assert any("record restarted, wave model kept" in m for m in wid2.log)
    # the model identified before the turn (about 5.0 rad/s in n) was still in use at the turn
    wid3 = W.WaveIdentifier(cfg)
    wm3 = _WaveModel([4.0] * 3, [0.1] * 3, [0.01] * 3)
    _feed(wid3, wm3, turn + need - 1.0, psi)
    assert wid3.heading_triggers == 1 and wid3.status[0] == W.STATUS_IDENTIFIED
    assert wm3.omega0[0] == pytest.approx(5.0, rel=0.05)


def test_wave_frequency_yaw_does_not_trip_the_heading_trigger():
    """The yaw of a high sea (2nd-order model at 5 rad/s, std 4 deg: peaks beyond the 10 deg
    threshold) at a constant mean heading restarts nothing: the trigger sees the heading
    averaged over 5 periods of the band's lower edge, not the sample."""
    cfg = W.LoopConfig(interval=100.0, window=80.0, retry=10.0, id=W.IdConfig(sea_state="moderate"))
    wid = W.WaveIdentifier(cfg)
    yaw = _sim_wave(5.0, 0.1, math.radians(4.0) / math.sqrt(0.5), 10.0, 300.0, 7)  # std sigma sqrt(lambda w0)
    assert np.max(np.abs(yaw)) > math.radians(10.0)
    for k, y in enumerate(yaw):
        wid.observe(k / 10.0, [0.0, 0.0, 0.3 + y], k % 2 == 0, True)
    assert wid.heading_triggers == 0 and wid.t_start == 0.0


def test_not_identifiable_lowers_sigma_to_what_the_data_allow_never_raises():
    """White noise only (no wave motion): every DOF is not identifiable; a sigma whose model
    wave-motion std sqrt(lambda omega0) sigma is above what the data allow (the upper confidence
    bound of the fit's wave std, DofFit.wave_std_upper, at most min_snr x the noise std) is
    lowered to it and then follows the last run's bound, never above its start; one below
    every bound is kept. The bound is the data's, not the detection threshold's:
    well below the noise std here (pure noise, 60 s at 5-10 Hz)."""
    r = (1e-3) ** 2
    cfg = W.LoopConfig(interval=100.0, window=80.0, retry=10.0, id=W.IdConfig(sea_state="moderate"))
    rng = np.random.default_rng(4)
    for s0, lowered in ((0.05, True), (1e-5, False)):
        wid = W.WaveIdentifier(cfg, noise_var={"n": r, "e": r, "psi": r})
        wm = _WaveModel([5.0] * 3, [0.1] * 3, [s0] * 3)
        caps = {d: [] for d in W.DOFS}
        for k in range(600):
            t = k / 10.0
            fits = wid.step(t, 1e-3 * rng.standard_normal(3), k % 2 == 0, True, wm)
            for d, f in (fits or {}).items():
                caps[d].append(min(max(cfg.id.min_snr, f.snr) * 1e-3, f.wave_std_upper) / math.sqrt(0.1 * 5.0))
        assert wid.status == [W.STATUS_NOT_IDENTIFIABLE] * 3
        for i, d in enumerate(W.DOFS):
            assert caps[d]
            if lowered:  # each run's bound replaces the last one (never above s0)
                assert wm.sigma[i] == pytest.approx(min(caps[d][-1], s0), rel=1e-12)
                assert wm.sigma[i] < s0
                assert wm.sigma[i] * math.sqrt(0.1 * 5.0) < 0.5e-3  # tighter than the detection threshold
            else:
                assert wm.sigma[i] == s0
        assert wm.omega0.tolist() == [5.0] * 3


def test_a_heading_change_ends_the_data_bound_of_a_not_identifiable_dof():
    """White noise only: the data lower every sigma below the detection threshold's (wave motion
    min_snr x the noise std); a 20 deg turn (the record restarts: the bound was for the old
    encounter angle) raises each back to the threshold's, never above the sigma before; the data
    at the new heading lower it again."""
    r = (1e-3) ** 2
    cfg = W.LoopConfig(interval=100.0, window=80.0, retry=10.0, heading_threshold=math.radians(10.0),
                       id=W.IdConfig(sea_state="moderate"))
    rng = np.random.default_rng(5)
    wid = W.WaveIdentifier(cfg, noise_var={"n": r, "e": r, "psi": r})
    wm = _WaveModel([5.0] * 3, [0.1] * 3, [0.05] * 3)
    threshold = cfg.id.min_snr * 1e-3 / math.sqrt(0.1 * 5.0)  # sigma of a model motion of 1 x the noise std
    turn, seen = 60.0, []
    for k in range(1500):
        t = k / 10.0
        psi = math.radians(20.0) if t >= turn else 0.0
        before = (wid.heading_triggers, wm.sigma.copy())
        wid.step(t, 1e-3 * rng.standard_normal(3) + [0.0, 0.0, psi], k % 2 == 0, True, wm)
        if wid.heading_triggers != before[0]:
            assert np.all(before[1] < 0.5 * threshold)  # the data's bound, well below the threshold
            assert wm.sigma.tolist() == pytest.approx([threshold] * 3, rel=1e-12)
            seen.append(t)
    assert len(seen) == 1 and seen[0] > turn
    assert np.all(wm.sigma < 0.5 * threshold)  # bound again by the data at the new heading
    assert any("the data's bound lapses" in m for m in wid.log)


def test_fmu_keeps_the_sigma_a_heading_change_raised_until_the_data_bound_it_again():
    """Through the FMU: the raise at a heading change (the data's bound lapses) is in the model
    and in its tunable wave.sigma.* parameters from that step on; the adapter does not put the
    previous model back at the next step (the tunable parameters' sync must see the model in use)."""
    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.helpers import inprocess_adapter

    f, idx = inprocess_adapter(MrEkfFmu, "ekf", **{"wave_id.enabled": True, "wave_id.interval": 100.0,
                                                   "wave_id.window": 80.0, "wave_id.retry": 10.0})
    rng = np.random.default_rng(5)
    sd = np.sqrt(f.model.Rdiag)
    meas = [idx[f"eta_m.{d}"] for d in W.DOFS]
    counts = [idx["pos.count"], idx["head.count"]]
    turn, raised = 60.0, None
    for k in range(1200):
        t = k / 10.0
        psi = math.radians(20.0) if t >= turn else 0.0
        f.set_real(meas, (sd * rng.standard_normal(3) + [0.0, 0.0, psi]).tolist())
        f.set_integer(counts, [k // 2, k])
        trig, before = f.wave_id.heading_triggers, f.model.sigma.copy()
        assert f.do_step(t, 0.1)
        if f.wave_id.heading_triggers != trig:
            raised = f.model.sigma.copy()
            assert np.all(raised > before)  # the data had lowered every sigma; the turn raises them
            runs = f.wave_id.runs
        elif raised is not None and f.wave_id.runs == runs:  # no identification since the turn yet
            assert np.array_equal(f.model.sigma, raised)
            assert f.get_real([idx[f"wave.sigma.{d}"] for d in W.DOFS]) == raised.tolist()
    assert raised is not None and f.wave_id.runs > runs


def test_wave_variance_spread_below_the_noise_is_the_welch_chi_square_one():
    """The spread of the estimated wave variance of pure white noise (true value 0) over 400
    seeds is band_variance_sd (the chi-square of Welch's Hann estimate with 50 % overlap and
    the correlation of neighbouring bins), within 12 % (the sampling error of a std from 400
    samples is ~4 %); and the mean estimate is unbiased (|mean| < 3 sd / sqrt(400))."""
    fs, r = 10.0, math.radians(0.2) ** 2
    cfg = W.IdConfig(sea_state="calm", scale=30.0)
    m0, sds = [], []
    for seed in range(400):
        x = np.random.default_rng(seed).normal(0.0, math.sqrt(r), int(219.0 * fs))
        f = W.identify_dof(x, fs, cfg, "psi", noise_var=r)
        assert not f.identifiable
        # the estimate m0 (may be negative) from the bound: upper^2 = max(m0, 0) + z sd, sd the formula
        k = int(f.fit_mask.sum())
        dw = float(f.omega[1] - f.omega[0])  # 2 pi fs / nperseg
        nper = int(round(2.0 * math.pi * fs / dw))
        sd = W.band_variance_sd(r / (math.pi * fs), dw, k, W.welch_segments(x.size, nper))
        sds.append(sd)
        m0.append(float(np.sum(f.psd[f.fit_mask] - r / (math.pi * fs))) * dw)
        assert f.wave_std_upper ** 2 == pytest.approx(max(m0[-1], 0.0) + W.WAVE_STD_Z * sd, rel=1e-9)
    m0 = np.array(m0)
    assert np.std(m0) == pytest.approx(np.mean(sds), rel=0.12)
    assert abs(np.mean(m0)) < 3.0 * np.mean(sds) / math.sqrt(m0.size)


def test_wave_std_upper_bound_covers_a_wave_motion_below_the_noise():
    """A wave motion of model (4) at 0.3 x the sensor noise (not identifiable): its true std is
    at most the fit's upper bound in at least 95 % of 100 seeds (nominal >= 97.5 %), and the bound
    is informative: median below 0.6 x the noise std (the old cap was 1 x)."""
    fs, noise = 10.0, math.radians(0.2)
    w0, lam = 0.5 * sum(W.sea_state_band("calm", 30.0)), 0.1
    true_std = 0.3 * noise
    sig = true_std / math.sqrt(lam * w0)  # Var(eta_WF) = lambda omega0 sigma^2 (unit intensity)
    cfg = W.IdConfig(sea_state="calm", scale=30.0)
    covered, ups = 0, []
    for seed in range(100):
        y = _sim_wave(w0, lam, sig, fs, 219.0, 1000 + seed)
        x = y + np.random.default_rng(seed).normal(0.0, noise, y.size)
        f = W.identify_dof(x, fs, cfg, "psi", noise_var=noise ** 2)
        assert not f.ok
        covered += f.wave_std_upper >= float(np.std(y))
        ups.append(f.wave_std_upper / noise)
    assert covered >= 95
    assert np.median(ups) < 0.6


def test_loop_config_errors_name_the_parameter():
    with pytest.raises(W.ParameterError, match="wave_id.interval"):
        W.LoopConfig(interval=0.0).validate()
    with pytest.raises(W.ParameterError, match="wave_id.heading_threshold"):
        W.LoopConfig(heading_threshold=-1.0).validate()
    with pytest.raises(W.ParameterError, match="wave_id.retry"):
        W.LoopConfig(retry=-1.0).validate()
    with pytest.raises(W.ParameterError, match="wave_id.min_snr"):
        W.IdConfig(min_snr=-1.0).validate()
    assert W.LoopConfig().retry_time == pytest.approx(60.0 / math.sqrt(30.0))
    assert W.LoopConfig(id=W.IdConfig(scale=1.0)).retry_time == pytest.approx(60.0)


def test_class_prior_is_the_mid_band_jonswap_sea():
    """Independent of wave_id: Table 1's band centres and the JONSWAP peak (5/16) Hs^2/w0
    e^-5/4 gamma (1 - 0.287 ln gamma) (DNV-RP-C205), Froude-scaled."""
    for sea, (w_lo, w_hi), (h_lo, h_hi) in (("calm", (1.11, 1.8), (0.0, 0.1)),
                                              ("moderate", (0.74, 1.11), (0.1, 1.69)),
                                              ("high", (0.53, 0.74), (1.69, 6.0))):
        for lam in (1.0, 30.0):
            w0 = 0.5 * (w_lo + w_hi) * math.sqrt(lam)
            hs = 0.5 * (h_lo + h_hi) / lam
            smax = 5 / 16 * hs ** 2 / w0 * math.exp(-1.25) * 3.3 * (1 - 0.287 * math.log(3.3))
            assert W.class_prior(sea, lam) == pytest.approx((w0, math.sqrt(smax)), rel=1e-12)
    with pytest.raises(W.ParameterError, match="sea_state"):
        W.class_prior("any")


# ----------------------------------------------------------------- through FMI
def test_fmu_identifies_within_minutes_and_state_round_trip(fmu_dir):
    path = fmu_dir / "mr_ekf.fmu"
    w_true, lam, sig = 5.2, 0.1, 0.02  # model scale; filter convention sigma (unit intensity)
    y = _sim_wave(w_true, lam, sig, 10.0, 200.0, 1)
    need = W.IdConfig(sea_state="moderate").min_record  # s
    params = {"wave_id.enabled": True, "wave_id.interval": 80.0, "wave_id.window": 80.0,
              "wave_id.sea_state": 2, "wave.omega0.n": 0.7 * w_true, "R.n": 1e-8}
    with Fmu(path, params=params) as f:
        def drive(k0, k1):
            for k in range(k0, k1):
                f.set("eta_m.n", y[k])
                f.set("pos.count", k + 1)
                f.set("head.count", k + 1)
                f.step(0.1)
        k_before = int(need * 10) - 5
        drive(0, k_before)
        assert f.get("wave_id.runs") == 0 and f.get("wave_id.omega0.n") == pytest.approx(0.7 * w_true)
        assert f.get("wave_id.status.n") == W.STATUS_PRIOR
        s = f.fmu.getFMUstate()
        t0 = f.t
        drive(k_before, 900)
        assert f.get("wave_id.runs") >= 1, f.messages
        w_id = f.get("wave_id.omega0.n")
        assert abs(w_id / w_true - 1) < 0.10
        assert f.get("wave.omega0.n") == w_id  # the tunable parameter shows the model in use
        assert f.get("wave_id.status.n") == W.STATUS_IDENTIFIED
        # the wave motion std sqrt(lambda w0) sig against the 1e-4 m noise
        assert f.get("wave_id.snr.n") == pytest.approx(math.sqrt(lam * w_true) * sig / 1e-4, rel=0.3)
        # e and psi carry no motion at all (held at 0): not identifiable
        assert f.get("wave_id.status.e") == W.STATUS_NOT_IDENTIFIABLE
        first = [f.get(n) for n in ("eta_hat.n", "eta_wf_hat.n", "wave_id.sigma.n", "P.trace", "wave_id.snr.n")]
        f.fmu.setFMUstate(s)
        f.t = t0
        drive(k_before, 900)
        assert [f.get(n) for n in ("eta_hat.n", "eta_wf_hat.n", "wave_id.sigma.n", "P.trace",
                                   "wave_id.snr.n")] == first
        assert any("wave_id" in m and "identified" in m for m in f.messages)
        f.fmu.freeFMUstate(s)


def test_fmu_class_prior(fmu_dir):
    """wave_id.prior = 1: the initial model is the class's (omega0 in n, e, psi; sigma in n, e in
    the filter's unit-intensity convention, sigma_Fossen sqrt(pi)); psi's sigma and every lambda
    are the parameters'; without a class the configuration is refused naming the parameter."""
    path = fmu_dir / "mr_ekf.fmu"
    w0, sig = W.class_prior("high", 30.0)
    with Fmu(path, params={"wave_id.enabled": True, "wave_id.sea_state": 3, "wave_id.prior": 1,
                           "wave.sigma.psi": 0.02, "wave.lambda.e": 0.2}) as f:
        assert [f.get(f"wave_id.omega0.{d}") for d in ("n", "e", "psi")] == pytest.approx([w0] * 3, rel=1e-12)
        assert f.get("wave_id.sigma.n") == pytest.approx(sig * math.sqrt(math.pi), rel=1e-12)
        assert f.get("wave_id.sigma.psi") == 0.02 and f.get("wave_id.lambda.e") == 0.2
        f.step(0.1)
        assert f.get("wave.omega0.n") == pytest.approx(w0, rel=1e-12)  # kept by the tunable check
        assert f.get("wave_id.omega0.n") == pytest.approx(w0, rel=1e-12)
    f = Fmu(path, params={"wave_id.enabled": True, "wave_id.sea_state": 0, "wave_id.prior": 1}, init=False)
    try:
        assert_config_refused(f, "wave_id.prior")
    finally:
        f.close()


def test_paper_system_identifies_a_high_sea_within_ten_minutes(system_dir, tmp_path):
    """End to end: the paper system (Case 2's .ssd, three FMUs, DTVSC in closed loop) in Table 1's
    high sea at mid-band (Hs 3.85 m, omega0 0.635 rad/s full scale), bow-quartering (150 deg),
    1 mm fixes and the default 0.2 deg heading noise, so that every DOF's wave motion is above
    3x its sensor noise (from the analytic response spectra: checked below); the filter's
    omega0 starts 30 % below the sea's peak, wave_id on; seeds 1-3, 10 min full scale. The first
    identification runs at 25 periods of the band's lower edge; by 10 min full scale every DOF
    is identified with omega0 within 10 % of the peak of its analytic response spectrum (the
    vessel holds psi ~ 0, so beta_r = 150 deg); status outputs and the run folder's log agree."""
    from fmus.vessel_plant import waves as waves_mod
    from master.studies.runner import run_scenario
    from master.studies.timeseries import read_timeseries
    from master.system.scenario import load_scenario
    sc = load_scenario("case2")
    sea = {"sea.Hs": 3.845, "sea.omega0": 0.635, "sea.dir": math.radians(150.0)}
    pl = plant_mod.VesselPlant({**sea, "pos.std": POS_STD})
    truth = plant_reference(pl)
    w = np.linspace(0.5 * pl.w0, 3 * pl.w0, 4001)
    spectra = waves_mod.response_spectra(w, pl.hs, pl.w0, 3.3, pl.beta, pl.rao, *pl.hull)
    noise = (POS_STD, POS_STD, pl.params["head.std"])
    assert all(math.sqrt(np.trapezoid(S, w)) > 3 * r for S, r in zip(spectra, noise))
    w_start = 0.7 * pl.w0
    ekf = {"wave_id.enabled": True, "wave_id.sea_state": 3, "R.n": POS_STD ** 2, "R.e": POS_STD ** 2}
    ekf.update({f"wave.omega0.{k}": w_start for k in ("n", "e", "psi")})
    need = W.IdConfig(sea_state="high").min_record
    for seed in (1, 2, 3):
        out = tmp_path / f"high_{seed}"
        s = run_scenario(sc, out, fmu_dir=system_dir, stop_time=math.ceil(TEN_MIN) + 1.0, plots=False, seed=seed,
                         parameters={"ekf": ekf, "plant": {**sea, "pos.std": POS_STD}})
        assert s["error"] is None
        ts = read_timeseries(out / "timeseries.csv")
        runs = ts["ekf.wave_id.runs"]
        log = (out / "fmu_log.txt").read_text()
        # the record starts at t = 0, or again where the start-up yaw transient of the cold system in
        # this sea (up to 11 deg in seed 3) trips the 10 deg heading trigger
        restarts = [float(m) for m in re.findall(r"t=([0-9.]+) s: heading changed", log)]
        t_first = ts["time"][int(np.argmax(runs >= 1))]
        assert t_first == pytest.approx(max([0.0] + [t for t in restarts if t < t_first]) + need, abs=0.2)
        settled = ts["time"] > 30.0
        assert np.max(np.abs(ts["plant.eta_lf.psi"][settled])) < math.radians(10)  # beta_r stays ~150 deg
        at = ts["time"] <= TEN_MIN
        for j, d in enumerate(("n", "e", "psi")):
            st = ts[f"ekf.wave_id.status.{d}"][at][-1]
            w_id = ts[f"ekf.wave_id.omega0.{d}"][at][-1]
            assert st == W.STATUS_IDENTIFIED, (seed, d, st)
            assert abs(w_id / truth[j][0] - 1) <= 0.10, (seed, d, w_id, truth[j][0])
            assert f"wave model {d} identified" in log
            assert ts[f"ekf.wave_id.snr.{d}"][at][-1] > 3.0
