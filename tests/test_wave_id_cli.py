"""`dpcosim identify timeseries.csv`: offline identification from a recorded CSV."""
from __future__ import annotations

import json

import numpy as np
import pytest

from master import cli
from tests.helpers import SQ30, fossen_reference, gen_jonswap


def _write_csv(path, t, n, e, psi, pos_count, head_count):
    with open(path, "w") as f:
        f.write("time,plant.eta_m.n,plant.eta_m.e,plant.eta_m.psi,plant.pos.count,plant.head.count,ctrl.eta_ref.n\n")
        for row in zip(t, n, e, psi, pos_count, head_count):
            f.write(",".join(repr(float(v)) for v in row[:4]) + f",{int(row[4])},{int(row[5])},0.0\n")


def _held_recording(tmp_path, seed=1, white=False):
    """A master-like recording at 20 Hz (0.05 s base step) of eta_m held between sensor
    samples: positions at 5 Hz, heading at 10 Hz (held values repeat)."""
    w0, Hs, T = 0.9 * SQ30, 1.0 / 30, 3 * 1200 / SQ30
    fs_rec = 20.0
    if white:
        rng = np.random.default_rng(seed)
        n5 = 1e-3 * rng.standard_normal(int(T * 5))
        e5 = 1e-3 * rng.standard_normal(int(T * 5))
        p10 = 1e-3 * rng.standard_normal(int(T * 10))
    else:
        n5 = gen_jonswap(Hs, w0, 5.0, T, seed, 0.5e-3, gain=0.8)
        e5 = gen_jonswap(Hs, w0, 5.0, T, seed + 1, 0.5e-3, gain=0.5)
        p10 = gen_jonswap(Hs, w0, 10.0, T, seed + 2, 1e-4, gain=0.3)
    t = np.arange(int(T * fs_rec)) / fs_rec
    kp = np.minimum((t * 5.0 + 1e-9).astype(int), n5.size - 1)
    kh = np.minimum((t * 10.0 + 1e-9).astype(int), p10.size - 1)
    path = tmp_path / "timeseries.csv"
    _write_csv(path, t, n5[kp], e5[kp], p10[kh], kp + 1, kh + 1)
    return path, (w0, Hs)


def test_identify_command_on_a_held_recording(tmp_path, capsys):
    path, (w0, Hs) = _held_recording(tmp_path)
    out = tmp_path / "out"
    rc = cli.main(["identify", str(path), "--out", str(out), "--sea-state", "moderate"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "omega0 =" in text and "+-" in text and "Q_w" in text
    assert (out / "wave_id_psd.png").stat().st_size > 10_000
    res = json.loads((out / "wave_id.json").read_text())
    for d, g in (("n", 0.8), ("e", 0.5), ("psi", 0.3)):
        ref = fossen_reference(Hs, w0, gain=g)
        r = res[d]
        assert r["ok"], r["reason"]
        assert abs(r["omega0"] / ref[0] - 1) <= 0.05
        assert abs(r["lam"] / ref[1] - 1) <= 0.25
        assert abs(r["sigma"] / ref[2] - 1) <= 0.15
        # the counters were used: sampling rate of the sensor, not of the recording
        assert r["fs"] == pytest.approx(10.0 if d == "psi" else 5.0)


def test_identify_command_refuses_white_noise(tmp_path, capsys):
    path, _ = _held_recording(tmp_path, white=True)
    rc = cli.main(["identify", str(path), "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert rc == 1
    assert text.count("NOT IDENTIFIABLE: no clear peak") == 3


def test_identify_command_bad_columns(tmp_path, capsys):
    path, _ = _held_recording(tmp_path, white=True)
    assert cli.main(["identify", str(path), "--columns", "time,nope,,"]) == 2
    assert "nope" in capsys.readouterr().out
