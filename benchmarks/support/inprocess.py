"""In-process backend: the same models, called with no FMI, by the same schedule.

This is the baseline (b) of the system benchmark (``python -m benchmarks.bench``): how long do
the three models take when the master calls them directly, so that
``(a) / (b)`` is the price of the FMI boundary (pythonfmu's C++ wrapper,
fmpy's ctypes calls, the adapter's FMI get/set with its input validation).

What runs, and what does not
----------------------------
:class:`InProcessExecution` is :class:`master.engine.execution.Execution` with one
thing changed: each component is an :class:`InProcessSlave` instead of an
FMI ``_Slave``. Everything else is *the same code*: the .ssd and its
connections, the integer-tick schedule (Gauss-Seidel or Jacobi, decimation,
the same order within a tick), the numpy input/output arrays, the connection
copies, observers and manipulators, the ``get``/``set`` access. Only the
FMU calls are replaced:

* ``mode="model"`` (the baseline (b), default): the FMU's adapter class
  (``fmus.<name>.fmu.<Name>Fmu``, found through :data:`master.system.build.FMU_SPECS`
  by the FMU's modelIdentifier) is imported from this checkout's ``fmus``
  package and instantiated as a plain Python object. Initialization goes
  through its normal Python path (``setup_experiment``, parameters by
  ``set_real``/``set_integer``/``set_boolean`` with range checks,
  ``exit_initialization_mode`` -> ``create_model``), so the model is built
  from exactly the parameter set the FMU gets. In the hot loop the inputs
  are written straight into the adapter's value list and the adapter's
  model hook ``step_model(t, h, inputs)`` is called; outputs are read
  straight from the value list. That is the FMI-free model (plain
  numpy/scipy: one model, two faces, FMU and in-process) plus the unavoidable
  mapping of named inputs/outputs onto it, and nothing of FMI: no C/ctypes
  crossing, no per-call input validation, no doStep time/state checks.
* ``mode="adapter"``: the adapter's own FMI methods, called from Python:
  ``set_real(vrs, values)``, ``do_step(t, h)``, ``get_real(vrs)`` - exactly
  the Python calls pythonfmu's C++ layer makes for one fmi2SetReal /
  fmi2DoStep / fmi2GetReal. ``(a) - adapter`` is then the C/ctypes crossing
  alone, ``adapter - model`` the adapter's Python get/set and checks. Used
  for the breakdown.

The values are the same floats either way (an FMI Real is a C double, as is
a Python float; Booleans and Integers are converted as pythonfmu does), so
the trajectories of FMI and in-process runs agree bit for bit (tested in
tests/test_perf_inprocess.py).

The FMU files are still read for their modelDescription (the .ssd names
them), but never extracted or loaded. Model sources come from this checkout
(``fmus/``), which is what the FMU was built from when the GUID matches
(:func:`master.studies.runner.ensure_built` rebuilds stale FMUs).
"""
from __future__ import annotations

import importlib
from operator import itemgetter
from typing import Any

from master.engine.execution import Execution
from master.engine.fmi_slave import FmiSlave, SimulationError, cast_value, py_value

MODES = ("model", "adapter")
_CONV = {"Real": float, "Integer": int, "Boolean": bool}


def adapter_class(model_identifier: str):
    """The FmuAdapter subclass of an FMU of this repo, by modelIdentifier."""
    from master.system.build import FMU_SPECS

    spec = FMU_SPECS.get(model_identifier)
    if spec is None:
        raise SimulationError(model_identifier, 0.0,
                              f"no in-process model for FMU '{model_identifier}' (known: {sorted(FMU_SPECS)})")
    mod, cls = spec
    return getattr(importlib.import_module(mod), cls)


def _getter(idx: list[int]):
    """A callable list -> tuple of the items at ``idx`` (itemgetter, also for one index)."""
    if len(idx) == 1:
        i = idx[0]
        return lambda v: (v[i],)
    return itemgetter(*idx)


