"""Wave-model identification: accuracy statistics and cost. Prints figures only.

    python -m benchmarks.bench_wave_id [--seeds 30]

For the 2nd-order model's own output (moderate sea, omega0 = 0.9 rad/s full scale x
sqrt(30), lambda = 0.1) and for a JONSWAP sum of harmonics (gamma 3.3, Hs 1 m full
scale), at window lengths of 1, 2 and 3 identification intervals (219 s each, 20 min
full scale): median and sd of the estimate / truth, the fraction of windows meeting
omega0 5 %, lambda 25 %, sigma 15 %, the fraction refused, and the
coverage of the 95 % intervals. Then, in the loop (Case 2 conditions, plant + filter,
``benchmarks.wave_id_study.run_case2``), per seed: the re-identified omega0 / the
response-spectrum peak per DOF (the filter started 30 % low) and the wave-band power of
eta_hat against the correctly tuned filter (re-identified and still mistuned, dB).
Then the cost of one identification (3 DOFs).
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from fmus.mr_ekf import wave_id as W
from benchmarks.wave_id_study import run_case2, wave_content_db
from tests.helpers import SQ30, WINDOW, fossen_reference, gen_jonswap, sim_second_order


def run(kind, n_win, seeds):
    w0 = 0.9 * SQ30
    if kind == "2nd-order":
        ref = (w0, 0.1, 0.01)
    else:
        ref = fossen_reference(1.0 / 30, w0)
    rows = []
    for s in range(seeds):
        if kind == "2nd-order":
            y, _ = sim_second_order(w0, 0.1, 0.01, 5.0, n_win * WINDOW, math.pi, 0.25e-6, 1000 + s)
        else:
            y = gen_jonswap(1.0 / 30, w0, 5.0, n_win * WINDOW, 1000 + s, 0.5e-3, N=1500)
        f = W.identify_dof(y, 5.0, W.IdConfig(sea_state="moderate"))
        rows.append((f.ok, f.omega0 / ref[0], f.lam / ref[1], f.sigma / ref[2],
                     abs(f.omega0 - ref[0]) <= f.ci95.get("omega0", 0), abs(f.lam - ref[1]) <= f.ci95.get("lam", 0)))
    R = np.array(rows, float)
    ok = R[:, 0] > 0
    A = R[ok]
    meet = (abs(A[:, 1] - 1) <= .05) & (abs(A[:, 2] - 1) <= .25) & (abs(A[:, 3] - 1) <= .15)
    print(f"{kind:>9} {n_win} x 219 s: refused {1 - ok.mean():4.0%}  median w0 {np.median(A[:, 1]):.3f} "
          f"lam {np.median(A[:, 2]):.3f} sig {np.median(A[:, 3]):.3f} | sd w0 {A[:, 1].std():.3f} "
          f"lam {A[:, 2].std():.3f} sig {A[:, 3].std():.3f} | meet all tol {meet.mean():4.0%} | "
          f"95% CI coverage w0 {A[:, 4].mean():4.0%} lam {A[:, 5].mean():4.0%}")


def run_loop(seeds):
    dofs = ("n", "e", "psi")
    worst = np.zeros(3)
    for seed in range(1, seeds + 1):
        r = run_case2(seed)
        _, _, fits, w_after = r["jumps"]
        cells = []
        for j, (d, (db_id, db_bad)) in enumerate(zip(dofs, wave_content_db(r))):
            ratio = w_after[j] / r["w_true"][j]
            worst[j] = max(worst[j], abs(ratio - 1))
            cells.append(f"{d} {'ok' if fits[d].ok else 'REFUSED'} w0 {ratio:.3f} "
                         f"{db_id:+5.2f} dB (mistuned {db_bad:+5.2f})")
        print(f"loop seed {seed:2d}: " + " | ".join(cells))
    print("loop worst |w0 / peak - 1|: " + ", ".join(f"{d} {w:.3f}" for d, w in zip(dofs, worst)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--loop-seeds", type=int, default=10, help="Case 2 in-loop runs (about 2 s each)")
    a = ap.parse_args()
    for kind in ("2nd-order", "JONSWAP"):
        for n_win in (1, 2, 3):
            run(kind, n_win, a.seeds)
    run_loop(a.loop_seeds)
    # cost of one identification of 3 DOFs from a 219 s window (n, e at 5 Hz, psi at 10 Hz)
    y5, _ = sim_second_order(4.93, 0.1, 0.01, 5.0, WINDOW, math.pi, 0.25e-6, 1)
    y10, _ = sim_second_order(4.93, 0.1, 0.01, 10.0, WINDOW, math.pi, 0.25e-6, 2)
    t5, t10 = np.arange(y5.size) / 5.0, np.arange(y10.size) / 10.0
    series = {"n": (t5, y5), "e": (t5, y5[::-1].copy()), "psi": (t10, y10)}
    W.identify(series)
    reps = 10
    t0 = time.perf_counter()
    for _ in range(reps):
        W.identify(series)
    dt = (time.perf_counter() - t0) / reps
    print(f"one identification (3 DOFs, 219 s window): {1e3 * dt:.1f} ms; amortised over the 2191 filter "
          f"steps (Ts = 0.1 s) of one interval: {1e6 * dt / 2191:.1f} us per step")


if __name__ == "__main__":
    main()
