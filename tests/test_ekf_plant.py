"""MR-EKF against the project's plant model (fmus/vessel_plant) in the mode that
matches the filter's model: linear damping (nonlinear=false), the paper's linear wave model
(4) (wave.mode=2, same omega0/lambda/sigma defaults), random-walk bias (3), no drift, no
current, instantaneous thrusters. The plant has no force noise and no thruster disturbance,
so the filter is configured with Q_nu = 0 and Q_d = 0 (exact model). In-process, no FMI.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats as ss

from fmus.common.geometry import thruster_matrix, wrap_angle
from fmus.common.vessel import VesselParams
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from fmus.vessel_plant import model as plant_mod

ALPHA = np.array([0.6, -0.6, math.pi / 2])
T_END = 600.0
SETTLE = 60.0


@pytest.fixture(scope="module")
def plant_run():
    plant = plant_mod.VesselPlant({
        "nonlinear": False, "wave.mode": 2, "drift.enable": False, "bias.enable": True,
        "thr.T": 0.0, "thr.slew": 1000.0, "seed": 7,
    })
    pq = [plant.params[f"bias.q.{k}"] for k in ("n", "e", "psi")]
    p = EkfParams(q_b=np.array(pq), q_d=0.0, q_nu=np.zeros(3),
                  omega0=np.array([plant.params[f"wf_lin.omega0.{k}"] for k in ("n", "e", "psi")]),
                  lam=np.array([plant.params[f"wf_lin.lambda.{k}"] for k in ("n", "e", "psi")]),
                  sigma=np.array([plant.params[f"wf_lin.sigma.{k}"] for k in ("n", "e", "psi")]),
                  r_pos=np.full(2, plant.params["pos.std"] ** 2), r_psi=plant.params["head.std"] ** 2,
                  p0_eta=np.array([1e-4, 1e-4, 1e-4]), p0_nu=np.full(3, 1e-6), p0_b=np.full(3, 1e-4),
                  p0_d=1e-8, nonlinear=False, thr_T=0.0, thr_slew=1000.0)  # the plant's linear mode, its thrusters
    f = MrEkf(p)
    v = VesselParams()
    T = thruster_matrix(ALPHA, v.x, v.y)
    Tp = np.linalg.pinv(T)
    out = plant.output_dict()
    rec = {"nees": [], "nis": [], "dof": [], "t": []}
    idx = np.r_[[1, 3, 5], 6:12, f.i_nu:f.i_nu + 3]  # eta_WF, eta_LF, b, nu_LF: what the plant reports
    n = int(round(T_END / p.Ts))
    for k in range(n):
        eta_m = [out["eta_m.n"], out["eta_m.e"], out["eta_m.psi"]]
        lf = np.array([out[f"eta_lf.{d}"] for d in ("n", "e", "psi")])
        nu = np.array([out[f"nu.{d}"] for d in ("u", "v", "r")])
        c, s = math.cos(lf[2]), math.sin(lf[2])
        eb = np.array([c * lf[0] + s * lf[1], -s * lf[0] + c * lf[1], wrap_angle(lf[2])])
        u = np.clip(Tp @ (-eb * [3.0, 5.0, 5.0] - nu * [25.0, 40.0, 20.0]), -v.f_max, v.f_max)
        f.step(eta_m, out["pos.count"], out["head.count"], u, ALPHA)
        rec["nis"].append(f.nis)
        rec["dof"].append(f.nis_dof)
        plant.step(p.Ts, list(u), list(ALPHA))
        out = plant.output_dict()
        truth = np.r_[[out[f"eta_wf.{d}"] for d in ("n", "e", "psi")], [out[f"eta_lf.{d}"] for d in ("n", "e", "psi")],
                      [out[f"b.{d}"] for d in ("n", "e", "psi")], [out[f"nu.{d}"] for d in ("u", "v", "r")]]
        e = truth - f.x[idx]
        e[5] = wrap_angle(float(e[5]))
        rec["nees"].append(float(e @ np.linalg.solve(f.P[np.ix_(idx, idx)], e)))
        rec["t"].append((k + 1) * p.Ts)
    res = {k: np.array(v) for k, v in rec.items()}
    res["counts_seen"] = (eta_m, f.last_pos_count, f.last_head_count)
    res["updates"] = (f.pos_updates, f.head_updates, f.pos_rejected, f.head_rejected)
    return res


def test_nees_on_the_plant_reported_states_within_95pct_bounds(plant_run):
    """Marginal NEES of the 12 states the plant reports (eta_WF, eta_LF, b, nu_LF) ~ chi2(12);
    conservative per-instant bound for the time average (see test_ekf_filter)."""
    k0 = int(SETTLE / 0.1)
    avg = float(plant_run["nees"][k0:].mean())
    lo, hi = ss.chi2.ppf([0.025, 0.975], 12)
    assert lo < avg < hi, (avg, lo, hi)


def test_nis_within_95pct_bounds_on_the_plant(plant_run):
    tot, D = float(plant_run["nis"].sum()), int(plant_run["dof"].sum())
    _, pc, hc = plant_run["counts_seen"]
    # one update per new plant sample (5 Hz / 10 Hz; the plant's counters start at 0)
    assert plant_run["updates"] == (pc, hc, 0, 0)
    assert D == 2 * pc + hc and abs(pc - T_END * 5) <= 1 and abs(hc - T_END * 10) <= 1
    lo, hi = ss.chi2.ppf([0.025, 0.975], D) / D
    assert lo < tot / D < hi, (tot / D, lo, hi)