class InProcessSlave(FmiSlave):
    """Same interface as :class:`master.engine.fmi_slave.FmiSlave` (the run loop and
    :class:`Execution`'s get/set use only that), backed by the FMU's Python
    adapter object instead of an FMI instance."""

    def __init__(self, name: str, comp, step_ticks: int, step: float, mode: str = "model"):
        if mode not in MODES:
            raise ValueError(f"in-process mode {mode!r} not in {MODES}")
        self._init_layout(name, comp, step_ticks, step)
        self.mode = mode
        cls = adapter_class(self.md.coSimulation.modelIdentifier)
        self.adapter = cls(instance_name=name, resources=None, visible=False)
        self.fmu = None  # no FMI instance
        self.instantiated = True
        self.freed = False
        ad = self.adapter
        self._setters = {"Real": ad.set_real, "Integer": ad.set_integer, "Boolean": ad.set_boolean}
        self._getters = {"Real": ad.get_real, "Integer": ad.get_integer, "Boolean": ad.get_boolean}

    # ---- arrays: the numpy arrays of _Slave plus the adapter's indices
    def build_arrays(self) -> None:
        super().build_arrays()
        idx = self.adapter._index
        self._in_py = []
        for typ, (vr, val, ptr, n) in self._in_list:
            names = self.in_names[typ]
            self._in_py.append((typ, [idx[x] for x in names], val, _CONV[typ]))
        self._out_py = []
        for typ, (vr, val, ptr, n) in self._out_list:
            ii = [idx[x] for x in self.out_names[typ]]
            self._out_py.append((typ, ii, _getter(ii), val))

    def _drain_log(self) -> None:
        q = self.adapter.log_queue
        for m in q:
            self.log.append(f"[{m.status.name.capitalize() if hasattr(m.status, 'name') else m.status}] {m.msg}")
        q.clear()

    def _fail(self, what: str, t: float):
        self._drain_log()
        raise SimulationError(self.name, t, what, list(self.log))

    # ---- the calls that replace FMI
    def push_inputs(self, t: float) -> None:
        # as _Slave.push_inputs: values the model holds already are not set again
        if self.mode == "adapter":
            for typ, ii, val, conv in self._in_py:
                if not self._holds(typ, val):
                    self._setters[typ](ii, val.tolist())
            if self.adapter.log_queue:
                self._drain_log()
            return
        v = self.adapter._v
        for typ, ii, val, conv in self._in_py:
            if self._holds(typ, val):
                continue
            if typ == "Real":
                for i, x in zip(ii, val.tolist()):
                    v[i] = x
            else:
                for i, x in zip(ii, val.tolist()):
                    v[i] = conv(x)

    def pull_outputs(self, t: float) -> None:
        if self.mode == "adapter":
            for typ, ii, get, val in self._out_py:
                val[:] = self._getters[typ](ii)
            if self.adapter.log_queue:
                self._drain_log()
            return
        v = self.adapter._v
        for typ, ii, get, val in self._out_py:
            val[:] = get(v)

    def do_step(self, t: float) -> None:
        ad = self.adapter
        if self.mode == "adapter":
            ok = ad.do_step(t, self.h)
            if ad.log_queue:
                self._drain_log()
            if ok is False:
                self._fail(f"do_step(t={t:.6g} s, h={self.h:g} s) returned False (fmi2Discard)", t)
        else:
            try:
                outs = ad.step_model(t, self.h, ad.input_values())
                ad._write_outputs(outs)
            except Exception as e:  # noqa: BLE001 - reported like an FMU failure
                self._fail(f"step_model(t={t:.6g} s, h={self.h:g} s) failed: {type(e).__name__}: {e}", t)
            ad._time = t + self.h
            if ad.log_queue:
                self._drain_log()
        self.steps += 1

    def read(self, var: str, t: float):
        v = self.vars[var]
        out = self._getters[v.type]([self.adapter._index[var]])
        return py_value(v.type, out[0])

    def write(self, var: str, value, t: float) -> None:
        v = self.vars[var]
        self._forget_pushed(v.type)  # the model's inputs may now differ from the last push
        self._setters[v.type]([self.adapter._index[var]], [cast_value(v.type, value)])
        if self.adapter.log_queue:
            self._drain_log()
        bad = self.adapter._bad.get(self.adapter._index[var])
        if bad is not None:
            raise SimulationError(self.name, t, f"set {var} = {value!r}: {bad}", list(self.log))

    # ---- lifecycle
    def initialize(self, t0: float, parameters: dict[str, Any]) -> None:
        ad = self.adapter
        ad.setup_experiment(t0)
        ad.enter_initialization_mode()
        for var, val in parameters.items():
            self.write(var, val, t0)
        ad.exit_initialization_mode()
        if ad._failed_reason is not None:
            self._fail(f"exitInitializationMode: configuration refused: {ad._failed_reason}", t0)
        self._drain_log()


class InProcessExecution(Execution):
    """:class:`Execution` whose components are :class:`InProcessSlave` s.
    Same constructor and ``from_ssd`` plus ``mode`` ("model" or "adapter")."""

    def __init__(self, system, algorithm: str = "gauss-seidel", parameters=None, mode: str = "model", **kw):
        if mode not in MODES:
            raise ValueError(f"in-process mode {mode!r} not in {MODES}")
        super().__init__(system, algorithm=algorithm, parameters=parameters, **kw)
        self.mode = mode

    @classmethod
    def from_ssd(cls, ssd_path, algorithm: str = "gauss-seidel", parameters=None, **kw) -> "InProcessExecution":
        from master.system.ssd import load_ssd

        return cls(load_ssd(ssd_path), algorithm=algorithm, parameters=parameters, **kw)

    # Only the slaves differ from Execution._instantiate; the connections are
    # wired by the same Execution._wire_connections.
    def _instantiate(self) -> None:
        comps = self.system.components
        for c in self.order:
            self._slaves[c] = InProcessSlave(c, comps[c], self.ticks_per_step[c], self.step_sizes[c], self.mode)
        self._wire_connections()  # the same grouping and lcm transfer ticks as Execution
        t0 = self.t0
        for c in self.order:
            s = self._slaves[c]
            s.initialize(t0, self.parameters[c])
            # the input arrays start from the model's own input values, as in Execution
            for typ, ii, val, conv in s._in_py:
                val[:] = s._getters[typ](ii)
            s.pull_outputs(t0)
            s.publish()

    def _free(self) -> None:
        for s in self._slaves.values():
            if not s.freed:
                s.adapter.terminate()
                s.freed = True


__all__ = ["InProcessExecution", "InProcessSlave", "adapter_class", "MODES"]
