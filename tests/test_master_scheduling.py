"""Scheduling of the multi-rate master, with the test-only probe FMU
(tests/fmus_testing/probe): step counts per rate, the exact Gauss-Seidel and
Jacobi semantics (closed forms), libcosim's transfer rule, FMI failures."""
from __future__ import annotations

import csv
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from master.engine.api import Manipulator, Observer
from master.engine.execution import Execution, SimulationError
from master.engine.observers import CsvRecorder
from master.system.ssd import load_ssd
from master.system.ssd_writer import write_ssd
from tests.fmus_testing import build_probe

DT = 0.05  # s, base step of these tests


@pytest.fixture(scope="module")
def probe_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("probe")
    build_probe(d)
    return d


def _chain(d, name, steps, conns, params=None):
    comps = {c: "probe.fmu" for c in steps}
    return load_ssd(write_ssd(d / f"{name}.ssd", comps, conns, step_sizes=steps, parameters=params or {}))


class SetAt(Manipulator):
    """Sets one input once, before the FMUs due at ``tick`` step."""

    def __init__(self, tick, comp, var, value):
        self.tick, self.comp, self.var, self.value = tick, comp, var, value

    def manipulate(self, sim, tick, t):
        if tick == self.tick:
            sim.set(self.comp, self.var, self.value)


class Trace(Observer):
    """Records, at every tick, the published values of some variables."""

    def __init__(self, names):
        self.names = names
        self.rows = []

    def observe(self, sim, tick, t):
        self.rows.append((tick, t, [sim.get(c, v) for c, v in self.names]))


def test_each_fmu_stepped_exactly_at_its_rate(probe_dir):
    steps = {"a": 0.05, "b": 0.1, "c": 0.15, "d": 0.25}
    sysd = _chain(probe_dir, "rates", steps, [("a", "y", "b", "x"), ("b", "y", "c", "x"), ("c", "y", "d", "x")])
    tr = Trace([(c, "t_last") for c in steps] + [(c, "h_last") for c in steps] + [(c, "steps") for c in steps])
    ex = Execution(sysd)
    ex.add_observer(tr)
    stop = 1.5
    res = ex.run(stop)
    assert res.base_step == pytest.approx(0.05)
    n_ticks = round(stop / DT)
    assert res.ticks == n_ticks
    for c, h in steps.items():
        n = round(h / DT)
        expected = math.ceil(n_ticks / n)  # steps start at ticks 0, n, 2n, ... < n_ticks
        assert res.steps[c] == expected, c
    # the probes' own counters agree, and every step had its own h
    last = tr.rows[-1][2]
    k = len(steps)
    for i, (c, h) in enumerate(steps.items()):
        assert last[2 * k + i] == res.steps[c]
        assert last[k + i] == pytest.approx(h)


