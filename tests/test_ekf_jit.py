"""The filter's compiled path (fmus/mr_ekf/kernels.py) against its interpreted reference
(fmus/mr_ekf/ekf.py), side by side on the same inputs.

Where numba is usable the compiled kernels are compared; with ``DPCOSIM_JIT=0`` the same
tests run the kernels' source as plain Python against the reference (``_jit`` set by hand),
which checks their equations without numba. Each comparison runs two filters from the same
state through the same steps and compares after every step:

* x per entry within 1e-12 of that entry's largest magnitude over the run, P per entry within
  1e-12 of sqrt(P_ii P_jj) (its correlation scale), the NIS within 1e-12 of max(1, NIS); the
  counters and the gate's decisions equal. Why these: the paths differ only in the order of
  floating-point sums (BLAS with FMA against explicit loops) at about 1e-16 relative per
  operation; along Case 1 (3000 steps) the largest deviations are 1.6e-13, 2e-14 and 4e-13
  of these scales. A wrong sign, index or branch shows up as O(1) or, for a term of the
  Van Loan series, at least 1e-6. One exception, by the numerics: at a gate re-acquisition
  the prior variance is inflated by y^2 first (25 m^2 on a posterior of 1e-4 m^2 here), and
  the correction's cancellation leaves the prior's round-off (1e-12 of the posterior, decaying
  over the next steps, and into x and the NIS), so runs with re-acquisitions compare
  norm-wise instead, to the largest entry of x, of P (P0 included) and of the NIS over the run, as
  tests/test_perf_fastpaths.py compares the short-form correction with the Joseph form.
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

COMPILED = jit.enabled()
RTOL = 1e-12
ALPHA = [0.3, -1.2, 2.0]


def _pair(params=None):
    """(compiled path, interpreted path) from the same construction."""
    a = MrEkf(params)
    E._load_kernels()
    a._jit = True  # the kernels: compiled, or their plain-Python source under DPCOSIM_JIT=0
    b = copy.deepcopy(a)
    b._jit = False
    return a, b


def _state(f):
    return dict(x=f.x.copy(), P=f.P.copy(), innov=f.innov_l, nis=f.nis, nis_pos=f.nis_pos, nis_head=f.nis_head,
                ints=(f.nis_dof, f.pos_updates, f.head_updates, f.pos_rejected, f.head_rejected, f.pos_consec,
                      f.head_consec, f.reacquired, f.last_pos_count, f.last_head_count),
                failed=list(f._failed_l))


def _run_both(a, b, steps, p_scale="step"):
    """Step both filters through ``steps`` ((args, kwargs) per step) and compare after each.
    p_scale: x per entry to its largest magnitude over the run and P to sqrt(P_ii P_jj) of the
    step ("step"), or norm-wise, to the largest entry of x, of P (the initial P included) and
    of the NIS over the run ("run", for runs with gate re-acquisitions, see the module doc)."""
    sa, sb = [], []
    p0 = np.diag(b.P).copy()
    for args, kw in steps:
        a.step(*args, **kw)
        b.step(*args, **kw)
        sa.append(_state(a))
        sb.append(_state(b))
        if COMPILED:  # the attributes keep their Python types (the FMU's outputs)
            for name in ("nis", "nis_pos", "nis_head", "nis_dof", "pos_updates", "reacquired"):
                assert type(getattr(a, name)) is type(getattr(b, name)), name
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
        assert np.all(np.abs(u["x"] - v["x"]) <= RTOL * xs), f"step {k}: x"
        d = np.sqrt(np.diag(v["P"])) if p_scale == "step" else d_run
        d = np.maximum(d, 1e-150)  # a failed thruster's d has zero variance (and zero deviation)
        assert np.all(np.abs(u["P"] - v["P"]) <= RTOL * np.outer(d, d)), f"step {k}: P"
        assert np.all(np.abs(np.subtract(u["innov"], v["innov"])) <= RTOL * ins), f"step {k}: innovation"
        for name in ("nis", "nis_pos", "nis_head"):
            scale = nis_run if p_scale == "run" else max(1.0, abs(v[name]))
            assert abs(u[name] - v[name]) <= RTOL * scale, f"step {k}: {name}"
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


# ---------------------------------------------------------------------------
# a captured Case 1 run (the closed loop's own filter inputs)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def case1_capture(system_dir):
    from benchmarks.bench_models import capture

    return capture("case1", 60.0 if COMPILED else 20.0, system_dir)["ekf"]


def test_kernel_constants_are_the_reference_constants():
    assert K.VL_THETA == E._VL_THETA and K.PS_THETA == E._PS_THETA
    assert np.array_equal(K.VL_COEF, E._VL_COEF) and np.array_equal(K.PS_COEF, E._PS_COEF)
    assert K.TWO_PI == E.TWO_PI
    assert K.H_LEN == E._H_LEN and K.H_WIDX == E._H_LEN - 1


def _pool_parts(f):
    """The arrays that MrEkf._pack lays out in the pools, read back through their header."""
    h = f._ipool[:K.H_LEN].tolist()
    nt, w, n = h[K.H_NT], h[K.H_W], h[K.H_N]
    fp = f._fpool
    return dict(par=fp[h[K.H_PAR]:h[K.H_PAR] + 5], thr=fp[h[K.H_THR]:h[K.H_THR] + 5 * nt].reshape(5, nt),
                Minv=fp[h[K.H_MINV]:h[K.H_MINV] + 9].reshape(3, 3), D=fp[h[K.H_D]:h[K.H_D] + 9].reshape(3, 3),
                buf=fp[h[K.H_BUF]:h[K.H_BUF] + 4 * w * w].reshape(4, w, w),
                Phi=fp[h[K.H_PHI]:h[K.H_PHI] + n * n].reshape(n, n), Qf=fp[h[K.H_QF]:h[K.H_QF] + n * n].reshape(n, n),
                widx=f._ipool[h[K.H_WIDX]:], end=h[K.H_QF] + n * n)


@pytest.mark.parametrize("nt", [1, 3, 6])
def test_the_pool_holds_the_kernels_arrays_and_copies_have_their_own(nt):
    """MrEkf._pack: every section of the float and int pools is the array it stands for (the
    kernel's constants, the templates, widx), the pool ends with the last one; _buf, _Phi and _Qf
    are views of the pool, and a deepcopy's or an unpickled copy's views are of the copy's pool."""
    from fmus.common.vessel import Thruster, VesselParams

    v = VesselParams(thrusters=[Thruster(x, 0.1, 5.0, True, 0.0) for x in np.linspace(-1.0, 1.0, nt)])
    f, _ = _pair(EkfParams(vessel=v))
    for args, kw in _synthetic(3, seed=nt, nt=nt):
        f.step(*args, **kw)
    parts = _pool_parts(f)
    par, thr, Minv, D = f._kconst
    for name, want in (("par", par), ("thr", thr), ("Minv", Minv), ("D", D), ("buf", f._buf), ("Phi", f._Phi),
                       ("Qf", f._Qf), ("widx", f._widx)):
        assert parts[name].shape == want.shape and np.array_equal(parts[name], want), name
    assert parts["end"] == f._fpool.size
    assert np.array_equal(parts["Minv"], f.Minv) and np.array_equal(parts["D"], f.D)
    for g in (f, copy.deepcopy(f), pickle.loads(pickle.dumps(f))):
        for name in ("_buf", "_Phi", "_Qf"):
            assert np.shares_memory(getattr(g, name), g._fpool), name
            assert g is f or not np.shares_memory(getattr(g, name), f._fpool), name
        assert np.array_equal(g._buf, f._buf) and np.array_equal(g._Phi, f._Phi) and np.array_equal(g._Qf, f._Qf)


def test_compiled_step_follows_the_interpreted_one_along_case1(case1_capture):
    """Every filter step of Case 1's closed loop (600 steps), from the captured initial filter."""
    a = copy.deepcopy(case1_capture["model"])
    E._load_kernels()
    a._jit = True
    b = copy.deepcopy(a)
    b._jit = False
    _run_both(a, b, case1_capture["calls"])
    if COMPILED:  # and the capture itself was made on the compiled path: the replay is that run
        assert a.x.tolist() == case1_capture["out"][-1][0]


@pytest.mark.parametrize("case", ["gates", "dropout", "failures", "multistep", "no_gates"])
def test_compiled_step_follows_the_interpreted_one_in_every_branch(case):
    """The update's branches: heading only / position and heading, single outliers refused,
    lock-out re-acquisition by inflation (position and heading), a 30 s position dropout,
    thruster failure and restore (d zeroed, P0.d restored), h = 3 Ts, gates disabled."""
    p = EkfParams()
    kw = {}
    if case == "gates":
        kw = dict(outliers={40, 41} | set(range(200, 240)), head_outliers={60} | set(range(300, 330)))
    elif case == "dropout":
        kw = dict(dropout=range(100, 400), pos_every=1)
    elif case == "failures":
        kw = dict(failures={1: (80, 250), 2: (150, 160)})
    elif case == "multistep":
        kw = dict(h=0.3, outliers={30})
    else:
        p = EkfParams(gate_pos=0.0, gate_head=0.0, gate_reacquire=0)
        kw = dict(outliers={50})
    a, b = _pair(p)
    seed = ["gates", "dropout", "failures", "multistep", "no_gates"].index(case)
    sa, _ = _run_both(a, b, _synthetic(450 if COMPILED else 150, seed=seed, **kw),
                      p_scale="run" if case == "gates" else "step")
    if case == "gates" and COMPILED:
        assert a.pos_rejected > 0 and a.head_rejected > 0 and a.reacquired >= 2
    if case == "failures" and COMPILED:
        assert a.x[a.i_d + 1] != 0.0 and sa[100]["x"][a.i_d + 1] == 0.0


def test_compiled_step_follows_the_interpreted_one_for_other_vessels():
    """Two and five thrusters, a fixed (non-azimuth) thruster at its alpha0, a wave model set
    on the fly (new discretisation)."""
    from fmus.common.vessel import Thruster, VesselParams

    for nt, azimuth in ((2, [True, False]), (5, [True, True, False, True, True])):
        v = VesselParams(thrusters=[Thruster(x, y, 5.0, az, a0) for x, y, az, a0 in
                                    zip(np.linspace(-1.0, 1.0, nt), np.linspace(0.1, -0.1, nt), azimuth,
                                        np.linspace(0.0, 1.5, nt))])
        a, b = _pair(EkfParams(vessel=v))
        steps = _synthetic(200 if COMPILED else 60, seed=nt, nt=nt)
        half = len(steps) // 2
        _run_both(a, b, steps[:half])
        for f in (a, b):
            f.set_wave_model([4.0, 4.5, 5.0], [0.2, 0.15, 0.1], [0.02, 0.01, 0.005])
        _run_both(a, b, steps[half:])


def test_exponential_above_its_threshold_takes_the_scaled_fallback():
    """Ts = 1 s puts ||W||_inf above 0.2: the degree-12 expm_ps with scaling and squaring,
    on both paths (the compiled one checked against the reference's choice)."""
    a, b = _pair(EkfParams(Ts=1.0))
    steps = _synthetic(60, seed=3, h=None)
    steps = [((args[0], k // 2 + 1, k + 1, *args[3:]), {}) for k, (args, _) in enumerate(steps)]
    _run_both(a, b, steps[:1])
    assert float(np.abs(a._buf[1]).sum(axis=1).max()) > K.VL_THETA  # the fallback was taken
    _run_both(a, b, steps[1:])


def test_exponential_kernel_is_the_reference_below_and_above_its_threshold():
    """kernels.expm_vl_rows against ekf._expm_vl_rows (rows r0: of exp(W)) on random Van Loan
    matrices, below the gate (degree 8) and above it (expm_ps), to round-off."""
    rng = np.random.default_rng(2)
    m = 13
    for a_norm in (0.05, 0.15, 0.8, 3.0):
        A = rng.standard_normal((m, m))
        A *= a_norm / max(np.abs(A).sum(axis=0).max(), np.abs(A).sum(axis=1).max())
        L = rng.standard_normal((m, m)) * 1e-3
        Z = np.zeros((2 * m, 2 * m))
        Z[:m, :m], Z[:m, m:], Z[m:, m:] = -A, L @ L.T, A.T
        buf = np.empty((4, 2 * m, 2 * m))
        buf[0] = np.eye(2 * m)
        buf[1] = Z.T
        want = E._expm_vl_rows(buf, m)
        got = K.expm_vl_rows(buf[1], m, np.empty((2 * m, 2 * m)), np.empty((2 * m, 2 * m)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * np.abs(want).max())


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
            f.step(eta, pc, hc, u, al, fl)
        f.P = snap["P"]
        for name in ("x", "P", "pos_updates", "head_updates", "last_pos_count", "_innov_l", "nis"):
            assert np.array_equal(getattr(f, name), snap[name]), name
    _run_both(a, b, _synthetic(30, seed=6)[20:])


def test_compiled_filter_deepcopies_and_pickles_bit_identically_and_falls_back_without_numba(monkeypatch):
    """deepcopy and pickle of a filter on the compiled path continue bit for bit; a state
    restored where the kernels are not compiled takes the interpreted path."""
    a, _ = _pair()
    steps = _synthetic(40, seed=7)
    for args, kw in steps[:20]:
        a.step(*args, **kw)
    g, h = copy.deepcopy(a), pickle.loads(pickle.dumps(a))
    assert g._jit is COMPILED and h._jit is COMPILED  # _jit True by hand stays so only where it compiles
    if COMPILED:
        for args, kw in steps[20:]:
            for f in (a, g, h):
                f.step(*args, **kw)
        for f in (g, h):
            assert np.array_equal(f.x, a.x) and np.array_equal(f.P, a.P)
    monkeypatch.setattr(E, "_jit_enabled", lambda: False)
    assert pickle.loads(pickle.dumps(a))._jit is False and copy.deepcopy(a)._jit is False


def test_the_step_kernel_is_compiled_once():
    """All the runs above share one signature of filter_step_pool, the kernel the filter calls
    (a new one costs a compile of seconds: argument types must not vary with the vessel or the
    branch taken; filter_step, called inside it, is compiled within it)."""
    if not COMPILED:
        pytest.skip("kernels interpreted (DPCOSIM_JIT=0 or no numba)")
    a, _ = _pair()
    for args, kw in _synthetic(5, seed=8):
        a.step(*args, **kw)
    assert jit.compiled_signatures(K.filter_step_pool) == 1
