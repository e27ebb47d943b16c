"""The plant's kernel (fmus/vessel_plant/kernels.py), run compiled and as plain Python, against
the equations it implements (tests/oracles.py) and the two forms against each other.

Every test runs both forms of the same kernel (``FORMS``): "compiled" is numba's code where
numba compiles in this process and the plain-Python kernel otherwise (DPCOSIM_JIT=0, no numba),
so nothing is skipped; "interpreted" is always the plain-Python kernel.

Between the forms every step's outputs and state must agree to RTOL of the column's scale over
the run (the largest magnitude reached; the east and north wave motion share one scale, since in
head seas eta_WF.e is zero in exact arithmetic and its values are the rounding of eta_WF.n's).
Why 1e-12: the two forms make the same operations in the same order; numba may fuse or reorder
at the rounding level and calls its own libm, and that rounding (a few eps on sums of 100-200
terms) is propagated by a damped ODE (the largest difference seen was 4e-18 of the column
scale). Counts, sensor sample numbers and types must be equal exactly.
"""
from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from fmus.common import jit
from fmus.common.errors import InputError
from fmus.common.vessel import MAX_THRUSTERS
from fmus.vessel_plant import kernels as K
from fmus.vessel_plant.model import OUTPUT_NAMES, VesselPlant
from tests import oracles

RTOL = 1e-12
FORMS = ["compiled", "interpreted"]
WF = [OUTPUT_NAMES.index("eta_wf.n"), OUTPUT_NAMES.index("eta_wf.e")]


def plant(form: str, params: dict | None = None) -> VesselPlant:
    m = VesselPlant(params, jit=form == "compiled")
    assert m.jit == (form == "compiled" and jit.enabled())
    return m


