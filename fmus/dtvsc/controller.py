"""The complete DTVSC DP controller of the paper, Section 4: reference
(18)-(21), sliding-mode law (22)-(27) on the control model (13)-(15), band
(28), integral action (29)-(30), thrust allocation (5)-(6) and anti-windup.
FMI-free; the FMU adapter :mod:`.fmu` maps variables onto it.

One sample k (at time t = k Ts), all computed from the inputs at t:

1. nu(k): the filter's nu_hat (default), or with ``nu_source = 1`` the
   backward difference nu(k) = R(psi(k))^T (eta(k) - eta(k-1)) / Ts (heading
   difference wrapped), for running on raw measurements, which carry no
   velocity. It lags by Ts/2 and amplifies position noise by 1/Ts.
2. eta_d(k), nu*(k): ``reference_sample`` of fmus/common/reference.py, on the
   filter's eta_hat (default), or on the measurement eta_m as (18) prints it
   with ``eta_source = 1`` (docs/PAPER.md#eq-18): the eta_m inputs, each the
   plant's last fix held between fixes, used as received (not moved over the
   loop delay, which the predictor does for eta_hat only).
3. s(k), tau*_eq(k), tau*_n(k): ``law_dof`` of :mod:`.law`, per DOF.
4. Integral action (29) over the earth-frame error, in force units (N, N,
   N.m): tau_I(k) = sat(tau_I(k-1) + K_I Ts (eta_d(k-1) - eta(k-1))), heading
   error wrapped. eta_d is the reference's output: the setpoint eta* in the
   paper's direct form (ref.mode 0, as printed), the pre-filter trajectory in
   ref.mode 1 and the reference track in ref.mode 2 (a move then does not wind the integral up). Deviations from the
   printed (29): each component is clamped to
   |tau_I,j| <= tau_I_max_j; and it is frozen in an earth-frame component
   while the last allocation left an unmet force in that component with the
   same sign as the integration (conditional integration, anti-windup).
5. Total (30) as docs/PAPER.md#eq-29-30 reads it: tau_c = G^-1 tau* + R(psi)^T tau_I
   (tau* is a velocity increment, tau_I an earth-frame force).
6. Allocation: thrust and azimuth commands, achieved tau and the unmet part.
7. Anti-windup of (27): the memory tau*_n(k-1) used inside the band stores the
   applied part tau*_n(k) - G tau_unmet(k), so saturation does not wind it up.

Band (28): rho = Delta F |nu|_max + Delta G_b + Delta G_d + rho* (+ rho_I),
computed per DOF from physical bounds (all >= 0):

* Delta F from a relative uncertainty ``unc.damping_rel`` of M^-1 D (16),
  times the speed bound V of (21) (the vessel tracks nu*, which is bounded by V);
* Delta G_b = |G| [b_ne, b_ne, b_psi], b_ne = hypot(b_max.n, b_max.e): the
  earth-fixed bias b (N, N, N.m) seen in {b} through R(psi)^T (17);
* Delta G_d = |G| |T| d_max: a bias d_max (N) on every thruster (7), |T| the
  elementwise bound of (6) over all angles;
* rho* of (20);
* rho_I = |G| [I_ne, I_ne, I_psi] with I_ne = hypot(tau_I_max.n, tau_I_max.e):
  the integral force is not in the model (15), so it acts like a disturbance;
  counting its bound keeps |delta| <= rho and s cannot be trapped outside the
  band at s* = (delta - theta rho) / (1 - theta) (docs/PAPER.md#eq-28). Switchable
  (``integral.in_rho``) only to demonstrate the run-off in a test;
* plus ``rho_margin`` (m/s, m/s, rad/s), which may be negative; the resulting
  rho must be >= 0.
Input-gain uncertainty (Delta G tau) is not in (28), as in the paper.

Computational delay: the command computed from the samples at t is the
output after doStep(t, Ts), i.e. it acts on [t + Ts, t + 2 Ts) in a
Gauss-Seidel chain (plant -> filter -> controller) and on [t, t + Ts) in
the model (15) only if the master applies it at once. This is the usual
one-sample delay of a DP computer; (15) does not contain it, so it is part of
the disturbance delta and of the reason for a nonzero band.

The sample is one kernel, :func:`.kernels.dtvsc_sample` (compiled where numba is, else the
same source as plain Python); only the constrained stages of the allocation are Python
(scipy). A step is atomic: the kernel writes the next state beside the current one, which
becomes the state once the sample is complete; the object is deep-copyable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..common import jit
from ..common.allocation import ALLOCATION, DP_HOLD_THRUST, DP_TURN_COST, PATTERN, AllocatorConfig, ThrustAllocator
from ..common.delay import MAX_PREDICT_SAMPLES, FeedbackPredictor
from ..common.errors import InputError, ParameterError
from ..common.jit import enabled as jit_enabled
from ..common.reference import ReferenceParams, capability, reference_values
from ..common.vessel import MAX_THRUSTERS, VesselParams
from . import kernels as K
from .control_model import damping_uncertainty_bound, discretize
from .law import check_design


@dataclass
class DtvscParams:
    """All controller parameters. Units: see the field comments; defaults and
    their sources in docs/fmus/dtvsc_model.md."""

    vessel: VesselParams = field(default_factory=VesselParams)
    Ts: float = 0.1  # s, sample time (paper Section 3: Ts)
    # (23)-(24): double root at 0.8 per DOF, z^2 - 1.6 z + 0.64 (time constant -Ts/ln 0.8 = 0.45 s)
    lambda1: tuple = (-1.6, -1.6, -1.6)  # 1
    lambda2: tuple = (0.64, 0.64, 0.64)  # 1
    theta: tuple = (0.5, 0.5, 0.5)  # 1, (27): halves the distance to the band each sample
    ref: ReferenceParams = field(default_factory=ReferenceParams)
    # (28) ingredients
    damping_rel: float = 0.5  # 1, relative uncertainty of M^-1 D (the CS3 M, D are a stand-in)
    b_max: tuple = (3.0, 3.0, 1.0)  # N, N, N.m: bound on the earth-fixed bias b (n, e, psi)
    d_max: float = 0.5  # N, bound on each thruster's input disturbance d (7)
    rho_margin: tuple = (0.0, 0.0, 0.0)  # m/s, m/s, rad/s, added to rho
    integral_in_rho: bool = True
    # (29)
    K_I: tuple = (0.5, 0.5, 0.5)  # N/(m.s), N/(m.s), N.m/(rad.s)
    tau_I_max: tuple = (3.0, 3.0, 1.0)  # N, N, N.m, per earth-frame component
    # feedback source
    nu_source: int = 0  # 0: nu_hat input; 1: backward difference of eta
    # the eta of (18)-(19): 0 eta_hat, the filter's low-frequency estimate; 1 eta_m, the measurement as printed
    # (docs/PAPER.md#eq-18)
    eta_source: int = 0
    # allocation
    reversible: bool = True
    q_N: float = 10.0  # 1/m^2
    slew_max: float = math.radians(60.0)  # rad/s, azimuth slew rate assumed by the allocation
    hold_thrust: float = DP_HOLD_THRUST  # 1, fraction of f_max: the allocation's angle hold (0: none) (common/allocation.py)
    turn_cost: float = DP_TURN_COST  # 1, the allocation's turning cost (1: none) (common/allocation.py)
    rotation_max: float = 0.0  # rad, azimuths' total rotation from alpha0 (allocation.py); 0: unlimited
    # loop delay: samples of feedback delay to predict over (fmus/common/delay.py); 1 under a Jacobi master
    delay_predict: int = 0

    def validate(self) -> "DtvscParams":
        self.vessel.validate()
        if not (math.isfinite(self.Ts) and self.Ts > 0):
            raise ParameterError(f"'Ts' = {self.Ts!r} s: the sample time must be finite and > 0")
        if abs(self.ref.Ts - self.Ts) > 1e-12:
            self.ref = ReferenceParams(**{**self.ref.__dict__, "Ts": self.Ts})
        self.ref.validate()
        vp = self.vessel  # K, V, rho* of (20)-(21) from capability, rule (R1)-(R4) of common/reference.py
        self.ref = self.ref.resolved(vp.M, vp.D, capability(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0))
        check_design(self.lambda1, self.lambda2, self.theta)
        if not (math.isfinite(self.damping_rel) and 0 <= self.damping_rel < 1):
            raise ParameterError(f"'unc.damping_rel' = {self.damping_rel!r}: allowed range [0, 1)")
        for name, vals, units in (("unc.b_max", self.b_max, ("N", "N", "N.m")),
                                  ("tau_I_max", self.tau_I_max, ("N", "N", "N.m")),
                                  ("K_I", self.K_I, ("N/(m.s)", "N/(m.s)", "N.m/(rad.s)"))):
            for d, v, u in zip(("n", "e", "psi"), vals, units):
                if not (math.isfinite(v) and v >= 0):
                    raise ParameterError(f"'{name}.{d}' = {v!r} {u}: must be finite and >= 0")
        if not (math.isfinite(self.d_max) and self.d_max >= 0):
            raise ParameterError(f"'unc.d_max' = {self.d_max!r} N: must be finite and >= 0")
        for d, v in zip(("u", "v", "r"), self.rho_margin):
            if not math.isfinite(v):
                raise ParameterError(f"'rho_margin.{d}' = {v!r}: must be finite")
        if not (isinstance(self.delay_predict, int) and 0 <= self.delay_predict <= MAX_PREDICT_SAMPLES):
            raise ParameterError(f"'delay.predict' = {self.delay_predict!r}: allowed range [0, {MAX_PREDICT_SAMPLES}] samples")
        if self.nu_source not in (0, 1):
            raise ParameterError(f"'nu_source' = {self.nu_source!r}: allowed values 0 (nu_hat input) or 1 (difference eta)")
        if self.eta_source not in (0, 1):
            raise ParameterError(f"'ref.eta_source' = {self.eta_source!r}: allowed values 0 (eta_hat) or 1 (eta_m)")
        return self


def band(p: DtvscParams, F, G) -> tuple[np.ndarray, dict]:
    """rho of (28) per DOF (m/s, m/s, rad/s) and its parts (for the docs and the tests)."""
    vp = p.vessel
    Gabs = np.abs(G)
    V = np.asarray(p.ref.V, float)
    dF = damping_uncertainty_bound(vp.M, vp.D, p.Ts, p.damping_rel)
    parts = {
        "F": dF @ V,
        "b": Gabs @ np.array([math.hypot(p.b_max[0], p.b_max[1])] * 2 + [p.b_max[2]]),
        "d": Gabs @ (np.array([1.0, 1.0, 0.0]) * vp.n_thrusters
                     + np.array([0.0, 0.0, float(np.sum(np.hypot(vp.x, vp.y)))])) * p.d_max,
        "rho_star": np.asarray(p.ref.rho_star, float),
        "I": (Gabs @ np.array([math.hypot(p.tau_I_max[0], p.tau_I_max[1])] * 2 + [p.tau_I_max[2]])
              if p.integral_in_rho else np.zeros(3)),
        "margin": np.asarray(p.rho_margin, float),
    }
    rho = sum(parts.values())
    return rho, parts


@dataclass
class ControllerOutput:
    """One sample's results; the vectors are views of one array made by the step."""

    thrust: np.ndarray  # N, per thruster in use
    alpha: np.ndarray  # rad
    tau_c: np.ndarray  # N, N, N.m  (30)
    tau_ach: np.ndarray
    tau_unmet: np.ndarray
    s: np.ndarray  # (23)
    tau_eq: np.ndarray  # (26)
    tau_n: np.ndarray  # (27)
    tau_I: np.ndarray  # (29), earth frame N, N, N.m
    eta_d: np.ndarray  # m, m, rad
    nu_d: np.ndarray  # nu*, m/s, m/s, rad/s
    nu: np.ndarray  # the velocity fed back
    feasible: bool


