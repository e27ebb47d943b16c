"""The plant's compiled step (fmus/vessel_plant/kernels.py) against its interpreted step.

Both paths run side by side on the same inputs, and every step's outputs and state must
agree to RTOL of the column's scale over the run (the largest magnitude the interpreted
run reached; the east and north wave motion share one scale, since in head seas eta_WF.e
is zero in exact arithmetic and its values are the rounding of eta_WF.n's). Why 1e-12:
the two paths do the same operations in the same order except for the summation order
and fused multiply-adds of the compiled code and its libm calls on whole arrays; that
rounding (a few eps on sums of 100-200 terms) is propagated by a damped ODE, and over
6000 steps of a Case 1 capture the largest difference seen was 2.2e-14 of the column
scale. Counts, sensor sample numbers and types must be equal exactly.

Skipped when kernels are interpreted (DPCOSIM_JIT=0 or no numba), except the tests of
the configurations the compiled step leaves to the interpreted one.
"""
from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from fmus.common.errors import InputError
from fmus.common.jit import enabled
from fmus.common.vessel import MAX_THRUSTERS
from fmus.vessel_plant.model import OUTPUT_NAMES, VesselPlant

RTOL = 1e-12
compiled = pytest.mark.skipif(not enabled(), reason="kernels interpreted (DPCOSIM_JIT=0 or numba missing)")
WF = [OUTPUT_NAMES.index("eta_wf.n"), OUTPUT_NAMES.index("eta_wf.e")]


@pytest.fixture(scope="module")
def warm():
    """Compile (or load) the kernel once for the module."""
    if enabled():
        VesselPlant().step(0.05, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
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
    """Run both paths; returns the two models and the largest |difference| / scale per output."""
    a, b = VesselPlant(params, jit=False), VesselPlant(params)
    assert not a.jit and b.jit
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
                      m.head.value, m.thr.f, m.thr.alpha) for m in (a, b)]  # read from the state array in b
        assert [[type(v) for v in (*p, *p[2], *p[5], *p[8], *p[9], *p[10])] for p in published] == \
               [[type(v) for v in (*published[0], *published[0][2], *published[0][5], *published[0][8],
                                   *published[0][9], *published[0][10])]] * 2
        outs_a.append(oa)
        outs_b.append(ob)
        xs_a.append(a.x + a.thr.f + a.thr.alpha)
        xs_b.append(b.x + b.thr.f + b.thr.alpha)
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
}


@compiled
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_step_is_the_interpreted_step(warm, name):
    a, b, wo, wx = side_by_side(CASES[name], 400)
    check(wo, wx)


@compiled
@pytest.mark.parametrize("h", [0.1, 0.13, 0.02, 0.5])
def test_compiled_step_at_other_communication_steps(warm, h):
    """Several nodes per step, sensor instants off the grid, steps shorter than dt."""
    a, b, wo, wx = side_by_side({"sea.Hs": 0.895, "sea.omega0": 0.925, "sea.dir": 2.5}, 120, h=h)
    check(wo, wx)


@compiled
def test_compiled_step_with_changing_step_sizes_and_many_nodes(warm):
    """A 2 s step with 200 Hz position fixes (more nodes than the work arrays hold at first, noise
    rows across a block boundary) between short ones, and a fast turn (many hull windows in one step)."""
    p = {"sea.Hs": 0.895, "sea.omega0": 0.925, "pos.rate": 200.0, "head.rate": 70.0, "nu0.r": 2.0}
    a, b, wo, wx = side_by_side(p, 30, h=lambda k: 2.0 if k % 3 == 0 else 0.07)
    check(wo, wx)
    assert b.pos.count > 2048 and b._jwk.shape[1] > 2 * 4 + 1 and b._jhullm.shape[0] > 16


@compiled
def test_compiled_step_keeps_errors_and_atomicity(warm):
    """Bad inputs raise the interpreted path's InputError; a failing step leaves the model as it was."""
    a, b = VesselPlant(jit=False), VesselPlant()
    for k in range(5):
        a.step(0.05, *inputs(k))
        b.step(0.05, *inputs(k))
    twin = copy.deepcopy(b)
    bad = [((0.05, [1.0, math.nan, 0.0], [0.0] * 3), {}),
           ((0.05, [1.0, 0.0, 0.0], [0.0, math.inf, 0.0]), {}),
           ((0.05,), {"current_speed": -0.1}),
           ((0.05,), {"pos_offset": (0.0, math.nan)}),
           ((0.0,), {}), ((math.nan,), {}),
           ((0.05, [1e308, 1e308, 0.0]), {})]  # finite inputs whose sum overflows
    for args, kw in bad:
        with pytest.raises(InputError) as ea:
            a.step(*args, **kw)
        with pytest.raises(InputError) as eb:
            b.step(*args, **kw)
        assert str(ea.value) == str(eb.value)
    assert b.step(0.05, *inputs(5)) == twin.step(0.05, *inputs(5))

    p = {"nu0.u": 1e200}  # the quadratic damping overflows: the state becomes non-finite
    a, b = VesselPlant(p, jit=False), VesselPlant(p)
    before = repr((b.outputs(), b.x, b.t, b._jst.tolist(), b._jzc.tolist()))  # the work arrays may change
    with pytest.raises(FloatingPointError) as ea:
        a.step(0.05)
    with pytest.raises(FloatingPointError) as eb:
        b.step(0.05)
    assert str(ea.value).split(":")[0] == str(eb.value).split(":")[0]
    assert repr((b.outputs(), b.x, b.t, b._jst.tolist(), b._jzc.tolist())) == before


