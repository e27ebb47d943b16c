"""The filter's kernels (fmus/mr_ekf/kernels.py) run compiled and as plain Python
(``kernel.py_func``), and both against the test oracle tests/ekf_reference.py.

Where numba is usable, a filter on the compiled path is compared with one on the interpreted
path (the kernels' source as plain Python), step by step. With ``DPCOSIM_JIT=0`` both filters
run the plain source, and the comparisons with the oracle (independent numpy/scipy code) check
the equations: nothing is skipped.

Tolerances. Compiled against interpreted: the same operations in the same order, except that
BLAS (np.dot) may be numpy's or scipy's build: x per entry within 1e-12 of that entry's
largest magnitude over the run, P per entry within 1e-12 of sqrt(P_ii P_jj), the NIS within
1e-12 of max(1, NIS), the counters and the gate's decisions equal. Against the oracle: the
filter's exponential is a degree-8 Taylor polynomial (truncation <= 1.5e-12 on exp(Z), <= 8e-11
relative on Q_D, see kernels.expm_vl_rows) where the oracle uses scipy's Pade expm, and its
Joseph-form update expands differently: 1e-9 of the same scales, far below anything that moves
an estimate, while a wrong sign, index or branch is O(1). One exception, by the numerics: at a
gate re-acquisition the prior variance is inflated by y^2 first (25 m^2 on a posterior of
1e-4 m^2 here), and the correction's cancellation leaves the prior's round-off (1e-12 of the
posterior, decaying over the next steps, and into x and the NIS), so runs with re-acquisitions
compare norm-wise, to the largest entry of x, of P (P0 included) and of the NIS over the run.
"""
from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from fmus.common import jit
from fmus.common.errors import InputError
from fmus.mr_ekf import ekf as E
from fmus.mr_ekf import kernels as K
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from tests.ekf_reference import ReferenceFilter

COMPILED = jit.enabled()
RTOL = 1e-12
RTOL_ORACLE = 1e-9
ALPHA = [0.3, -1.2, 2.0]


def _pair(params=None):
    """(the default path: compiled where numba is usable, interpreted path) from one construction."""
    a = MrEkf(params)
    b = copy.deepcopy(a)
    b._jit = False
    return a, b


def _state(f):
    return dict(x=f.x.copy(), P=f.P.copy(), innov=f.innov_l, nis=f.nis, nis_pos=f.nis_pos, nis_head=f.nis_head,
                ints=(f.nis_dof, f.pos_updates, f.head_updates, f.pos_rejected, f.head_rejected, f.pos_consec,
                      f.head_consec, f.reacquired, f.last_pos_count, f.last_head_count),
                failed=np.asarray(f.failed, bool).tolist())


def _run_both(a, b, steps, p_scale="step", rtol=RTOL):
    """Step both filters (an MrEkf or a ReferenceFilter for b) through ``steps`` ((args, kwargs)
    per step) and compare after each. p_scale: x per entry to its largest magnitude over the
    run and P to sqrt(P_ii P_jj) of the step ("step"), or norm-wise, to the largest entry of x,
    of P (the initial P included) and of the NIS over the run ("run", for runs with gate
    re-acquisitions, see the module doc)."""
    sa, sb = [], []
    p0 = np.diag(b.P).copy()
    for args, kw in steps:
        a.step(*args, **kw)
        b.step(*args, **kw)
        sa.append(_state(a))
        sb.append(_state(b) if isinstance(b, MrEkf) else dict(
            x=b.x.copy(), P=b.P.copy(), innov=list(b.innov), failed=b.failed.tolist(),
            ints=tuple(b.s[k] for k in ("nis_dof", "pos_updates", "head_updates", "pos_rejected", "head_rejected",
                                        "pos_consec", "head_consec", "reacquired", "last_pos_count",
                                        "last_head_count")), **{k: b.s[k] for k in ("nis", "nis_pos", "nis_head")}))
        for name in ("nis", "nis_pos", "nis_head", "nis_dof", "pos_updates", "reacquired"):  # the FMU's outputs
            assert type(getattr(a, name)) in (int, float), name
        assert list(map(type, a.innov_l)) == [float] * 3
    xs = np.max([np.abs(s["x"]) for s in sb], axis=0)
    xs[xs == 0.0] = 1.0
    ins = np.max([np.abs(s["innov"]) for s in sb], axis=0)
    ins[ins == 0.0] = 1.0
    d_run = np.full(len(p0), np.sqrt(max(np.abs(s["P"]).max() for s in sb + [dict(P=p0)])))
    if p_scale == "run":  # norm-wise: x to its largest entry over the run, P to its largest
        xs[:] = xs.max()
    nis_run = max(1.0, max(max(s["nis"], s["nis_pos"], s["nis_head"]) for s in sb))
    for k, (u, v) in enumerate(zip(sa, sb)):
        assert u["ints"] == v["ints"] and u["failed"] == v["failed"], f"step {k}: counters/decisions differ"
        assert np.all(np.abs(u["x"] - v["x"]) <= rtol * xs), f"step {k}: x"
        d = np.sqrt(np.diag(v["P"])) if p_scale == "step" else d_run
        d = np.maximum(d, 1e-150)  # a failed thruster's d has zero variance (and zero deviation)
        assert np.all(np.abs(u["P"] - v["P"]) <= rtol * np.outer(d, d)), f"step {k}: P"
        assert np.all(np.abs(np.subtract(u["innov"], v["innov"])) <= rtol * ins), f"step {k}: innovation"
        for name in ("nis", "nis_pos", "nis_head"):
            scale = nis_run if p_scale == "run" else max(1.0, abs(v[name]))
            assert abs(u[name] - v[name]) <= rtol * scale, f"step {k}: {name}"
    return sa, sb


