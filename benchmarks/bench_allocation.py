"""The allocation's constrained stages (fmus/common/allocation.py): what one call costs where stage 1
exceeds a limit and stage 2 misses tau, by the dual Newton method of stages 3a/3b, against scipy's
SLSQP on the same problems (15 and 30 iterations at most, the limits it ran with as the allocator's
solver). Prints figures only.

    python -m benchmarks.bench_allocation [--n 300] [--seed 1] [--compiled]

Demands: CS3 with each single thruster lost (intact too), thrust commands drawn at 60-140 % of f_max
in random directions, so a thruster saturates, kept where stage 2 misses (the calls the capability
analysis's failure cases spend their fallback on). Newton iterations of 3a and 3b (mean, largest);
per final stage: calls, microseconds of CPU per call of stage 3 alone (stage 2's point given), and
SLSQP's cost against the Newton solution's (3a: |y|^2, 3b: weighted residual; above 1 means SLSQP's
is worse). ``--compiled``: the solver in a numba kernel too (the first call compiles it). Timings on
a loaded machine are noisy: alternate runs, or compare the ratios.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from scipy.optimize import minimize


def slsqp_stage3(al, A, Qs, owner, tau_s, y0, exact, ftol, maxiter):
    """scipy's SLSQP on stage 3a (``exact``: least |y|^2 subject to A y = tau_s) or 3b (least
    weighted residual + STAGE4_EPS |y|^2), both over C (each azimuth's disc |y_j| <= 1, each fixed
    thruster's interval), then the allocator's final projection. The one SLSQP formulation of the
    constrained stages: this benchmark runs it with the old runtime's limits, the tests' oracle
    (tests/test_allocation_stage3.py) to convergence."""
    from fmus.common.allocation import STAGE4_EPS

    lo = -1.0 if al.cfg.reversible else 0.0
    az = [bool(al.az[i]) for i in owner]
    idx = np.array([j for j in range(len(owner)) if az[j] and (j == 0 or owner[j - 1] != owner[j])], int)
    bounds = [(-1.0, 1.0) if az[j] else (lo, 1.0) for j in range(len(owner))]

    def g(v):
        return 1.0 - v[idx] ** 2 - v[idx + 1] ** 2

    def gj(v):
        J = np.zeros((len(idx), len(v)))
        J[np.arange(len(idx)), idx] = -2.0 * v[idx]
        J[np.arange(len(idx)), idx + 1] = -2.0 * v[idx + 1]
        return J

    cons = [{"type": "ineq", "fun": g, "jac": gj}] if len(idx) else []
    opts = {"ftol": ftol, "maxiter": maxiter}
    if exact:
        eq = {"type": "eq", "fun": lambda v: A @ v - tau_s, "jac": lambda v: A}
        r = minimize(lambda v: 0.5 * v @ v, y0, jac=lambda v: v, method="SLSQP", bounds=bounds,
                     constraints=[eq] + cons, options=opts)
    else:
        def f(v):
            e = A @ v - tau_s
            return 0.5 * (e * Qs) @ e + 0.5 * STAGE4_EPS * v @ v

        def fg(v):
            return A.T @ (Qs * (A @ v - tau_s)) + STAGE4_EPS * v

        r = minimize(f, y0, jac=fg, method="SLSQP", bounds=bounds, constraints=cons, options=opts)
    return al._project(r.x, owner)


def _slsqp(al, A, Qs, owner, tau_s, y0, exact):
    """The limits SLSQP ran with as the allocator's solver: 3a ftol 1e-12 / 15 iterations, 3b
    1e-20 / 30."""
    return slsqp_stage3(al, A, Qs, owner, tau_s, y0, exact, *((1e-12, 15) if exact else (1e-20, 30)))


def main(argv=None) -> int:
    from fmus.common import allocation as AL
    from fmus.common import jit
    from fmus.common.geometry import thruster_matrix
    from fmus.common.vessel import VesselParams

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="demands tried per failure pattern")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--compiled", action="store_true", help="also time the solver compiled (numba)")
    args = ap.parse_args(argv)
    vp = VesselParams()
    al = AL.ThrustAllocator(AL.AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0))
    rng = np.random.default_rng(args.seed)
    cases = []  # (failed, tau_s, y2, A, Qs, owner, stage)
    for fail in (-1, 0, 1, 2):
        failed = [i == fail for i in range(al.n)]
        struct = al._pattern(failed)
        Bs, owner = struct[3], struct[2]
        A = np.ascontiguousarray(Bs / al.scale[:, None])
        Qs = al.Q * al.scale ** 2 / al.scale[0] ** 2
        for _ in range(args.n):
            u = rng.uniform(-1.0, 1.0, al.n) * vp.f_max * rng.uniform(0.6, 1.4)
            u[fail] = 0.0 if fail >= 0 else u[fail]
            tau = thruster_matrix(rng.uniform(-math.pi, math.pi, al.n), vp.x, vp.y) @ np.clip(u, -vp.f_max, vp.f_max)
            tau *= rng.uniform(0.9, 1.3)
            if al.allocate(tau, failed).stage < 3:
                continue
            tau_s = tau / al.scale
            y2 = al._rpi(tau, Bs, owner)

            def cost(v, A=A, tau_s=tau_s, Qs=Qs):
                e = A @ v - tau_s
                return (e * Qs) @ e

            y, stage = al._stage3(tau_s, y2, A, Qs, owner, cost)
            cases.append((failed, tau_s, y2, A, Qs, owner, stage, cost, y))
    print(f"constrained stages of CS3's allocation, {len(cases)} demands where stage 2 misses tau "
          f"(intact and each single failure), load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}:")
    its = {3: [], 4: []}
    orig = AL.dual_newton

    def counting(*a):
        r = orig(*a)
        its[3 if a[4][0] == 0.0 else 4].append(r[1])
        return r

    AL.dual_newton = counting
    for c in cases:
        al._stage3(c[1], c[2], c[3], c[4], c[5], c[7])
    AL.dual_newton = orig
    for st_, what in ((3, "3a"), (4, "3b")):
        if its[st_]:
            print(f"  {what} Newton iterations: mean {np.mean(its[st_]):.1f}, max {max(its[st_])} over "
                  f"{len(its[st_])} solves (cap {AL.DUAL_MAXIT})")
    for stage, what in ((3, "3a exact, least thrust"), (4, "3b least weighted residual")):
        sel = [c for c in cases if c[6] == stage]
        if not sel:
            continue
        t0 = time.process_time()
        for c in sel:
            al._stage3(c[1], c[2], c[3], c[4], c[5], c[7])
        t_new = (time.process_time() - t0) / len(sel)
        t0 = time.process_time()
        ratios = []
        for c in sel:
            y3 = _slsqp(al, c[3], c[4], c[5], c[1], c[2], True)
            ok = np.max(np.abs(c[3] @ y3 - c[1])) <= 1e-10
            if stage == 4 or not ok:
                y3 = _slsqp(al, c[3], c[4], c[5], c[1], c[2], False)
            if stage == 3:
                ratios.append((y3 @ y3) / max(c[8] @ c[8], 1e-300) if ok else math.inf)
            else:
                ratios.append(c[7](y3) / max(c[7](c[8]), 1e-300))
        t_old = (time.process_time() - t0) / len(sel)
        r = np.array(ratios)
        print(f"  ending in stage {what}: {len(sel)} calls; dual Newton {t_new * 1e6:.0f} us a call, "
              f"SLSQP {t_old * 1e6:.0f} us a call; SLSQP's cost / Newton's: min {r.min():.6g}, median {np.median(r):.6g}, max {r.max():.6g}"
              f" ({int(np.sum(~np.isfinite(r)))} not met by SLSQP)")
    if args.compiled and jit.enabled():
        @jit.njit(cache=False)
        def solve(A, kind, lo, s, wd, tau, mu, y):
            return AL.dual_newton(A, kind, lo, s, wd, tau, mu, y, 1e-13, AL.DUAL_MAXIT)

        for stage in (3, 4):
            sel = [c for c in cases if c[6] == stage]
            if not sel:
                continue
            prep = []
            for c in sel:
                kind = al._kinds(c[5])
                if stage == 3:
                    prep.append((c[3], kind, 1.0, np.zeros(3), c[1], np.linalg.pinv(c[3] @ c[3].T) @ c[1]))
                else:
                    prep.append((c[3], kind, 1e10, 1.0 / c[4], c[1], -c[4] * (c[3] @ c[2] - c[1])))
            p = prep[0]
            solve(p[0], p[1], -1.0, p[2], p[3], p[4], p[5].copy(), np.zeros(p[0].shape[1]))  # compiles
            t0 = time.process_time()
            for p in prep:
                solve(p[0], p[1], -1.0, p[2], p[3], p[4], p[5].copy(), np.zeros(p[0].shape[1]))
            print(f"  stage {stage} solver compiled: {(time.process_time() - t0) / len(prep) * 1e6:.1f} us a call")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
