"""Thin FMI 2.0 co-simulation adapter shared by all dpcosim FMUs.

This is the *only* module of the model packages that imports pythonfmu. A
concrete FMU subclasses :class:`FmuAdapter`, declares its variables
(:meth:`declare`) and maps them onto an FMI-free numpy model through four
hooks: :meth:`create_model`, :meth:`initial_outputs`, :meth:`step_model` and
(optionally) :meth:`get_model_state` / :meth:`set_model_state`.

Error policy (measured with pythonfmu 0.7.0, see docs/FMI-NOTES.md):

* Any Python exception that escapes a callback becomes ``fmi2Fatal`` and,
  worse, pythonfmu's ``handle_py_exception`` then releases the Python
  instance without clearing its pointer: the next call on that instance
  (``fmi2Terminate``, sometimes ``fmi2FreeInstance``) crashes the host.
  Therefore **no callback of this adapter ever raises**.
* ``do_step`` returning ``False`` becomes ``fmi2Discard``; that is the only
  non-OK status pythonfmu lets a Python slave return safely.

Hence:

* set_real/set_integer/set_boolean: a NaN/Inf or out-of-range input or
  parameter is logged at once (status Error, naming the variable and the
  allowed range) and remembered; the next ``doStep`` returns ``fmi2Discard``
  and logs it again, until a valid value is set. (The call itself returns
  fmi2OK: pythonfmu 0.7.0 ignores what a setter returns, see
  docs/FMI-NOTES.md.) Real inputs without a declared range get the
  plausibility range of their unit (``variables.INPUT_LIMITS``, e.g. |x| <=
  1e6 m, |u| <= 100 m/s), so an absurd but finite input (1e300) is refused
  as NaN is.
* ``doStep`` runs the model under ``np.errstate(all="ignore")``: an FMU never
  prints numpy warnings on the host's stderr. A step whose outputs are not all
  finite (from finite, in-range inputs: a model defect) is refused with
  ``fmi2Discard``, the outputs keep their last finite values, the log names
  the outputs, and every later ``doStep`` is refused (the model state is not
  trusted) until an FMU state saved earlier is restored or the instance is
  reset.
* Every OpenBLAS in the process is set to one thread at instantiation and at
  exitInitializationMode (:mod:`.blas_threads`): dtvsc's outputs moved by 2.7e-6 N
  between a host with OPENBLAS_NUM_THREADS=1 and one with 2.
* ``doStep`` before initialization, with ``h <= 0``, or at a time that does not
  continue the last step returns ``fmi2Discard`` with a log line naming the
  call.
* Sampled-data FMUs (:attr:`FmuAdapter.SAMPLE_TIME_PARAMETER`): a step no longer
  than :func:`grid_tolerance` (1e-10 s at t = 0, 8.9e-9 s at 2000 s for Ts = 0.1 s) is
  a no-op returning OK, state and outputs unchanged, so hosts that sum their time grid
  (20000 steps of 0.1 s leave 7.2e-10 s to 2000 s) finish cleanly; a step within that
  tolerance of a whole multiple m Ts is taken as m Ts. Any other step is left to the
  model, which refuses it (fmi2Discard, a log line naming Ts; the instance steps on
  when the host retries with h = Ts).
* Model exceptions inside ``doStep`` are caught, logged with their message and
  give ``fmi2Discard``. Models must make a step atomic (compute into locals,
  commit at the end), so a failed step leaves the state as it was; the
  adapter does not deep-copy the model every step (that would cost more than
  the models themselves).
* Invalid parameter sets: ``exitInitializationMode`` logs the reason
  (parameter name and allowed range) with status Error and puts the instance
  in a *configuration-error* state in which every ``doStep`` returns
  ``fmi2Discard`` with the same reason. (Raising would give fmi2Fatal and a
  dangling instance, see above.) Hosts should watch the log during
  initialization; the dpcosim master does. The instance can be freed safely
  and a new one made.
* Unknown value references or type mismatches (host bugs) are logged; getters
  return NaN/0/false for them and setters ignore them.
* Every call that can refuse (doStep, exitInitializationMode, setFMUstate) leaves
  its verdict where the FMU's binary reads it (:data:`STATUS_VR`): 0 done, 1 refused
  and nothing changed (a retry with other arguments can succeed), 2 the instance
  cannot go on (configuration refused, model state not usable). The binary
  (fmus/common/shim/fmu_shim.c) returns fmi2Discard for 1 and fmi2Error for 2, and
  answers fmi2Terminated = true only for 2 (pythonfmu alone says true after every
  Discard, so hosts ended a run at a wrong step size and called it successful).
* FMU states: a serialized state carries the FMU's identity (modelIdentifier and
  bundle, i.e. the build), a format version and a SHA-256 checksum
  (:meth:`FmuAdapter._fmu_state_to_bytes`). A foreign, corrupt, truncated or
  other-version state is refused at fmi2SetFMUstate with a log line naming why,
  and the instance is left exactly as it was (fmi2Error from the binary).

"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import operator
import pickle
import traceback
from typing import Any, Sequence

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from .blas_threads import single_thread
from .errors import ParameterError
from .variables import Var, with_input_limits

# Relative tolerance when checking that doStep continues the last step.
TIME_TOL = 1e-9
# Sampled-data FMUs: the floor of the step tolerance, as a fraction of Ts (grid_tolerance).
NOOP_STEP = 1e-9
# ... and its ceiling: a step shorter than this share of Ts is never a sample.
GRID_TOL_MAX = 1e-3
_EPS = 2.220446049250313e-16  # sys.float_info.epsilon: the spacing of doubles at 1.0


def grid_tolerance(Ts: float, t: float, t0: float = 0.0) -> float:
    """How far (s) a host's communication point or step may be off the sample grid
    t0 + k Ts at time t and still mean that grid, for a host that adds up its steps.

    A host that computes t += h rounds each sum, by at most half the spacing of doubles
    at t (eps |t| / 2); after the n = (t - t0) / Ts steps up to t its time is off k Ts by at
    most n eps |t| / 2 (20000 steps of 0.1 s: 4.4e-9 s at 2000 s; measured 7.2e-10 s).
    The tolerance is twice that bound, plus a floor of 1e-9 Ts for the step itself:

        tol = 1e-9 Ts + eps |t| ((|t - t0|) / Ts + 1)       (eps = 2.2e-16)

    so 1e-10 s at t = 0 and 8.9e-9 s at t = 2000 s for Ts = 0.1 s. It grows as t^2, and is
    capped at 1e-3 Ts (reached at t ~ 2e5 s for Ts = 0.1 s): a step shorter than that is
    never mistaken for a sample, and one that far off a multiple of Ts is refused."""
    tol = NOOP_STEP * Ts + _EPS * abs(t) * (abs(t - t0) / Ts + 1.0)
    return min(tol, GRID_TOL_MAX * Ts)

_PINNED: dict[str, Any] = {}

# The verdict of the last call that can refuse (doStep, exitInitializationMode,
# setFMUstate), read by the FMU's binary (fmus/common/shim/fmu_shim.c) through this
# private Integer value reference, which no modelDescription lists. pythonfmu 0.7.0 lets a
# Python slave say only "doStep: false"; the binary turns the verdict into FMI statuses.
STATUS_VR = 2_147_483_000
VERDICT_OK, VERDICT_REFUSED, VERDICT_UNUSABLE = 0, 1, 2
_STATUS_VRS = [STATUS_VR]

# Serialized FMU states (fmi2SerializeFMUstate): magic line, a JSON header line naming the
# FMU, its build and the format version, the payload (pickle), and the SHA-256 of all of it.
STATE_MAGIC = b"dpcosim FMU state\n"
STATE_VERSION = 1
_DIGEST = 32


class RefusedState:
    """What fmi2DeSerializeFMUstate gives for bytes this FMU does not accept: the reason,
    logged (and the state refused, the instance unchanged) when a host sets it."""

    def __init__(self, reason: str):
        self.reason = reason


def _quiet_numpy():
    """(enter, exit) for ``np.errstate(all="ignore")`` around one doStep: ``exit(enter())``.

    numpy >= 2 keeps its error state in a context variable; setting it to an error
    object made once costs two C calls, against about 1.7 us for entering and leaving a
    new ``np.errstate`` (numpy 2.4), once per doStep of every FMU. The semantics are
    errstate's own: the state is the thread's (and task's), and the caller's state is
    restored on exit, also after an exception. Older numpy (or a changed private
    layout): ``np.errstate`` itself."""
    try:
        from numpy._core._ufunc_config import _extobj_contextvar, _make_extobj

        quiet = _make_extobj(all="ignore")
        return (lambda: _extobj_contextvar.set(quiet)), _extobj_contextvar.reset
    except Exception:  # noqa: BLE001 - any failure: the public, slower form
        def enter():
            e = np.errstate(all="ignore")
            e.__enter__()
            return e

        return enter, (lambda e: e.__exit__(None, None, None))


_QUIET_ENTER, _QUIET_EXIT = _quiet_numpy()


def _span(vrs: list[int]) -> slice | None:
    """slice(a, b) if the value references are exactly a, a+1, ..., b-1 (b > a), else None."""
    if not vrs or vrs != list(range(vrs[0], vrs[0] + len(vrs))):
        return None
    return slice(vrs[0], vrs[0] + len(vrs))


def _pin_binary(resources: str | None) -> None:
    """Keep this FMU's own binary loaded until process exit (RTLD_NODELETE).

    Measured here with pythonfmu 0.7.0: once an instance has emitted a log
    message, a host that frees the instance *and unloads the library*
    (fmpy's ``freeInstance()`` does ``dlclose``) corrupts the heap, and a
    later instantiation or garbage collection segfaults. Freeing without
    unloading never crashed. Re-opening our own binary with RTLD_NODELETE
    makes every later ``dlclose`` keep it mapped, for every host (fmpy,
    libcosim, C hosts). Cost: the library stays in memory until exit.
    Linux only; elsewhere a no-op. See docs/FMI-NOTES.md.
    """
    import ctypes
    import os
    import sys
    from pathlib import Path

    if not sys.platform.startswith("linux") or not resources or not hasattr(os, "RTLD_NODELETE"):
        return
    try:
        res = resources[7:] if resources.startswith("file://") else resources
        for so in sorted((Path(res).parent / "binaries" / "linux64").glob("*.so")):
            key = str(so.resolve())
            if key not in _PINNED:
                _PINNED[key] = ctypes.CDLL(key, mode=os.RTLD_NOW | os.RTLD_NODELETE)
    except OSError:
        pass  # not fatal: only the unload protection is lost

_INSTANTIATED, _INIT, _RUNNING, _TERMINATED = range(4)
_PHASE_NAMES = ("instantiated", "initializationMode", "stepping", "terminated")


class FmuAdapter(Fmi2Slave):
    """Base class of the dpcosim FMUs. Subclasses set the class attributes and
    implement the hooks; they never touch value references directly."""

    MODEL_NAME: str = ""  # modelIdentifier, e.g. "vessel_plant"
    DESCRIPTION: str = ""
    DEFAULT_STEP: float = 0.1  # s, DefaultExperiment stepSize
    DEFAULT_STOP: float = 2000.0  # s, DefaultExperiment stopTime
    VERSION: str = "0.1.0"
    # Sampled-data FMUs (a fixed sample time Ts; they take only h = Ts, or whole
    # multiples) name their sample-time parameter here. The build then declares
    # canHandleVariableCommunicationStepSize="false", and doStep treats a step
    # h <= NOOP_STEP * Ts as a no-op. None: any h > 0 is fine (the plant).
    SAMPLE_TIME_PARAMETER: str | None = None

    # ------------------------------------------------------------------ API
    @classmethod
    def declare(cls) -> list[Var]:
        """All variables of this FMU, in value-reference order."""
        raise NotImplementedError

    def create_model(self, params: dict[str, Any]) -> None:
        """Build ``self.model`` from the parameter values (name -> value).

        Raise :class:`ParameterError` (or ``ValueError``) for an unusable
        set; the message must name the parameter and its allowed range."""
        raise NotImplementedError

    def initial_outputs(self) -> Sequence[Any]:
        """Output values after initialization, in output declaration order."""
        raise NotImplementedError

    def step_model(self, t: float, h: float, inputs: list[Any]) -> Sequence[Any]:
        """Advance the model from t to t+h with the inputs (in input
        declaration order); return the outputs (output declaration order)."""
        raise NotImplementedError

    def get_model_state(self) -> Any:
        return copy.deepcopy(self.model)

    def set_model_state(self, state: Any) -> None:
        self.model = copy.deepcopy(state)

    # ------------------------------------------------------------ machinery
    @classmethod
    def variables(cls) -> list[Var]:
        """The declared variables as the FMU has them (modelDescription and
        runtime): :meth:`declare` with the plausibility ranges of Real inputs
        that declare none (``fmus.common.variables.INPUT_LIMITS``)."""
        return with_input_limits(cls.declare())

    @classmethod
    def _layout(cls):
        lay = cls.__dict__.get("_dpc_layout")
        if lay is None:
            decl = cls.variables()
            names = [v.name for v in decl]
            if len(set(names)) != len(names):
                dup = sorted({n for n in names if names.count(n) > 1})
                raise ValueError(f"{cls.MODEL_NAME}: duplicate variable names {dup}")
            lay = {
                "vars": decl,
                "index": {v.name: i for i, v in enumerate(decl)},
                "inputs": [i for i, v in enumerate(decl) if v.causality == "input"],
                "outputs": [i for i, v in enumerate(decl) if v.causality == "output"],
                "params": [i for i, v in enumerate(decl) if v.causality == "parameter"],
                "types": [v.type for v in decl],
                # fast path of set_real: valueReference -> (lo, hi) of the Real *inputs*
                # (finite stand-ins for open bounds, so inf/NaN fall through to the checked path)
                "real_in_rng": {i: (-1.7e308 if v.min is None else float(v.min),
                                    1.7e308 if v.max is None else float(v.max))
                                for i, v in enumerate(decl) if v.causality == "input" and v.type == "Real"},
                # the same for set_integer's fast path: the Integer inputs' (lo, hi), open bounds as the
                # 32-bit range an fmi2Integer can hold
                "int_in_rng": {i: (-2 ** 31 if v.min is None else int(v.min), 2 ** 31 - 1 if v.max is None else int(v.max))
                               for i, v in enumerate(decl) if v.causality == "input" and v.type == "Integer"},
                # type -> the value references of that type (a C-level subset test in _bad_fast)
                "vr_by_type": {t: frozenset(i for i, v in enumerate(decl) if v.type == t)
                               for t in {v.type for v in decl}},
            }
            setattr(cls, "_dpc_layout", lay)
        return lay

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _pin_binary(kwargs.get("resources"))
        single_thread()  # outputs independent of the host's BLAS threads (fmus/common/blas_threads.py)
        lay = self._layout()
        self.modelName = self.MODEL_NAME
        self.description = self.DESCRIPTION
        self._vars: list[Var] = lay["vars"]
        self._index: dict[str, int] = lay["index"]
        self._in_vrs: list[int] = lay["inputs"]
        self._out_vrs: list[int] = lay["outputs"]
        self._par_vrs: list[int] = lay["params"]
        self._types: list[str] = lay["types"]
        self._real_in_rng: dict[int, tuple[float, float]] = lay["real_in_rng"]
        self._int_in_rng: dict[int, tuple[int, int]] = lay["int_in_rng"]
        self._vr_by_type: dict[str, frozenset] = lay["vr_by_type"]
        # inputs and outputs as list slices where their value references are contiguous
        # (they are in every dpcosim FMU: one C-level copy per step instead of a Python loop)
        self._in_span = _span(self._in_vrs)
        self._out_span = _span(self._out_vrs)
        ts_par = self.SAMPLE_TIME_PARAMETER
        self._ts_vr = None if ts_par is None else self._index[ts_par]
        self._v: list[Any] = [v.start for v in self._vars]
        self._bad: dict[int, str] = {}
        self._phase = _INSTANTIATED
        self._time = 0.0
        self._start_time = 0.0
        self._failed_reason: str | None = None
        self._halted: str | None = None  # a step produced non-finite outputs: every later doStep refused
        self._verdict = VERDICT_OK  # of the last doStep / exitInitializationMode / setFMUstate (STATUS_VR)
        self._plans: dict = {}  # the host's batches of value references (_plan)
        self.model: Any = None

    # -- logging helpers
    def _err(self, msg: str) -> None:
        self.log(f"[{self.MODEL_NAME}:{self.instance_name}] {msg}", Fmi2Status.error)

    # -- FMI lifecycle
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self._start_time = float(start_time)
        self._time = float(start_time)

    def enter_initialization_mode(self):
        self._phase = _INIT

    def exit_initialization_mode(self):
        par_vrs = set(self._par_vrs)
        bad_pars = [msg for vr, msg in self._bad.items() if vr in par_vrs]
        reason = None
        if bad_pars:
            reason = "; ".join(bad_pars)
        else:
            params = {self._vars[i].name: self._v[i] for i in self._par_vrs}
            try:
                self.create_model(params)
                single_thread()  # again: the model may have loaded another BLAS, or the host changed it
                self._write_outputs(self.initial_outputs())
            except (ParameterError, ValueError) as e:
                reason = f"invalid parameters: {e}"
            except Exception as e:  # a bug; report it, never raise into pythonfmu
                reason = f"{type(e).__name__}: {e}\n{traceback.format_exc()}"
        self._time = self._start_time
        if reason is not None:
            self._failed_reason = reason
            self.model = None
            self._verdict = VERDICT_UNUSABLE
            self._err(f"exitInitializationMode: configuration refused: {reason}")
            return
        self._failed_reason = None
        self._verdict = VERDICT_OK
        self._phase = _RUNNING

    def terminate(self):
        self._phase = _TERMINATED

    def _refuse(self, msg: str, verdict: int = VERDICT_REFUSED) -> bool:
        """Log why doStep refused and return False (fmi2Discard; fmi2Error from the FMU's
        binary when the instance cannot go on, ``VERDICT_UNUSABLE``)."""
        self._verdict = verdict
        self._err(msg)
        return False

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed_reason is not None:
            return self._refuse(f"doStep(t={current_time!r}) refused: configuration refused at initialization: "
                                f"{self._failed_reason}", VERDICT_UNUSABLE)
        if self._phase != _RUNNING:
            return self._refuse(f"doStep(t={current_time!r}, h={step_size!r}) refused: FMU is in state "
                                f"'{_PHASE_NAMES[self._phase]}'; call exitInitializationMode first")
        if not (step_size > 0.0) or not math.isfinite(step_size):
            return self._refuse(f"doStep refused: communication step h={step_size!r} s must be finite and > 0")
        d = current_time - self._time  # |d| <= TIME_TOL always passes the test below: no calls then
        if (d > TIME_TOL or d < -TIME_TOL) and abs(d) > TIME_TOL * max(1.0, abs(self._time)):
            return self._refuse(f"doStep refused: currentCommunicationPoint t={current_time!r} s does not continue "
                                f"the last step, which ended at t={self._time!r} s")
        if self._bad:
            for msg in self._bad.values():
                self._err(f"doStep(t={current_time:g} s) refused: {msg}")
            self._verdict = VERDICT_REFUSED
            return False
        if self._halted is not None:
            return self._refuse(f"doStep(t={current_time:g} s) refused: {self._halted}", VERDICT_UNUSABLE)
        v = self._v
        h = step_size
        if self._ts_vr is not None:  # a sampled-data FMU: the step as whole samples of Ts
            Ts = v[self._ts_vr]
            if step_size != Ts:  # h = Ts (a host's every step) is one whole sample as it is: no tolerance
                tol = grid_tolerance(Ts, current_time, self._start_time)
                if step_size <= tol:
                    self._time = current_time + step_size  # a round-off step: nothing to sample
                    return True
                m = round(step_size / Ts)
                if m >= 1 and abs(step_size - m * Ts) <= tol:
                    h = m * Ts  # the model sees the exact multiple (its own checks are tight)
        inputs = self.input_values()
        try:
            quiet = _QUIET_ENTER()  # np.errstate(all="ignore"): never print numpy warnings on the host's stderr
            try:
                outs = self.step_model(current_time, h, inputs)
            finally:
                _QUIET_EXIT(quiet)
            if not math.isfinite(sum(outs)):  # cheap test first; names the outputs only if it fails
                bad = self._non_finite(outs)
                if bad:
                    self._halted = (f"the step from t={current_time:g} s gave non-finite output(s) {bad} from finite "
                                    f"inputs; the model state is not usable: restore a saved FMU state or reset")
                    return self._refuse(f"doStep(t={current_time:g} s, h={step_size:g} s) refused: {self._halted}",
                                        VERDICT_UNUSABLE)
            self._write_outputs(outs)
        except Exception as e:  # the model's step is atomic: the instance is as it was
            return self._refuse(f"doStep(t={current_time:g} s, h={step_size:g} s) failed: {type(e).__name__}: {e}")
        self._time = current_time + step_size
        self._verdict = VERDICT_OK
        return True

    def input_values(self) -> list[Any]:
        """The current values of the inputs, in declaration order: what :meth:`step_model` gets."""
        span = self._in_span
        return self._v[span] if span is not None else [self._v[i] for i in self._in_vrs]

    def _non_finite(self, outs) -> str:
        """'name = value, ...' of the non-finite outputs (empty if none)."""
        names = [self._vars[i].name for i in self._out_vrs]
        return ", ".join(f"{n} = {x!r}" for n, x in zip(names, outs)
                         if isinstance(x, float) and not math.isfinite(x))

    def _write_outputs(self, outs: Sequence[Any]) -> None:
        v = self._v
        ovr = self._out_vrs
        if len(outs) != len(ovr):
            raise RuntimeError(f"{self.MODEL_NAME}: model returned {len(outs)} outputs, expected {len(ovr)}")
        span = self._out_span
        if span is not None:
            v[span] = outs
        else:
            for i, val in zip(ovr, outs):
                v[i] = val

    # -- getters / setters (fast paths; no per-variable lambdas)
    def _bad_vrs(self, vrs, typ: str, op: str) -> set:
        """Value references that are not ``typ`` variables (logged, never raised)."""
        types = self._types
        n = len(types)
        bad = set()
        for vr in vrs:
            if vr < 0 or vr >= n or types[vr] != typ:
                got = "unknown" if vr < 0 or vr >= n else types[vr]
                self._err(f"{op}: valueReference {vr} is not a {typ} variable (it is {got}); ignored")
                bad.add(vr)
        return bad

    def _get(self, vrs, typ: str, op: str, conv, default):
        try:
            plan = self._plan(vrs, typ)
            if plan is None or plan[1] is None:  # no plan for this batch, or a bad value reference in it
                if self._bad_fast(vrs, typ):
                    return self._get_slow(vrs, typ, op, conv, default)
                v = self._v
                return [conv(v[i]) for i in vrs]
            return list(map(conv, plan[1](self._v)))  # [conv(v[i]) for i in vrs], at C level
        except Exception as e:  # never raise into pythonfmu
            self._err(f"{op} failed: {type(e).__name__}: {e}")
            return [default for _ in vrs]

    def _plan(self, vrs, typ: str):
        """What the adapter keeps of a batch of value references that a host sends again and again
        (its per-step get and set of each type): (the batch, a getter of its values from the value
        list or None if a value reference in it is not a ``typ`` variable, the Real/Integer input
        bounds (lo, hi lists) or None if one is not such an input, the slice it spans or None).
        Kept per (type, length, first reference), made on first use from a batch of ints (what an
        fmi2ValueReference is; a batch equal to a kept one by value is served by it); None for a
        batch that is not kept (other references). The paths that use it do what the general
        ones do."""
        try:
            key = (typ, len(vrs), vrs[0] if vrs else None)
            plan = self._plans.get(key)
        except (TypeError, KeyError, IndexError):
            return None
        if plan is not None and plan[0] == vrs:
            return plan
        batch = list(vrs)
        if not all(type(vr) is int for vr in batch):
            return None
        getter = bounds = None
        if not self._bad_fast(batch, typ):
            n = len(batch)
            if n >= 2:
                getter = operator.itemgetter(*batch)
            elif n == 1:
                i = batch[0]
                getter = lambda v: (v[i],)  # noqa: E731 - itemgetter of one returns the value, not a tuple
            else:
                getter = lambda v: ()  # noqa: E731
            rng = self._real_in_rng if typ == "Real" else self._int_in_rng if typ == "Integer" else {}
            if all(vr in rng for vr in batch):
                bounds = ([rng[vr][0] for vr in batch], [rng[vr][1] for vr in batch])
        plan = (batch, getter, bounds, _span(batch) if batch else None)
        self._plans[key] = plan
        return plan

    def _bad_fast(self, vrs, typ) -> bool:
        """Cheap check: does any value reference not name a ``typ`` variable?
        (one frozenset subset test instead of a Python loop; same answer)"""
        try:
            return not self._vr_by_type.get(typ, frozenset()).issuperset(vrs)
        except TypeError:  # unhashable value reference: let the slow path name it
            return True

    def _get_slow(self, vrs, typ, op, conv, default):
        bad = self._bad_vrs(vrs, typ, op)
        v = self._v
        return [default if i in bad else conv(v[i]) for i in vrs]

    def get_real(self, vrs):
        return self._get(vrs, "Real", "fmi2GetReal", float, float("nan"))

    def get_integer(self, vrs):
        if vrs == _STATUS_VRS:  # the FMU's binary asks for the verdict (STATUS_VR)
            return [self._verdict]
        return self._get(vrs, "Integer", "fmi2GetInteger", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", "fmi2GetBoolean", bool, False)

    def get_string(self, vrs):
        self._bad_vrs(vrs, "String", "fmi2GetString")
        return ["" for _ in vrs]

    def _set(self, vrs, values, typ: str, op: str) -> None:
        try:
            self._set_checked(vrs, values, typ, op)
        except Exception as e:  # never raise into pythonfmu
            self._err(f"{op} failed: {type(e).__name__}: {e}")

    def _set_checked(self, vrs, values, typ: str, op: str) -> None:
        bad_vrs = self._bad_vrs(vrs, typ, op) if self._bad_fast(vrs, typ) else ()
        for vr, val in zip(vrs, values):
            if vr in bad_vrs:
                continue
            var = self._vars[vr]
            if var.causality == "output" or var.causality == "calculatedParameter":
                self._err(f"{op}: '{var.name}' is an {var.causality} and cannot be set; value ignored")
                continue
            if var.causality == "parameter" and var.variability in ("fixed", "constant") and self._phase >= _RUNNING:
                self._err(
                    f"{op}: parameter '{var.name}' is {var.variability} and cannot be changed after "
                    f"initialization; value {val!r} ignored"
                )
                continue
            msg = None
            if typ == "Real":
                val = float(val)
                if not math.isfinite(val):
                    msg = f"'{var.name}' = {val!r} is not finite; allowed range {var.range_text()}"
            else:
                val = int(val) if typ == "Integer" else bool(val)
            if msg is None and typ != "Boolean":
                if (var.min is not None and val < var.min) or (var.max is not None and val > var.max):
                    msg = f"'{var.name}' = {val!r} is outside its allowed range {var.range_text()}"
            if msg is not None:
                self._err(f"{op}: {msg}")
                self._bad[vr] = msg
            else:
                self._bad.pop(vr, None)
            self._v[vr] = val

    def set_real(self, vrs, values):
        # fast path (a host's per-step batch of Real inputs): when every value
        # reference is a Real input, every value is within its range (so finite) and no
        # bad value is pending, the checked path would only store float(value); do that.
        # Anything else (parameters, out-of-range, NaN/inf, unknown vr, pending errors)
        # takes the checked path below, with its logging, unchanged.
        if self._bad or not self._set_inputs_fast(vrs, values, float, self._real_in_rng):
            self._set(vrs, values, "Real", "fmi2SetReal")

    def _set_inputs_fast(self, vrs, values, conv, rng) -> bool:
        """Store ``conv(value)`` for every value reference if each is an input of ``rng`` (vr ->
        (lo, hi)) and each converted value lies within its range; True if it did. Otherwise
        nothing is stored and the caller takes the checked path, with its logging."""
        try:
            vals = list(map(conv, values))
            if len(vals) != len(vrs):
                return False
            plan = self._plan(vrs, "Real" if rng is self._real_in_rng else "Integer")
            if plan is not None and plan[2] is not None:  # the batch's bounds, compared at C level
                lo, hi = plan[2]
                if not (all(map(operator.le, lo, vals)) and all(map(operator.le, vals, hi))):
                    return False
                if plan[3] is not None:
                    self._v[plan[3]] = vals
                    return True
            else:
                for vr, x in zip(vrs, vals):
                    lo, hi = rng[vr]
                    if not lo <= x <= hi:
                        return False
        except (KeyError, TypeError, ValueError, OverflowError):
            return False
        v = self._v
        for vr, x in zip(vrs, vals):
            v[vr] = x
        return True

    def set_integer(self, vrs, values):
        # the same fast path for the host's per-step Integer inputs (the filter's sample counters)
        if self._bad or not self._set_inputs_fast(vrs, values, int, self._int_in_rng):
            self._set(vrs, values, "Integer", "fmi2SetInteger")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean", "fmi2SetBoolean")

    def set_string(self, vrs, values):
        self._bad_vrs(vrs, "String", "fmi2SetString")

    # -- FMU state (complete: variables, time, phase, model internals)
    @classmethod
    def state_identity(cls) -> str:
        """Which FMU and build a state belongs to: the modelIdentifier and the bundle package
        (``dpcosim_<fmu>_<source hash>`` in a built FMU, ``fmus`` in-process)."""
        return f"{cls.MODEL_NAME} {cls.__module__.split('.', 1)[0]}"

    def _get_fmu_state(self) -> dict[str, Any] | None:
        try:
            return self._snapshot()
        except Exception as e:  # never raise into pythonfmu
            self._err(f"fmi2GetFMUstate failed: {type(e).__name__}: {e}")
            return None

    def _snapshot(self) -> dict[str, Any]:
        return {
            "identity": self.state_identity(),
            "v": list(self._v),
            "bad": dict(self._bad),
            "time": self._time,
            "start_time": self._start_time,
            "phase": self._phase,
            "failed": self._failed_reason,
            "halted": self._halted,
            "model": self.get_model_state() if self.model is not None else None,
        }

    def _set_fmu_state(self, state) -> None:
        """Restore a state, or refuse it with a log line and leave the instance exactly as it
        was (the FMU's binary then returns fmi2Error; pythonfmu alone would say fmi2OK)."""
        try:
            why = self._state_refusal(state)
            if why is None:
                backup = dict(self.__dict__)  # the hooks assign new objects: the old ones stay intact
                try:
                    self._restore(state)
                except Exception as e:
                    self.__dict__.clear()
                    self.__dict__.update(backup)
                    why = f"{type(e).__name__}: {e}"
            if why is not None:
                self._verdict = VERDICT_REFUSED
                self._err(f"fmi2SetFMUstate refused: {why}; the instance is unchanged")
                return
            self._verdict = VERDICT_OK
        except Exception as e:  # never raise into pythonfmu (which ignores a returned status, docs/FMI-NOTES.md)
            self._verdict = VERDICT_REFUSED
            self._err(f"fmi2SetFMUstate failed: {type(e).__name__}: {e}")

    def _state_refusal(self, state) -> str | None:
        if isinstance(state, RefusedState):
            return state.reason
        if not isinstance(state, dict):
            return f"not an FMU state of this FMU ({type(state).__name__})"
        ident = state.get("identity")
        if ident != self.state_identity():
            return f"the state belongs to {ident!r}, this FMU is {self.state_identity()!r}"
        return None

    def _restore(self, state: dict[str, Any]) -> None:
        v = list(state["v"])
        if len(v) != len(self._vars):
            raise ValueError(f"the state has {len(v)} variables, this FMU {len(self._vars)}")
        self._v = v
        self._bad = dict(state["bad"])
        self._time = state["time"]
        self._start_time = state["start_time"]
        self._phase = state["phase"]
        self._failed_reason = state.get("failed")
        self._halted = state.get("halted")
        if state["model"] is not None:
            self.set_model_state(state["model"])
        else:
            self.model = None

    @classmethod
    def _fmu_state_to_bytes(cls, state: dict[str, Any] | None) -> bytes:
        """The serialized state: ``STATE_MAGIC``, a JSON header line (FMU identity, format
        version, payload length), the payload (pickle: exact floats, arrays and RNG states)
        and the SHA-256 of everything before it."""
        try:
            payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # never raise into pythonfmu; an empty state is refused on set
            payload = pickle.dumps(None)
        header = json.dumps({"fmu": cls.state_identity(), "version": STATE_VERSION, "length": len(payload)},
                            sort_keys=True).encode() + b"\n"
        body = STATE_MAGIC + header + payload
        return body + hashlib.sha256(body).digest()

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        """The state in ``data``, or a :class:`RefusedState` saying why not: not a dpcosim
        state, another FMU's or build's, another format version, truncated, or corrupt
        (checksum). Nothing is unpickled before all of that is checked."""
        try:
            return cls._unpack_state(bytes(data))
        except Exception as e:  # never raise into pythonfmu
            return RefusedState(f"unreadable state ({type(e).__name__}: {e})")

    @classmethod
    def _unpack_state(cls, data: bytes):
        if not data.startswith(STATE_MAGIC):
            return RefusedState("not a serialized dpcosim FMU state")
        nl = data.find(b"\n", len(STATE_MAGIC))
        if nl < 0:
            return RefusedState("truncated state (no header)")
        try:
            header = json.loads(data[len(STATE_MAGIC):nl])
        except ValueError:
            return RefusedState("corrupt state header")
        if not isinstance(header, dict):
            return RefusedState("corrupt state header")
        if header.get("fmu") != cls.state_identity():
            return RefusedState(f"the state belongs to {header.get('fmu')!r}, this FMU is {cls.state_identity()!r}")
        if header.get("version") != STATE_VERSION:
            return RefusedState(f"state format version {header.get('version')!r}, this FMU reads {STATE_VERSION}")
        n = header.get("length")
        end = nl + 1 + n if isinstance(n, int) else -1
        if end < 0 or len(data) != end + _DIGEST:
            return RefusedState(f"truncated or padded state ({len(data)} bytes, expected "
                                f"{end + _DIGEST if end >= 0 else '?'})")
        if hashlib.sha256(data[:end]).digest() != data[end:]:
            return RefusedState("corrupt state (SHA-256 checksum mismatch)")
        state = pickle.loads(data[nl + 1:end])
        if state is None:
            return RefusedState("the state is empty (its fmi2GetFMUstate had failed)")
        return state
