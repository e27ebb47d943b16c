"""The allocation's constrained stages 3a and 3b (fmus/common/allocation.py, dual_newton) against an
independent oracle: scipy's SLSQP on the same convex problems, run to convergence (300
iterations, tight tolerances), on random attainable and unattainable demands for the failure
patterns of CS3 (three azimuths) and of the supply vessel (six fixed-direction thrusters, read
from its scenario), reversible and not.

What is asserted: y lies in C (every azimuth's |F / f_max| <= 1, every fixed thruster within its
range) up to the final projection's rounding; an attainable demand is met to the module's 1e-10
rule with no more thrust (|y|^2) than the oracle's, to 1e-9 relative; an unattainable one leaves no
larger weighted residual than the oracle's, to 1e-9 relative. The two problems are strictly
convex (3a: |y|^2; 3b: + eps |y|^2), so both solvers aim at the same unique minimizer: the
tolerance is the oracle's own convergence, not a tuning. Also the solver compiled (a test kernel)
and as plain Python on the same problems.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from benchmarks.bench_allocation import slsqp_stage3
from fmus.common import jit
from fmus.common.allocation import DUAL_MAXIT, STAGE4_EPS, AllocatorConfig, ThrustAllocator, dual_newton
from fmus.common.vessel import VesselParams

ROOT = Path(__file__).resolve().parents[1]
VP = VesselParams()  # CS3: two aft azimuths (21.9 N) and a bow azimuth (10 N)
REL = 1e-9  # cost against the oracle's (relative)


def cs3(reversible=True):
    return ThrustAllocator(AllocatorConfig(VP.x, VP.y, VP.f_max, VP.azimuth, VP.alpha0, reversible=reversible))


def supply(reversible=True):
    """The supply vessel's thrusters, as its scenario gives them (4 tunnels, 2 main propellers)."""
    raw = tomllib.loads((ROOT / "master" / "scenarios" / "supply_vessel.toml").read_text())
    p = raw["parameters"]["plant"]
    n = int(p["n_thrusters"])
    g = [[p[f"thruster[{i}].{k}"] for i in range(1, n + 1)] for k in ("x", "y", "f_max", "azimuth", "alpha0")]
    return ThrustAllocator(AllocatorConfig(np.array(g[0], float), np.array(g[1], float), np.array(g[2], float),
                                           np.array(g[3], bool), np.array(g[4], float), reversible=reversible))


def problem(al, failed):
    """A (scaled B), the residual weights Qs, owner, and the cost of stages 2-4 for a pattern."""
    struct = al._pattern(list(failed))
    Bs, owner = struct[3], struct[2]
    A = Bs / al.scale[:, None]
    Qs = al.Q * al.scale ** 2 / al.scale[0] ** 2
    return Bs, A, Qs, owner


def oracle(al, A, Qs, owner, tau_s, y0, exact):
    """SLSQP on 3a (exact) or 3b, to convergence (300 iterations, tight tolerances), then the
    allocator's projection: the benchmark's formulation of the two problems."""
    return slsqp_stage3(al, A, Qs, owner, tau_s, y0, exact, 1e-15 if exact else 1e-22, 300)


def in_C(al, y, owner):
    """y within the discs and boxes up to the projection's rounding (a few ulp)."""
    lo = -1.0 if al.cfg.reversible else 0.0
    j = 0
    while j < len(owner):
        if al.az[owner[j]]:
            assert math.hypot(y[j], y[j + 1]) <= 1.0 + 4e-16
            j += 2
        else:
            assert lo <= y[j] <= 1.0
            j += 1


def patterns(al):
    n = al.n
    return [tuple(False for _ in range(n))] + [tuple(k == i for k in range(n)) for i in range(n)]


def demands(al, A, owner, rng, k):
    """tau_s = A y for a y in C (attainable, util < 1) or beyond it (factor 1.05-3: mostly not)."""
    y = al._project(rng.uniform(-1.4, 1.4, len(owner)), owner)
    return A @ y * (rng.uniform(0.5, 0.999) if k % 2 == 0 else rng.uniform(1.05, 3.0))


def check(al, failed, tau_s):
    Bs, A, Qs, owner = problem(al, failed)

    def cost(v):
        e = A @ v - tau_s
        return (e * Qs) @ e

    y2 = al._rpi(tau_s * al.scale, Bs, owner)
    y, stage = al._stage3(tau_s, y2, A, Qs, owner, cost)
    in_C(al, y, owner)
    if stage == 3:
        assert np.max(np.abs(A @ y - tau_s)) <= 1e-10
        yo = oracle(al, A, Qs, owner, tau_s, y2, True)
        assert y @ y <= yo @ yo * (1 + REL) + 1e-14
        return stage
    assert stage == 4
    yo = oracle(al, A, Qs, owner, tau_s, y2, False)
    if np.max(np.abs(A @ yo - tau_s)) <= 1e-10:
        # the oracle meets tau: it was attainable, and 3a must have found it
        raise AssertionError(f"stage 3a missed an attainable tau_s {tau_s}")
    assert cost(y) <= cost(yo) * (1 + REL) + 1e-18
    return stage


