"""Thin FMI 2.0 adapter of the MR-EKF wave filter (:mod:`.ekf`). See docs/fmus/mr_ekf_model.md.

Semantics of one doStep(t, h): the inputs are the values at t (eta_m(t), the sample
counters, the thrust and azimuth commands held over [t, t+h)). The filter updates with
the channels whose counter changed (with ``meas.every_step``: both channels, every step,
for a vessel without counters), then predicts to t+h with the commands (with
``thr.delivered``: the delivered ``thrust[i]``, ``alpha[i]`` inputs instead). Outputs after the call are the
estimate at t+h given measurements up to t: they depend on the state only (no direct
feedthrough, ``depends_on=[]``).
"""
from __future__ import annotations

import copy
from typing import Any

import numpy as np

from ..common.adapter import Fmi2Status, FmuAdapter  # (the adapter is the one module importing pythonfmu)
from ..common.errors import ParameterError
from ..common.variables import Var, indexed
from ..common.vessel import MAX_THRUSTERS, VesselParams, vessel_vars
from . import ekf as E
from . import wave_id as WID

_DOF = ("n", "e", "psi")
_DOF_B = ("u", "v", "r")
_U_ETA = ("m", "m", "rad")
_U_NU = ("m/s", "m/s", "rad/s")
_U_B = ("N", "N", "N.m")
#: parameters whose CS3 default depends on the vessel's size (scale.defaults): the hull's quadratic
#: damping, the noise model and the initial covariance
_SCALED = ("dnl.", "Q.", "P0.", "thr.T", "thr.slew")
_add_reduce = np.add.reduce  # the sum of ndarray.sum (numpy/_core/_methods.py), without its wrapper
#: filter steps in a row with every working thruster's delivered thrust exactly 0 while one of
#: them is commanded, after which thr.delivered is taken as unconnected (a wiring error) and
#: logged: a thruster's delivered thrust follows a non-zero command at once (first-order lag),
#: so 10 steps of exact zeros are not a slow thruster
ZERO_THRUST_STEPS = 10


def _par(name, start, unit, desc, mn=None, mx=None, variability=None, typ="Real"):
    return Var(name, type=typ, causality="parameter", start=start, unit=unit if typ == "Real" else None,
               description=desc, min=mn, max=mx, variability=variability)


def _out(name, unit, desc, typ="Real"):
    return Var(name, type=typ, causality="output", unit=unit if typ == "Real" else None, description=desc,
               depends_on=[])


