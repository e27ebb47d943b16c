"""One FMU instance as the master drives it: FMI 2.0 co-simulation through fmpy, with the
per-step calls on raw ctypes function pointers.

Speed: each FMU's connected inputs and exposed outputs live in numpy arrays
whose memory is handed to the raw ctypes FMI functions (one fmi2SetReal /
SetInteger / SetBoolean, one fmi2DoStep and one GetReal/GetInteger/GetBoolean
per FMU step; no per-step name lookups). A connection is a numpy fancy-index
copy from the producer's output array into the consumer's input array.
Outputs that an observer reads with :meth:`Execution.get` are exposed on
first use and are then fetched in the same batch.

An FMI status worse than Warning is :class:`SimulationError` (component, simulation time,
the FMU's log messages).
"""
from __future__ import annotations

import collections
import ctypes

import numpy as np

fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending = range(6)
STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
_NP = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}
_CT = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
LOG_KEEP = 200  # log messages kept per FMU instance


class SimulationError(RuntimeError):
    """An FMU failed (non-OK status) or the system could not be set up."""

    def __init__(self, component: str, t: float, what: str, log: list[str] | None = None):
        self.component, self.time, self.what = component, t, what
        self.log = list(log or [])
        self.result = None  # the partial RunResult (master.engine.execution), set by the run
        msg = f"FMU '{component}' failed at t = {t:.6g} s: {what}"
        if self.log:
            msg += "\n  FMU log:\n" + "\n".join(f"    {m}" for m in self.log[-20:])
        super().__init__(msg)