@pytest.fixture(scope="module")
def warm():
    """Compile (or load) the kernel once for the module."""
    plant("compiled").step(0.05, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
    return True


def inputs(k: int, fail=(), pos_do=False, head_do=False, current=(0.0, 0.0), offset=(0.0, 0.0)):
    """Smoothly varying commands of a station-keeping controller at step k (N, rad)."""
    tc = [2.0 * math.sin(0.013 * k), 1.5 * math.cos(0.007 * k), -1.0 + 0.5 * math.sin(0.02 * k)]
    ac = [0.8 * math.sin(0.011 * k), -2.5 + 0.3 * math.cos(0.017 * k), 3.0 * math.sin(0.005 * k)]
    fl = [i in fail for i in range(3)]
    return (tc, ac, fl, pos_do, head_do, offset, current[0], current[1])


def schedule(n: int):
    """Inputs of n steps: a thruster failure, both dropouts, an offset and a current step in turn."""
    for k in range(n):
        ph = (4 * k) // n
        yield inputs(k, fail=(1,) if ph == 1 else (), pos_do=ph == 2 and k % 3 == 0, head_do=ph == 2 and k % 5 == 0,
                     current=(0.05, 1.2) if ph >= 2 else (0.0, 0.0), offset=(0.1, -0.2) if ph == 3 else (0.0, 0.0))


def side_by_side(params: dict, n: int, h=0.05, steps=None):
    """Run both forms; returns the two models and the largest |difference| / scale per output."""
    a, b = plant("interpreted", params), plant("compiled", params)
    assert a.outputs() == b.outputs()
    outs_a, outs_b, xs_a, xs_b = [], [], [], []
    hs = h if callable(h) else (lambda k: h)
    for k, args in enumerate(steps if steps is not None else schedule(n)):
        oa, ob = a.step(hs(k), *args), b.step(hs(k), *args)
        assert [type(v) for v in oa] == [type(v) for v in ob]
        assert oa[3:5] == ob[3:5]  # sample counts
        assert (a.t, a.j, a.pos.next_k, a.head.next_k, a.pos.count, a.head.count) == \
               (b.t, b.j, b.pos.next_k, b.head.next_k, b.pos.count, b.head.count)
        published = [(m.t, m.j, m.x, m.pos.next_k, m.pos.count, m.pos.value, m.head.next_k, m.head.count,
                      m.head.value, m.thr.f, m.thr.alpha) for m in (a, b)]
        assert [[type(v) for v in (*q, *q[2], *q[5], *q[8], *q[9], *q[10])] for q in published] == \
               [[type(v) for v in (*published[0], *published[0][2], *published[0][5], *published[0][8],
                                   *published[0][9], *published[0][10])]] * 2
        outs_a.append(oa)
        outs_b.append(ob)
        xs_a.append(a.x + a.thr.f + a.thr.alpha + a.b_knot)
        xs_b.append(b.x + b.thr.f + b.thr.alpha + b.b_knot)
    worst = []
    for A, B, grouped in ((np.array(outs_a, float), np.array(outs_b, float), True),
                          (np.array(xs_a), np.array(xs_b), False)):
        scale = np.max(np.abs(A), axis=0)
        if grouped:
            scale[WF] = np.max(scale[WF])
        d = np.max(np.abs(A - B), axis=0)
        worst.append(np.where(d == 0.0, 0.0, d / np.where(scale > 0, scale, np.inf)))
    return a, b, worst[0], worst[1]


def check(worst_out, worst_x):
    bad = [(OUTPUT_NAMES[i], float(worst_out[i])) for i in np.flatnonzero(worst_out > RTOL)]
    assert not bad, bad
    assert np.all(worst_x <= RTOL), worst_x


CASES = {
    "case1-like head sea, finite hull": {"sea.Hs": 0.05, "sea.omega0": 1.455},
    "moderate bow-quartering sea": {"sea.Hs": 0.895, "sea.omega0": 0.925, "sea.dir": math.radians(150.0)},
    "point body, linear model, frozen failures": {"rao.length": 0.0, "rao.beam": 0.0, "nonlinear": False,
                                                  "thr.fail_mode": 1, "sea.dir": 2.0},
    "waves off, constant drift, ramp": {"wave.mode": 0, "drift.slow": False, "env.ramp": 3.0, "sea.Hs": 0.895},
    "calm (no harmonic sum), no thrust lag": {"sea.Hs": 0.0, "thr.T": 0.0},
    "bias": {"bias.enable": True, "bias.q.n": 1e-3, "bias.q.e": 1e-3, "bias.q.psi": 1e-4, "bias.b0.n": 0.5},
    "wind with gusts, ramp": {"wind.speed": 10.0, "wind.dir": 2.0, "env.ramp": 3.0},
    "linear wave model (4), drift": {"wave.mode": 2, "sea.Hs": 0.895},
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_step_is_the_interpreted_step(warm, name):
    a, b, wo, wx = side_by_side(CASES[name], 400)
    check(wo, wx)


@pytest.mark.parametrize("h", [0.1, 0.13, 0.02, 0.5])
def test_the_two_forms_at_other_communication_steps(warm, h):
    """Several nodes per step, sensor instants off the grid, steps shorter than dt."""
    p = {"sea.Hs": 0.895, "sea.omega0": 0.925, "sea.dir": 2.5, "bias.enable": True, "bias.q.n": 1e-3}
    a, b, wo, wx = side_by_side(p, 120, h=h)
    check(wo, wx)


def test_the_two_forms_with_changing_step_sizes_and_many_nodes(warm):
    """A 2 s step with 200 Hz position fixes (more nodes than the work tables hold at first, noise
    rows across a block boundary) between short ones, and a fast turn (many hull windows in one
    step); the linear wave model and the bias on grid knots across noise blocks too."""
    p = {"sea.Hs": 0.895, "sea.omega0": 0.925, "pos.rate": 200.0, "head.rate": 70.0, "nu0.r": 2.0}
    a, b, wo, wx = side_by_side(p, 30, h=lambda k: 2.0 if k % 3 == 0 else 0.07)
    check(wo, wx)
    assert b.pos.count > 2048 and len(b._nodes) > 4 and b._table("hull_keys").shape[0] > 16
    p = {"wave.mode": 2, "bias.enable": True, "bias.q.e": 1e-3, "dt": 0.01}
    a, b, wo, wx = side_by_side(p, 20, h=lambda k: 3.0 if k % 2 == 0 else 0.03)
    check(wo, wx)
    assert b.j > 2048


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("form", FORMS)
def test_errors_and_atomicity(warm, form):
    """Bad inputs raise InputError naming them; a failing step leaves the model as it was."""
    b = plant(form)
    for k in range(5):
        b.step(0.05, *inputs(k))
    twin = copy.deepcopy(b)
    bad = [((0.05, [1.0, math.nan, 0.0], [0.0] * 3), {}, "thrust_cmd[2]"),
           ((0.05, [1.0, 0.0, 0.0], [0.0, math.inf, 0.0]), {}, "alpha_cmd[2]"),
           ((0.05,), {"current_speed": -0.1}, "current.speed"),
           ((0.05,), {"pos_offset": (0.0, math.nan)}, "pos.offset.e"),
           ((0.0,), {}, "communication step"), ((math.nan,), {}, "communication step"),
           ((0.05, [1e308, 1e308, 0.0]), {}, "sum overflows")]  # finite inputs whose sum overflows
    for args, kw, name in bad:
        with pytest.raises(InputError, match=name.replace("[", r"\[").replace("]", r"\]")):
            b.step(*args, **kw)
    assert b.step(0.05, *inputs(5)) == twin.step(0.05, *inputs(5))

    p = {"nu0.u": 1e200}  # the quadratic damping overflows: the state becomes non-finite
    b = plant(form, p)
    before = repr((b.outputs(), b.x, b.t, b.thr.f, b.pos.value, b._table("zc").tolist()))
    with pytest.raises(FloatingPointError, match="non-finite at t = 0.05 s"):
        b.step(0.05)
    assert repr((b.outputs(), b.x, b.t, b.thr.f, b.pos.value, b._table("zc").tolist())) == before


@pytest.mark.parametrize("form", FORMS)
def test_copies_and_pickles_continue_exactly_and_have_pools_of_their_own(warm, form):
    """deepcopy and pickle (the FMU state) of a model mid-run continue exactly as the original; the
    copy's tables are its own (a copied view is a copy): stepping one never moves the other."""
    m = plant(form, {"sea.Hs": 0.895, "sea.omega0": 0.925, "bias.enable": True})
    steps = list(schedule(60))
    for args in steps[:30]:
        m.step(0.05, *args)
    c, p = copy.deepcopy(m), pickle.loads(pickle.dumps(m))
    assert c.jit == m.jit == p.jit
    for other in (c, p):
        assert other._fp is not m._fp and np.shares_memory(other._out, other._fp)
    before = (c.t, c.x, c.pos.value)
    m.step(0.05, *steps[30])
    assert (c.t, c.x, c.pos.value) == before
    assert c.step(0.05, *steps[30]) == m.outputs() == p.step(0.05, *steps[30])
    for args in steps[31:]:
        o = m.step(0.05, *args)
        assert c.step(0.05, *args) == o
        assert p.step(0.05, *args) == o


def fmu_inputs(args):
    """step()'s arguments after h as the FMU's input list (fmu.py: MAX_THRUSTERS per thruster input)."""
    tc, ac, fl, pdo, hdo, off, cs, cd = args
    pad = [0.0] * (MAX_THRUSTERS - len(tc))
    return [*tc, *pad, *ac, *pad, *fl, *[False] * len(pad), pdo, hdo, off[0], off[1], cs, cd]


@pytest.mark.parametrize("form", FORMS)
def test_step_inputs_is_step_on_the_fmu_input_list(warm, form):
    """VesselPlant.step_inputs (what the FMU calls, its flat input list packed as it is) steps as
    step() does, and refuses the same bad inputs with the same message; fewer or more thruster
    entries than the FMU's are padded or ignored."""
    p = {"sea.Hs": 0.895, "sea.omega0": 0.925}
    a, b = plant(form, p), plant(form, p)
    for args in schedule(80):
        assert b.step_inputs(0.05, fmu_inputs(args)) == a.step(0.05, *args)
        assert (b.t, b.x, b.pos.value, b.head.count, b.thr.alpha) == (a.t, a.x, a.pos.value, a.head.count,
                                                                      a.thr.alpha)
    twin = copy.deepcopy(b)
    for k, bad in ((1, math.nan), (8, math.inf), (22, -0.1), (20, math.nan)):  # thrust, alpha, speed, offset
        args = fmu_inputs(inputs(3))
        args[k] = bad
        with pytest.raises(InputError) as ea:
            a.step(0.05, *(args[0:6], args[6:12], args[12:18], args[18], args[19], (args[20], args[21]), args[22],
                           args[23]))
        with pytest.raises(InputError) as eb:
            b.step_inputs(0.05, args)
        assert str(ea.value) == str(eb.value)
    assert b.step_inputs(0.05, fmu_inputs(inputs(4))) == twin.step_inputs(0.05, fmu_inputs(inputs(4)))
    c, d = plant(form), plant(form)
    assert c.step(0.05, [1.0, 2.0, 3.0, 9.0, 9.0, 9.0], [0.1, 0.2, 0.3, 9.0, 9.0, 9.0], [False] * 6) == \
        d.step(0.05, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3], [False] * 3)


# ---------------------------------------------------------------------------
# the kernel's parts against the equations (tests/oracles.py)
# ---------------------------------------------------------------------------
@jit.njit(cache=False)
def _deriv(par, stages, vc, ccd, scd, psi, u, v, r):
    """kernels.deriv at stage 0 (a test kernel: compiled where numba is)."""
    p = par[0]
    A, B = p.Minv, p.D
    mi = (A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0], A[2, 1], A[2, 2])
    dd = (B[0, 0], B[0, 1], B[0, 2], B[1, 0], B[1, 1], B[1, 2], B[2, 0], B[2, 1], B[2, 2])
    return K.deriv(p, mi, dd, stages, vc, ccd, scd, psi, u, v, r, 0)


