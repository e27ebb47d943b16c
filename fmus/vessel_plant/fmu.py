"""Thin FMI 2.0 co-simulation adapter of the vessel plant (pythonfmu via
fmus.common.adapter). All physics is in model.py; see docs/fmus/vessel_plant_model.md.
Outputs have no direct feedthrough: they depend on the state after the last doStep."""
from __future__ import annotations


from ..common.adapter import FmuAdapter
from ..common.variables import Var
from ..common.vessel import MAX_THRUSTERS
from .model import OUTPUT_NAMES, VesselPlant
from .params import all_param_vars

M = MAX_THRUSTERS


def _inputs() -> list[Var]:
    v = []
    for i in range(1, M + 1):
        v.append(Var(f"thrust_cmd[{i}]", causality="input", unit="N",
                     description=f"commanded thrust of thruster {i}; saturated to [-f_max, f_max] (thruster[{i}].f_max)"))
    for i in range(1, M + 1):
        v.append(Var(f"alpha_cmd[{i}]", causality="input", unit="rad",
                     description=f"commanded azimuth of thruster {i} (0 = forward, pi/2 = starboard); "
                                 f"reached the shortest way at the slew-rate limit thr.slew"))
    for i in range(1, M + 1):
        v.append(Var(f"thruster_failed[{i}]", type="Boolean", causality="input",
                     description=f"thruster {i} failed (effect chosen by thr.fail_mode: zero thrust or frozen)"))
    v += [
        Var("pos.dropout", type="Boolean", causality="input", description="position sensor delivers no samples while true"),
        Var("head.dropout", type="Boolean", causality="input", description="heading sensor delivers no samples while true"),
        Var("pos.offset.n", causality="input", unit="m", description="additive fault on delivered north fixes (outlier tests)"),
        Var("pos.offset.e", causality="input", unit="m", description="additive fault on delivered east fixes (outlier tests)"),
        Var("current.speed", causality="input", unit="m/s", min=0.0, max=10.0,
            description="ocean current speed, model scale, irrotational and constant in {n}"),
        Var("current.dir", causality="input", unit="rad", description="direction the current flows towards, in {n}"),
    ]
    return v


_DOF = {"n": ("m", "north position"), "e": ("m", "east position"), "psi": ("rad", "heading, wrapped to (-pi, pi]")}
_NU = {"u": ("m/s", "surge velocity"), "v": ("m/s", "sway velocity"), "r": ("rad/s", "yaw rate")}
_TAU = {"X": ("N", "surge force"), "Y": ("N", "sway force"), "N": ("N.m", "yaw moment")}
_B = {"n": ("N", "north"), "e": ("N", "east"), "psi": ("N.m", "yaw")}


def _out_var(name: str) -> Var:
    kw = dict(causality="output", depends_on=[])
    base, _, k = name.partition(".")
    if name.startswith("eta_m."):
        u, d = _DOF[k]
        return Var(name, unit=u, description=f"measured {d} incl. WF motion and noise, held between samples", **kw)
    if name in ("pos.count", "head.count"):
        s = "position" if name.startswith("pos") else "heading"
        return Var(name, type="Integer", description=f"number of {s} samples delivered so far (+1 per new sample)", **kw)
    if base in ("eta", "eta_lf", "eta_wf"):
        u, d = _DOF[k]
        what = {"eta": "true total (LF + WF)", "eta_lf": "true low-frequency", "eta_wf": "true wave-frequency"}[base]
        if base == "eta_wf" and k == "psi":
            d = "heading"
        return Var(name, unit=u, description=f"{what} {d}", **kw)
    if base == "nu":
        u, d = _NU[k]
        return Var(name, unit=u, description=f"true low-frequency body {d} (paper (1))", **kw)
    if name.startswith("thrust["):
        return Var(name, unit="N", description="thrust actually delivered (0 beyond n_thrusters)", **kw)
    if name.startswith("alpha["):
        return Var(name, unit="rad", description="azimuth actually delivered, wrapped (0 beyond n_thrusters)", **kw)
    if base == "tau":
        u, d = _TAU[k]
        return Var(name, unit=u, description=f"thruster {d} applied in {{b}}, paper (6)", **kw)
    if base == "tau_env":
        u, d = _TAU[k]
        return Var(name, unit=u, description=f"environmental {d} in {{b}}: wave drift (W5) + wind (V3) + R(psi)^T b", **kw)
    if base == "b":
        u, d = _B[k]
        return Var(name, unit=u, description=f"true random-walk bias b, {d} component, earth frame, paper (3)", **kw)
    if name == "wave.zeta":
        return Var(name, unit="m", description="wave elevation at the vessel origin, model scale (JONSWAP mode)", **kw)
    raise KeyError(name)


class VesselPlantFmu(FmuAdapter):
    MODEL_NAME = "vessel_plant"
    DESCRIPTION = ("CyberShip III (1:30) truth model: 3-DOF nonlinear LF dynamics with current, JONSWAP or "
                   "linear (4) wave motion, wave drift, bias (3), 3 azimuth thrusters (6) and multirate sensors")
    DEFAULT_STEP = 0.05

    @classmethod
    def declare(cls) -> list[Var]:
        return _inputs() + [_out_var(n) for n in OUTPUT_NAMES] + all_param_vars()

    def create_model(self, params):
        self.model = VesselPlant(params)

    def initial_outputs(self):
        return self.model.outputs()

    def step_model(self, t, h, inputs):
        return self.model.step_inputs(h, inputs)  # the inputs in _inputs() order