class MrEkfFmu(FmuAdapter):
    MODEL_NAME = "mr_ekf"
    DESCRIPTION = ("Multirate extended Kalman wave filter (paper Sec. 3, model (9)) for DP of CyberShip III: "
                   "estimates eta_LF, nu_LF, wave motion, bias b and thruster disturbance d")
    DEFAULT_STEP = 0.1
    SAMPLE_TIME_PARAMETER = "Ts"  # steps only with h = k Ts (k >= 1): no variable communication step
    wave_id = None  # WaveIdentifier when wave_id.enabled, set in create_model

    @classmethod
    def declare(cls) -> list[Var]:
        v: list[Var] = []
        # ---------------- inputs
        for k, d in enumerate(_DOF):
            v.append(Var(f"eta_m.{d}", causality="input", unit=_U_ETA[k],
                         description=f"measured {d} (eta_m of (9)), held between samples, from the plant"))
        v.append(Var("pos.count", type="Integer", causality="input",
                     description="position samples delivered so far; a change since the last step = new fix"))
        v.append(Var("head.count", type="Integer", causality="input",
                     description="heading samples delivered so far; a change since the last step = new sample"))
        for i, n in enumerate(indexed("thrust_cmd", MAX_THRUSTERS), 1):
            v.append(Var(n, causality="input", unit="N",
                         description=f"commanded thrust u_{i} of thruster {i}, the u of (9); clipped to +-f_max"))
        for i, n in enumerate(indexed("alpha_cmd", MAX_THRUSTERS), 1):
            v.append(Var(n, causality="input", unit="rad",
                         description=f"commanded azimuth alpha_{i} of thruster {i}, (6); ignored for fixed thrusters"))
        for i, n in enumerate(indexed("thruster_failed", MAX_THRUSTERS), 1):
            v.append(Var(n, type="Boolean", causality="input",
                         description=f"thruster {i} known failed by the DP system: its u and d are zeroed in the model"))
        for i, n in enumerate(indexed("thrust", MAX_THRUSTERS), 1):
            v.append(Var(n, causality="input", unit="N",
                         description=f"delivered thrust of thruster {i} (thruster feedback), used for u_{i} of (9) "
                                     f"instead of thrust_cmd[{i}] when thr.delivered = true"))
        for i, n in enumerate(indexed("alpha", MAX_THRUSTERS), 1):
            v.append(Var(n, causality="input", unit="rad",
                         description=f"delivered azimuth of thruster {i} (thruster feedback), used for alpha_{i} of "
                                     f"(6) instead of alpha_cmd[{i}] when thr.delivered = true"))
        # ---------------- parameters
        v += vessel_vars()
        v.append(_par("Ts", 0.1, "s", "filter period Ts of (11); the communication step must be a whole multiple",
                      1e-4, 10.0))
        for k, d in enumerate(_DOF):
            v.append(_par(f"wave.omega0.{d}", E.OMEGA0_DEFAULT, "rad/s",
                          f"dominant wave frequency omega0 of (4), {d}; default Table 1 moderate 0.9 rad/s full "
                          f"scale x sqrt(30) (Froude, model scale). Tunable: a change re-derives the discretisation",
                          0.0, 100.0, "tunable"))
            v.append(_par(f"wave.lambda.{d}", E.LAMBDA_DEFAULT, "1",
                          f"relative damping lambda of (4), {d}; default 0.1 (Fossen 2011 sec. 10.2). Tunable",
                          0.0, 5.0, "tunable"))
            v.append(_par(f"wave.sigma.{d}", E.SIGMA_DEFAULT[k], _U_ETA[k],
                          f"wave intensity sigma of (4), {d}, K_w = 2 lambda omega0 sigma, w_w unit intensity "
                          f"(strictly {_U_ETA[k]}.s^0.5); std of eta_WF = sigma sqrt(lambda omega0); default gives "
                          f"std {E.WF_STD_DEFAULT[k]:.4g} {_U_ETA[k]}. Tunable", 0.0, 10.0, "tunable"))
        v.append(_par("scale.defaults", True, None,
                      "true: every parameter of dnl.*, thr.T, thr.slew, Q.* and P0.* left at its CS3 default is "
                      "that default "
                      "Froude-scaled to this vessel, with k_m = installed thrust / 53.8 N and k_L = "
                      "sqrt((M[3,3]/M[1,1]) / CS3's), as dpcosim vessel-id scales them (time as sqrt(k_L)); "
                      "false: every value as given", typ="Boolean"))
        v.append(_par("model.nonlinear", True, None,
                      "true: the filter's model (8) has the hull terms of the plant's truth model that (1) neglects "
                      "at low speed, Coriolis-centripetal with the added-mass (Munk) terms C(nu) nu from M, and "
                      "quadratic damping dnl.*, with their Jacobians in (10); false: (8) as printed", typ="Boolean"))
        for k, (d, u, src) in enumerate((("X_uu", "kg/m", "1/2 rho C_x B T, C_x = 0.5"),
                                         ("Y_vv", "kg/m", "1/2 rho C_y L T, C_y = 1.0 cross-flow drag"),
                                         ("N_rr", "kg.m2", "1/2 rho C_y T L^4/32, strip cross-flow"))):
            v.append(_par(f"dnl.{d}", E.DNL_DEFAULT[k], u,
                          f"quadratic damping of the model with model.nonlinear, {d[0]} = {d} |{d[-1]}| {d[-1]}; "
                          f"default CS3 (the plant's): {src}, tank water, draft 0.13 m assumed (Fossen 2011 "
                          f"sec. 6.4)", 0.0))
        v.append(_par("thr.model", True, None,
                      "true: the commands thrust_cmd, alpha_cmd act on the model through the thrusters' dynamics "
                      "as the plant's (first-order thrust lag thr.T, azimuth slew limit thr.slew); false: as "
                      "commanded (the paper's u of (9)); not used with thr.delivered", typ="Boolean"))
        v.append(_par("thr.T", E.THR_T_DEFAULT, "s", "thrust time constant of the thrusters' first-order lag "
                      "(thr.model); default the plant's (assumption: ~1.6 s full scale, Froude-scaled)", 0.0, 100.0))
        v.append(_par("thr.slew", E.THR_SLEW_DEFAULT, "rad/s", "azimuth slew-rate limit (thr.model); default the "
                      "plant's (assumption: 60 deg/s model scale)", 1e-3, 1000.0))
        v.append(_par("thr.timing", E.THR_TIMING_DEFAULT, "s",
                      "std of the instant a thrust command takes effect relative to the filter's: the process "
                      "noise of (8) grows with the model's thrust change dtau per period, Q_nu(t) = Q_nu + "
                      "(thr.timing^2 / Ts) dtau dtau^T (a timing error's force error thr.timing x dtau/dt); "
                      "default one plant step of the paper system (0.05 s), not scaled; 0: the constant Q_nu",
                      0.0, 10.0))
        for k, d in enumerate(_DOF):
            v.append(_par(f"Q.b.{d}", E.Q_B_DEFAULT[k], ("N2/s", "N2/s", "N2.m2/s")[k],
                          f"intensity Q_b of the earth-fixed bias random walk (3), {d}", 0.0))
        for i in range(1, MAX_THRUSTERS + 1):
            v.append(_par(f"Q.d[{i}]", E.Q_D_DEFAULT, "N2/s",
                          f"intensity Q_d of the thruster-{i} disturbance random walk (7); default 100x below Q_b "
                          f"so b takes common forces (b and d are not separable at constant heading)", 0.0))
        for k, d in enumerate(_DOF_B):
            v.append(_par(f"Q.nu.{d}", E.Q_NU_DEFAULT[k], ("N2.s", "N2.s", "N2.m2.s")[k],
                          f"intensity Q_nu of the unmodelled force/moment w_nu of (8), {d}", 0.0))
        v.append(_par("R.n", E.R_POS_DEFAULT, "m2", "position fix noise variance, north (0.01 m std)", 0.0))
        v.append(_par("R.e", E.R_POS_DEFAULT, "m2", "position fix noise variance, east (0.01 m std)", 0.0))
        v.append(_par("R.psi", E.R_PSI_DEFAULT, "rad2", "heading noise variance (0.2 deg std)", 0.0))
        for k, d in enumerate(_DOF):
            v.append(_par(f"eta0.{d}", 0.0, _U_ETA[k], f"initial estimate of eta_LF, {d}"))
        for k, d in enumerate(_DOF_B):
            v.append(_par(f"nu0.{d}", 0.0, _U_NU[k], f"initial estimate of nu_LF, {d}"))
        for k, d in enumerate(_DOF):
            v.append(_par(f"b0.{d}", 0.0, _U_B[k], f"initial estimate of the bias b, {d} (a warm start: the "
                                                         f"environmental force expected, with a small P0.b)"))
        for i in range(1, MAX_THRUSTERS + 1):
            v.append(_par(f"d0[{i}]", 0.0, "N", f"initial estimate of the thruster-{i} disturbance d_{i} of (7)"))
        for k, d in enumerate(_DOF):
            v.append(_par(f"P0.eta.{d}", E.P0_ETA_DEFAULT[k], ("m2", "m2", "rad2")[k],
                          f"initial variance of eta_LF, {d} (> 0)", 0.0))
        for k, d in enumerate(_DOF_B):
            v.append(_par(f"P0.nu.{d}", E.P0_NU_DEFAULT[k], ("m2/s2", "m2/s2", "rad2/s2")[k],
                          f"initial variance of nu_LF, {d} (> 0)", 0.0))
        for k, d in enumerate(_DOF):
            v.append(_par(f"P0.b.{d}", E.P0_B_DEFAULT[k], ("N2", "N2", "N2.m2")[k],
                          f"initial variance of b, {d} (> 0)", 0.0))
        for i in range(1, MAX_THRUSTERS + 1):
            v.append(_par(f"P0.d[{i}]", E.P0_D_DEFAULT, "N2", f"initial variance of d_{i} (> 0)", 0.0))
        v.append(_par("gate.pos", E.GATE_POS_DEFAULT, "1",
                      "chi-square gate on a position fix's NIS (2 dof); default chi2 quantile at 1e-5 false "
                      "rejection; 0 disables", 0.0))
        v.append(_par("gate.head", E.GATE_HEAD_DEFAULT, "1",
                      "chi-square gate on a heading sample's NIS (1 dof); default chi2 quantile at 1e-5; 0 disables",
                      0.0))
        v.append(_par("gate.reacquire", E.GATE_REACQUIRE_DEFAULT, "1",
                      "gate lock-out recovery: after this many consecutive refusals of one sensor the "
                      "filter presumes itself wrong, inflates the prior variance by the squared innovation "
                      "and uses the sample (a single outlier is still refused); 0 never re-acquires",
                      0, None, typ="Integer"))
        v.append(_par("meas.every_step", False, None,
                      "each filter step takes the connected eta_m as a new position fix and heading sample "
                      "(for a vessel without sample counters; pos.count/head.count are then ignored); "
                      "false: a sample is new when its counter changed", typ="Boolean"))
        v.append(_par("thr.delivered", False, None,
                      "the model input u, alpha of (9) is the delivered thrust[i], alpha[i] (connect the vessel's "
                      "thruster feedback); false: the commands thrust_cmd[i], alpha_cmd[i] (an FMU cannot tell "
                      "whether an input is connected, so this says it)", typ="Boolean"))
        v += _wave_id_params()  # in-loop wave identification
        # ---------------- outputs
        for k, d in enumerate(_DOF):
            v.append(_out(f"eta_hat.{d}", _U_ETA[k], f"estimate of eta_LF, {d}, at t+h given data up to t"))
        for k, d in enumerate(_DOF_B):
            v.append(_out(f"nu_hat.{d}", _U_NU[k], f"estimate of nu_LF, {d}"))
        for k, d in enumerate(_DOF):
            v.append(_out(f"eta_wf_hat.{d}", _U_ETA[k], f"estimate of the wave motion eta_WF = C_w xi, {d}"))
        for k, d in enumerate(_DOF):
            v.append(_out(f"b_hat.{d}", _U_B[k], f"estimate of the earth-fixed bias b, {d} (tau_env = R^T b)"))
        for i in range(1, MAX_THRUSTERS + 1):
            v.append(_out(f"d_hat[{i}]", "N", f"estimate of the thruster-{i} disturbance d_{i} (0 if unused/failed)"))
        for k, d in enumerate(_DOF):
            v.append(_out(f"innov.{d}", _U_ETA[k], f"innovation of the last {d} sample (accepted or not); heading wrapped"))
        v.append(_out("nis", "1", "normalized innovation squared of this step's accepted update (0 if none)"))
        v.append(_out("nis.dof", "1", "number of channels in this step's accepted update (0..3)", "Integer"))
        v.append(_out("nis.pos", "1", "NIS of the last position fix (the gate statistic), accepted or not"))
        v.append(_out("nis.head", "1", "NIS of the last heading sample (the gate statistic), accepted or not"))
        v.append(_out("P.trace", "1", "trace of P (mixed units: health indicator only)"))
        for k, d in enumerate(_DOF):
            v.append(_out(f"P.eta.{d}", ("m2", "m2", "rad2")[k], f"variance of the eta_LF estimate, {d}"))
        for k, d in enumerate(_DOF_B):
            v.append(_out(f"P.nu.{d}", ("m2/s2", "m2/s2", "rad2/s2")[k], f"variance of the nu_LF estimate, {d}"))
        v.append(_out("pos.updates", "1", "position measurement updates done", "Integer"))
        v.append(_out("head.updates", "1", "heading measurement updates done", "Integer"))
        v.append(_out("pos.rejected", "1", "position fixes refused by the innovation gate", "Integer"))
        v.append(_out("head.rejected", "1", "heading samples refused by the innovation gate", "Integer"))
        v.append(_out("gate.reacquired", "1", "re-acquisitions after gate.reacquire consecutive refusals", "Integer"))
        v += _wave_id_outputs()
        return v

    # ------------------------------------------------------------------ hooks
    @classmethod
    def scaled_defaults(cls, p: dict[str, Any], vessel: VesselParams) -> dict[str, Any]:
        """p with every scale.defaults parameter (_SCALED) that is at its CS3 default Froude-scaled
        to the vessel (E.vessel_scale, E.froude_factor); p itself without scale.defaults."""
        if not p["scale.defaults"]:
            return p
        k_m, k_L = E.vessel_scale(vessel)
        out = dict(p)
        for v in cls.declare():
            if v.causality == "parameter" and v.name.startswith(_SCALED) and p[v.name] == v.start:
                out[v.name] = v.start * E.froude_factor(v.unit, k_m, k_L)
        return out

    @classmethod
    def params_from_fmi(cls, p: dict[str, Any]) -> E.EkfParams:
        vessel = VesselParams.from_fmi(p)
        p = cls.scaled_defaults(p, vessel)
        nt = vessel.n_thrusters
        g = lambda names: np.array([p[n] for n in names], float)  # noqa: E731
        return E.EkfParams(
            vessel=vessel,
            Ts=float(p["Ts"]),
            omega0=g([f"wave.omega0.{d}" for d in _DOF]),
            lam=g([f"wave.lambda.{d}" for d in _DOF]),
            sigma=g([f"wave.sigma.{d}" for d in _DOF]),
            q_b=g([f"Q.b.{d}" for d in _DOF]),
            q_d=g([f"Q.d[{i}]" for i in range(1, nt + 1)]),
            q_nu=g([f"Q.nu.{d}" for d in _DOF_B]),
            nonlinear=bool(p["model.nonlinear"]),
            dnl=g(["dnl.X_uu", "dnl.Y_vv", "dnl.N_rr"]),
            thr_model=bool(p["thr.model"]) and not bool(p["thr.delivered"]),
            thr_T=float(p["thr.T"]), thr_slew=float(p["thr.slew"]), thr_timing=float(p["thr.timing"]),
            r_pos=g(["R.n", "R.e"]),
            r_psi=float(p["R.psi"]),
            eta0=g([f"eta0.{d}" for d in _DOF]),
            nu0=g([f"nu0.{d}" for d in _DOF_B]),
            b0=g([f"b0.{d}" for d in _DOF]),
            d0=g([f"d0[{i}]" for i in range(1, nt + 1)]),
            p0_eta=g([f"P0.eta.{d}" for d in _DOF]),
            p0_nu=g([f"P0.nu.{d}" for d in _DOF_B]),
            p0_b=g([f"P0.b.{d}" for d in _DOF]),
            p0_d=g([f"P0.d[{i}]" for i in range(1, nt + 1)]),
            gate_pos=float(p["gate.pos"]),
            gate_head=float(p["gate.head"]),
            gate_reacquire=int(p["gate.reacquire"]),
        )

    def create_model(self, params: dict[str, Any]) -> None:
        self.model = E.MrEkf(self.params_from_fmi(params))
        if params["scale.defaults"]:
            k_m, k_L = E.vessel_scale(self.model.p.vessel)
            if max(abs(k_m - 1.0), abs(k_L - 1.0)) > 1e-9:
                self.log(f"[{self.MODEL_NAME}:{self.instance_name}] scale.defaults: vessel scale k_m = {k_m:.6g} "
                         f"(thrust), k_L = {k_L:.6g} (length); dnl.*, Q.*, P0.* left at their CS3 defaults are "
                         f"scaled by it")
        self._every_step = bool(params["meas.every_step"])
        self._delivered = bool(params["thr.delivered"])
        idx = self._index
        self._wave_vrs = [idx[f"wave.{k}.{d}"] for k in ("omega0", "lambda", "sigma") for d in _DOF]
        # the nine wave.* parameters are one contiguous run of value references (declared per DOF):
        # _sync_wave compares that slice with the model's values in the same order, kept per model
        lo = min(self._wave_vrs)
        self._wave_span = slice(lo, lo + 9)
        self._wave_perm = [self._wave_vrs.index(lo + q) for q in range(9)]  # slice position -> model order
        assert sorted(self._wave_vrs) == list(range(lo, lo + 9))
        self._wave_seen = None  # the model's wave_params_l that _wave_in_vr_order was made from
        self._wave_in_vr_order: list = []
        self.wave_id = _make_wave_id(params, self.model)  # None if disabled
        if self.wave_id is not None:  # the class prior may have set the model: the wave.* parameters show it
            for i, val in zip(self._wave_vrs, self.model.wave_params_l):
                self._v[i] = val
        self._zero_thrust_steps = 0  # thr.delivered: steps in a row of zero delivered, non-zero commanded thrust

    def _outputs(self) -> list[Any]:
        m = self.model
        x = m.x.tolist()
        i_nu = m.i_nu  # x[9:i_nu] = b (3), then d (nt): padded with zeros to MAX_THRUSTERS
        diag = m.P.diagonal()
        dg = diag.tolist()
        wid = self.wave_id
        st = m.status_l  # innovation (3), nis, nis_dof, nis_pos, nis_head, then the gate's counters
        return (
            x[6:9] + x[i_nu:] + [x[1], x[3], x[5]] + x[9:i_nu] + [0.0] * (MAX_THRUSTERS - m.nt)
            # add.reduce is what ndarray.sum calls
            + [*st[0:7], float(_add_reduce(diag))]
            + dg[6:9] + dg[i_nu:]
            + [*st[7:12]]  # pos_updates, head_updates, pos_rejected, head_rejected, reacquired
            + ([wid.runs, wid.updates, wid.refusals] if wid is not None else [0, 0, 0])
            + m.wave_params_l  # = _wave_id_values(wid, m), without three tolist() per step
            + (wid.out_l if wid is not None else _WID_OFF)
        )

    def initial_outputs(self):
        return self._outputs()

    def _sync_wave(self) -> None:
        """Tunable wave parameters: apply a change through set_wave_model (no estimate jump)."""
        m = self.model
        cur = m.wave_params_l  # omega0, lambda, sigma per DOF, as plain floats
        if cur is not self._wave_seen:  # a new model or a new wave model: reorder once
            self._wave_in_vr_order = [cur[k] for k in self._wave_perm]
            self._wave_seen = cur
        # one C-level slice compare per step (the same verdict as comparing in model order)
        if self._v[self._wave_span] != self._wave_in_vr_order:
            vals = [self._v[i] for i in self._wave_vrs]
            try:
                m.set_wave_model(vals[0:3], vals[3:6], vals[6:9])
            except ParameterError as e:
                raise ParameterError(f"tunable wave parameters refused: {e}") from None

    def step_model(self, t: float, h: float, inputs: list[Any]):
        self._sync_wave()
        M = MAX_THRUSTERS
        eta_m = inputs[0:3]
        pos_c, head_c = inputs[3], inputs[4]
        if self._every_step:  # no counters: every step is a new sample of both channels
            pos_c, head_c = self.model.last_pos_count + 1, self.model.last_head_count + 1
        lo = 5 + 3 * M if self._delivered else 5  # delivered thrust[i], alpha[i] or the commands
        u = inputs[lo:lo + M]
        alpha = inputs[lo + M:lo + 2 * M]
        failed = inputs[5 + 2 * M:5 + 3 * M]
        if self._delivered and self._zero_thrust_steps < ZERO_THRUST_STEPS:
            self._check_delivered(inputs[5:5 + M], u, failed)
        if self.wave_id is not None:  # record eta_m, re-identify when due
            self._wave_id_step(t, eta_m, pos_c, head_c)
        self.model.step(eta_m, pos_c, head_c, u, alpha, failed, h)
        return self._outputs()

    def _check_delivered(self, cmd, delivered, failed) -> None:
        """thr.delivered: log once (warning) when every working thruster's delivered thrust has
        stayed exactly 0 for ZERO_THRUST_STEPS steps while one of them is commanded: the
        delivered inputs are most likely not connected, and the filter would work on zero thrust."""
        nt = self.model.nt
        work = [i for i in range(nt) if not failed[i]]
        if work and all(delivered[i] == 0.0 for i in work) and any(cmd[i] != 0.0 for i in work):
            self._zero_thrust_steps += 1
            if self._zero_thrust_steps == ZERO_THRUST_STEPS:
                self.log(f"[{self.MODEL_NAME}:{self.instance_name}] thr.delivered = true, but the delivered "
                         f"thrust[1..{nt}] inputs have been 0 for {ZERO_THRUST_STEPS} steps while thrust_cmd is "
                         f"not: are they connected? The filter takes the delivered thrust as its input u",
                         Fmi2Status.warning)
        else:
            self._zero_thrust_steps = 0

    # -- in-loop wave identification (fmus/mr_ekf/wave_id.py) -------------
    def _wave_id_step(self, t, eta_m, pos_c, head_c) -> None:
        m = self.model
        wid = self.wave_id
        before = m.wave_params_l  # a new list at every change of the wave model
        wid.step(t, eta_m, int(pos_c) != m.last_pos_count, int(head_c) != m.last_head_count, m)
        if wid.log:
            for msg in wid.log:
                self.log(f"[{self.MODEL_NAME}:{self.instance_name}] wave_id: {msg}")
            wid.log.clear()
        if m.wave_params_l is not before:  # identified, or a heading change let a bound lapse
            # the tunable wave.* parameters show the model in use, so _sync_wave keeps it (and does
            # not put the previous model back at the next step)
            for i, val in zip(self._wave_vrs, m.wave_params_l):
                self._v[i] = val

    def get_model_state(self) -> Any:
        return copy.deepcopy((self.model, self.wave_id))

    def set_model_state(self, state: Any) -> None:
        self.model, self.wave_id = copy.deepcopy(state)