_DERIV = {"compiled": _deriv, "interpreted": jit.interpreted(_deriv)}


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("nonlinear", [True, False])
def test_derivative_is_the_equations_of_motion(form, nonlinear):
    """kernels.deriv, the only implementation of (P1)-(P4), against their matrix form (C_RB, C_A, D,
    D_nl, the current's nu_r and nu_c'; tests/oracles.py) for random states, forces and currents,
    with a mismatched truth model (k_M, k_D): to 1e-12 of the terms' scale."""
    p = {"nonlinear": nonlinear, "mismatch.M_scale": 1.1, "mismatch.D_scale": 0.9, "wave.mode": 0,
         "drift.enable": False}
    m = VesselPlant(p, jit=form == "compiled")
    par = m._par
    stages = jit.record(K.STAGE, m.jit, n=1)
    rng = np.random.default_rng(4)
    for _ in range(300):
        eta = rng.uniform(-3.0, 3.0, 3)
        nu = rng.normal(scale=[0.3, 0.2, 0.3])
        tau = rng.normal(scale=[20.0, 10.0, 5.0])
        Vc, bc = (float(rng.uniform(0.0, 0.2)), float(rng.uniform(-3.0, 3.0))) if rng.random() < 0.7 else (0.0, 0.0)
        st = jit.fields(stages)
        st.X, st.Y, st.N = tau.tolist()
        got = _DERIV[form](par, stages, Vc, math.cos(bc), math.sin(bc), eta[2], *nu.tolist())
        e_dot, nu_dot = oracles.plant_derivative(m, tau, eta, nu, (Vc, bc))
        want = np.concatenate([e_dot, nu_dot])
        scale = np.abs(want) + np.concatenate([np.full(3, np.sum(np.abs(nu))),
                                               np.abs(np.linalg.solve(m.M, np.abs(tau)))]) + 1e-3
        assert np.all(np.abs(np.array(got) - want) <= 1e-12 * scale), (got, want)


