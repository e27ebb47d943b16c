"""The NIS figures of benchmarks.bench_turns: one NIS per new sample, and the chi-square band of
their mean (its arithmetic against the Gamma distribution of a mean of chi-square values, and
its coverage on seeded chi-square samples)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats as ss

from benchmarks.bench_turns import turn_figures


def _record(nis_pos, nis_head, every_pos=2):
    """A synthetic record at 10 ticks/s: a new heading sample every tick, a new position fix every
    ``every_pos`` ticks (the gate statistic held in between, as the filter's output is)."""
    n = len(nis_head)
    t = np.arange(n) * 0.1
    pos_new = np.arange(n) % every_pos == 0
    pos_cnt = np.cumsum(pos_new)
    ip = np.clip(pos_cnt - 1, 0, len(nis_pos) - 1)
    z = np.zeros(n)
    return {"t": t, "ekf.pos.rejected": z, "ekf.head.rejected": z, "ekf.gate.reacquired": z,
            "ekf.pos.updates": pos_cnt.astype(float), "ekf.head.updates": np.arange(1, n + 1, dtype=float),
            "ekf.nis.pos": np.asarray(nis_pos)[ip], "ekf.nis.head": np.asarray(nis_head),
            "ekf.eta_hat.psi": z, "plant.eta_lf.psi": z, "plant.eta.psi": z, "ctrl.eta_ref.psi": z}


def test_one_nis_per_new_sample_and_the_band_is_the_gamma_of_a_chi_square_mean():
    rng = np.random.default_rng(3)
    head = rng.chisquare(1, 2000)
    pos = rng.chisquare(2, 1000)
    r = turn_figures(_record(pos, head), 0.0, 1e9)
    # the samples at the first tick come before the first difference of the counters: not counted
    assert r["nis.head.n"] == 1999 and r["nis.head"] == pytest.approx(head[1:].mean(), rel=1e-12)
    assert r["nis.pos.n"] == 999
    assert r["nis.pos"] == pytest.approx(pos[1:].mean(), rel=1e-12)
    for ch, k in (("pos", 2), ("head", 1)):
        n = r[f"nis.{ch}.n"]
        # mean of n chi2(k) values: Gamma(shape k n / 2, scale 2 / n)
        lo, hi = ss.gamma.ppf([0.025, 0.975], k * n / 2.0, scale=2.0 / n)
        assert r[f"nis.{ch}.band"] == pytest.approx((lo, hi), rel=1e-9)


def test_the_band_covers_the_mean_of_consistent_nis_95_percent_of_the_time():
    """400 seeded sets of 1500 independent chi2(1) values (a consistent filter's heading NIS over
    150 s): the mean lies in the band 95 % +- 3 % (3 binomial sd at 400) of the time."""
    inside = 0
    for seed in range(400):
        head = np.random.default_rng(seed).chisquare(1, 1500)
        r = turn_figures(_record(np.ones(750), head), 0.0, 1e9)
        lo, hi = r["nis.head.band"]
        inside += lo <= r["nis.head"] <= hi
    assert 0.92 <= inside / 400 <= 0.98


def test_thrust_figures_find_the_tick_by_which_the_filters_actuator_model_lags_the_plant():
    """--thrust: a plant that delivers at t what the filter's model has at t + 0.05 s (known at the
    filter's instants, every 0.1 s) matches exactly at that shift and not at the same instant."""
    from benchmarks.bench_turns import thrust_lines

    t = np.round(np.arange(1, 400) * 0.05, 10)
    t_model = np.ceil(t / 0.1 - 1e-9) * 0.1
    n_pl = np.sin(t)
    n_ek = np.sin(t_model - 0.05)  # the model at t_m is the plant's at t_m - 0.05 s
    line = thrust_lines(np.c_[t, n_pl, n_ek, t_model], 1.0, 19.0)[0]
    same, later = line.split("; ")[1:]
    assert "0.05 s later" in later
    rms_later = float(later.split("RMS ")[1].split(" ")[0])
    rms_same = float(same.split("RMS ")[1].split(" ")[0])
    assert rms_later < 1e-12
    k = (t > 1.0) & (t <= 19.0) & (np.abs(t_model - t) < 1e-8)
    assert rms_same == pytest.approx(np.sqrt(np.mean((np.sin(t[k]) - np.sin(t[k] - 0.05)) ** 2)), rel=1e-2)
