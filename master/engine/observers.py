"""Observers of the master (master/engine/api.py): streaming CSV recorder, ISE
metrics, progress; and the scenario event manipulator.

ISE (paper Section 5): ISE = (t_f - t_0)^-1 * integral_{t_0}^{t_f} e(t)^2 dt per
DOF, i.e. the mean squared error, in m^2 (n, e) and deg^2 (psi), with the
heading error wrapped to (-180, 180] deg. The integral is the trapezoidal rule
over every base tick (0.05 s in the paper system).

Error definitions (the paper's e(t) = eta_des(t) - eta(t) is ambiguous, see
docs/MASTER.md):

* ``eta`` is the plant's **true total position** ``eta.n/e/psi`` (low
  frequency + first-order wave motion): what the position sensors measure,
  without their noise. The variant against the low-frequency position
  ``eta_lf`` is reported too.
* ``eta_des`` is either the **step setpoint** of Table 2 (the controller's
  input ``eta_ref``; the variant set beside Table 3) or the **bounded
  reference trajectory** ``eta_d`` produced by the controller.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from master.engine.api import Manipulator, Observer

_DEG = 180.0 / math.pi


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi] (rad)."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class _Ise:
    """Trapezoidal mean of the squared error of one (reference, position) pair."""

    def __init__(self):
        self.acc = [0.0, 0.0, 0.0]
        self.prev: list[float] | None = None
        self.t_prev = 0.0
        self.t0: float | None = None
        self.n = 0

    def add(self, t: float, e: list[float]) -> None:
        self.add3(t, e[0], e[1], e[2])

    def add3(self, t: float, e0: float, e1: float, e2: float) -> None:
        """One sample of the errors (e0, e1, e2) at time t (s): the trapezoid since the last."""
        s0, s1, s2 = e0 * e0, e1 * e1, e2 * e2
        if self.prev is not None:
            h = t - self.t_prev
            a, p = self.acc, self.prev
            a[0] += 0.5 * h * (s0 + p[0])
            a[1] += 0.5 * h * (s1 + p[1])
            a[2] += 0.5 * h * (s2 + p[2])
        else:
            self.t0 = t
        self.prev, self.t_prev = (s0, s1, s2), t
        self.n += 1

    def result(self) -> dict[str, float] | None:
        if self.t0 is None or self.t_prev <= self.t0:
            return None
        T = self.t_prev - self.t0
        return {"n": self.acc[0] / T, "e": self.acc[1] / T, "psi": self.acc[2] / T}


class IseObserver(Observer):
    """ISE per DOF of the plant position against the controller's setpoint
    input and against its bounded reference trajectory (if the controller
    has ``eta_d.*`` outputs). Units: m^2, m^2, deg^2.

    ``t_start``: integration starts here (s; default the run's start)."""

    def __init__(self, plant: str = "plant", ctrl: str = "ctrl", t_start: float | None = None):
        self.plant, self.ctrl, self.t_start = plant, ctrl, t_start
        self.variants: dict[str, _Ise] = {}
        self.max_abs: dict[str, list[float]] = {}
        self.read = None

    def start(self, sim, t0):
        names = {"eta": [(self.plant, f"eta.{k}") for k in "n e psi".split()],
                 "eta_lf": [(self.plant, f"eta_lf.{k}") for k in "n e psi".split()],
                 "ref": [(self.ctrl, f"eta_ref.{k}") for k in "n e psi".split()],
                 "eta_d": [(self.ctrl, f"eta_d.{k}") for k in "n e psi".split()]}
        have = {}
        for key, vs in names.items():
            try:
                have[key] = all(sim.variable(c, v) is not None for c, v in vs)
            except (KeyError, AttributeError):
                have[key] = False
        self.pairs = []
        if not (have["eta"] and have["ref"]):
            # not a DP system (e.g. a test system): nothing to measure
            self.variants, self.max_abs = {}, {}
            self.read = None
            return
        self.pairs = [("setpoint", "ref", "eta")]
        if have["eta_d"]:
            self.pairs.append(("trajectory", "eta_d", "eta"))
        if have["eta_lf"]:
            self.pairs.append(("setpoint_lf", "ref", "eta_lf"))
        used = sorted({k for p in self.pairs for k in p[1:]})
        flat = [cv for k in used for cv in names[k]]
        self.slot = {k: 3 * i for i, k in enumerate(used)}
        self.read = sim.reader(flat) if hasattr(sim, "reader") else (lambda: [sim.get(c, v) for c, v in flat])
        self.variants = {name: _Ise() for name, _, _ in self.pairs}
        self.max_abs = {name: [0.0, 0.0, 0.0] for name, _, _ in self.pairs}
        # per pair: (slot of the reference, slot of the position, its accumulator, its maxima)
        self._plan = [(self.slot[r], self.slot[p], self.variants[name], self.max_abs[name])
                      for name, r, p in self.pairs]

    def observe(self, sim, tick, t):
        if self.read is None or (self.t_start is not None and t < self.t_start - 1e-12):
            return
        vals = self.read()
        for i, j, ise, m in self._plan:
            e0 = float(vals[i]) - float(vals[j])
            e1 = float(vals[i + 1]) - float(vals[j + 1])
            e2 = wrap_pi(float(vals[i + 2]) - float(vals[j + 2])) * _DEG
            ise.add3(t, e0, e1, e2)
            if abs(e0) > m[0]:
                m[0] = abs(e0)
            if abs(e1) > m[1]:
                m[1] = abs(e1)
            if abs(e2) > m[2]:
                m[2] = abs(e2)

    def results(self) -> dict[str, dict[str, float] | None]:
        return {name: v.result() for name, v in self.variants.items()}


class CsvRecorder(Observer):
    """Streams ``time`` and the given ``(component, variable)`` columns to a
    CSV file, one row every ``interval`` s (default: every base tick),
    flushed every ``flush_every`` rows and at the end (also after a failure),
    so memory stays constant and the file is valid at any time."""

    def __init__(self, path: Path | str, columns: list[tuple[str, str]] | None = None,
                 interval: float | None = None, flush_every: int = 200):
        self.path = Path(path)
        self.columns = columns
        self.interval = interval
        self.flush_every = flush_every
        self.rows = 0
        self._f = None

    @staticmethod
    def default_columns(sim) -> list[tuple[str, str]]:
        """Every connected signal, all plant outputs (ground truth), the
        controller's setpoint inputs and its outputs, and the filter's outputs."""
        cols: list[tuple[str, str]] = []
        seen = set()

        def add(c, v):
            if (c, v) not in seen:
                seen.add((c, v))
                cols.append((c, v))

        system = sim.system
        for con in system.connections:
            add(con.src, con.src_var)
        for c, comp in system.components.items():
            for v in comp.model_description.modelVariables:
                if v.causality == "output" and c in ("plant", "ctrl", "ekf"):
                    add(c, v.name)
            if c == "ctrl":
                for k in ("n", "e", "psi"):
                    if f"eta_ref.{k}" in comp.variables:
                        add(c, f"eta_ref.{k}")
        return cols

    def start(self, sim, t0):
        if self.columns is None:
            self.columns = self.default_columns(sim)
        self.every = 1 if not self.interval else max(1, round(self.interval / sim.base_step))
        self.read = sim.reader(self.columns) if hasattr(sim, "reader") else (
            lambda: [sim.get(c, v) for c, v in self.columns])
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", buffering=1 << 16)
        self._f.write("time," + ",".join(f"{c}.{v}" for c, v in self.columns) + "\n")
        self._f.flush()

    def observe(self, sim, tick, t):
        if tick % self.every:
            return
        vals = self.read()
        self._f.write(f"{t:.6f}," + ",".join(f"{float(x):.9g}" for x in vals) + "\n")
        self.rows += 1
        if self.rows % self.flush_every == 0:
            self._f.flush()

    def stop(self, sim, t, error):
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None


class ProgressObserver(Observer):
    """A progress line on stderr, at most every ``every_s`` wall seconds."""

    def __init__(self, stop_time: float, label: str = "", every_s: float = 2.0, stream=None):
        self.stop_time, self.label, self.every_s = stop_time, label, every_s
        self.stream = stream or sys.stderr

    def start(self, sim, t0):
        self.t0 = t0
        self.w0 = self.w_last = time.perf_counter()

    def observe(self, sim, tick, t):
        if tick & 63:
            return
        w = time.perf_counter()
        if w - self.w_last >= self.every_s:
            self.w_last = w
            self._line(t, w)

    def _line(self, t, w, end=""):
        span = max(self.stop_time - self.t0, 1e-12)
        frac = (t - self.t0) / span
        rtf = (t - self.t0) / max(w - self.w0, 1e-9)
        eta = (self.stop_time - t) / rtf if rtf > 0 else float("inf")
        lab = f"{self.label}: " if self.label else ""
        print(f"\r{lab}t = {t:8.1f} / {self.stop_time:g} s ({100 * frac:5.1f} %), {rtf:6.1f}x real time, "
              f"{eta:5.0f} s left{end}", end="", file=self.stream, flush=True)

    def stop(self, sim, t, error):
        self._line(t, time.perf_counter(), end="\n" if error is None else " (failed)\n")


class EventManipulator(Manipulator):
    """Writes scenario events ``(time s, component, variable, value)``: each
    one just before the first tick that starts at or after its time (the
    events at t = 0 before the first step)."""

    def __init__(self, events: list[tuple[float, str, str, Any]]):
        self.events = sorted(events, key=lambda e: e[0])
        self.i = 0
        self.applied: list[tuple[float, float, str, str, Any]] = []  # (event time, applied time, c, v, value)

    def start(self, sim, t0):
        self.i = 0
        eps = 1e-9 * max(1.0, sim.base_step)
        self._eps = eps

    def manipulate(self, sim, tick, t):
        ev = self.events
        while self.i < len(ev) and ev[self.i][0] <= t + self._eps:
            te, c, v, val = ev[self.i]
            sim.set(c, v, val)
            self.applied.append((te, t, c, v, val))
            self.i += 1