@jit.njit(cache=False)
def _thrusters(par, state, f0, a0, cmd_f, cmd_a, failed, stages, nt):
    p, s = par[0], state[0]
    K.thrusters_at(p.thr, s.plan, f0, a0, cmd_f, cmd_a, failed, stages, nt)


_THRUSTERS = {"compiled": _thrusters, "interpreted": jit.interpreted(_thrusters)}


@pytest.mark.parametrize("form", FORMS)
def test_thrusters_are_the_per_offset_formula(form):
    """kernels.thrusters_at (T1)-(T3): the force at every offset is the per-offset formula of
    tests/oracles.py (a settled azimuth's moment arm computed once per step gives the same doubles),
    over random commands, failures (both modes) and start states; the end state wrapped."""
    rng = np.random.default_rng(8)
    s_off = [0.0, 0.025, 0.05, 0.3]
    for mode in (0, 1):
        m = VesselPlant({"thr.T": 0.3, "thr.slew": 1.0, "thr.fail_mode": mode, "wave.mode": 0}, jit=form == "compiled")
        tr = m._bank
        stages = jit.record(K.STAGE, m.jit, n=len(s_off))
        for k, s in enumerate(s_off):
            jit.fields(stages, k).s = s
        for _ in range(200):
            f0 = np.zeros(MAX_THRUSTERS)
            a0 = np.zeros(MAX_THRUSTERS)
            f0[:3], a0[:3] = rng.uniform(-2.0, 2.0, 3), rng.uniform(-math.pi, math.pi, 3)
            settle = rng.random() < 0.5
            cmd_f, cmd_a, failed = np.zeros(MAX_THRUSTERS), np.zeros(MAX_THRUSTERS), np.zeros(MAX_THRUSTERS)
            cmd_f[:3] = rng.uniform(-30.0, 30.0, 3)
            cmd_a[:3] = a0[:3] if settle else rng.uniform(-math.pi, math.pi, 3)
            failed[:3] = rng.random(3) < 0.3
            _THRUSTERS[form](m._par, m._st, f0, a0, cmd_f, cmd_a, failed, stages, len(s_off))
            plan = []
            for i in range(3):
                fm = float(tr.f_max[i])
                if failed[i]:
                    fs = 0.0 if mode == 0 else f0[i]
                    plan.append((fs, 0.0 if mode == 0 else 0.0, a0[i], 0.0, 0.0))
                    continue
                d = math.remainder(cmd_a[i] - a0[i], 2.0 * math.pi)
                plan.append((min(max(cmd_f[i], -fm), fm), f0[i] - min(max(cmd_f[i], -fm), fm), a0[i],
                             1.0 if d > 0 else -1.0, abs(d)))
            fc, df, aa, sg, mag = (list(v) for v in zip(*plan))
            for k, s in enumerate(s_off):
                want = oracles.thruster_force(fc, df, aa, sg, mag, tr.x, tr.y, 0.3, 1.0, s)
                r = jit.fields(stages, k)
                assert [r.X, r.Y, r.N] == pytest.approx(list(want), rel=1e-13, abs=1e-13)
            pl = jit.fields(m._st).plan
            for i in range(3):
                ang = aa[i] + sg[i] * min(mag[i], 1.0 * s_off[-1])
                assert pl.f_end[i] == pytest.approx(fc[i] + df[i] * math.exp(-s_off[-1] / 0.3), rel=1e-14, abs=1e-14)
                assert abs(math.remainder(pl.a_end[i] - ang, 2 * math.pi)) <= 1e-14 and -math.pi < pl.a_end[i] <= math.pi


