"""Parameters of the vessel plant: one table drives the FMI declaration
(fmu.py), the in-process defaults (``default_params``) and the docs.

All values are model scale (CyberShip III, 1:30) unless the name says
``full scale`` (the sea state, as in the paper's Table 1).
"""
from __future__ import annotations

import math

from ..common.errors import ParameterError
from ..common.variables import Var
from ..common.vessel import CS3_BEAM, CS3_LENGTH, CS3_MASS, vessel_vars

RHO_TANK = 1000.0  # kg/m^3, fresh water of the MCLab towing tank (paper Sec. 5)
DRAFT_CS3 = 0.13  # m, assumed CS3 draft (not published): 1:30 of ~4 m of a 68 m supply vessel

# Quadratic (cross-flow) damping defaults, Fossen 2011 sec. 6.4 / Faltinsen 1990 ch. 9:
#   X_uu = 1/2 rho C_x B T,  Y_vv = 1/2 rho C_y L T,  N_rr = 1/2 rho C_y T int |x|^3 dx = 1/2 rho C_y T L^4/32
# with C_x = 0.5 (streamlined bow, resistance-type drag) and C_y = 1.0 (cross-flow drag of a ship hull).
_CX, _CY = 0.5, 1.0
X_UU = 0.5 * RHO_TANK * _CX * CS3_BEAM * DRAFT_CS3  # kg/m  (~13.0)
Y_VV = 0.5 * RHO_TANK * _CY * CS3_LENGTH * DRAFT_CS3  # kg/m (~147.6)
N_RR = 0.5 * RHO_TANK * _CY * DRAFT_CS3 * CS3_LENGTH**4 / 32.0  # kg.m^2 (~53.9)

# Yaw inertia: radius of gyration 0.25 L (assumption; typical ship values are 0.2-0.3 L)
I_Z = CS3_MASS * (0.25 * CS3_LENGTH) ** 2  # kg.m^2 (~24.2)

# Drift coefficients, eq. (W5) in waves.py: a fraction R of a fully reflecting wall,
# R = 0.5, over the projected width: head seas B, beam seas L.
DRIFT_CX = 0.5 * CS3_BEAM / CS3_LENGTH  # -, (~0.088)
DRIFT_CY = 0.5  # -
DRIFT_CN = 0.05  # -, moment ~ 0.1 L lever of the quartering-sea side force

# Wind (wind.py), FULL scale like the sea state. CS3 stands for a 1:30 supply vessel
# (L_oa ~ 30 x 2.27 = 68 m, B ~ 12 m); its windage is not published, so (assumption):
# frontal A_F = B x 12.5 m (hull freeboard and the forward superstructure seen from ahead),
# lateral A_L = 68 m x 3 m hull freeboard + 25 m x 8 m superstructure ~ 400 m2, its centroid
# 0.15 L forward of midships (supply vessels carry the superstructure forward).
WIND_A_F_CS3 = 150.0  # m2, full scale
WIND_A_L_CS3 = 400.0  # m2, full scale
WIND_L_OA_CS3 = 30.0 * CS3_LENGTH  # m, full scale (68.1 m)
WIND_S_L_CS3 = 0.15 * WIND_L_OA_CS3  # m, full scale
# Blendermann (1994) coefficients, "offshore supply vessel" row (MSS blendermann94.m, vessel_no 11)
BLENDERMANN_OSV = {"CD_t": 0.90, "CD_l_bow": 0.55, "CD_l_stern": 0.80, "delta": 0.55}
RHO_AIR = 1.226  # kg/m3, ISO standard atmosphere at sea level, 15 deg C

W0_MOD = 0.9 * math.sqrt(30.0)  # rad/s, Table 1 moderate sea 0.9 rad/s Froude-scaled to 1:30

P = "parameter"


def _r(name, start, unit, desc, lo=None, hi=None):
    return Var(name, causality=P, start=start, unit=unit, description=desc, min=lo, max=hi)


def _b(name, start, desc):
    return Var(name, type="Boolean", causality=P, start=start, description=desc)


def _i(name, start, desc, lo=None, hi=None):
    return Var(name, type="Integer", causality=P, start=start, description=desc, min=lo, max=hi)