@pytest.mark.parametrize("vessel", ["cs3", "supply"])
@pytest.mark.parametrize("reversible", [True, False])
def test_stage3_matches_slsqp_on_every_failure_pattern(vessel, reversible):
    """Per single failure (and intact), 12 random demands, half attainable: stage 3a or 3b gives
    the oracle's cost or better, feasibly; both stages are exercised."""
    al = cs3(reversible) if vessel == "cs3" else supply(reversible)
    rng = np.random.default_rng(7 + reversible)
    seen = set()
    for failed in patterns(al):
        _, A, _, owner = problem(al, failed)
        for k in range(12):
            seen.add(check(al, failed, demands(al, A, owner, rng, k)))
    assert seen == {3, 4}


@settings(max_examples=120, deadline=None, derandomize=True)
@given(mag=st.tuples(*[st.floats(-1.5, 1.5)] * 6), fail=st.integers(-1, 2), factor=st.floats(0.3, 2.0))
def test_stage3_matches_slsqp_near_the_boundary_of_the_attainable_set(mag, fail, factor):
    """CS3, any single failure: demands A y for y from the scaled projection of a box point,
    factor 0.3-2 (through the attainable set's boundary, where the dual's multipliers grow)."""
    al = cs3()
    failed = tuple(i == fail for i in range(3))
    _, A, _, owner = problem(al, failed)
    y = al._project(np.array(mag[:len(owner)]), owner)
    check(al, failed, A @ y * factor)


@jit.njit(cache=False)
def _solve(A, kind, lo, s, wd, tau, mu, y):
    """dual_newton (a test kernel: compiled where numba is)."""
    return dual_newton(A, kind, lo, s, wd, tau, mu, y, 1e-13, DUAL_MAXIT)


def test_dual_newton_runs_compiled_and_as_plain_python_with_the_same_results():
    """The solver in a compiled kernel and as plain Python: the same status and the same y to
    rounding (numba may contract or reorder sums) on attainable and unattainable demands."""
    al = cs3()
    rng = np.random.default_rng(3)
    for failed in patterns(al):
        _, A, Qs, owner = problem(al, failed)
        A = np.ascontiguousarray(A)
        kind = al._kinds(owner)
        for k in range(8):
            tau_s = demands(al, A, owner, rng, k)
            for s, wd in ((1.0, np.zeros(3)), (1.0 / STAGE4_EPS, 1.0 / Qs)):
                out = []
                for f in (_solve, jit.interpreted(_solve)):
                    mu, y = np.linalg.pinv(A @ A.T) @ tau_s, np.zeros(A.shape[1])
                    st_, _ = f(A, kind, -1.0, s, wd, tau_s, mu, y)
                    out.append((st_, y))
                assert out[0][0] == out[1][0]
                np.testing.assert_allclose(out[0][1], out[1][1], rtol=0, atol=1e-9)


def test_allocate_never_exceeds_f_max_through_the_constrained_stages():
    """Whole allocations of loaded demands with a thruster failed (stage 1 over a limit, stages
    2-4): every command within f_max exactly, and an attainable demand met."""
    from fmus.common.geometry import thruster_matrix

    al = cs3()
    rng = np.random.default_rng(11)
    stages = set()
    for fail in range(3):
        failed = [i == fail for i in range(3)]
        for _ in range(40):
            u = rng.uniform(-1.0, 1.0, 3) * VP.f_max * rng.uniform(0.6, 1.4)
            u[fail] = 0.0
            tau = thruster_matrix(rng.uniform(-math.pi, math.pi, 3), VP.x, VP.y) @ np.clip(u, -VP.f_max, VP.f_max)
            tau = tau * rng.uniform(0.9, 1.6)
            res = al.allocate(tau, failed)
            stages.add(res.stage)
            assert np.all(np.abs(res.thrust) <= VP.f_max)
            assert res.thrust[fail] == 0.0
            if res.stage == 3:
                assert res.feasible
    assert {3, 4} <= stages


@pytest.mark.parametrize("form", ["compiled", "interpreted"])
def test_dual_newton_starts_where_every_variable_is_at_a_bound(form):
    """The supply vessel, propellers not reversible, started at multipliers where every variable
    sits at a bound (the dual's generalized Jacobian is 0): the method still reaches the
    attainable tau = A y (y = 1/2 each) to the module's rule, within its iteration cap."""
    al = supply(False)
    _, A, _, owner = problem(al, (False,) * al.n)
    A = np.ascontiguousarray(A)
    tau_s = A @ np.full(al.n, 0.5)
    mu = -A @ np.ones(al.n)
    assert np.all(A.T @ mu < 0.0)  # every fixed thruster at its bound 0
    y = np.zeros(al.n)
    f = _solve if form == "compiled" else jit.interpreted(_solve)
    status, it = f(A, al._kinds(owner), 0.0, 1.0, np.zeros(3), tau_s, mu, y)
    assert status == 1 and it < DUAL_MAXIT
    assert np.max(np.abs(A @ y - tau_s)) <= 1e-10
    in_C(al, y, owner)
