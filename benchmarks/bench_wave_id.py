"""Wave-model identification: from the start in any sea, accuracy statistics and cost.
Prints figures only.

    python -m benchmarks.bench_wave_id              # the sea matrix (about 4 min on one core)
    python -m benchmarks.bench_wave_id --quick      # 4 directions, CS3 Froude and the supply vessel
    python -m benchmarks.bench_wave_id --stats --loop --cost   # the sections below

**Sea matrix** (default; ``benchmarks.wave_id_study.start_run``): per vessel and reading
(CS3 at model scale with Table 1 Froude-scaled and unscaled, the full-scale supply vessel of
master/scenarios/supply_vessel.toml as it stands and with the wave averaging over its own
hull), Table 1 sea (mid-band Hs and omega0: calm, moderate, high), wave direction (8, psi = 0;
one seed each, ``--matrix-repeats`` for more) and DOF, with the default sensor noise: the wave motion / noise ratio (truth and the
identifier's estimate), the time of the first accepted estimate (min, full scale), the errors
of omega0 and sigma of the model in use at 10 min full scale against the truth (least-squares
2nd-order approximation of the analytic response spectrum; omega0 also against the
spectrum's peak), and the verdict against the rule: above 3x the noise, identified with omega0
within 10 % and sigma within 25 %; "not identifiable" only below. Then a summary.

**--stats**: for the 2nd-order model's own output (moderate sea, omega0 = 0.9 rad/s full scale
x sqrt(30), lambda = 0.1) and for a JONSWAP sum of harmonics (gamma 3.3, Hs 1 m full scale),
at window lengths of 1, 2 and 3 identification intervals (219 s each, 20 min full scale):
median and sd of the estimate / truth, the fraction of windows meeting omega0 5 %, lambda 25 %,
sigma 15 %, the fraction refused, and the coverage of the 95 % intervals.
**--loop**: Case 2 conditions in the loop (``benchmarks.wave_id_study.run_case2``), per seed:
the time of the first identification, the identified omega0 / the response-spectrum peak per
DOF after the first full window (the filter started 30 % low) and the wave-band power of
eta_hat over the second window against the correctly tuned filter (identified and still
mistuned, dB).
**--cost**: one identification (3 DOFs, a 219 s window).
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from benchmarks import wave_id_study as S
from fmus.mr_ekf import wave_id as W
from tests.helpers import SQ30, WINDOW, fossen_reference, gen_jonswap, sim_second_order


# ----------------------------------------------------------------- the sea matrix
def run_matrix(vessels, directions, repeats=1):
    print("vessel        sea       dir  DOF  wave/noise (est)  first    omega0 err (vs peak)  sigma err  verdict")
    rows = []
    t0 = time.perf_counter()
    runs = (r for i in range(repeats) for r in S.sea_matrix(vessels=vessels, directions=directions, seed0=1 + 100 * i))
    for r in runs:
        for k, d in enumerate(S.DOFS):
            tr = r.truth[k]
            if tr.std < 1e-12:
                cell = "no wave motion"
                v = "ok (not identifiable)" if r.status[k] == W.STATUS_NOT_IDENTIFIABLE else \
                    "below rule (" + W.STATUS_NAMES[r.status[k]] + ")"
                print(f"{r.vessel:13s} {r.sea:8s} {r.direction:4.0f}  {d:3s}  {cell:36s} {'':30s} {v}")
                rows.append((r, k, v))
                continue
            v = r.verdict(k)
            first = f"{r.first[k] / 60:5.1f} min" if math.isfinite(r.first[k]) else "   none  "
            ew, es = r.err(k)
            ewp, _ = r.err(k, "peak")
            bb = " broadband" if tr.broadband else ""
            if r.status[k] == W.STATUS_IDENTIFIED or tr.snr >= S.SNR_RULE:
                errs = f"{100 * ew:+6.1f} % ({100 * ewp:+6.1f} %)   {100 * es:+6.1f} %"
            else:  # the model in use is the prior (or its sigma lowered): no estimate to judge
                errs = f"{'-':>8s}   {'':8s}   {'-':>8s}"
            print(f"{r.vessel:13s} {r.sea:8s} {r.direction:4.0f}  {d:3s}  {tr.snr:7.2f} ({r.snr_est[k]:6.2f})   "
                  f"{first}  {errs}   {v}{bb}", flush=True)
            rows.append((r, k, v))
    print(f"\n{len(rows) // 3} runs in {time.perf_counter() - t0:.0f} s")
    above = [(r, k, v) for r, k, v in rows if r.truth[k].snr >= S.SNR_RULE]
    passed = [x for x in above if x[2] == "pass"]
    print(f"above {S.SNR_RULE:g}x the noise: {len(above)} DOF runs, {len(passed)} identified within omega0 10 % "
          f"and sigma 25 % at 10 min full scale; failed: {len(above) - len(passed)}")
    for label, sel in (("peaked like (W1)", False), ("broadband", True)):
        sub = [x for x in above if x[0].truth[x[1]].broadband is sel]
        print(f"  response spectra {label}: {sum(x[2] == 'pass' for x in sub)} of {len(sub)} pass")
    for r, k, v in above:
        if v != "pass":
            print(f"  FAIL {r.vessel} {r.sea} {r.direction:.0f} deg {S.DOFS[k]}: {v}, omega0 {100 * r.err(k)[0]:+.1f} %, "
                  f"sigma {100 * r.err(k)[1]:+.1f} %{' (broadband spectrum)' if r.truth[k].broadband else ''}")
    ni = [(r, k) for r, k, v in rows if r.status[k] == W.STATUS_NOT_IDENTIFIABLE]
    wrong = [(r, k) for r, k in ni if r.truth[k].snr >= S.SNR_RULE]
    print(f"'not identifiable': {len(ni)} DOF runs, all below {S.SNR_RULE:g}x the noise: "
          f"{'yes' if not wrong else 'NO (' + str(len(wrong)) + ')'}; largest true ratio among them "
          f"{max((r.truth[k].snr for r, k in ni), default=0.0):.2f}")
    firsts = [r.first[k] for r, k, _ in above if math.isfinite(r.first[k])]
    if firsts:
        print(f"first estimate above the rule: median {np.median(firsts) / 60:.1f} min, latest {max(firsts) / 60:.1f} min "
              f"full scale")
    peak_ok = [x for x in above if x[0].status[x[1]] == W.STATUS_IDENTIFIED and abs(x[0].err(x[1], "peak")[0]) <= 0.1
               and abs(x[0].err(x[1], "peak")[1]) <= 0.25]
    print(f"against Fossen's peak approximation instead: {len(peak_ok)} of {len(above)} within tolerance "
          f"(the broadband yaw spectra part the two)")


# ----------------------------------------------------------------- statistics
def run_stats(kind, n_win, seeds):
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
    worst = np.zeros(3)
    for seed in range(1, seeds + 1):
        r = S.run_case2(seed)
        full = [x for x in r["runs"] if x[0] >= W.INTERVAL_DEFAULT - 1e-6][0]  # the first full-window run
        _, fits, w_after, _ = full
        cells = []
        for j, (d, (db_id, db_bad)) in enumerate(zip(S.DOFS, S.wave_content_db(r))):
            ratio = w_after[j] / r["w_true"][j]
            worst[j] = max(worst[j], abs(ratio - 1))
            cells.append(f"{d} {'ok' if fits[d].ok else 'REFUSED'} w0 {ratio:.3f} "
                         f"{db_id:+5.2f} dB (mistuned {db_bad:+5.2f})")
        first = min(t for t in r["wid"].first_identified if math.isfinite(t))
        print(f"loop seed {seed:2d}: first at {first:5.1f} s | " + " | ".join(cells))
    print("loop worst |w0 / peak - 1| after the first full window: "
          + ", ".join(f"{d} {w:.3f}" for d, w in zip(S.DOFS, worst)))


def run_cost():
    # one identification of 3 DOFs from a 219 s window (n, e at 5 Hz, psi at 10 Hz)
    y5, _ = sim_second_order(4.93, 0.1, 0.01, 5.0, WINDOW, math.pi, 0.25e-6, 1)
    y10, _ = sim_second_order(4.93, 0.1, 0.01, 10.0, WINDOW, math.pi, 0.25e-6, 2)
    t5, t10 = np.arange(y5.size) / 5.0, np.arange(y10.size) / 10.0
    series = {"n": (t5, y5), "e": (t5, y5[::-1].copy()), "psi": (t10, y10)}
    W.identify(series)
    reps = 10
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(reps):
        W.identify(series)
    dt, dc = (time.perf_counter() - t0) / reps, (time.process_time() - c0) / reps
    n_start = 20 - int(W.IdConfig().min_record / (W.RETRY_FULL / SQ30))  # start-up runs in the first window
    print(f"one identification (3 DOFs, 219 s window): {1e3 * dt:.1f} ms wall clock, {1e3 * dc:.1f} ms CPU; the "
          f"first 20 min full scale run about {n_start + 1} of them on growing records (start-up every minute, "
          f"then the full window), then one per interval: {1e6 * dc / 2191:.1f} us CPU per filter step (Ts = 0.1 s) "
          f"amortised over an interval")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the matrix on 4 directions, CS3 Froude and the supply vessel")
    ap.add_argument("--no-matrix", action="store_true", help="skip the sea matrix")
    ap.add_argument("--matrix-repeats", type=int, default=1,
                    help="run the matrix this many times, with other seeds (seed 1 + 100 i + direction index)")
    ap.add_argument("--stats", action="store_true", help="accuracy statistics of single windows")
    ap.add_argument("--seeds", type=int, default=30, help="windows per --stats row")
    ap.add_argument("--loop", action="store_true", help="the Case 2 loop")
    ap.add_argument("--loop-seeds", type=int, default=10, help="Case 2 in-loop runs (about 10 s each)")
    ap.add_argument("--cost", action="store_true", help="the cost of one identification")
    a = ap.parse_args()
    if not a.no_matrix:
        if a.quick:
            run_matrix(("cs3-froude", "supply"), (0, 45, 90, 135), a.matrix_repeats)
        else:
            run_matrix(S.VESSELS, S.DIRECTIONS, a.matrix_repeats)
    if a.stats:
        for kind in ("2nd-order", "JONSWAP"):
            for n_win in (1, 2, 3):
                run_stats(kind, n_win, a.seeds)
    if a.loop:
        run_loop(a.loop_seeds)
    if a.cost:
        run_cost()


if __name__ == "__main__":
    main()