def plant_param_vars() -> list[Var]:
    """Plant-specific FMI parameters (the shared vessel ones come from vessel_vars())."""
    v = [
        _r("dt", 0.05, "s", "fixed internal RK4 step; each doStep is integrated exactly to t+h (default: global "
           "error < 2e-7 m over 100 s, see tests/test_plant_physics.py RK4 test)", 1e-5, 1.0),
        _i("seed", 1, "random seed of waves, bias and sensor noise (counter-based streams)", 0, 2**31 - 1),
        _b("nonlinear", True, "true: add the truth-model terms the paper's (1) neglects: Coriolis C_RB+C_A, "
           "quadratic damping, current kinematics (Fossen 2011 Sec. 10.3); false: exactly the linear model (1)-(2)"),
        _r("m_rb", CS3_MASS, "kg", "rigid-body mass for C_RB (paper Sec. 5: 75 kg); added mass M_A = M - M_RB", 0.0),
        _r("x_g", 0.0, "m", "longitudinal centre of gravity in {b} for C_RB (assumed at the origin)"),
        _r("I_z", I_Z, "kg.m2", "rigid-body yaw inertia for M_RB: m (0.25 L)^2 (radius of gyration 0.25 L, assumption)", 0.0),
        _r("dnl.X_uu", X_UU, "kg/m", "quadratic surge damping |u_r| u_r: 1/2 rho C_x B T, C_x=0.5, T=0.13 m (assumed)", 0.0),
        _r("dnl.Y_vv", Y_VV, "kg/m", "quadratic sway damping |v_r| v_r: 1/2 rho C_y L T, C_y=1.0 cross-flow drag", 0.0),
        _r("dnl.N_rr", N_RR, "kg.m2", "quadratic yaw damping |r| r: 1/2 rho C_y T L^4/32 (strip cross-flow)", 0.0),
        _r("mismatch.M_scale", 1.0, "1", "truth M = M_scale * M (also scales M_RB): model mismatch for robustness", 0.05, 20.0),
        _r("mismatch.D_scale", 1.0, "1", "truth D and quadratic damping scaled by D_scale: model mismatch", 0.0, 20.0),
    ]
    for k, u in (("n", "m"), ("e", "m"), ("psi", "rad")):
        v.append(_r(f"eta0.{k}", 0.0, u, f"initial low-frequency position eta_LF.{k} in {{n}}"))
    for k, u in (("u", "m/s"), ("v", "m/s"), ("r", "rad/s")):
        v.append(_r(f"nu0.{k}", 0.0, u, f"initial body velocity nu.{k}"))
    v += [
        _i("wave.mode", 1, "first-order wave motion: 0 off, 1 JONSWAP harmonic sum (W1-W3), 2 paper linear model (4)", 0, 2),
        _r("sea.Hs", 1.0, "m", "significant wave height, FULL scale (Table 1 moderate: 0.1-1.69 m)", 0.0, 20.0),
        _r("sea.omega0", 0.9, "rad/s", "JONSWAP peak frequency, FULL scale (Table 1 moderate: 0.74-1.11 rad/s)", 0.05, 50.0),
        _r("sea.Tp", 0.0, "s", "peak period, FULL scale; if > 0 it overrides sea.omega0 = 2 pi/Tp", 0.0, 100.0),
        _r("sea.gamma", 3.3, "1", "JONSWAP peak enhancement (DNV-RP-C205: 1..7; North Sea mean 3.3)", 1.0, 10.0),
        _r("sea.dir", math.pi, "rad", "direction the waves travel towards, in {n} (default 180 deg: along the tank "
           "axis towards -n, head seas at psi=0; the MCLab basin's single paddle makes long-crested waves along the tank)"),
        _r("sea.scale", 30.0, "1", "model scale factor lambda (CS3 1:30)", 1.0, 1000.0),
        _b("sea.froude", True, "true: Froude-scale the sea state (Hs/lambda, omega0*sqrt(lambda)); false: use Table 1 "
           "values unscaled (a possible reading of the paper's simulations, docs/PAPER.md#table-1)"),
        _i("wave.n_comp", 100, "number of JONSWAP harmonic components (>= 50)", 50, 5000),
        _r("wave.band_lo", 0.5, "1", "lowest component frequency / omega0 (S < 1e-8 of the peak below 0.5)", 0.05, 0.99),
        _r("wave.band_hi", 3.0, "1", "highest component frequency / omega0 (tail above 3 omega0: ~1.5 % of m0)", 1.01, 20.0),
        _r("rao.x", 1.0, "1", "surge RAO gain on the surface-particle displacement (1 = long-wave limit), eq. (W3)", 0.0, 10.0),
        _r("rao.y", 1.0, "1", "sway RAO gain (1 = long-wave limit), eq. (W3)", 0.0, 10.0),
        _r("rao.psi", 0.5, "1", "yaw RAO gain on the wave slope k a, times sin(2 beta_r), eq. (W3) (assumption)", 0.0, 10.0),
        _r("rao.length", CS3_LENGTH, "m", "waterplane length over which each wave component is averaged, "
           "eqs. (W3a)-(W3b) (paper Sec. 5: 2.27 m); 0 with rao.beam = 0: point body (long-wave limit)", 0.0, 1000.0),
        _r("rao.beam", CS3_BEAM, "m", "waterplane beam for the averaging of eqs. (W3a)-(W3b) (paper Sec. 5: 0.4 m); "
           "must be < rao.length", 0.0, 1000.0),
    ]
    for k, s_def, u in (("n", 0.01, "m"), ("e", 0.01, "m"), ("psi", 0.01, "rad")):
        v += [
            _r(f"wf_lin.omega0.{k}", W0_MOD, "rad/s", f"linear wave model (4), {k}: dominating frequency "
               f"(model scale; default Table 1 moderate 0.9 rad/s x sqrt(30))", 1e-3, 100.0),
            _r(f"wf_lin.lambda.{k}", 0.1, "1", f"linear wave model (4), {k}: relative damping (Fossen 2011: 0.05-0.2)", 1e-4, 5.0),
            _r(f"wf_lin.sigma.{k}", s_def, u, f"linear wave model (4), {k}: wave intensity; std of eta_WF = "
               f"sigma sqrt(lambda omega0) (unit-intensity noise)", 0.0),
        ]
    v += [
        _b("drift.enable", True, "second-order mean wave drift force, eq. (W5), scales with Hs^2"),
        _b("drift.slow", True, "slow variation of the drift with the squared wave-group envelope (Newman), eq. (W5)"),
        _r("drift.cx", DRIFT_CX, "1", "surge drift coefficient in short waves: reflection 0.5 x B/L (Faltinsen 1990, ch. 5)", 0.0, 10.0),
        _r("drift.cy", DRIFT_CY, "1", "sway drift coefficient in short waves: reflection 0.5 over L", 0.0, 10.0),
        _r("drift.cn", DRIFT_CN, "1", "yaw drift coefficient in short waves (assumption: 0.1 L lever)", 0.0, 10.0),
        _b("drift.frequency_dependent", True, "true: each wave component's drift scaled by |R(kT)|^2 of a thin barrier of "
           "draught T (Ursell 1947), eq. (W6): 0 in waves much longer than the hull, 1 in short waves; false: "
           "the short-wave coefficients at every frequency"),
        _r("drift.draft", DRAFT_CS3, "m", "draught T of the drift transfer (W6): 0.13 m assumed for CS3 (not published)",
           1e-4, 100.0),
        _r("rho", RHO_TANK, "kg/m3", "water density for drift forces (fresh tank water)", 1.0, 2000.0),
        _r("L", CS3_LENGTH, "m", "length for drift forces (paper Sec. 5: 2.27 m)", 0.01, 1000.0),
        _r("wind.speed", 0.0, "m/s", "mean wind speed U0 at 10 m, FULL scale (1-hour mean for the NPD gusts); "
           "0 = no wind. Froude-scaled with sea.scale when sea.froude, eq. (V3)", 0.0, 80.0),
        _r("wind.dir", math.pi, "rad", "direction the wind travels towards, in {n} (default = sea.dir's "
           "default: wind, waves collinear)"),
        _b("wind.gust", True, "true: NPD (ISO 19901-1) gusts about the mean, eqs. (V1)-(V2); false: steady wind"),
        _i("wind.n_comp", 64, "number of gust harmonic components (log-spaced bins)", 8, 2000),
        _r("wind.f_lo", 1.0 / 3600.0, "Hz", "lowest gust frequency, FULL scale (NPD validity: periods up to 1 h)",
           1e-5, 1.0),
        _r("wind.f_hi", 0.5, "Hz", "highest gust frequency, FULL scale (NPD validity limit)", 1e-4, 10.0),
        _r("wind.z", 10.0, "m", "height of the wind speed for the NPD spectrum, FULL scale", 1.0, 200.0),
        _r("wind.A_F", WIND_A_F_CS3, "m2", "frontal projected wind area, FULL scale (CS3: assumed, params.py)",
           0.0, 1e5),
        _r("wind.A_L", WIND_A_L_CS3, "m2", "lateral projected wind area, FULL scale (CS3: assumed, params.py)",
           0.0, 1e6),
        _r("wind.L_oa", WIND_L_OA_CS3, "m", "length overall for the wind moment, FULL scale (CS3: 30 x 2.27 m)",
           0.0, 1000.0),
        _r("wind.s_L", WIND_S_L_CS3, "m", "centroid of A_L forward of midships, FULL scale (CS3: 0.15 L_oa, assumed)",
           -500.0, 500.0),
        _r("wind.CD_t", BLENDERMANN_OSV["CD_t"], "1", "Blendermann transverse drag coefficient (1994, offshore "
           "supply vessel), eq. (V4)", 0.01, 5.0),
        _r("wind.CD_l_bow", BLENDERMANN_OSV["CD_l_bow"], "1", "Blendermann longitudinal drag on A_F, wind from "
           "ahead (1994, offshore supply vessel), eq. (V4)", 0.01, 5.0),
        _r("wind.CD_l_stern", BLENDERMANN_OSV["CD_l_stern"], "1", "Blendermann longitudinal drag on A_F, wind from "
           "astern (1994, offshore supply vessel), eq. (V4)", 0.01, 5.0),
        _r("wind.delta", BLENDERMANN_OSV["delta"], "1", "Blendermann cross-force parameter (1994, offshore supply "
           "vessel), eq. (V4)", 0.0, 1.0),
        _r("env.ramp", 0.0, "s", "ramp-in time of wind, wave drift and current from t = 0 (model.py (P5)); "
           "0 = all at full strength from the start", 0.0, 1e5),
        _r("rho_air", RHO_AIR, "kg/m3", "air density for the wind force (ISO standard atmosphere)", 0.5, 2.0),
        _b("bias.enable", False, "random-walk bias b' = w_b, paper (3), earth frame; tau_env += R(psi)^T b"),
    ]
    for k, u, uq in (("n", "N", "N2/s"), ("e", "N", "N2/s"), ("psi", "N.m", "N2.m2/s")):
        v.append(_r(f"bias.q.{k}", 1e-3, uq, f"bias random-walk intensity Q_b,{k} (paper (3)); default: ~1.4 {u} "
                    f"std after 2000 s (assumption)", 0.0))
    for k, u in (("n", "N"), ("e", "N"), ("psi", "N.m")):
        v.append(_r(f"bias.b0.{k}", 0.0, u, f"initial bias b.{k}, earth frame (used only if bias.enable)"))
    v += [
        _r("thr.T", 0.3, "s", "first-order thrust time constant (assumption: ~1.6 s full scale, Froude-scaled)", 0.0, 100.0),
        _r("thr.slew", math.radians(60.0), "rad/s", "azimuth slew-rate limit (assumption: 60 deg/s model scale)", 1e-3, 1000.0),
        _i("thr.fail_mode", 0, "failed thruster: 0 = zero thrust at once, 1 = frozen at its last thrust and angle", 0, 1),
        _r("pos.rate", 5.0, "Hz", "position sensor rate (1 Hz full-scale GPS ~ 5 Hz at 1:30, docs/PAPER.md#sensor-rates)", 0.01, 1000.0),
        _r("head.rate", 10.0, "Hz", "heading sensor rate", 0.01, 1000.0),
        _r("pos.std", 0.01, "m", "position noise std, north and east (assumption: 0.3 m full scale, DGPS class)", 0.0),
        _r("head.std", math.radians(0.2), "rad", "heading noise std (assumption: 0.2 deg, gyro compass class)", 0.0),
    ]
    return v


def all_param_vars() -> list[Var]:
    return vessel_vars() + plant_param_vars()


def default_params() -> dict:
    """name -> default value of every plant parameter (vessel + plant)."""
    return {p.name: p.start for p in all_param_vars()}


def check_ranges(params: dict) -> None:
    """Range check of in-process parameter dicts (the FMI side checks at set time)."""
    decl = {p.name: p for p in all_param_vars()}
    for k, val in params.items():
        if k not in decl:
            raise ParameterError(f"unknown plant parameter {k!r}")
        p = decl[k]
        if p.type == "Real":
            if not math.isfinite(float(val)):
                raise ParameterError(f"'{k}' = {val!r} is not finite; allowed range {p.range_text()}")
        if p.type != "Boolean":
            if (p.min is not None and val < p.min) or (p.max is not None and val > p.max):
                raise ParameterError(f"'{k}' = {val!r} is outside its allowed range {p.range_text()}")