@pytest.mark.parametrize("form", FORMS)
def test_wave_elevation_is_the_harmonic_sum_with_the_held_phasors_exact(warm, form):
    """The plant's wave.zeta (W1) after each step: the term-by-term sum of tests/oracles.py within its
    rounding bound (the held phasors are rotated step to step and re-anchored every PHASE_REANCHOR
    steps), and eta_WF of the point body (W3) from the other two sums: Case 1's sea, 1500 s of
    steps in the compiled form, 150 s as plain Python."""
    n = 30000 if form == "compiled" and jit.enabled() else 3000
    m = plant(form, {"sea.Hs": 1.0 / 30.0, "sea.omega0": 0.9 * math.sqrt(30.0), "sea.froude": False,
                     "rao.length": 0.0, "rao.beam": 0.0, "drift.enable": False})
    hw = m.harm
    iz, iw = OUTPUT_NAMES.index("wave.zeta"), OUTPUT_NAMES.index("eta_wf.n")
    worst = 0.0
    for j in range(n):
        o = m.step(0.05)
        if j % 97 == 0 or j > n - 40:
            t = m.t
            want = oracles.harmonic_sums(hw, [t])[:, 0]
            bound = oracles.harmonic_sums_bound(hw, [t])[:, 0]
            worst = max(worst, abs(o[iz] - want[0]) / bound[0])
            psi = m.x[2]
            cbr = math.cos(m.beta) * math.cos(psi) + math.sin(m.beta) * math.sin(psi)
            sbr = math.sin(m.beta) * math.cos(psi) - math.cos(m.beta) * math.sin(psi)
            xw, yw = m.rao[0] * cbr * want[1], m.rao[1] * sbr * want[1]  # (W3), rotated by R(psi)
            assert abs(o[iw] - (math.cos(psi) * xw - math.sin(psi) * yw)) <= 2 * bound[1] + 1e-15, j
    assert worst <= 1.0, worst


