"""The multi-rate master: an execution that owns the FMUs and integer-tick time.

Time
----
The base step ``dt`` is the greatest common divisor of the components' step
sizes (the ``osp:StepSizeHint`` of the .ssd, or overrides). Component *i*
steps every ``n_i = h_i / dt`` ticks, at ticks ``0, n_i, 2 n_i, ...``; the
time of tick ``k`` is ``t0 + k*dt`` (a product, never a float sum).

Algorithms (one tick ``k``, from ``t = t0 + k dt``)
--------------------------------------------------
1. manipulators ``manipulate(sim, k, t)`` (scenario events, faults, HIL input);
2. ``pacer.wait(t)`` if real time is wanted;
3. the FMUs due at ``k`` step:

   * **gauss-seidel** (default): in the documented order, which is the order of
     the .ssd's ``ssd:Elements`` (paper system: plant -> filter -> controller),
     each due FMU takes the *latest* output of each producer, including
     outputs produced earlier in the same tick, then steps. Example: at a tick
     where all three are due, the filter's step [t, t+0.1] sees the plant's
     measurement at t+0.05 (the plant just stepped), and the controller sees
     the estimate the filter just produced.
   * **jacobi**: all due FMUs read their inputs from the values as they were at
     the start of the tick, then step. The transfer rule is libcosim's
     ``fixed_step_algorithm``: a connection from producer p (decimation n_p)
     to consumer c (n_c) is transferred at ticks that are multiples of
     ``lcm(n_p, n_c)`` (libcosim transfers at the end of the tick whose
     counter reaches that multiple, and the consumer applies it at its next
     step, which is the same thing). For harmonic rates (one step a multiple
     of the other, as in the paper system) that is the producer's latest
     output; for non-harmonic rates (e.g. 2 and 3 ticks) the consumer may see
     an older value, exactly as in libcosim.

4. observers ``observe(sim, k+1, t+dt)``. Observers also see tick 0 (the
   state after initialization) once, before the first tick.

FMI 2.0 initialization: instantiate, setupExperiment(t0), enterInitialization-
Mode, set parameters (the .ssd's parameter values, then the ``parameters``
overrides) and input start values, exitInitializationMode, read outputs.

Failure: any FMI status worse than Warning stops the run with
:class:`SimulationError` (component, simulation time, the FMU's log
messages). Observers get ``stop(sim, t, error)`` first, so recorders flush
what they have; the partial :class:`RunResult` is ``error.result``.
"""
from __future__ import annotations

import gc
import math
import operator
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from master.engine.api import Manipulator, Observer
from master.engine.fmi_slave import (
    STATUS,
    FmiSlave,
    SimulationError,
    cast_value,
    fmi2Warning,
    py_value,
)
from master.engine.signals import Stopped, defer_signals
from master.system.mapping import DELAY_PARAMETER, DELAY_PREDICT, communication_steps, master_parameters
from master.system.ssd import SystemDescription, load_ssd
from master.system.ticks import as_fraction, base_step_of, ticks_of

ALGORITHMS = ("gauss-seidel", "jacobi")


@dataclass
class RunResult:
    algorithm: str
    base_step: float  # s
    step_sizes: dict[str, float]  # s per component
    start_time: float  # s
    stop_time: float  # s, requested
    end_time: float  # s, reached
    ticks: int
    steps: dict[str, int]  # doStep calls per component
    wall_time: float  # s
    error: str | None = None
    realtime: dict | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return (self.end_time - self.start_time) / self.wall_time if self.wall_time > 0 else math.inf

    def to_dict(self) -> dict:
        d = dict(algorithm=self.algorithm, base_step=self.base_step, step_sizes=self.step_sizes,
                 start_time=self.start_time, stop_time=self.stop_time, end_time=self.end_time, ticks=self.ticks,
                 steps=self.steps, wall_time_s=self.wall_time, real_time_factor=self.real_time_factor,
                 error=self.error)
        if self.realtime is not None:
            d["realtime"] = self.realtime
        return d


