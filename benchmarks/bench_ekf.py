"""Cost of one MR-EKF filter step (Ts = 0.1 s, 18 states), in-process and through FMI (fmpy).
Prints figures; asserts nothing (the machine is shared: read the median, not the mean).

    .venv/bin/python -m benchmarks.bench_ekf [--steps 3000] [--repeat 5] [--quality]

Cases (position at 5 Hz, heading at 10 Hz is the default sensor mix):
* predict only (no new sample);
* heading update + predict (1 row);
* position + heading update + predict (3 rows);
* the default mix (alternating the two above);
* the pieces: one prediction (kernels.predict: the Van Loan matrix, its exponential and the
  propagation of P), the exponential alone (kernels.expm_vl_rows, 26 x 26), and
  scipy.linalg.expm of the same matrix for comparison;
* one FMI cycle: set the inputs that change (eta_m, counters, 3 thrusts), doStep, get
  eta_hat and nu_hat (8 values), through fmpy.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from fmus.mr_ekf import kernels as K  # noqa: E402
from fmus.mr_ekf.ekf import MrEkf  # noqa: E402
from master.system.build import build_fmu  # noqa: E402
from tests.helpers import Fmu  # noqa: E402

ALPHA = np.array([0.3, -0.3, 1.5])
U = np.array([2.0, 2.0, -1.0])


def _time(fn, n, repeat):
    """(median wall, min wall, median CPU) microseconds per call. CPU time (process_time)
    is less disturbed by the other jobs on a shared machine than wall time."""
    per, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(n)
        per.append((time.perf_counter() - t0) / n * 1e6)
        cpu.append((time.process_time() - c0) / n * 1e6)
    return statistics.median(per), min(per), statistics.median(cpu)


def in_process(n, repeat):
    f = MrEkf()
    st = {"k": 0}

    def run(kind):
        def go(n):
            k = st["k"]
            for i in range(n):
                k += 1
                if kind == "pred":
                    pc, hc = f.last_pos_count, f.last_head_count
                elif kind == "head":
                    pc, hc = f.last_pos_count, k
                elif kind == "both":
                    pc, hc = k, k
                else:  # mix: pos every 2nd step, heading every step
                    pc, hc = f.last_pos_count + k % 2, k
                f.step([0.01, -0.01, 0.001], pc, hc, U, ALPHA)
            st["k"] = k
        return go

    res = {}
    for kind, label in (("pred", "predict only"), ("head", "heading update + predict"),
                        ("both", "position + heading update + predict"), ("mix", "default mix (pos 5 Hz, head 10 Hz)")):
        res[label] = _time(run(kind), n, repeat)
    x, P = f.x.copy(), f.P.copy()
    fl = np.zeros(3, bool)
    md = f._model[0] if f._jit else f._model.view(np.recarray)[0]
    kern = (lambda fn: fn) if f._jit else (lambda fn: fn.py_func)
    T = kern(K.thrust_matrix)(md, ALPHA, fl)
    W = kern(K.van_loan_matrix)(md, x, T, U, fl)
    # the pieces on arrays of a compiled caller's kind (a Python call of a compiled kernel that
    # takes a record element pays for its boxing, which the step does not)
    predict, expm = kern(K.predict), kern(K.expm_vl_rows)
    res["  of which predict (Van Loan matrix, expm, P propagation)"] = _time(
        lambda n: [predict(md, x, P, T, U, fl) for _ in range(n)], n, repeat)
    res["  of which expm_vl_rows(26x26)"] = _time(lambda n: [expm(W, 13) for _ in range(n)], n, repeat)
    res["  (scipy.linalg.expm(26x26), for comparison)"] = _time(lambda n: [sla.expm(W) for _ in range(n)], n, repeat)
    return res


def through_fmi(n, repeat):
    out = Path(tempfile.mkdtemp(prefix="bench_ekf_"))
    path = build_fmu("mr_ekf", out)
    res = {}
    with Fmu(path) as f:
        vr = {name: f.vr(name) for name in ("eta_m.n", "eta_m.e", "eta_m.psi", "thrust_cmd[1]", "thrust_cmd[2]",
                                             "thrust_cmd[3]", "pos.count", "head.count")}
        outs = [f.vr(x) for x in ("eta_hat.n", "eta_hat.e", "eta_hat.psi", "nu_hat.u", "nu_hat.v", "nu_hat.r",
                                  "P.trace", "nis")]
        reals = [vr[k] for k in ("eta_m.n", "eta_m.e", "eta_m.psi", "thrust_cmd[1]", "thrust_cmd[2]", "thrust_cmd[3]")]
        ints = [vr["pos.count"], vr["head.count"]]
        st = {"k": 0}

        def go(n):
            k = st["k"]
            fmu = f.fmu
            for i in range(n):
                k += 1
                fmu.setReal(reals, [0.01, -0.01, 0.001, 2.0, 2.0, -1.0])
                fmu.setInteger(ints, [k // 2, k])
                fmu.doStep(currentCommunicationPoint=f.t, communicationStepSize=0.1)
                f.t += 0.1
                fmu.getReal(outs)
            st["k"] = k

        res["FMI cycle (set 6 reals + 2 ints, doStep, get 8), default mix"] = _time(go, n, repeat)
    return res


def quality():
    """Filter-quality figures quoted in docs/fmus/mr_ekf_model.md (same truth simulator and
    seeds as tests/test_ekf_filter.py)."""
    import math

    import scipy.signal as sig
    import scipy.stats as ss

    from fmus.mr_ekf.ekf import EkfParams
    from tests.helpers import run_ekf_truth as run

    p = EkfParams()
    r = run(p, 600.0, runs=3, seed=11, record_every=2)
    n = r["err"].shape[2]
    lo, hi = ss.chi2.ppf([0.025, 0.975], 3 * n) / 3
    print(f"consistency, 600 s x 3 runs: mean NEES {r['nees'].mean():.2f} (n = {n}, 95 % bounds {lo:.2f}..{hi:.2f})")
    D = int(r["nis_dof"].sum())
    lo, hi = ss.chi2.ppf([0.025, 0.975], D) / D
    print(f"  NIS per dof {r['nis'].sum() / D:.4f} (95 % bounds {lo:.4f}..{hi:.4f}, {D} dof)")
    k0 = 300
    for j, d in enumerate(("n", "e", "psi")):
        em, eh = r["eta_m"][k0:, 0, j], r["eta_hat"][k0:, 0, j]
        if j == 2:
            em, eh = np.unwrap(em), np.unwrap(eh)
        f0 = p.omega0[j] / (2 * math.pi)
        pm = np.interp(f0, *sig.welch(em, fs=5.0, nperseg=512, detrend="linear"))
        ph = np.interp(f0, *sig.welch(eh, fs=5.0, nperseg=512, detrend="linear"))
        e_hat = r["err"][k0:, :, 6 + j]
        e_raw = r["eta_m"][k0:, :, j] - r["eta_lf_m"][k0:, :, j]
        if j == 2:
            e_raw = (e_raw + math.pi) % (2 * math.pi) - math.pi
        print(f"  {d}: PSD(eta_m)/PSD(eta_hat) at omega0 {10 * math.log10(pm / ph):.1f} dB; RMS(eta_hat - eta_LF) "
              f"{math.sqrt((e_hat ** 2).mean()):.3g}, RMS(eta_m - eta_LF) {math.sqrt((e_raw ** 2).mean()):.3g}")
    for pe, rate in ((2, "5 Hz"), (10, "1 Hz")):
        r = run(p, 240.0, runs=1, seed=5, pos_every=pe)
        e = r["err"][600:, 0, 6:8]
        sd = np.sqrt(r["P_diag"][600:, 0, 6:8])
        print(f"dead reckoning, position {rate}: RMS err n/e {np.sqrt((e ** 2).mean(0)).round(4)} m, max "
              f"{np.abs(e).max(0).round(4)} m, filter sigma {sd.min(0).round(4)}..{sd.max(0).round(4)} m, "
              f"inside 3 sigma {(np.abs(e) <= 3 * sd).mean():.4f}")
    r = run(p, 230.0, runs=1, seed=4, pos_dropout=(100.0, 160.0))
    t, sd = r["t"], np.sqrt(r["P_diag"][:, 0, 6])
    e = r["err"][:, 0, 6]
    for tt in (99.0, 130.0, 159.9, 161.0, 170.0, 190.0):
        i = int(np.argmin(abs(t - tt)))
        print(f"dropout 100..160 s: t = {tt:5.1f} s sigma_n {sd[i]:.4f} m, error_n {e[i]:+.4f} m")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quality", action="store_true", help="also print the filter-quality figures of the docs")
    a = ap.parse_args(argv)
    if a.quality:
        quality()
    print(f"MR-EKF step cost, 18 states, Ts = 0.1 s; {a.repeat} x {a.steps} steps; microseconds per step:")
    print(f"  {'':<60s} {'wall med':>9s} {'wall min':>9s} {'CPU med':>9s}")
    for label, (med, mn, cpu) in {**in_process(a.steps, a.repeat), **through_fmi(a.steps, a.repeat)}.items():
        print(f"  {label:<60s} {med:9.1f} {mn:9.1f} {cpu:9.1f}")
    try:
        print(f"  (load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores)")
    except OSError:
        pass


if __name__ == "__main__":
    main()
