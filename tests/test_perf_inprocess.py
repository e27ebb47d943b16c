"""The in-process backend (benchmarks/support/inprocess.py, baseline (b) of
``python -m benchmarks.bench``) runs the same models by the same schedule: its
trajectories equal the FMI run's. Independent expectation: the FMI path
(pythonfmu C++ + fmpy ctypes) passes C doubles, which are Python floats, so
nothing may differ, not even in the last bit."""
from __future__ import annotations

import numpy as np
import pytest

from master.engine.api import Observer
from master.engine.execution import Execution
from benchmarks.support.inprocess import InProcessExecution
from master.engine.observers import CsvRecorder, EventManipulator
from benchmarks.support.timing import BreakdownTimer
from master.system.scenario import load_scenario
from master.system.ssd import load_ssd


class _Rec(Observer):
    def start(self, sim, t0):
        self.cols = CsvRecorder.default_columns(sim)
        self.read = sim.reader(self.cols)
        self.rows = []

    def observe(self, sim, tick, t):
        self.rows.append([float(x) for x in self.read()])


def _run(system_dir, cls, algorithm, duration=6.0, faults=True, **kw):
    sc = load_scenario("case2").with_overrides(duration=duration)
    ev = sc.events()
    if faults:  # a fault in the middle: the manipulator path must behave the same too
        ev = sorted(ev + [(3.0, "plant", "thruster_failed[2]", True), (3.0, "ctrl", "thruster_failed[2]", True)],
                    key=lambda e: e[0])
    ex = cls(load_ssd(system_dir / "SystemStructure.ssd"), algorithm=algorithm, parameters=sc.fmu_parameters(),
             step_sizes=sc.rates or None, **kw)
    ex.add_manipulator(EventManipulator(ev))
    rec = _Rec()
    ex.add_observer(rec)
    tm = BreakdownTimer()
    ex.add_observer(tm)
    res = ex.run(sc.duration)
    return rec, res, tm.result()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_inprocess_model_equals_fmi_bitwise(system_dir, algorithm):
    a, ra, _ = _run(system_dir, Execution, algorithm)
    b, rb, tb = _run(system_dir, InProcessExecution, algorithm, mode="model")
    assert a.cols == b.cols
    A, B = np.array(a.rows), np.array(b.rows)
    assert A.shape == B.shape and A.shape[0] == round(6.0 / 0.05) + 1
    assert np.array_equal(A, B, equal_nan=True), f"max |diff| {np.nanmax(np.abs(A - B))}"
    assert ra.steps == rb.steps == {"plant": 120, "ekf": 60, "ctrl": 60}
    # the trajectory is not trivially constant (the test could not fail otherwise)
    i = a.cols.index(("plant", "eta.n"))
    assert np.ptp(A[:, i]) > 1e-4
    # the breakdown counted every step
    assert {c: d["steps"] for c, d in tb["components"].items()} == rb.steps


def test_inprocess_adapter_mode_equals_fmi_bitwise(system_dir):
    a, _, _ = _run(system_dir, Execution, "gauss-seidel", duration=3.0, faults=False)
    b, _, _ = _run(system_dir, InProcessExecution, "gauss-seidel", duration=3.0, faults=False, mode="adapter")
    assert np.array_equal(np.array(a.rows), np.array(b.rows), equal_nan=True)


def test_inprocess_refuses_bad_parameter_like_fmi(system_dir):
    """An out-of-range parameter is refused by the same adapter checks, naming the variable."""
    from master.engine.execution import SimulationError

    sysd = load_ssd(system_dir / "SystemStructure.ssd")
    ex = InProcessExecution(sysd, parameters={"plant": {"sea.Hs": -1.0}})
    with pytest.raises(SimulationError, match="sea.Hs"):
        ex.run(1.0)


def test_instruction_counts_are_read_from_callgrind_output_and_spans_checked(tmp_path, monkeypatch):
    """The bench's --instructions figures: the total comes from callgrind's summary line
    (older files: totals), and a span that cannot give a rate is refused before any run."""
    from benchmarks.support import measure

    f = tmp_path / "cg.out"
    f.write_text("# callgrind format\nversion: 1\nevents: Ir\nfn=(1) main\n3 17\nsummary: 123456789\n")
    assert measure.callgrind_total(f) == 123456789
    f.write_text("events: Ir\nfn=(1) main\n3 17\ntotals: 42\n")
    assert measure.callgrind_total(f) == 42
    f.write_text("events: Ir\nfn=(1) main\n")
    with pytest.raises(RuntimeError, match="no 'summary:'"):
        measure.callgrind_total(f)
    for span in ((30.0, 10.0), (0.0, 10.0), (5.0, 5.0)):
        with pytest.raises(ValueError, match="T1 < T2"):
            measure.count_instructions("b", tmp_path, span=span, valgrind="/bin/true")
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(RuntimeError, match="valgrind is not on PATH"):
        measure.count_instructions("b", tmp_path)
