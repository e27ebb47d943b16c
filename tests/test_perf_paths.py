"""The per-step shortcuts of the adapters and models against the general forms they skip:
the compiled kernels' bound entry points (filter, controller) against numba's dispatcher, the
sampled-data step h = Ts against the tolerance path, and the ISE observer against the trapezoidal
rule written with numpy."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from fmus.common import jit


# --------------------------------------------------------------------------- the ISE observer
class _Sim:
    """What IseObserver reads: variable() and reader() over a table of values per tick."""

    def __init__(self, rows):
        self.rows, self.k = rows, 0

    def variable(self, c, v):
        return (c, v)

    def reader(self, flat):
        assert len(flat) == 12  # eta, eta_lf (plant), eta_d, eta_ref (ctrl), in sorted key order
        return lambda: list(self.rows[self.k])


def test_ise_observer_is_the_trapezoid_of_the_squared_errors():
    """ISE and the largest |error| of each pair from random values (headings across +-pi), against
    numpy's trapezoidal rule on the same errors, the heading error wrapped to (-180, 180] deg."""
    from master.engine.observers import IseObserver

    rng = np.random.default_rng(7)
    n = 200
    t = np.arange(n) * 0.05
    rows = rng.normal(0.0, 2.0, (n, 12))
    rows[:, [2, 5, 8, 11]] = rng.uniform(-4.0, 4.0, (n, 4))  # psi of eta, eta_d, eta_lf, eta_ref
    sim = _Sim(rows.tolist())
    obs = IseObserver()
    obs.start(sim, 0.0)
    for k in range(n):
        sim.k = k
        obs.observe(sim, k, float(t[k]))
    slot = {"eta": 0, "eta_d": 3, "eta_lf": 6, "ref": 9}
    res = obs.results()
    for name, r, p in (("setpoint", "ref", "eta"), ("trajectory", "eta_d", "eta"), ("setpoint_lf", "ref", "eta_lf")):
        e = rows[:, slot[r]:slot[r] + 3] - rows[:, slot[p]:slot[p] + 3]
        e[:, 2] = np.degrees(np.angle(np.exp(1j * e[:, 2])))
        want = np.trapezoid(e ** 2, t, axis=0) / (t[-1] - t[0])
        np.testing.assert_allclose([res[name][d] for d in ("n", "e", "psi")], want, rtol=1e-12)
        np.testing.assert_allclose(obs.max_abs[name], np.abs(e).max(axis=0), rtol=1e-12)


# --------------------------------------------------------------------------- sampled-data steps
@pytest.mark.parametrize("fmu", ["mr_ekf", "dtvsc"])
def test_a_step_of_exactly_ts_is_the_step_the_tolerance_path_takes(fmu):
    """h = Ts skips the grid tolerance; a step off Ts by round-off takes it and is the same sample:
    the two instances' outputs agree bit for bit at every step, and a round-off step is a no-op."""
    from tests.helpers import inprocess_adapter

    if fmu == "mr_ekf":
        from fmus.mr_ekf.fmu import MrEkfFmu as cls
    else:
        from fmus.dtvsc.fmu import DtvscFmu as cls
    exact, _ = inprocess_adapter(cls, "exact")
    off, _ = inprocess_adapter(cls, "off")
    Ts = exact._v[exact._ts_vr]
    rng = np.random.default_rng(3)
    inp = [i for i in exact._in_vrs if exact._types[i] == "Real"]
    t = 0.0
    for k in range(20):
        vals = rng.normal(0.0, 0.3, len(inp)).tolist()
        exact.set_real(inp, vals)
        off.set_real(inp, vals)
        assert exact.do_step(t, Ts)
        assert off.do_step(t, Ts * (1.0 + 4e-15))  # a host's summed time: off by a few ulp
        assert exact._v == off._v, k
        t = exact._time
        off._time = t
    before = list(off._v)
    assert off.do_step(t, 1e-13) and off._v == before  # a round-off step: nothing sampled