def _synthetic(n_steps, seed=0, nt=3, pos_every=2, dropout=None, outliers=(), head_outliers=(),
               failures=None, h=None):
    """Filter inputs of a station-keeping run: eta_m = slow drift + first-order waves + noise;
    position at 1/pos_every of the steps (none during ``dropout``, a range of steps), heading
    every step; outliers (steps) 5 m / 0.5 rad off; commands slowly varying."""
    rng = np.random.default_rng(seed)
    steps = []
    pc = hc = 0
    for k in range(n_steps):
        t = 0.1 * k
        eta = [0.3 * math.sin(0.01 * t) + 0.02 * math.sin(4.9 * t) + 0.01 * rng.standard_normal(),
               -0.2 + 0.02 * math.sin(5.1 * t + 1.0) + 0.01 * rng.standard_normal(),
               0.1 * math.sin(0.02 * t) + 0.005 * math.sin(4.7 * t) + 0.003 * rng.standard_normal()]
        if k in outliers:
            eta[0] += 5.0
        if k in head_outliers:
            eta[2] += 0.5
        if k % pos_every == 0 and not (dropout and k in dropout):
            pc += 1
        hc += 1
        u = (1.5 * np.sin(0.05 * t + np.arange(nt)) + 0.1 * rng.standard_normal(nt)).tolist() + [0.0] * (6 - nt)
        al = (np.array(ALPHA * 2)[:nt] + 0.3 * np.sin(0.03 * t + np.arange(nt))).tolist() + [0.0] * (6 - nt)
        fl = [False] * 6
        if failures:
            for i, (k0, k1) in failures.items():
                fl[i] = k0 <= k < k1
        steps.append(((eta, pc, hc, u, al, fl), {} if h is None else {"h": h}))
    return steps


_BRANCHES = ["gates", "dropout", "failures", "multistep", "no_gates"]


def _branch(case):
    """(parameters, inputs, p_scale) of a run through one of the update's branches."""
    p = EkfParams()
    kw = {}
    if case == "gates":
        kw = dict(outliers={40, 41} | set(range(200, 240)), head_outliers={60} | set(range(300, 330)))
    elif case == "dropout":
        kw = dict(dropout=range(100, 400), pos_every=1)
    elif case == "failures":
        kw = dict(failures={1: (80, 180), 2: (150, 160)})  # restored within the shorter interpreted run too
    elif case == "multistep":
        kw = dict(h=0.3, outliers={30})
    else:
        p = EkfParams(gate_pos=0.0, gate_head=0.0, gate_reacquire=0)
        kw = dict(outliers={50})
    n = 450 if COMPILED or case in ("gates", "dropout") else 200
    return p, _synthetic(n, seed=_BRANCHES.index(case), **kw), "run" if case == "gates" else "step"


# ---------------------------------------------------------------------------
# a captured Case 1 run (the closed loop's own filter inputs)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def case1_capture(system_dir):
    from benchmarks.bench_models import capture

    # identification off: its wave-model updates happen between the captured steps
    return capture("case1", 60.0 if COMPILED else 20.0, system_dir, identify=False)["ekf"]


def test_kernel_records_hold_every_thruster_the_interface_allows():
    """The thruster fields of the kernels' records have MAX_THRUSTERS entries (one compiled
    signature for every vessel), and a filter refuses more thrusters than that."""
    from fmus.common.vessel import MAX_THRUSTERS, Thruster, VesselParams

    for name in ("q_d", "p0_d", "f_max", "lx", "ly", "alpha0", "azimuth"):
        assert K.MODEL[name].shape == (MAX_THRUSTERS,), name
    assert K.STATUS["failed"].shape == (MAX_THRUSTERS,)
    v = VesselParams(thrusters=[Thruster(0.1 * i, 0.0, 5.0, True, 0.0) for i in range(MAX_THRUSTERS + 1)])
    with pytest.raises(Exception, match="n_thrusters"):
        MrEkf(EkfParams(vessel=v))