# ---------------------------------------------------------------------------
# wave identification variables (fmus/mr_ekf/wave_id.py, docs/WAVE_ID.md)
# ---------------------------------------------------------------------------
_SEA_STATES = ("any", "calm", "moderate", "high")
_WID_OFF = [WID.STATUS_PRIOR] * 3 + [0.0] * 3  # wave_id.status.*, wave_id.snr.* with identification off


def _wave_id_params() -> list[Var]:
    return [
        _par("wave_id.enabled", False, None, "identify the wave model (4) in the loop from eta_m "
             "(Fossen & Perez 2009, paper Sec. 2.2; docs/WAVE_ID.md)", typ="Boolean"),
        _par("wave_id.interval", WID.INTERVAL_DEFAULT, "s", "time between identifications once the record spans "
             "a full window; default 20 min full scale (paper Sec. 2.2) Froude-scaled: 1200/sqrt(30) s",
             1.0, 1e6),
        _par("wave_id.window", WID.INTERVAL_DEFAULT, "s", "length of the recorded eta_m window used by one "
             "identification (default = interval)", 1.0, 1e6),
        _par("wave_id.retry", 0.0, "s", "start-up cadence: from the first usable record (25 periods of the "
             "band's lower edge) until it spans a full window, identify every retry s on all that is "
             "recorded; 0 = 1 min full scale, 60/sqrt(wave_id.scale) s", 0.0, 1e6),
        _par("wave_id.heading_threshold", WID.HEADING_THRESHOLD_DEFAULT, "rad", "a heading change larger than "
             "this restarts the record, keeps the wave model and resumes the start-up cadence "
             "(assumption: 10 deg)", 1e-3, 3.1416),
        _par("wave_id.sea_state", 0, None, "Table 1 band a credible spectral peak must lie in: 0 any "
             "(0.53-1.8 rad/s full scale), 1 calm, 2 moderate, 3 high", 0, 3, typ="Integer"),
        _par("wave_id.prior", 0, None, "initial wave model: 0 the wave.* parameters; 1 the Table 1 class of "
             "wave_id.sea_state (1-3): omega0 = band centre, sigma n, e = the class's mid-band JONSWAP "
             "elevation (long-wave upper bound), psi and lambda from wave.*", 0, 1, typ="Integer"),
        _par("wave_id.scale", WID.FROUDE_SCALE_DEFAULT, "1", "Froude scale of the Table 1 bands: "
             "omega_model = omega_full sqrt(scale); 30 = CS3, 1 = full scale", 1.0, 1000.0),
        _par("wave_id.min_peak_ratio", 10.0, "1", "not identifiable unless PSD peak / noise floor >= this (10 dB)",
             1.0, 1e6),
        _par("wave_id.min_snr", 1.0, "1", "not identifiable unless the wave motion's std is at least this "
             "multiple of the sensor noise's (R.n, R.e, R.psi)", 0.0, 1e3),
    ]