def _vector3(v, name: str) -> list:
    """An input 3-vector as 3 finite plain floats; InputError naming it otherwise. (The
    check of anything but three lists of finite floats: step_floats tests those at once.)"""
    arr = np.asarray(v, float)
    if arr.shape != (3,) or not all(math.isfinite(x) for x in arr.tolist()):
        raise InputError(f"'{name}' must be 3 finite values, got {arr!r}")
    return arr.tolist()


def _input_floats(eta_hat, nu_hat, eta_ref, eta_m) -> tuple[list, list, list, list]:
    """The inputs eta_hat, nu_hat, eta_ref, eta_m as lists of 3 finite plain floats; InputError
    naming the vector otherwise. One finiteness test of the 12 floats' sum (finite only if all
    are; an overflowing sum of finite values only takes the per-vector check, which accepts)."""
    if type(eta_hat) is list and type(nu_hat) is list and type(eta_ref) is list and type(eta_m) is list:
        try:  # the adapter's slices
            a0, a1, a2 = eta_hat
            b0, b1, b2 = nu_hat
            c0, c1, c2 = eta_ref
            m0, m1, m2 = eta_m
            a0, a1, a2, b0, b1, b2 = float(a0), float(a1), float(a2), float(b0), float(b1), float(b2)
            c0, c1, c2, m0, m1, m2 = float(c0), float(c1), float(c2), float(m0), float(m1), float(m2)
        except (TypeError, ValueError):
            pass
        else:
            if math.isfinite(a0 + a1 + a2 + b0 + b1 + b2 + c0 + c1 + c2 + m0 + m1 + m2):
                return [a0, a1, a2], [b0, b1, b2], [c0, c1, c2], [m0, m1, m2]
    return (_vector3(eta_hat, "eta_hat"), _vector3(nu_hat, "nu_hat"), _vector3(eta_ref, "eta_ref"),
            _vector3(eta_m, "eta_m"))