def test_compiled_step_follows_the_interpreted_one_along_case1(case1_capture):
    """Every filter step of Case 1's closed loop, from the captured initial filter; the replay
    on the default path is the run itself, bit for bit."""
    a = copy.deepcopy(case1_capture["model"])
    b = copy.deepcopy(a)
    b._jit = False
    _run_both(a, b, case1_capture["calls"])
    assert a.x.tolist() == case1_capture["out"][-1][0]


@pytest.mark.parametrize("case", _BRANCHES)
def test_compiled_step_follows_the_interpreted_one_in_every_branch(case):
    """The update's branches: heading only / position and heading, single outliers refused,
    lock-out re-acquisition by inflation (position and heading), a 30 s position dropout,
    thruster failure and restore (d zeroed, P0.d restored), h = 3 Ts, gates disabled."""
    p, steps, scale = _branch(case)
    a, b = _pair(p)
    sa, _ = _run_both(a, b, steps, p_scale=scale)
    if case == "gates":
        assert a.pos_rejected > 0 and a.head_rejected > 0 and a.reacquired >= 2
    if case == "failures":
        assert a.x[a.i_d + 1] != 0.0 and sa[100]["x"][a.i_d + 1] == 0.0


@pytest.mark.parametrize("compiled", [True, False], ids=["default_path", "interpreted"])
@pytest.mark.parametrize("case", _BRANCHES)
def test_kernel_step_follows_the_reference_filter_in_every_branch(case, compiled):
    """The same runs against the oracle (scipy's expm on the full state, the Joseph form), on
    the default path and on the interpreted one: the same decisions, estimates within 1e-9."""
    p, steps, scale = _branch(case)
    a = MrEkf(p)
    a._jit = a._jit and compiled
    _run_both(a, ReferenceFilter(a), steps, p_scale=scale, rtol=RTOL_ORACLE)


def test_compiled_step_follows_the_interpreted_one_for_other_vessels():
    """Two and five thrusters, a fixed (non-azimuth) thruster at its alpha0, a wave model set
    on the fly (new discretisation); and the same against the oracle."""
    from fmus.common.vessel import Thruster, VesselParams

    for nt, azimuth in ((2, [True, False]), (5, [True, True, False, True, True])):
        v = VesselParams(thrusters=[Thruster(x, y, 5.0, az, a0) for x, y, az, a0 in
                                    zip(np.linspace(-1.0, 1.0, nt), np.linspace(0.1, -0.1, nt), azimuth,
                                        np.linspace(0.0, 1.5, nt))])
        a, b = _pair(EkfParams(vessel=v))
        steps = _synthetic(200 if COMPILED else 60, seed=nt, nt=nt)
        half = len(steps) // 2
        c = copy.deepcopy(a)
        _run_both(c, ReferenceFilter(c), steps[:half], rtol=RTOL_ORACLE)
        _run_both(a, b, steps[:half])
        for f in (a, b):
            f.set_wave_model([4.0, 4.5, 5.0], [0.2, 0.15, 0.1], [0.02, 0.01, 0.005])
        c = copy.deepcopy(a)
        _run_both(c, ReferenceFilter(c), steps[half:], rtol=RTOL_ORACLE)
        _run_both(a, b, steps[half:])


