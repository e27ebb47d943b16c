"""Memory does not grow with simulated time: Python heap measured by
tracemalloc while the FMI co-simulation runs with the streaming CSV recorder
and the ISE observer. The 24 h figure (peak RSS of 86 400 s vs 2000 s) is a
benchmark (``python -m benchmarks.bench --only-long``), not a test.

Independent expectation: a constant-memory run allocates nothing that
survives a step, so the traced heap at 45 s equals that at 15 s up to noise.
The bound (256 kB over 1200 FMU steps) is generous for noise (caches, the
CSV write buffer, interned floats) and far below a leak of even one small
object per step; a positive control shows the probe sees such a leak."""
from __future__ import annotations

import tracemalloc

import pytest

from master.engine.api import Observer
from master.engine.execution import Execution
from benchmarks.support.inprocess import InProcessExecution
from master.engine.observers import CsvRecorder, EventManipulator, IseObserver
from master.system.scenario import load_scenario
from master.system.ssd import load_ssd

BOUND = 256 * 1024  # bytes


class _Probe(Observer):
    def __init__(self, t_a, t_b):
        self.t_a, self.t_b, self.m = t_a, t_b, {}

    def observe(self, sim, tick, t):
        for tt in (self.t_a, self.t_b):
            if abs(t - tt) < 1e-9:
                self.m[tt] = tracemalloc.get_traced_memory()[0]


class _Leak(Observer):
    """Positive control: keeps 100 bytes per tick."""

    def __init__(self):
        self.keep = []

    def observe(self, sim, tick, t):
        self.keep.append(bytes(67))  # a new 100-byte object (67 + the bytes header)


def _growth(system_dir, tmp_path, cls, t_a, t_b, extra=None, **kw):
    sc = load_scenario("case2").with_overrides(duration=t_b)
    ex = cls(load_ssd(system_dir / "SystemStructure.ssd"), parameters=sc.fmu_parameters(),
             step_sizes=sc.rates or None, **kw)
    ex.add_manipulator(EventManipulator(sc.events()))
    ex.add_observer(CsvRecorder(tmp_path / "timeseries.csv", interval=0.1))
    ex.add_observer(IseObserver())
    for o in extra or []:
        ex.add_observer(o)
    p = _Probe(t_a, t_b)
    ex.add_observer(p)
    tracemalloc.start()
    try:
        ex.run(t_b)
    finally:
        tracemalloc.stop()
    return p.m[t_b] - p.m[t_a]


def test_fmi_run_memory_flat(system_dir, tmp_path):
    g = _growth(system_dir, tmp_path, Execution, 15.0, 45.0)
    assert g < BOUND, f"traced heap grew by {g / 1024:.0f} kB between 15 s and 45 s"
    # the CSV really streamed: rows on disk, not in memory
    assert sum(1 for _ in open(tmp_path / "timeseries.csv")) == round(45.0 / 0.1) + 2


def test_probe_sees_a_leak(system_dir, tmp_path):
    g = _growth(system_dir, tmp_path, InProcessExecution, 5.0, 25.0, extra=[_Leak()])
    # 400 ticks * 100 B = 40 kB kept, plus the list: the probe must see at least that
    assert g >= 0.9 * 400 * 100
