"""Sensors of the vessel plant: sample instants, counters, noise, dropout, RNG independence."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.vessel_plant.model import VesselPlant

from tests.helpers import QUIET

# steps that divide 100 s; 0.032 and 0.16 are not multiples of the 0.01 s internal step
STEPS = [0.01, 0.05, 0.1, 0.032, 0.16, 0.25, 1.0]


@pytest.mark.parametrize("h", STEPS)
def test_counts_over_100_s(h):
    """Exactly 500 position and 1000 heading samples in 100 s at 5/10 Hz, whatever h;
    after every step the count is the number of instants k/f_s passed."""
    p = VesselPlant(QUIET)
    n = int(round(100.0 / h))
    for i in range(1, n + 1):
        p.step(h, [1.0, 1.0, 0.0])
        o = p.output_dict()
        t = i * h
        assert o["pos.count"] == math.floor(t * 5 + 1e-6)
        assert o["head.count"] == math.floor(t * 10 + 1e-6)
    assert (o["pos.count"], o["head.count"]) == (500, 1000)


def test_sample_is_truth_at_sample_instant():
    """With zero noise the held sample equals the true eta at t_k = k/f_s, also when t_k lies
    inside a communication step (h = 0.5 s vs h = 0.2 s, which ends at t_k)."""
    prm = {"pos.std": 0.0, "head.std": 0.0, "seed": 2}
    a, b = VesselPlant(prm), VesselPlant(prm)
    cmd = dict(thrust_cmd=[6.0, 3.0, 2.0], alpha_cmd=[0.3, 0.0, 1.2])
    truth = {}
    for i in range(1, 51):  # b: 10 s in 0.2 s steps, record truth at every 0.2 s
        b.step(0.2, **cmd)
        o = b.output_dict()
        truth[i] = o
    for i in range(1, 21):  # a: 10 s in 0.5 s steps; last pos sample at 0.4 + 0.5 (i-1)... = k/5
        a.step(0.5, **cmd)
        o = a.output_dict()
        k = math.floor(0.5 * i * 5 + 1e-9)  # last position sample index
        assert o["pos.count"] == k
        assert [o["eta_m.n"], o["eta_m.e"]] == pytest.approx([truth[k]["eta.n"], truth[k]["eta.e"]], abs=1e-12)
        if i % 2 == 0:  # the last heading sample is at t = 0.5 i, a 0.2 s point for even i
            assert o["eta_m.psi"] == pytest.approx(truth[round(2.5 * i)]["eta.psi"], abs=1e-12)


def test_noise_std_and_independence():
    """Noise std within 10 % of pos.std / head.std; north and east uncorrelated; zero mean."""
    p = VesselPlant({**QUIET, "pos.std": 0.02, "head.std": 0.004, "seed": 11})
    n_, e_, h_ = [], [], []
    last = (0, 0)
    for _ in range(10000):  # 1000 s
        p.step(0.1)
        o = p.output_dict()
        if o["pos.count"] != last[0]:
            n_.append(o["eta_m.n"] - o["eta.n"])
            e_.append(o["eta_m.e"] - o["eta.e"])
        if o["head.count"] != last[1]:
            h_.append(o["eta_m.psi"] - o["eta.psi"])
        last = (o["pos.count"], o["head.count"])
    n_, e_, h_ = map(np.array, (n_, e_, h_))
    assert len(n_) == 5000 and len(h_) == 10000
    assert n_.std() == pytest.approx(0.02, rel=0.10)
    assert e_.std() == pytest.approx(0.02, rel=0.10)
    assert h_.std() == pytest.approx(0.004, rel=0.10)
    assert abs(np.corrcoef(n_, e_)[0, 1]) < 0.1
    assert abs(n_.mean()) < 4 * 0.02 / math.sqrt(5000)


def test_rng_stream_independent_of_step_cutting():
    """The same seed gives the same sample sequence for h = 0.05 and an off-grid h = 0.13."""
    def samples(h, t_end=13.0):
        p = VesselPlant({"seed": 9, "dt": 0.01})  # partial steps at off-grid ends then differ < 1e-11
        seq, last = {}, 0
        for _ in range(int(round(t_end / h))):
            p.step(h, [4.0, 4.0, 1.0], [0.0, 0.0, 0.5])
            o = p.output_dict()
            if o["pos.count"] != last:
                seq[o["pos.count"]] = (o["eta_m.n"], o["eta_m.e"])
                last = o["pos.count"]
        return seq

    a, b = samples(0.05), samples(0.13)
    common = sorted(set(a) & set(b))
    assert len(common) > 20
    for k in common:
        assert a[k] == pytest.approx(b[k], abs=1e-9)
    p1, p2 = VesselPlant({"seed": 1}), VesselPlant({"seed": 2})
    p1.step(0.2)
    p2.step(0.2)
    assert p1.output_dict()["eta_m.n"] != p2.output_dict()["eta_m.n"]


def test_dropout_and_offset():
    """Dropout: no new samples, value held; offset: added to delivered position fixes."""
    p = VesselPlant({**QUIET, "pos.std": 0.0, "head.std": 0.0})
    p.step(1.0)
    o = p.output_dict()
    assert (o["pos.count"], o["head.count"]) == (5, 10)
    for _ in range(10):
        p.step(0.1, [5.0, 5.0, 0.0], pos_dropout=True, head_dropout=True)
    o2 = p.output_dict()
    assert (o2["pos.count"], o2["head.count"]) == (5, 10)
    assert (o2["eta_m.n"], o2["eta_m.psi"]) == (o["eta_m.n"], o["eta_m.psi"])
    assert o2["eta.n"] != o["eta.n"]
    p.step(0.2, [5.0, 5.0, 0.0], pos_offset=(1.5, -2.0))
    o3 = p.output_dict()
    assert (o3["pos.count"], o3["head.count"]) == (6, 12)
    assert o3["eta_m.n"] == pytest.approx(o3["eta.n"] + 1.5, abs=1e-12)
    assert o3["eta_m.e"] == pytest.approx(o3["eta.e"] - 2.0, abs=1e-12)


def test_heading_measurement_is_wrapped():
    p = VesselPlant({**QUIET, "eta0.psi": math.pi - 1e-4, "head.std": 0.01, "nu0.r": 0.0})
    vals = []
    for _ in range(50):
        p.step(0.1)
        vals.append(p.output_dict()["eta_m.psi"])
    assert all(-math.pi < v <= math.pi for v in vals)
    assert min(vals) < 0 < max(vals)  # noise crosses the +-pi seam


def test_no_time_drift_over_2000_s():
    """20 000 steps of 0.1 s end exactly at 2000 s on the grid, with exactly 10 000 and
    20 000 samples (a float accumulator 0.1+0.1+... would be off by ~1e-10 s)."""
    p = VesselPlant({**QUIET, "nonlinear": False, "dt": 0.1})
    acc = 0.0
    for _ in range(20000):
        p.step(0.1)
        acc += 0.1
    assert acc != 2000.0  # the naive accumulator drifts ...
    assert p.t == 2000.0 and p.j == 20000  # ... the plant's grid time does not
    o = p.output_dict()
    assert (o["pos.count"], o["head.count"]) == (10000, 20000)