@pytest.mark.parametrize("form", FORMS)
def test_a_step_is_rk4_of_the_equations_of_motion(warm, form):
    """With the environment off and the thrust settled (T_f = 0, the angles commanded where they
    are), one plant step of dt is classical RK4 of (P1)-(P4) in matrix form (tests/oracles.py) with
    the thrust force (6), current included: the state to 1e-13 of its scale, over 200 steps."""
    p = {"wave.mode": 0, "drift.enable": False, "thr.T": 0.0, "nu0.u": 0.1, "nu0.r": 0.05}
    m = plant(form, p)
    tr = m._bank
    rng = np.random.default_rng(2)
    Vc, bc = 0.05, 1.0
    for k in range(200):
        f = rng.uniform(-5.0, 5.0, 3)
        alpha = np.array(m.thr.alpha)
        tau = np.array([np.sum(f * np.cos(alpha)), np.sum(f * np.sin(alpha)),
                        np.sum(f * (np.array(tr.x) * np.sin(alpha) - np.array(tr.y) * np.cos(alpha)))])
        x0 = np.array(m.x)

        def fx(x):
            e, v = oracles.plant_derivative(m, tau, x[:3], x[3:], (Vc, bc))
            return np.concatenate([e, v])

        h = m.dt
        k1 = fx(x0)
        k2 = fx(x0 + 0.5 * h * k1)
        k3 = fx(x0 + 0.5 * h * k2)
        k4 = fx(x0 + h * k3)
        want = x0 + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        m.step(h, f.tolist(), alpha.tolist(), [False] * 3, current_speed=Vc, current_dir=bc)
        assert np.all(np.abs(np.array(m.x) - want) <= 1e-13 * (np.abs(want) + 1.0)), k