def test_time_continuity_is_checked_as_before():
    """doStep at a time off the last step's end by more than TIME_TOL x max(1, |t|) is refused, and
    within it taken (the shortcut for |d| <= TIME_TOL gives the same verdict)."""
    from fmus.common.adapter import TIME_TOL
    from fmus.dtvsc.fmu import DtvscFmu
    from tests.helpers import inprocess_adapter

    f, _ = inprocess_adapter(DtvscFmu, "c")
    Ts = f._v[f._ts_vr]
    assert f.do_step(0.0, Ts)
    t = f._time
    assert not f.do_step(t + 3 * TIME_TOL, Ts)  # refused; the state is kept
    assert not f.do_step(t - 3 * TIME_TOL, Ts)
    assert f.do_step(t + 0.5 * TIME_TOL, Ts)
    f._time = 1e4  # at large t the tolerance is relative
    assert f.do_step(1e4 + 5e3 * TIME_TOL, Ts)
    assert not f.do_step(f._time + 2e4 * TIME_TOL, Ts)


# --------------------------------------------------------------------------- bound entry points
needs_numba = pytest.mark.skipif(not jit.enabled(), reason="the entry points exist where kernels are compiled")


@needs_numba
def test_controller_samples_through_the_entry_point_as_through_the_dispatcher():
    """A controller (and a deep copy of one mid-run) samples through one bound entry point; the
    dispatcher called on copies of the same records gives the same outputs and state bit for bit."""
    from fmus.dtvsc import controller as C
    from fmus.dtvsc import kernels as K

    c = C.DtvscController()
    rng = np.random.default_rng(5)
    for k in range(30):
        if k == 10:
            c = copy.deepcopy(c)
        eta_hat, nu_hat, eta_ref = (rng.normal(0.0, 0.5, 3).tolist() for _ in range(3))
        pat = c._pats.get((False,) * c.alloc.n, (None,))[0]
        if pat is not None:
            xs, w, out = c._xs.copy(), c._w.copy(), c._out.copy()
            ref = K.dtvsc_sample(c._ctl, pat, xs, c._cur, w, out, *eta_hat, *nu_hat, *eta_ref, *eta_hat, False)
        got = c.step_outputs(eta_hat, nu_hat, eta_ref, [False] * c.alloc.n, eta_hat)
        assert C._ENTRY is not None and C._ENTRY is not K.dtvsc_sample
        if pat is not None and not ref:  # stage 1 only: the sample is one kernel call
            assert np.array_equal(out, c._out), k
            assert xs.tobytes() == c._xs.tobytes() and w.tobytes() == c._w.tobytes(), k
            assert got[:K.N_OUT - 1] == out[:K.N_OUT - 1].tolist(), k


@needs_numba
def test_filter_steps_through_the_entry_point_as_through_the_dispatcher():
    """The filter's step through its bound entry point against the dispatcher on the same arrays, bit
    for bit; a state set from outside in another layout or type is taken as C float64 first (the
    same values), and one of the wrong size is refused."""
    from fmus.common.errors import InputError
    from fmus.mr_ekf import ekf as E
    from fmus.mr_ekf import kernels as K

    f = E.MrEkf(E.EkfParams())
    nt = f.nt
    rng = np.random.default_rng(11)
    for k in range(1, 25):
        em = (rng.normal(0.0, 0.2, 3)).tolist()
        u, al = rng.normal(0.0, 1.0, nt).tolist(), rng.normal(0.0, 0.3, nt).tolist()
        xn, Pn = np.empty(f.n), np.empty((f.n, f.n))
        st = [a.copy() for a in f._views()]
        ok = K.filter_step(*st, f.x, f.P, xn, Pn, np.array(em + u + al), f.failed, k, k, 1)
        if k == 12:  # set from outside, in Fortran order (the same values)
            f.x = np.asfortranarray(f.x)
            f.P = np.asfortranarray(f.P)
        f.step(em, k, k, u, al, [False] * nt)
        assert ok and E._ENTRY is not None and E._ENTRY is not K.filter_step
        assert np.array_equal(f.x, xn) and np.array_equal(f.P, Pn), k
        assert f.P.flags.c_contiguous
    f.x = np.zeros(f.n + 1)
    with pytest.raises(InputError, match="need"):
        f.step([0.0, 0.0, 0.0], 30, 30, [0.0] * nt, [0.0] * nt, [False] * nt)