def _gs_expected(k, na, a_first=True):
    """Gauss-Seidel: b steps at tick k and sees a's latest output y = time at
    the end of a's last completed step."""
    if a_first:
        return (k // na + 1) * na * DT  # a stepped at its last due tick <= k, in this tick if due
    return (-(-k // na)) * na * DT if k > 0 else 0.0  # a not yet stepped in this tick


def _jacobi_expected(k, na, nb):
    """libcosim fixed-step: the connection is transferred at ticks that are
    multiples of lcm(na, nb); then a's output is the time m*dt of that tick."""
    L = na * nb // math.gcd(na, nb)
    return (k // L) * L * DT


def _run_pair(probe_dir, na, nb, algorithm, order=None, ticks=24):
    # "z" (unconnected, every tick) pins the base step to DT whatever na, nb are
    sysd = _chain(probe_dir, f"pair_{na}_{nb}", {"a": na * DT, "b": nb * DT, "z": DT}, [("a", "y", "b", "x")],
                  {"a": {"time_gain": 1.0}})
    order = order + ["z"] if order else None
    ex = Execution(sysd, algorithm=algorithm, order=order)
    seen = []

    class Rec(Observer):
        def observe(self, sim, tick, t):
            # b's step that started at tick - nb just ended: its x_seen is published now
            if tick > 0 and tick % nb == 0:
                seen.append((tick - nb, sim.get("b", "x_seen")))

    ex.add_observer(Rec())
    ex.run(ticks * DT)
    return seen


@pytest.mark.parametrize("na,nb", [(1, 2), (2, 1), (1, 1), (2, 3)])
def test_gauss_seidel_consumer_sees_outputs_of_the_same_tick(probe_dir, na, nb):
    for k, x in _run_pair(probe_dir, na, nb, "gauss-seidel"):
        assert x == pytest.approx(_gs_expected(k, na), abs=1e-12), k


def test_gauss_seidel_order_is_the_documented_one(probe_dir):
    # with b before a, b sees a's output of the previous tick: one plant step later
    for k, x in _run_pair(probe_dir, 1, 2, "gauss-seidel", order=["b", "a"]):
        assert x == pytest.approx(_gs_expected(k, 1, a_first=False), abs=1e-12), k


@pytest.mark.parametrize("na,nb", [(1, 2), (2, 1), (1, 1), (2, 3), (3, 2)])
def test_jacobi_consumer_sees_start_of_tick_values_with_libcosim_transfer_rule(probe_dir, na, nb):
    for k, x in _run_pair(probe_dir, na, nb, "jacobi"):
        assert x == pytest.approx(_jacobi_expected(k, na, nb), abs=1e-12), k


def test_gauss_seidel_and_jacobi_differ_by_exactly_one_producer_step(probe_dir):
    """The documented difference for the paper's rates (plant 1 tick, consumer
    2 ticks): Jacobi sees the producer's output one producer step (0.05 s) older."""
    gs = _run_pair(probe_dir, 1, 2, "gauss-seidel")
    ja = _run_pair(probe_dir, 1, 2, "jacobi")
    assert [k for k, _ in gs] == [k for k, _ in ja]
    for (k, xg), (_, xj) in zip(gs, ja):
        assert xg - xj == pytest.approx(DT, abs=1e-12)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(na=st.integers(1, 4), nb=st.integers(1, 4))
def test_property_both_algorithms_match_their_closed_forms(probe_dir, na, nb):
    for k, x in _run_pair(probe_dir, na, nb, "jacobi", ticks=12):
        assert x == pytest.approx(_jacobi_expected(k, na, nb), abs=1e-12)
    for k, x in _run_pair(probe_dir, na, nb, "gauss-seidel", ticks=12):
        assert x == pytest.approx(_gs_expected(k, na), abs=1e-12)


def test_integer_and_boolean_connections_and_parameters(probe_dir):
    sysd = _chain(probe_dir, "types", {"a": 0.05, "b": 0.05},
                  [("a", "steps", "b", "k_in"), ("a", "b_seen", "b", "b_in")])
    ex = Execution(sysd, parameters={"a": {"b_in": True}})
    tr = Trace([("b", "k_seen"), ("b", "b_seen"), ("a", "steps")])
    ex.add_observer(tr)
    ex.run(0.5)
    tick, t, (k_seen, b_seen, a_steps) = tr.rows[-1]
    assert a_steps == 10
    assert k_seen == 10  # GS: b saw a's count after a's step in the same tick
    assert b_seen is True and isinstance(k_seen, int)


def test_parameters_refused_before_the_run(probe_dir):
    sysd = _chain(probe_dir, "pars", {"a": 0.05}, [])
    with pytest.raises(ValueError, match="has no variable 'nope'"):
        Execution(sysd, parameters={"a": {"nope": 1.0}})
    with pytest.raises(ValueError, match="output"):
        Execution(sysd, parameters={"a": {"y": 1.0}})
    with pytest.raises(ValueError, match="unknown component"):
        Execution(sysd, parameters={"zz": {"x": 1.0}})
    with pytest.raises(ValueError, match="whole number of base steps"):
        Execution(sysd, step_sizes={"a": 0.05}).run(0.125)


def test_failing_fmu_stops_the_run_with_name_time_and_log_and_keeps_the_record(probe_dir, tmp_path):
    sysd = _chain(probe_dir, "fail", {"a": 0.05, "b": 0.1}, [("a", "y", "b", "x")],
                  {"a": {"time_gain": 1.0}, "b": {"fail_at": 0.3}})
    ex = Execution(sysd)
    rec = CsvRecorder(tmp_path / "ts.csv", columns=[("a", "y"), ("b", "x_seen")])
    ex.add_observer(rec)
    with pytest.raises(SimulationError) as ei:
        ex.run(1.0)
    e = ei.value
    assert e.component == "b"
    assert e.time == pytest.approx(0.3)
    assert any("probe failure injected at t=0.3" in m for m in e.log)
    assert "b" in str(e) and "0.3" in str(e)
    assert e.result is not None and e.result.steps["b"] == 3
    rows = list(csv.reader(open(tmp_path / "ts.csv")))
    assert rows[0] == ["time", "a.y", "b.x_seen"]
    times = [float(r[0]) for r in rows[1:]]
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.3)  # everything up to the failure, flushed
    assert all(len(r) == 3 for r in rows)


def test_sim_access_get_set_is_due(probe_dir):
    sysd = _chain(probe_dir, "access", {"a": 0.05, "b": 0.1}, [("a", "y", "b", "x")])
    ex = Execution(sysd)
    got = []

    class O(Observer):
        def observe(self, sim, tick, t):
            got.append((tick, sim.is_due("b", tick), sim.get("a", "x"), sim.get("a", "y")))

    ex.add_manipulator(SetAt(4, "a", "x", 7.5))
    ex.add_observer(O())
    ex.run(0.4)
    assert [g[1] for g in got[:5]] == [True, False, True, False, True]
    by_tick = {g[0]: g for g in got}
    assert by_tick[4][2] == 0.0 and by_tick[5][2] == 7.5  # input set before tick 4, read back
    assert by_tick[5][3] == 7.5  # a stepped at tick 4 with x = 7.5 (time_gain 0)


def test_batch_reader_gives_what_get_gives_value_and_type(probe_dir):
    """sim.reader (the recorders' batch read: one tolist per array) against sim.get, at every
    tick, for outputs, connected inputs, an input set by a manipulator, Integers and Booleans."""
    sysd = _chain(probe_dir, "reader", {"a": 0.05, "b": 0.1},
                  [("a", "y", "b", "x"), ("a", "steps", "b", "k_in"), ("a", "b_seen", "b", "b_in")])
    ex = Execution(sysd, parameters={"a": {"b_in": True}})
    cols = [("a", "y"), ("b", "x"), ("b", "k_in"), ("a", "steps"), ("b", "y"), ("b", "k_seen")]  # in arrays
    others = [("a", "x"), ("b", "b_seen"), ("b", "b_in")]  # an unconnected input, Booleans: through get()
    seen = []

    class O(Observer):
        def start(self, sim, t0):
            self.r = sim.reader(cols)
            self.rb = sim.reader(cols + others)
            self.r1 = sim.reader(cols[:1])

        def observe(self, sim, tick, t):
            want = [sim.get(c, v) for c, v in cols]
            wb = want + [sim.get(c, v) for c, v in others]
            for got, exp in ((self.r(), want), (self.rb(), wb), (self.r1(), want[:1])):
                assert got == exp and [type(x) for x in got] == [type(x) for x in exp], (tick, got, exp)
            seen.append(want)

    ex.add_manipulator(SetAt(3, "a", "x", 2.5))
    ex.add_observer(O())
    ex.run(0.5)
    assert len(seen) == 11 and seen[-1][3] == 10 and ex.get("a", "x") == 2.5


@pytest.mark.parametrize("engine", ["fmi", "inprocess-adapter"])
def test_unchanged_inputs_are_not_set_again_and_a_manipulated_input_is_restored(probe_dir, engine, monkeypatch):
    """A consumer at twice its producer's rate gets each new value once (an FMI 2.0 input keeps
    its last set value), sees the connection's value at every step as before, and an input a
    manipulator set is overwritten by the connection at the next transfer, although the
    connected value itself did not change."""
    from benchmarks.support.inprocess import InProcessExecution
    from master.system import build

    monkeypatch.setitem(build.FMU_SPECS, "probe", ("tests.fmus_testing.probe.fmu", "ProbeFmu"))
    sysd = _chain(probe_dir, f"skip_{engine}", {"p": 0.1, "q": 0.05}, [("p", "y", "q", "x")], {"p": {"time_gain": 1.0}})
    ex = Execution(sysd) if engine == "fmi" else InProcessExecution(sysd, mode="adapter")
    calls = []
    seen = []

    class Count(Observer):
        def start(self, sim, t0):
            sim.get("q", "x_seen"), sim.get("p", "y")  # exposed now: a new output layout resends all inputs
            q = sim._slaves["q"]
            # FMI: the batched push calls the bound C function (_rset), a single set fmpy's (_set)
            for table in ((q._set, q._rset) if engine == "fmi" else (q._setters,)):
                real = table["Real"]

                def counting(*a, real=real):
                    calls.append(sim.tick)
                    return real(*a)

                table["Real"] = counting
            if engine == "fmi":
                q._bind_lists()

        def observe(self, sim, tick, t):
            if tick > 0:
                seen.append((tick - 1, sim.get("q", "x_seen"), sim.get("p", "y")))

    ex.add_observer(Count())
    ex.add_manipulator(SetAt(5, "q", "x", 99.0))  # an odd tick: p does not step, its y is unchanged
    ex.run(20 * DT)
    # q stepped at every tick with p's latest output (p steps first, at the even ticks)
    for tick, x_seen, _ in seen:
        assert x_seen == pytest.approx((tick // 2 + 1) * 0.1), tick
    assert seen[5][1] != 99.0
    # one set per new value (the even ticks); at tick 5 the manipulator's own set, then the
    # transfer's, which restores the connected value
    assert calls == sorted([k for k in range(20) if k % 2 == 0] + [5, 5])


@pytest.mark.parametrize("enabled", [True, False])
@pytest.mark.parametrize("fail", [False, True])
def test_instantiation_runs_without_the_cyclic_collector_and_the_run_restores_it(probe_dir, monkeypatch, enabled,
                                                                                 fail):
    """The FMUs are instantiated with Python's cyclic garbage collector off (start-up speed);
    the collector is as the caller had it during the loop and after the run, also when
    instantiation fails."""
    import gc

    sysd = _chain(probe_dir, "gc_state", {"p": 0.1, "q": 0.05}, [("p", "y", "q", "x")])
    ex = Execution(sysd)
    seen = {}
    orig = Execution._wire_connections

    def wire(self):
        seen["during"] = gc.isenabled()
        orig(self)
        if fail:
            raise RuntimeError("instantiation failed (test)")

    monkeypatch.setattr(Execution, "_wire_connections", wire)

    class Loop(Observer):
        def observe(self, sim, tick, t):
            seen["loop"] = gc.isenabled()

    ex.add_observer(Loop())
    was = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    try:
        if fail:
            with pytest.raises(RuntimeError, match="instantiation failed"):
                ex.run(10 * DT)
        else:
            ex.run(10 * DT)
        after = gc.isenabled()
    finally:
        (gc.enable if was else gc.disable)()
    assert seen["during"] is False
    assert after is enabled
    if not fail:
        assert seen["loop"] is enabled