@compiled
def test_compiled_model_copies_and_pickles_mid_run(warm):
    """deepcopy and pickle (the FMU state) of a compiled model continue exactly as the original."""
    m = VesselPlant({"sea.Hs": 0.895, "sea.omega0": 0.925})
    steps = list(schedule(60))
    for args in steps[:30]:
        m.step(0.05, *args)
    c, p = copy.deepcopy(m), pickle.loads(pickle.dumps(m))
    assert c.jit and p.jit
    for args in steps[30:]:
        o = m.step(0.05, *args)
        assert c.step(0.05, *args) == o
        assert p.step(0.05, *args) == o


@compiled
def test_a_compiled_step_with_fmu_sized_inputs(warm):
    """The FMU passes MAX_THRUSTERS entries per thruster input (the extra ones ignored), or fewer."""
    a, b = VesselPlant(jit=False), VesselPlant()
    for args in ([1.0, 2.0, 3.0, 9.0, 9.0, 9.0], [0.1, 0.2, 0.3, 9.0, 9.0, 9.0], [False] * 6), ([1.0], [0.5], []):
        oa, ob = a.step(0.05, *args), b.step(0.05, *args)
        assert np.allclose(oa, ob, rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("p", [{"bias.enable": True}, {"wind.speed": 10.0}, {"wave.mode": 2}])
def test_configurations_the_kernel_leaves_out_run_interpreted(p):
    """Bias, wind and the linear wave model take the interpreted step (and still step)."""
    m = VesselPlant(p)
    assert not m.jit and not m.jit_covers()
    ref = VesselPlant(p, jit=False)
    for k in range(20):
        assert m.step(0.05, *inputs(k)) == ref.step(0.05, *inputs(k))


def fmu_inputs(args):
    """step()'s arguments after h as the FMU's input list (fmu.py: MAX_THRUSTERS per thruster input)."""
    tc, ac, fl, pdo, hdo, off, cs, cd = args
    pad = [0.0] * (MAX_THRUSTERS - len(tc))
    return [*tc, *pad, *ac, *pad, *fl, *[False] * len(pad), pdo, hdo, off[0], off[1], cs, cd]


@pytest.mark.parametrize("jit", [False, True])
def test_step_inputs_is_step_on_the_fmu_input_list(warm, jit):
    """VesselPlant.step_inputs (what the FMU calls, its flat input list packed as it is) steps as
    step() does, on either path, and refuses the same bad inputs with the same message."""
    if jit and not enabled():
        pytest.skip("kernels interpreted (DPCOSIM_JIT=0 or numba missing)")
    p = {"sea.Hs": 0.895, "sea.omega0": 0.925}
    a, b = VesselPlant(p, jit=jit), VesselPlant(p, jit=jit)
    assert b.jit == jit
    for args in schedule(80):
        assert b.step_inputs(0.05, fmu_inputs(args)) == a.step(0.05, *args)
        assert (b.t, b.x, b.pos.value, b.head.count, b.thr.alpha) == (a.t, a.x, a.pos.value, a.head.count,
                                                                      a.thr.alpha)
    twin = copy.deepcopy(b)
    for k, bad in ((1, math.nan), (8, math.inf), (22, -0.1), (20, math.nan)):  # thrust, alpha, speed, offset
        args = fmu_inputs(inputs(3))
        args[k] = bad
        with pytest.raises(InputError) as ea:
            a.step(0.05, *inputs(3)[:0], *(args[0:6], args[6:12], args[12:18], args[18], args[19],
                                           (args[20], args[21]), args[22], args[23]))
        with pytest.raises(InputError) as eb:
            b.step_inputs(0.05, args)
        assert str(ea.value) == str(eb.value)
    assert b.step_inputs(0.05, fmu_inputs(inputs(4))) == twin.step_inputs(0.05, fmu_inputs(inputs(4)))


@compiled
def test_a_copied_compiled_model_has_a_pool_of_its_own(warm):
    """The compiled model's arrays are views of one pool; a deepcopy or unpickled copy makes its
    views of its own pool again (a copied view is a copy), and stepping one never moves the other."""
    m = VesselPlant({"sea.Hs": 0.895, "sea.omega0": 0.925})
    for args in schedule(10):
        m.step(0.05, *args)
    for k, make in enumerate((copy.deepcopy, lambda x: pickle.loads(pickle.dumps(x)))):
        c = make(m)
        assert type(c) is type(m) and c._jfp is not m._jfp
        for name in ("_jst", "_jout", "_jwk", "_jmc", "_jiw", "_jhullm"):
            assert np.shares_memory(getattr(c, name), c._jfp if name not in ("_jiw", "_jhullm") else c._jip), name
        before = (c.t, c.x, c.pos.value)
        m.step(0.05, *inputs(11 + k))
        assert (c.t, c.x, c.pos.value) == before
        assert c.step(0.05, *inputs(11 + k)) == m.outputs()
        m = c