def _wave_id_outputs() -> list[Var]:
    v = [_out("wave_id.runs", "1", "identifications run so far", "Integer"),
         _out("wave_id.updates", "1", "DOF wave models updated by identification so far", "Integer"),
         _out("wave_id.refusals", "1", "DOF identifications refused (not identifiable included) so far", "Integer")]
    for k, d in enumerate(_DOF):
        v.append(_out(f"wave_id.omega0.{d}", "rad/s", f"wave model (4) omega0 in use, {d}"))
    for k, d in enumerate(_DOF):
        v.append(_out(f"wave_id.lambda.{d}", "1", f"wave model (4) lambda in use, {d}"))
    for k, d in enumerate(_DOF):
        v.append(_out(f"wave_id.sigma.{d}", _U_ETA[k], f"wave model (4) sigma in use (unit-intensity w_w), {d}"))
    for d in _DOF:
        v.append(_out(f"wave_id.status.{d}", "1", f"wave model in use, {d}: 0 the prior (parameters or class; not "
                      f"identified yet), 1 identified, 2 not identifiable at the last identification (wave motion "
                      f"not above the sensor noise: the model kept, its sigma at most what the data allow)",
                      "Integer"))
    for d in _DOF:
        v.append(_out(f"wave_id.snr.{d}", "1", f"wave-motion std / sensor-noise std at the last identification, {d} "
                      f"(0 before the first)"))
    return v