def test_exponential_above_its_threshold_takes_the_scaled_fallback():
    """Ts = 1 s puts ||W||_inf above 0.2: the degree-12 expm_ps with scaling and squaring,
    on both paths, and the oracle agrees."""
    a, b = _pair(EkfParams(Ts=1.0))
    steps = _synthetic(60, seed=3, h=None)
    steps = [((args[0], k // 2 + 1, k + 1, *args[3:]), {}) for k, (args, _) in enumerate(steps)]
    md = a._model.view(np.recarray)[0]
    W = K.van_loan_matrix.py_func(md, a.x, K.thrust_matrix.py_func(md, ALPHA, [False] * 3), np.zeros(3),
                                  [False] * 3)
    assert float(np.abs(W).sum(axis=1).max()) > K.VL_THETA  # the fallback is taken
    c = copy.deepcopy(a)
    _run_both(a, b, steps)
    _run_both(c, ReferenceFilter(c), steps, rtol=RTOL_ORACLE)


def test_exponential_kernel_compiled_and_interpreted_below_and_above_its_threshold():
    """kernels.expm_vl_rows (rows r0: of exp(W)) compiled and as plain Python, on random Van Loan
    matrices below the gate (degree 8) and above it (expm_ps), to round-off, and both within
    their truncation bound of scipy."""
    import scipy.linalg as sla

    rng = np.random.default_rng(2)
    m = 13
    for a_norm in (0.05, 0.15, 0.8, 3.0):
        A = rng.standard_normal((m, m))
        A *= a_norm / max(np.abs(A).sum(axis=0).max(), np.abs(A).sum(axis=1).max())
        L = rng.standard_normal((m, m)) * 1e-3
        Z = np.zeros((2 * m, 2 * m))
        Z[:m, :m], Z[:m, m:], Z[m:, m:] = -A, L @ L.T, A.T
        W = np.ascontiguousarray(Z.T)
        want = K.expm_vl_rows.py_func(W, m)
        got = K.expm_vl_rows(W, m)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * np.abs(want).max())
        ref = sla.expm(W)[m:]
        np.testing.assert_allclose(want, ref, rtol=0, atol=2e-12 * np.abs(ref).max())


def test_compiled_step_refuses_what_the_interpreted_one_refuses_and_keeps_its_state():
    """NaN inputs (InputError naming the variable), a step h not a multiple of Ts, and a step
    whose result overflows (FloatingPointError): the filter is left exactly as it was."""
    a, b = _pair()
    steps = _synthetic(20, seed=5)
    _run_both(a, b, steps)
    (eta, pc, hc, u, al, fl), _ = steps[-1]
    for f in (a, b):
        snap = copy.deepcopy(f.__dict__)
        with pytest.raises(InputError, match="eta_m"):
            f.step([eta[0], float("nan"), eta[2]], pc + 1, hc + 1, u, al, fl)
        with pytest.raises(InputError, match="thrust_cmd"):
            f.step(eta, pc + 1, hc + 1, [float("inf")] + u[1:], al, fl)
        with pytest.raises(InputError, match="whole multiple"):
            f.step(eta, pc + 1, hc + 1, u, al, fl, 0.15)
        f.P = f.P.copy()
        f.P[9, 9] = f.P[10, 10] = 1.7e308  # finite, but the step's P sums to inf
        with pytest.raises(FloatingPointError, match="non-finite"), np.errstate(over="ignore"):
            f.step(eta, pc + 1, hc + 1, u, al, [True] + fl[1:])
        f.P = snap["P"]
        for name in ("x", "P", "_status", "_status_l", "failed"):
            assert np.array_equal(getattr(f, name), snap[name]) if name != "_status_l" else \
                getattr(f, name)[:16] == snap[name][:16], name
    _run_both(a, b, _synthetic(30, seed=6)[20:])


def test_compiled_filter_deepcopies_and_pickles_bit_identically_and_falls_back_without_numba(monkeypatch):
    """deepcopy and pickle of a filter continue bit for bit; a state restored where the kernels
    are not compiled takes the interpreted path."""
    a, _ = _pair()
    steps = _synthetic(40, seed=7)
    for args, kw in steps[:20]:
        a.step(*args, **kw)
    g, h = copy.deepcopy(a), pickle.loads(pickle.dumps(a))
    assert g._jit is COMPILED and h._jit is COMPILED
    for args, kw in steps[20:]:
        for f in (a, g, h):
            f.step(*args, **kw)
    for f in (g, h):
        assert np.array_equal(f.x, a.x) and np.array_equal(f.P, a.P) and f.status_l[:16] == a.status_l[:16]
    monkeypatch.setattr(E, "_jit_enabled", lambda: False)
    assert pickle.loads(pickle.dumps(a))._jit is False and copy.deepcopy(a)._jit is False


def test_the_step_kernel_is_compiled_once_or_is_its_own_source():
    """Compiled: all the runs above share one signature of filter_step, the kernel the filter
    calls (a new one costs a compile of seconds: argument types must not vary with the vessel
    or the branch taken). Interpreted: the kernel is the plain function, its own py_func."""
    from fmus.common.vessel import Thruster, VesselParams

    for nt in (1, 3, 6):
        v = VesselParams(thrusters=[Thruster(x, 0.1, 5.0, True, 0.0) for x in np.linspace(-1.0, 1.0, nt)])
        a = MrEkf(EkfParams(vessel=v))
        for args, kw in _synthetic(5, seed=8, nt=nt):
            a.step(*args, **kw)
    if COMPILED:
        assert jit.compiled_signatures(K.filter_step) == 1
    else:
        assert K.filter_step.py_func is K.filter_step and jit.compiled_signatures(K.filter_step) == 0