class _no_cyclic_gc:
    """Python's cyclic garbage collector off while the FMUs are instantiated, as it was after.

    Instantiation imports each FMU's packages (numpy, scipy, numba and the models: about a
    million objects) and builds the models. Each full collection walks every object made so
    far, and the imports trigger about 320 collections, two of them full: measured, about
    0.05 s of CPU of the 0.9 s start-up of paper Case 1 (median of 5). Nothing here needs cycles freed
    early; the garbage is collected as usual once the collector is on again (the run loop
    itself makes no cyclic garbage to speak of). Reference counting frees everything else
    as always."""

    def __enter__(self):
        self._was = gc.isenabled()
        gc.disable()

    def __exit__(self, *exc):
        if self._was:
            gc.enable()
        return False


class Execution:
    """A co-simulation of the FMUs of one .ssd. Implements ``SimAccess``
    (master/engine/api.py): :meth:`get`, :meth:`set`, :meth:`is_due`, ``base_step``.
    Runs once: :meth:`run` frees the FMU instances at the end."""

    def __init__(self, system: SystemDescription, algorithm: str = "gauss-seidel",
                 parameters: dict[str, dict[str, Any]] | None = None,
                 step_sizes: dict[str, float] | None = None, order: list[str] | None = None,
                 start_time: float | None = None):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm {algorithm!r} not in {ALGORITHMS}")
        self.system = system
        self.algorithm = algorithm
        self.t0 = float(system.start_time if start_time is None else start_time)
        comps = system.components
        for c, comp in comps.items():
            if not comp.variables:
                raise SimulationError(c, self.t0, "component has no modelDescription (load the .ssd with check_fmus)")
        steps = communication_steps(system, step_sizes)
        self.step_sizes = steps
        self.base_step = base_step_of(steps.values())
        if system.base_step is not None and (step_sizes is None):
            # honour the .ssd's base step if it divides every step size
            try:
                for h in steps.values():
                    ticks_of(h, system.base_step)
                self.base_step = system.base_step
            except ValueError:
                pass
        self.ticks_per_step = {c: ticks_of(h, self.base_step) for c, h in steps.items()}
        self.order = list(order or comps)
        if sorted(self.order) != sorted(comps):
            raise ValueError(f"order {self.order} must list each component once: {list(comps)}")
        # parameters: .ssd values, then overrides; validated here, before any FMU is loaded
        self.parameters: dict[str, dict[str, Any]] = {c: dict(comp.parameters) for c, comp in comps.items()}
        for c, pars in (parameters or {}).items():
            if c not in comps:
                raise ValueError(f"parameters for unknown component '{c}'; components: {list(comps)}")
            for var, val in pars.items():
                v = comps[c].variables.get(var)
                if v is None:
                    raise ValueError(f"component '{c}' ({comps[c].source}) has no variable '{var}'")
                if v.causality not in ("parameter", "input"):
                    raise ValueError(f"'{c}.{var}' is an {v.causality}; only parameters and inputs take values")
                try:
                    cast_value(v.type, val)
                except (TypeError, ValueError) as e:
                    raise ValueError(f"'{c}.{var}': value {val!r} is not a valid {v.type}: {e}") from None
                self.parameters[c][var] = val
        # the values that follow from how this master runs the system (Ts = the communication step,
        # delay.predict for the algorithm; master.system.mapping), unless the caller gives them
        for c, derived in master_parameters(system, algorithm, steps).items():
            for var, val in derived.items():
                if var not in (parameters or {}).get(c, {}):
                    self.parameters[c][var] = val
        self.observers: list[Observer] = []
        self.manipulators: list[Manipulator] = []
        self._slaves: dict[str, FmiSlave] = {}
        self._tmp: str | None = None
        self._ran = False
        self._input_cache: dict[tuple[str, str], Any] = {}
        self._layout_version = 0
        self.tick = 0
        self.time = self.t0

    @classmethod
    def from_ssd(cls, ssd_path, algorithm: str = "gauss-seidel",
                 parameters: dict[str, dict[str, Any]] | None = None, **kw) -> "Execution":
        """Load and validate ``ssd_path`` (see :func:`master.system.ssd.load_ssd`)."""
        return cls(load_ssd(ssd_path), algorithm=algorithm, parameters=parameters, **kw)

    # ------------------------------------------------------------ plug-ins
    def add_observer(self, obs: Observer) -> None:
        self.observers.append(obs)

    def add_manipulator(self, m: Manipulator) -> None:
        self.manipulators.append(m)

    # ------------------------------------------------------------ SimAccess
    def is_due(self, component: str, tick: int) -> bool:
        return tick % self.ticks_per_step[component] == 0

    def components(self) -> list[str]:
        return list(self.system.components)

    def variable(self, component: str, variable: str):
        """The modelDescription ScalarVariable (raises KeyError with a clear message)."""
        comp = self.system.components.get(component)
        if comp is None:
            raise KeyError(f"no component '{component}'; components: {list(self.system.components)}")
        v = comp.variables.get(variable)
        if v is None:
            raise KeyError(f"component '{component}' ({comp.source}) has no variable '{variable}'")
        return v

    def get(self, component: str, variable: str) -> Any:
        """Latest value. Outputs are cached after each step of their FMU; an
        output read here the first time is added to the FMU's batch read."""
        s = self._slaves.get(component)
        if s is None:
            v = self.variable(component, variable)
            raise RuntimeError(f"get({component}.{variable}): the FMUs are not instantiated (call inside run)")
        oi = s.out_index.get(variable)
        if oi is not None and oi[0] in s.published:
            return py_value(oi[0], s.published[oi[0]][oi[1]])
        ii = s.in_index.get(variable)
        if ii is not None and ii[0] in s.inputs:
            return py_value(ii[0], s.inputs[ii[0]][1][ii[1]])
        key = (component, variable)
        if key in self._input_cache:
            return self._input_cache[key]
        v = self.variable(component, variable)
        if v.causality == "input":
            # inputs change only through set(): read once, then cache
            val = s.read(variable, self.time)
            self._input_cache[key] = val
            return val
        if v.causality == "output":
            # expose it: from now on it is read in the FMU's batch after each step
            s.add_output(variable, v.type)
            s.build_arrays()
            self._layout_version += 1
            s.pull_outputs(self.time)
            oi = s.out_index[variable]
            s.published[oi[0]][oi[1]] = s.outputs[oi[0]][1][oi[1]]
            return py_value(oi[0], s.published[oi[0]][oi[1]])
        return s.read(variable, self.time)

    def set(self, component: str, variable: str, value: Any) -> None:
        """Set an input (or, before initialization, a parameter) now. A
        connected input is overwritten at the consumer's next transfer."""
        s = self._slaves.get(component)
        v = self.variable(component, variable)
        if s is None:
            raise RuntimeError(f"set({component}.{variable}): the FMUs are not instantiated (call inside run)")
        if v.causality not in ("input", "parameter"):
            raise ValueError(f"set({component}.{variable}): it is an {v.causality}, not an input")
        ii = s.in_index.get(variable)
        if ii is not None and ii[0] in s.inputs:
            s.inputs[ii[0]][1][ii[1]] = cast_value(v.type, value)
        s.write(variable, value, self.time)
        if v.causality == "input":
            self._input_cache[(component, variable)] = py_value(v.type, cast_value(v.type, value))

    def reader(self, variables: list[tuple[str, str]]) -> Callable[[], list]:
        """A fast batch read of many ``(component, variable)``: returns a
        function that gives their current values (as :meth:`get` would), for
        recorders that read dozens of values every tick."""
        for c, v in variables:
            self.get(c, v)  # validates and exposes outputs
        state: dict[str, Any] = {"version": -1, "fn": None}

        def resolve():
            # Each value held in an array the master keeps (published outputs, or the inputs it
            # sets) is read by one tolist() per distinct array and one itemgetter over their
            # concatenation, which gives Python values, as get() does. The others (inputs set by
            # manipulators, Booleans, which get() gives as bool) are read by get() itself.
            arrays: list = []
            where: dict[int, int] = {}  # id(array) -> offset of its values in the concatenation
            picks, fast_pos, others = [], [], []
            for pos, (c, v) in enumerate(variables):
                s = self._slaves[c]
                src = None
                oi = s.out_index.get(v)
                if oi is not None and oi[0] in s.published:
                    src = (oi[0], s.published[oi[0]], oi[1])
                else:
                    ii = s.in_index.get(v)
                    if ii is not None and ii[0] in s.inputs:
                        src = (ii[0], s.inputs[ii[0]][1], ii[1])
                if src is None or src[0] == "Boolean":
                    others.append((pos, c, v))
                    continue
                typ, arr, i = src
                if id(arr) not in where:
                    where[id(arr)] = sum(len(a) for a in arrays)
                    arrays.append(arr)
                picks.append(where[id(arr)] + i)
                fast_pos.append(pos)
            state["version"] = self._layout_version
            get = self.get
            if not picks:
                state["fn"] = lambda: [get(c, v) for c, v in variables]
                return
            ig = operator.itemgetter(*picks)
            one = len(picks) == 1

            def gather() -> list:
                if len(arrays) == 1:
                    flat = arrays[0].tolist()
                else:
                    flat = []
                    for a in arrays:
                        flat += a.tolist()
                return [ig(flat)] if one else list(ig(flat))

            if not others:
                state["fn"] = gather
            else:
                n = len(variables)

                cache = self._input_cache  # inputs set by set(), or read once: what get() returns for them
                keyed = [(p, (c, v)) for p, c, v in others]

                def mixed() -> list:
                    out = [None] * n
                    for p, x in zip(fast_pos, gather()):
                        out[p] = x
                    for p, key in keyed:
                        x = cache.get(key, cache)
                        out[p] = get(*key) if x is cache else x
                    return out

                state["fn"] = mixed

        def read() -> list:
            if state["version"] != self._layout_version:
                resolve()
            return state["fn"]()

        return read

    def log_messages(self, component: str) -> list[str]:
        return list(self._slaves[component].log) if component in self._slaves else []

    def all_log_messages(self) -> dict[str, list[str]]:
        """The last LOG_KEEP messages each FMU sent to the logger callback, per component."""
        return {name: list(sl.log) for name, sl in self._slaves.items()}

    # ------------------------------------------------------------ setup
    def _wire_connections(self) -> None:
        """Batch the connections per (producer, consumer, type) into index arrays
        and give each group its transfer period: the lcm of the two step counts
        (libcosim's fixed-step rule). Needs ``self._slaves`` filled; any slave
        class with add_output/add_input/build_arrays works (see inprocess.py)."""
        groups: dict[tuple[str, str, str], list[tuple[int, int]]] = {}
        for con in self.system.connections:
            src, dst = self._slaves[con.src], self._slaves[con.dst]
            si = src.add_output(con.src_var, con.type)
            di = dst.add_input(con.dst_var, con.type)
            groups.setdefault((con.src, con.dst, con.type), []).append((si, di))
        for s in self._slaves.values():
            s.build_arrays()
        for (a, b, typ), pairs in groups.items():
            src, dst = self._slaves[a], self._slaves[b]
            lcm = src.n * dst.n // math.gcd(src.n, dst.n)
            dst.incoming.append((src, typ, np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]), lcm))

    def _instantiate(self) -> None:
        from fmpy import extract

        self._tmp = tempfile.mkdtemp(prefix="dpcosim_exec_")
        unz: dict[Path, str] = {}
        comps = self.system.components
        for c in self.order:
            comp = comps[c]
            p = comp.path.resolve()
            if p not in unz:
                unz[p] = extract(str(p), unzipdir=str(Path(self._tmp) / f"{len(unz)}_{p.stem}"))
            self._slaves[c] = FmiSlave(c, comp, unz[p], self.ticks_per_step[c], self.step_sizes[c])
        self._wire_connections()
        t0 = self.t0
        for c in self.order:
            s = self._slaves[c]
            try:
                s.fmu.instantiate(loggingOn=True, callbacks=s._cb)
            except Exception as e:  # noqa: BLE001 - fmpy raises a bare Exception
                raise SimulationError(c, t0, f"fmi2Instantiate failed: {e}", list(s.log)) from None
            s.instantiated = True
            s.bind_calls()
            f = s.fmu._functions
            s.check(f["fmi2SetupExperiment"](s.fmu.component, 0, 0.0, t0, 0, 0.0), "fmi2SetupExperiment", t0)
            s.check(f["fmi2EnterInitializationMode"](s.fmu.component), "fmi2EnterInitializationMode", t0)
            for var, val in self.parameters[c].items():
                try:
                    s.write(var, val, t0)
                except SimulationError as e:
                    e.what = f"setting {var} = {val!r} before initialization: {e.what}"
                    raise
            n_log = s.n_logged
            status = f["fmi2ExitInitializationMode"](s.fmu.component)
            # a refusal is logged with status Error; the dpcosim FMUs also return fmi2Error (their
            # binary, docs/FMI-NOTES.md), FMUs of stock pythonfmu 0.7.0 cannot and return OK. Stop at
            # the call either way, with the FMU's reason.
            new = list(s.log)[-min(s.n_logged - n_log, len(s.log)):] if s.n_logged > n_log else []
            refused = [m for m in new if m.startswith(("[Error]", "[Fatal]"))]
            if refused or status > fmi2Warning:
                why = f": {refused[0]}" if refused else ""
                raise SimulationError(c, t0, f"fmi2ExitInitializationMode returned fmi2{STATUS.get(status, status)}"
                                             f"{why}", list(s.log))
            # the input arrays start from the FMU's own input values (start values or set above)
            for typ, (vr, val, ptr, n) in s.inputs.items():
                s.check(s._get[typ](s.fmu.component, vr, n, ptr), f"fmi2Get{typ}(inputs)", t0)
            s.pull_outputs(t0)
            s.publish()

    def _free(self) -> None:
        for s in self._slaves.values():
            if s.instantiated and not s.freed:
                try:
                    s.fmu.fmi2Terminate(s.fmu.component)
                except Exception:  # noqa: BLE001 - best effort at shutdown
                    pass
                try:
                    s.fmu.freeInstance()
                except Exception:  # noqa: BLE001
                    pass
                s.freed = True
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    # ------------------------------------------------------------ run
    def run(self, stop_time: float, pacer=None, progress: bool | Callable[[float, float], None] | None = None
            ) -> RunResult:
        """Simulate from the start time to ``stop_time`` (s, a whole number of
        base steps). ``pacer``: object with start(), wait(t_sim), stats().
        ``progress``: True for a stderr progress line, or a callable(t, stop)
        called about every 1 % of the run."""
        if self._ran:
            raise RuntimeError("an Execution runs once; make a new one")
        self._ran = True
        dt = self.base_step
        r = as_fraction(stop_time - self.t0) / as_fraction(dt)
        n_ticks = round(float(r))
        if n_ticks < 0 or abs(float(r) - n_ticks) > 1e-6:
            raise ValueError(f"stop_time {stop_time!r} s is not start {self.t0!r} s + a whole number of base steps "
                             f"{dt!r} s")
        if progress is True:
            from master.engine.observers import ProgressObserver

            self.observers.append(ProgressObserver(stop_time))
        elif callable(progress):
            cb = progress
            every = max(1, n_ticks // 100)

            class _P(Observer):
                def observe(self, sim, tick, t):
                    if tick % every == 0 or tick == n_ticks:
                        cb(t, stop_time)

            self.observers.append(_P())
        wall0 = time.perf_counter()
        error: BaseException | None = None
        t0 = self.t0
        restore: dict = {}
        try:
            with _no_cyclic_gc():
                self._instantiate()
            order = [self._slaves[c] for c in self.order]
            period = 1
            for s in order:
                period = period * s.n // math.gcd(period, s.n)
            due = [[s for s in order if k % s.n == 0] for k in range(period)]
            # outputs become visible to observers when the step interval ends
            ends = [[s for s in order if k % s.n == 0] for k in range(period)]
            jacobi = self.algorithm == "jacobi"
            for o in self.manipulators:
                o.start(self, t0)
            for o in self.observers:
                o.start(self, t0)
            for o in self.observers:
                o.observe(self, 0, t0)
            manips = self.manipulators
            obs = self.observers
            if pacer is not None:
                pacer.start()
            stop_sig = defer_signals(restore)  # Ctrl-C/SIGTERM stop between ticks
            for k in range(n_ticks):
                t = t0 + k * dt
                self.tick, self.time = k, t
                if stop_sig:
                    raise Stopped(stop_sig[0], t)
                for m in manips:
                    m.manipulate(self, k, t)
                if pacer is not None:
                    pacer.wait(t)
                dl = due[k % period]
                if jacobi:
                    for s in dl:
                        for src, typ, si, di, lcm in s.incoming:
                            if k % lcm == 0:
                                s.inputs[typ][1][di] = src.outputs[typ][1][si]
                        s.push_inputs(t)
                    for s in dl:
                        s.do_step(t)
                    for s in dl:
                        s.pull_outputs(t + s.h)
                else:
                    for s in dl:
                        for src, typ, si, di, lcm in s.incoming:
                            s.inputs[typ][1][di] = src.outputs[typ][1][si]
                        s.push_inputs(t)
                        s.do_step(t)
                        s.pull_outputs(t + s.h)
                self.tick, self.time = k + 1, t0 + (k + 1) * dt
                for s in ends[(k + 1) % period]:
                    s.publish()
                for o in obs:
                    o.observe(self, k + 1, self.time)
        except BaseException as e:  # noqa: BLE001 - recorded, observers told, re-raised
            error = e
        for sg, h in restore.items():
            signal.signal(sg, h)
        wall = time.perf_counter() - wall0
        res = RunResult(algorithm=self.algorithm, base_step=dt, step_sizes=dict(self.step_sizes), start_time=t0,
                        stop_time=float(stop_time), end_time=self.time, ticks=self.tick,
                        steps={c: s.steps for c, s in self._slaves.items()}, wall_time=wall,
                        error=None if error is None else str(error),
                        realtime=pacer.stats() if pacer is not None and hasattr(pacer, "stats") else None)
        stop_errors = []
        for o in list(self.observers) + list(self.manipulators):
            try:
                o.stop(self, self.time, error)
            except Exception as e:  # noqa: BLE001 - a failing observer must not hide the run's error
                stop_errors.append(f"{type(o).__name__}.stop: {e}")
                print(f"dpcosim: {type(o).__name__}.stop failed: {e}", file=sys.stderr)
        self._free()
        if error is not None:
            if isinstance(error, SimulationError):
                error.result = res
            else:
                try:
                    error.result = res  # type: ignore[attr-defined]
                except Exception:  # noqa: BLE001
                    pass
            raise error
        if stop_errors:
            res.error = "; ".join(stop_errors)
        return res


# SimulationError and Stopped are importable from here too, where callers have always found them
__all__ = ["Execution", "RunResult", "ALGORITHMS", "DELAY_PREDICT", "DELAY_PARAMETER", "SimulationError", "Stopped"]