def _wave_id_values(wid, m) -> list[Any]:
    """The wave_id.* outputs (reference for the inlined form in MrEkfFmu._outputs)."""
    c = (wid.runs, wid.updates, wid.refusals) if wid is not None else (0, 0, 0)
    st = (list(wid.status) + list(wid.snr)) if wid is not None else _WID_OFF
    return list(c) + m.omega0.tolist() + m.lam.tolist() + m.sigma.tolist() + st


def _make_wave_id(p: dict[str, Any], model):
    """The identifier of the wave_id.* parameters (None if disabled); with wave_id.prior = 1 it
    sets the model's initial wave model from the Table 1 class (WID.class_prior)."""
    if not p["wave_id.enabled"]:
        return None
    sea = _SEA_STATES[int(p["wave_id.sea_state"])]
    scale = float(p["wave_id.scale"])
    cfg = WID.LoopConfig(
        interval=float(p["wave_id.interval"]), window=float(p["wave_id.window"]), retry=float(p["wave_id.retry"]),
        heading_threshold=float(p["wave_id.heading_threshold"]), q_filter=1.0,
        id=WID.IdConfig(sea_state=sea, scale=scale, min_peak_ratio=float(p["wave_id.min_peak_ratio"]),
                        min_snr=float(p["wave_id.min_snr"])))
    if int(p["wave_id.prior"]) == 1:
        if sea == "any":
            raise ParameterError("wave_id.prior = 1 needs a Table 1 class: wave_id.sea_state 1 (calm), "
                                 "2 (moderate) or 3 (high), not 0 (any)")
        w0, sig = WID.class_prior(sea, scale)
        su = WID.sigma_for_intensity(sig, cfg.q_filter)
        model.set_wave_model([w0] * 3, model.lam, [su, su, float(model.sigma[2])])
    r = model.Rdiag
    return WID.WaveIdentifier(cfg, noise_var={"n": float(r[0]), "e": float(r[1]), "psi": float(r[2])})


__all__ = ["MrEkfFmu"]