class DtvscController:
    """The controller: every sample is :func:`.kernels.dtvsc_sample`, compiled where kernels are
    compiled in this process (fmus/common/jit.py), else the same kernel as plain Python.
    ``compiled``: None follows the process; False runs the plain-Python kernel (True only where
    numba compiles). The choice is made here, once.

    State (:data:`.kernels.STATE`): two records, the current one (``_cur``) and the next; a
    sample writes the next and the swap commits it, so a sample that fails changes nothing.
    Deep-copyable and picklable (numpy arrays, records and floats only)."""

    def __init__(self, p: DtvscParams | None = None, compiled: bool | None = None):
        p = (p or DtvscParams()).validate()
        self.p = p
        vp = p.vessel
        self.F, self.G = discretize(vp.M, vp.D, p.Ts)  # (13)
        self.Ginv = np.linalg.inv(self.G)
        self.rho, self.rho_parts = band(p, self.F, self.G)  # (28)
        check_design(p.lambda1, p.lambda2, p.theta, self.rho)
        self.alloc = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0,
                                                     reversible=p.reversible, q_N=p.q_N,
                                                     slew_step=p.slew_max * p.Ts, hold_thrust=p.hold_thrust,
                                                     turn_cost=p.turn_cost, rotation_max=p.rotation_max))
        self.predictor = FeedbackPredictor(vp.M, vp.D, p.Ts, p.delay_predict)
        self.K_I = np.asarray(p.K_I, float)
        self.tau_I_max = np.asarray(p.tau_I_max, float)
        self.compiled = jit_enabled() if compiled is None else bool(compiled) and jit_enabled()
        c = self.compiled
        self._ctl = jit.record(K.CONTROLLER, c, {
            "Ts": p.Ts, "nu_source": p.nu_source, "eta_source": p.eta_source, "F": self.F, "G": self.G, "Ginv": self.Ginv,
            "lambda1": p.lambda1, "lambda2": p.lambda2, "theta": p.theta, "rho": self.rho,
            "K_I_Ts": [k * p.Ts for k in self.K_I.tolist()], "tau_I_max": self.tau_I_max,
            "ref": reference_values(p.ref), "alloc": self.alloc.record_values(),
            "pred": self.predictor.record_values()})
        alpha0 = np.zeros(MAX_THRUSTERS)
        alpha0[:self.alloc.n] = vp.alpha0
        self._xs = jit.record(K.STATE, c, {"alpha": alpha0}, n=2)
        self._cur = 0  # the element of _xs that holds the state
        self._w = jit.record(ALLOCATION, c)
        self._out = np.zeros(K.N_SAMPLE_OUT)
        self._pats: dict[tuple, tuple] = {}  # thruster_failed as given -> (PATTERN record, Bs, owner, cap)
        self.k = 0
        if c:  # compile (or load from the cache) now, not in the first sample: a sample on scratch records
            pat = self._pattern((False,) * self.alloc.n)[0]
            K.dtvsc_sample(self._ctl, pat, jit.record(K.STATE, True, n=2), 0, jit.record(ALLOCATION, True),
                           np.zeros(K.N_SAMPLE_OUT), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                           False)

    def _pattern(self, key: tuple) -> tuple:
        """The PATTERN record of a failure pattern (and what the constrained stages need), from the
        allocator (:meth:`ThrustAllocator.pattern_values`)."""
        failed = [bool(f) for f in key]
        _, cap, owner, Bs = self.alloc._pattern(failed)[:4]
        hit = self._pats[key] = (jit.record(PATTERN, self.compiled, self.alloc.pattern_values(failed)), Bs, owner,
                                 cap)
        return hit

    def _sample(self, eta_hat, nu_hat, eta_ref, failed, eta_m=None) -> None:
        """One sample by the kernel: its outputs in ``self._out`` (:mod:`.kernels` OUT_*), the state
        committed (the records swapped) only once the sample is complete. InputError naming the
        vector for anything but finite inputs. ``eta_m`` None: not given, which only ref.eta_source
        = 0 (eta_hat in (18)) allows."""
        if eta_m is None:
            if self.p.eta_source == 1:
                raise InputError("'eta_m' must be given: ref.eta_source = 1 feeds the measurement back in (18)")
            eta_m = eta_hat
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (m0, m1, m2) = _input_floats(eta_hat, nu_hat, eta_ref, eta_m)
        if type(failed) is list:
            key = tuple(failed[:self.alloc.n])
        elif failed is None:
            key = (False,) * self.alloc.n
        else:
            key = tuple(np.asarray(failed, bool)[:self.alloc.n].tolist())
        hit = self._pats.get(key)
        if hit is None:
            hit = self._pattern(key)
        pat = hit[0]
        kernel = (_ENTRY or _bind(self._ctl, pat, self._xs, self._w, self._out)) if self.compiled else _SAMPLE
        xs, cur, ctl, w, out = self._xs, self._cur, self._ctl, self._w, self._out
        if kernel(ctl, pat, xs, cur, w, out, a0, a1, a2, b0, b1, b2, c0, c1, c2, m0, m1, m2, False):
            # stage 1 exceeds a limit: the constrained stages 2-4 (allocation.py), then the sample with their z
            _, Bs, owner, cap = hit
            tau = out[K.OUT_TAU_C:K.OUT_TAU_C + 3].copy()
            m = len(cap)
            y, stage = self.alloc._constrained(tau, tau / self.alloc.scale, jit.get(w, "y")[:m].copy(), Bs, owner)
            jit.get(w, "z")[:m] = cap * y
            jit.put(w, "stage", stage)
            kernel(ctl, pat, xs, cur, w, out, a0, a1, a2, b0, b1, b2, c0, c1, c2, m0, m1, m2, True)
        self._cur = 1 - cur
        self.k += 1

    def step_outputs(self, eta_hat, nu_hat, eta_ref, failed, eta_m=None) -> list:
        """One sample as the FMU's outputs: thrust_cmd and alpha_cmd (MAX_THRUSTERS each, 0.0 for the
        thrusters not in use), the 27 floats of :meth:`step_floats`, rho (28), and alloc.feasible as a
        bool."""
        self._sample(eta_hat, nu_hat, eta_ref, failed, eta_m)
        o = self._out[:K.N_OUT].tolist()
        o[K.OUT_FEASIBLE] = o[K.OUT_FEASIBLE] == 1.0
        return o

    def state(self) -> dict:
        """The state after the last sample (:data:`.kernels.STATE` fields as lists; for tests)."""
        return {name: np.asarray(jit.get(self._xs, name, self._cur)).tolist() for name in K.STATE.names}

    def set_state(self, state: dict) -> None:
        """Make ``state`` (as :meth:`state` gives it) the current state (for tests)."""
        for name, v in state.items():
            if K.STATE.fields[name][0].shape:
                jit.get(self._xs, name, self._cur)[...] = v
            else:
                jit.put(self._xs, name, v, self._cur)
        self.k = int(state["k"])

    @property
    def stage(self) -> int:
        """The allocation stage of the last sample (0 none working, 1-4, allocation.py)."""
        return int(jit.get(self._w, "stage"))

    def step(self, eta_hat, nu_hat, eta_ref, failed=None, eta_m=None) -> ControllerOutput:
        """One sample from the inputs at t (see module doc). eta_hat, eta_ref, eta_m:
        [n (m), e (m), psi (rad)]; nu_hat: [u, v (m/s), r (rad/s)]; failed:
        bool per thruster. The vectors of the result are views of one array;
        :meth:`step_floats` is the same sample as lists of plain floats."""
        self._sample(eta_hat, nu_hat, eta_ref, failed, eta_m)
        n, o = self.alloc.n, self._out.copy()
        c = K.OUT_TAU_C
        return ControllerOutput(o[:n], o[K.OUT_ALPHA:K.OUT_ALPHA + n], o[c:c + 3], o[c + 3:c + 6], o[c + 6:c + 9],
                                o[c + 9:c + 12], o[c + 12:c + 15], o[c + 15:c + 18], o[c + 18:c + 21],
                                o[c + 21:c + 24], o[c + 24:c + 27], o[K.OUT_NU:K.OUT_NU + 3],
                                bool(o[K.OUT_FEASIBLE] == 1.0))

    def step_floats(self, eta_hat, nu_hat, eta_ref, failed=None, eta_m=None) -> tuple[list, list, list, list, bool]:
        """:meth:`step` as lists of plain floats: (thrust, alpha, o27, nu, feasible), o27 the 27
        floats tau_c, tau_ach, tau_unmet, s, tau_eq, tau_n, tau_I, eta_d, nu* (3 each, in the
        order of the FMU's outputs)."""
        self._sample(eta_hat, nu_hat, eta_ref, failed, eta_m)
        o = self._out.tolist()
        n = self.alloc.n
        return (o[:n], o[K.OUT_ALPHA:K.OUT_ALPHA + n], o[K.OUT_TAU_C:K.OUT_RHO], o[K.OUT_NU:K.OUT_NU + 3],
                o[K.OUT_FEASIBLE] == 1.0)


_SAMPLE = jit.interpreted(K.dtvsc_sample)  # the plain-Python form of the kernel
_ENTRY = None  # the compiled kernel's entry point (_bind)


def _bind(ctl, pat, xs, w, out):
    """The compiled kernel's machine-code entry point (:func:`..common.jit.bound`), which skips
    numba's typing of the 19 arguments at every sample (four of them records, which its
    dispatcher types in Python). Every sample of every controller passes arguments of the same
    numba types: records of this module's dtypes (CONTROLLER, PATTERN, STATE x 2, ALLOCATION)
    made by :func:`..common.jit.record`, the C-contiguous float64 output array, the record index
    as an int, the 12 inputs as floats and a bool; so one entry point serves them all, whatever
    record objects a controller (or a copy of one) holds."""
    global _ENTRY
    _ENTRY = jit.bound(K.dtvsc_sample, (ctl, pat, xs, 0, w, out) + (0.0,) * 12 + (False,))
    return _ENTRY
