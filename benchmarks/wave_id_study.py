"""Wave-model identification study: the Case 2 loop, shared by the benchmark
(benchmarks/bench_wave_id.py) and the in-loop tests (tests/test_wave_id_loop.py), so both
measure the same thing. The truth generators it uses are the shared test helpers
(tests/helpers.py), written independently of :mod:`fmus.mr_ekf.wave_id`.

* The in-loop Case 2 run (:func:`run_case2`): the in-process plant
  (fmus.vessel_plant, JONSWAP harmonic waves) and three MR-EKFs (correctly
  tuned, re-identified, mistuned 30 % low in omega0), open loop, with the
  plant's second-order drift and bias walk off so the sea seen by the sensors
  is stationary; position fixes 5 Hz with 1 mm noise (``POS_STD``).
  The correctly tuned filter uses the 2nd-order approximation of the plant's
  *analytic* response spectra (``waves.response_spectra``).

Units: rad/s, m, s; model scale (Froude 1:30) unless named full scale.
"""
from __future__ import annotations

import math

import numpy as np

from fmus.mr_ekf import wave_id as W
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from fmus.vessel_plant import model as plant_mod
from fmus.vessel_plant import waves as waves_mod
from tests.helpers import fossen_grid

H = 0.1  # s, filter and loop step of the Case 2 loop
POS_STD = 1e-3  # m, position-fix noise of the Case 2 loop (optical tracking as in MCLab)


# ----------------------------------------------------------------- the Case 2 loop
def plant_reference(pl):
    """Fossen's approximation of each analytic response spectrum (the vessel holds psi = 0,
    so the body frame is {n} and beta_r = beta)."""
    w0 = pl.w0
    w = np.linspace(pl.params["wave.band_lo"] * w0, pl.params["wave.band_hi"] * w0, 20001)
    spectra = waves_mod.response_spectra(w, pl.hs, w0, pl.params["sea.gamma"], pl.beta, pl.rao, *pl.hull)
    return [fossen_grid(w, S) for S in spectra]


def make_plant(seed, pos_std=POS_STD):
    # bow-quartering (150 deg) as the study was designed, so every DOF has wave motion to identify;
    # the plant's default now runs the waves along the tank (head seas at psi = 0)
    return plant_mod.VesselPlant({"seed": seed, "pos.std": pos_std, "drift.enable": False,
                                  "bias.enable": False, "sea.Hs": 1.0, "sea.omega0": 0.9,
                                  "sea.dir": math.radians(150.0)})


def band_power(x, w0):
    om, G = W.welch_psd_rad(np.asarray(x) - np.mean(x), 1.0 / H, 256)
    m = (om > 0.5 * w0) & (om < 2.0 * w0)
    return float(np.trapezoid(G[m], om[m]))


def run_case2(seed):
    """Plant + three filters (tuned, re-identified, mistuned) over two windows."""
    pl = make_plant(seed=seed)
    refs = plant_reference(pl)
    w_true = np.array([r[0] for r in refs])
    lam_true = np.array([r[1] for r in refs])
    sig_true = np.array([W.sigma_for_intensity(r[2], 1.0) for r in refs])  # filter: unit-intensity w_w
    R = dict(r_pos=np.full(2, POS_STD ** 2), r_psi=pl.params["head.std"] ** 2)
    good = MrEkf(EkfParams(omega0=w_true, lam=lam_true, sigma=sig_true, **R))
    off = dict(omega0=0.7 * w_true, lam=np.full(3, 0.1), sigma=sig_true, **R)  # omega0 30 % low
    idf, bad = MrEkf(EkfParams(**off)), MrEkf(EkfParams(**off))
    wid = W.WaveIdentifier(W.LoopConfig(), noise_var={"n": R["r_pos"][0], "e": R["r_pos"][1], "psi": R["r_psi"]})
    T = 2 * W.INTERVAL_DEFAULT + 1.0
    lp = lh = 0
    rec, jumps = [], None
    t_id = None
    for _ in range(int(T / H)):
        d = pl.output_dict()
        t = pl.t
        em = [d["eta_m.n"], d["eta_m.e"], d["eta_m.psi"]]
        pc, hc = d["pos.count"], d["head.count"]
        before = (idf.x.copy(), idf.P.copy())
        fits = wid.step(t, em, pc != lp, hc != lh, idf)
        if fits is not None and t_id is None:
            t_id = t
            jumps = (before, (idf.x.copy(), idf.P.copy()), dict(fits), idf.omega0.copy())
        lp, lh = pc, hc
        for f in (good, idf, bad):
            f.step(em, pc, hc, [0.0] * 3, [0.0] * 3)
        rec.append([t] + good.eta_hat.tolist() + idf.eta_hat.tolist() + bad.eta_hat.tolist())
        pl.step(H)
    return dict(rec=np.array(rec), t_id=t_id, jumps=jumps, w_true=w_true, wid=wid, w0=pl.w0)


def wave_content_db(r):
    """Per DOF, the wave-band power of eta_hat over the window after the first
    identification, against the correctly tuned filter: (re-identified dB, mistuned dB)."""
    rec = r["rec"]
    sel = rec[:, 0] >= r["t_id"] + 5.0
    out = []
    for j in range(3):
        p_good, p_id, p_bad = (band_power(rec[sel, 1 + 3 * k + j], r["w0"]) for k in range(3))
        out.append((10 * math.log10(p_id / p_good), 10 * math.log10(p_bad / p_good)))
    return out