class FmiSlave:
    """One FMU instance with its pre-built value-reference and value arrays."""

    def __init__(self, name: str, comp, unzip_dir: str, step_ticks: int, step: float):
        from fmpy.fmi2 import (
            FMU2Slave,
            defaultCallbacks,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self._init_layout(name, comp, step_ticks, step)
        self.n_logged = 0  # messages logged so far (the deque keeps the last LOG_KEEP)

        def _log(env, instance, status, category, message):
            m = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
            self.log.append(f"[{STATUS.get(status, status)}] {m}")
            self.n_logged += 1

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(_log)
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.instantiated = False
        self.freed = False
        f = self.fmu._functions
        self._set = {"Real": f["fmi2SetReal"], "Integer": f["fmi2SetInteger"], "Boolean": f["fmi2SetBoolean"]}
        self._get = {"Real": f["fmi2GetReal"], "Integer": f["fmi2GetInteger"], "Boolean": f["fmi2GetBoolean"]}

    def _init_layout(self, name: str, comp, step_ticks: int, step: float) -> None:
        """What every slave has, whatever runs the model: its name, modelDescription, steps and
        log, and the (still empty) layout of its connected inputs and outputs."""
        self.name = name
        self.md = comp.model_description
        self.vars = comp.variables
        self.n = step_ticks
        self.h = step
        self.steps = 0
        self.log: collections.deque[str] = collections.deque(maxlen=LOG_KEEP)
        # connected inputs and outputs: per type, names -> index; arrays built in build_arrays()
        self.in_names: dict[str, list[str]] = {t: [] for t in _NP}
        self.out_names: dict[str, list[str]] = {t: [] for t in _NP}
        self.in_index: dict[str, tuple[str, int]] = {}
        self.out_index: dict[str, tuple[str, int]] = {}
        self.inputs: dict[str, tuple] = {}
        self.outputs: dict[str, tuple] = {}
        self.incoming: list = []  # (producer slave, type, src idx, dst idx, lcm ticks)
        self._one: dict[str, tuple] = {}  # variable -> (type, vr array, value array) for single get/set

    # ---- arrays
    @staticmethod
    def _arrays(vars_, names, typ):
        n = len(names)
        vr = (ctypes.c_uint * n)(*[vars_[x].valueReference for x in names])
        val = np.zeros(n, dtype=_NP[typ])
        ptr = val.ctypes.data_as(ctypes.POINTER(_CT[typ]))
        return vr, val, ptr, n

    def add_input(self, var: str, typ: str) -> int:
        if var not in self.in_index:
            self.in_index[var] = (typ, len(self.in_names[typ]))
            self.in_names[typ].append(var)
        return self.in_index[var][1]

    def add_output(self, var: str, typ: str) -> int:
        if var not in self.out_index:
            self.out_index[var] = (typ, len(self.out_names[typ]))
            self.out_names[typ].append(var)
        return self.out_index[var][1]

    def build_arrays(self) -> None:
        old_in = {t: v[1] for t, v in self.inputs.items()}
        self.inputs = {}
        for t, names in self.in_names.items():
            if names:
                self.inputs[t] = self._arrays(self.vars, names, t)
                if t in old_in:
                    self.inputs[t][1][: len(old_in[t])] = old_in[t]
        old_pub = getattr(self, "published", {})
        self.outputs = {t: self._arrays(self.vars, names, t) for t, names in self.out_names.items() if names}
        self.published = {t: v[1].copy() for t, v in self.outputs.items()}
        for t, arr in old_pub.items():
            self.published[t][: len(arr)] = arr
        self._in_list = list(self.inputs.items())
        self._out_list = list(self.outputs.items())
        self._pushed: dict[str, bytes] = {}  # type -> the input values last set, see push_inputs
        self._pub_list = [(self.published[t], v[1]) for t, v in self.outputs.items()]
        self._bind_lists()

    def publish(self) -> None:
        """Make the outputs of the last step visible to observers (at the end
        of the step interval, as libcosim's observers see them)."""
        for pub, live in self._pub_list:
            pub[:] = live

    # ---- FMI calls
    def check(self, status: int, what: str, t: float) -> None:
        if status > fmi2Warning:
            raise SimulationError(self.name, t, f"{what} returned fmi2{STATUS.get(status, status)}", list(self.log))

    def bind_calls(self) -> None:
        """Bind the per-step calls (fmi2DoStep, the batched fmi2Set/Get) once the instance
        exists: C function pointers of the FMU's library without argtypes, called with
        arguments made once as ctypes objects (the instance pointer, the batch sizes, the step's
        two times). ctypes then converts nothing per call: about 0.4 us less per call than
        through fmpy's prototypes, of 1.5 us (benchmarks/bench_crossing.py). The same C
        functions get the same values; fmpy's functions serve every other call."""
        dll = self.fmu.dll

        def raw(name):
            f = dll[name]  # a new function pointer: fmpy's own keeps its argtypes
            f.argtypes = None
            f.restype = ctypes.c_int
            return f

        self._comp = ctypes.c_void_p(self.fmu.component)
        self._rdo = raw("fmi2DoStep")
        self._rset = {t: raw(f"fmi2Set{t}") for t in _NP}
        self._rget = {t: raw(f"fmi2Get{t}") for t in _NP}
        self._t_c, self._h_c, self._no_set_prior = ctypes.c_double(0.0), ctypes.c_double(self.h), ctypes.c_int(1)
        self._bind_lists()

    def _bind_lists(self) -> None:
        """Per input/output type: (type, C function, value references, values, pointer, size)."""
        if getattr(self, "_rdo", None) is None:
            return  # not instantiated yet: bind_calls binds them
        self._push_calls = [(typ, self._rset[typ], vr, val, ptr, ctypes.c_size_t(n))
                            for typ, (vr, val, ptr, n) in self._in_list]
        self._pull_calls = [(typ, self._rget[typ], vr, ptr, ctypes.c_size_t(n))
                            for typ, (vr, val, ptr, n) in self._out_list]

    def push_inputs(self, t: float) -> None:
        """Set the connected inputs of each type in one fmi2Set call, unless the FMU holds
        exactly these values already: an FMI 2.0 input keeps its last set value (FMI 2.0.4
        sec. 2.1.7), and a consumer that steps faster than its producer would otherwise be
        sent the same values again at every step (the plant gets each thrust command twice).
        Any other setting of this FMU (:meth:`write`) and a new array layout forget what was
        sent, so the next push sets every input."""
        c = self._comp
        for typ, f, vr, val, ptr, n in self._push_calls:
            if self._holds(typ, val):
                continue
            st = f(c, vr, n, ptr)
            if st > fmi2Warning:
                self.check(st, f"fmi2Set{typ}", t)

    def _holds(self, typ: str, val) -> bool:
        """Whether the FMU holds the input values ``val`` of type ``typ`` already (the last
        batch set); if not, they are recorded as set now (a failing set ends the run)."""
        b = val.tobytes()
        if self._pushed.get(typ) == b:
            return True
        self._pushed[typ] = b
        return False

    def _forget_pushed(self, typ: str) -> None:
        """A single value of type ``typ`` was set: the next batch sets every input again."""
        self._pushed.pop(typ, None)

    def pull_outputs(self, t: float) -> None:
        c = self._comp
        for typ, f, vr, ptr, n in self._pull_calls:
            st = f(c, vr, n, ptr)
            if st > fmi2Warning:
                self.check(st, f"fmi2Get{typ}", t)

    def do_step(self, t: float) -> None:
        tc = self._t_c
        tc.value = t
        st = self._rdo(self._comp, tc, self._h_c, self._no_set_prior)
        if st > fmi2Warning:
            self.check(st, f"fmi2DoStep(t={t:.6g} s, h={self.h:g} s)", t)
        self.steps += 1

    def _single(self, var: str):
        s = self._one.get(var)
        if s is None:
            v = self.vars[var]
            typ = v.type
            if typ not in _NP:
                raise TypeError(f"{self.name}.{var}: type {typ} is not supported (Real, Integer, Boolean)")
            s = (typ, (ctypes.c_uint * 1)(v.valueReference), (_CT[typ] * 1)())
            self._one[var] = s
        return s

    def read(self, var: str, t: float):
        typ, vr, val = self._single(var)
        self.check(self._get[typ](self.fmu.component, vr, 1, val), f"fmi2Get{typ}({var})", t)
        return py_value(typ, val[0])

    def write(self, var: str, value, t: float) -> None:
        typ, vr, val = self._single(var)
        val[0] = cast_value(typ, value)
        self._forget_pushed(typ)  # the FMU's inputs may now differ from the last push
        self.check(self._set[typ](self.fmu.component, vr, 1, val), f"fmi2Set{typ}({var}={value!r})", t)


def py_value(typ: str, x):
    """An FMI value of type ``typ`` as the Python value ``Execution.get`` gives (float, int, bool)."""
    if typ == "Real":
        return float(x)
    if typ == "Integer":
        return int(x)
    return bool(x)


def cast_value(typ: str, value):
    """``value`` as FMI type ``typ`` takes it (float, int, 0/1); a non-integral float for an Integer is refused."""
    if typ == "Real":
        return float(value)
    if typ == "Integer":
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{value!r} is not an integer")
        return int(value)
    return 1 if bool(value) else 0


__all__ = ["FmiSlave", "SimulationError", "LOG_KEEP", "STATUS", "py_value", "cast_value"]
