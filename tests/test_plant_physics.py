"""Open-loop physics of the vessel plant against closed forms and independent numerics."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import fsolve

from fmus.common.vessel import CS3_D, CS3_M
from fmus.vessel_plant.model import VesselPlant
from fmus.vessel_plant.params import default_params

from tests.helpers import QUIET
from tests.helpers import run_plant as run

# paper Sec. 5 thruster arms, used literally in the printed (6)
LX1 = LX2 = 0.789
LY1 = LY2 = 0.11
LX3 = 0.636


def paper_T(a1, a2, a3):
    """Thruster configuration matrix as printed in paper (6) (geometry of docs/PAPER.md#eq-6)."""
    c, s = np.cos([a1, a2, a3]), np.sin([a1, a2, a3])
    return np.array([
        [c[0], c[1], c[2]],
        [s[0], s[1], s[2]],
        [-LX1 * s[0] - LY1 * c[0], -LX2 * s[1] + LY2 * c[1], LX3 * s[2]],
    ])


def test_steady_surge_speed_linear():
    """Constant surge thrust X: u -> X / D11 (paper (1) with nonlinear terms off)."""
    p = VesselPlant({**QUIET, "nonlinear": False})
    f = 4.0
    run(p, 200.0, 0.1, thrust_cmd=[f, f, 0.0], alpha_cmd=[0.0, 0.0, 0.0])
    o = p.output_dict()
    u_ss = 2 * f / CS3_D[0, 0]
    assert abs(o["nu.u"] - u_ss) < 0.01 * u_ss
    assert abs(o["nu.v"]) < 1e-9 and abs(o["nu.r"]) < 1e-9
    assert o["tau.X"] == pytest.approx(2 * f, rel=1e-12)


def test_surge_step_response_time_constant():
    """With T_f = 0 the surge response is u(t) = u_ss (1 - exp(-t D11/M11)), exactly first order."""
    p = VesselPlant({**QUIET, "nonlinear": False, "thr.T": 0.0})
    f = 3.0
    tau = CS3_M[0, 0] / CS3_D[0, 0]
    outs = run(p, 2 * tau, 0.1, thrust_cmd=[f, f, 0.0], alpha_cmd=[0.0, 0.0, 0.0])
    u_ss = 2 * f / CS3_D[0, 0]
    for k in (49, 149, len(outs) - 1):
        t = (k + 1) * 0.1
        assert outs[k]["nu.u"] == pytest.approx(u_ss * (1 - math.exp(-t / tau)), rel=1e-6)


def test_pure_yaw_moment_linear_closed_form():
    """tau = [0, 0, N]: steady nu = D^-1 tau, sway coupled through D[2,3], D[3,2]."""
    p = VesselPlant({**QUIET, "nonlinear": False})
    f = 3.0
    run(p, 200.0, 0.1, thrust_cmd=[f, f, 0.0], alpha_cmd=[0.0, math.pi, 0.0])
    o = p.output_dict()
    tau = np.array([0.0, 0.0, -2 * LY1 * f])  # aft thrusters opposed: pure moment
    assert [o["tau.X"], o["tau.Y"], o["tau.N"]] == pytest.approx(tau.tolist(), abs=1e-12)
    nu_ss = np.linalg.solve(CS3_D, tau)
    assert abs(nu_ss[1]) > 0.05 * abs(nu_ss[2])  # the coupling matters
    got = np.array([o["nu.u"], o["nu.v"], o["nu.r"]])
    np.testing.assert_allclose(got, nu_ss, rtol=1e-3, atol=1e-6)  # u: slew transient of thruster 2


def _nonlinear_steady(tau, p):
    """Independent steady state of M nu' + C_RB nu + C_A nu + D nu + D_nl nu = tau,
    C matrices written in Fossen's (2011) matrix form, solved with fsolve."""
    M, D = CS3_M, CS3_D
    m, iz = p["m_rb"], p["I_z"]
    M_RB = np.diag([m, m, iz])
    MA = M - M_RB

    def resid(nu):
        u, v, r = nu
        C_RB = np.array([[0, -m * r, 0], [m * r, 0, 0], [0, 0, 0]])
        a23 = 0.5 * (MA[1, 2] + MA[2, 1])
        C_A = np.array([[0, 0, -MA[1, 1] * v - a23 * r], [0, 0, MA[0, 0] * u],
                        [MA[1, 1] * v + a23 * r, -MA[0, 0] * u, 0]])
        Dnl = np.array([p["dnl.X_uu"] * abs(u) * u, p["dnl.Y_vv"] * abs(v) * v, p["dnl.N_rr"] * abs(r) * r])
        return (C_RB + C_A + D) @ nu + Dnl - tau

    nu0 = np.linalg.solve(D, tau)
    sol, info, ier, msg = fsolve(resid, nu0, full_output=True, xtol=1e-13)
    assert ier == 1, msg
    return sol


def test_pure_yaw_moment_nonlinear_steady_state():
    """Nonlinear truth model: the yaw rate settles at the root of the steady equations."""
    p = VesselPlant(QUIET)
    f = 4.0
    run(p, 150.0, 0.1, thrust_cmd=[f, f, 0.0], alpha_cmd=[0.0, math.pi, 0.0])
    o = p.output_dict()
    nu_ss = _nonlinear_steady(np.array([0.0, 0.0, -2 * LY1 * f]), default_params())
    got = np.array([o["nu.u"], o["nu.v"], o["nu.r"]])
    np.testing.assert_allclose(got, nu_ss, rtol=1e-3, atol=1e-7)
    # and it differs from the linear answer (the nonlinear terms are really on)
    assert abs(nu_ss[2] - np.linalg.solve(CS3_D, [0, 0, -2 * LY1 * f])[2]) > 0.02 * abs(nu_ss[2])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2), st.floats(-21.9, 21.9), st.floats(-math.pi, math.pi))
def test_each_thruster_matches_eq6(i, f, a):
    """Each thruster's generalized force equals its column of (6) times its thrust."""
    f = min(abs(f), 10.0) * (1 if f >= 0 else -1) if i == 2 else f
    cmd_f = [0.0, 0.0, 0.0]
    cmd_a = [0.0, 0.0, 0.0]
    cmd_f[i], cmd_a[i] = f, a
    p = VesselPlant({**QUIET, "thr.T": 0.0, "thr.slew": 1000.0})
    p.step(0.05, cmd_f, cmd_a)
    o = p.output_dict()
    alphas = [o["alpha[1]"], o["alpha[2]"], o["alpha[3]"]]
    assert math.remainder(alphas[i] - a, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    expect = paper_T(*cmd_a) @ np.array(cmd_f)
    assert [o["tau.X"], o["tau.Y"], o["tau.N"]] == pytest.approx(expect.tolist(), abs=1e-12)
    assert o[f"thrust[{i+1}]"] == pytest.approx(f, abs=1e-12)


def test_thrust_limits_lag_and_slew():
    """Saturation at f_max, first-order lag f = f_c (1 - exp(-t/T)), slew-limited shortest-way azimuth."""
    T, w = 0.3, math.radians(60)
    p = VesselPlant({**QUIET, "thr.T": T, "thr.slew": w})
    # thruster 1 asks 50 N (limit 21.9), thruster 3 asks 30 N (limit 10); 2 turns to +3.5 rad = -2.78 rad
    p.step(0.5, [50.0, 5.0, 30.0], [0.5, 3.5, -2.0])
    o = p.output_dict()
    lag = 1 - math.exp(-0.5 / T)
    assert o["thrust[1]"] == pytest.approx(21.9 * lag, rel=1e-12)
    assert o["thrust[3]"] == pytest.approx(10.0 * lag, rel=1e-12)
    assert o["alpha[1]"] == pytest.approx(min(0.5, w * 0.5), rel=1e-12)
    assert o["alpha[2]"] == pytest.approx(-w * 0.5, rel=1e-12)  # shortest way: negative
    assert o["alpha[3]"] == pytest.approx(-w * 0.5, rel=1e-12)
    run(p, 10.0, 0.5, thrust_cmd=[50.0, 5.0, 30.0], alpha_cmd=[0.5, 3.5, -2.0])
    o = p.output_dict()
    assert o["alpha[2]"] == pytest.approx(3.5 - 2 * math.pi, abs=1e-12)
    assert o["thrust[1]"] == pytest.approx(21.9, rel=1e-9)


@pytest.mark.parametrize("mode", [0, 1])
def test_thruster_failure_modes(mode):
    """Mode 0: a failed thruster gives zero thrust at once; mode 1: it stays frozen."""
    p = VesselPlant({**QUIET, "thr.fail_mode": mode})
    run(p, 5.0, 0.1, thrust_cmd=[8.0, 8.0, 4.0], alpha_cmd=[0.2, -0.2, 1.0])
    before = p.output_dict()
    run(p, 3.0, 0.1, thrust_cmd=[2.0, 2.0, -4.0], alpha_cmd=[1.0, -1.0, -1.0], failed=[False, True, False])
    o = p.output_dict()
    if mode == 0:
        assert o["thrust[2]"] == 0.0
    else:
        assert o["thrust[2]"] == before["thrust[2]"] and o["alpha[2]"] == before["alpha[2]"]
    assert o["thrust[1]"] == pytest.approx(2.0, rel=1e-3)  # healthy ones follow their commands


def test_current_carries_the_vessel():
    """Without thrust the vessel ends up moving with the current (nu_r -> 0), eta' = V_c [cos, sin]."""
    for nonlinear in (False, True):
        p = VesselPlant({**QUIET, "nonlinear": nonlinear, "eta0.psi": 0.4})
        V, bc = 0.1, 2.0
        run(p, 200.0, 0.5, current_speed=V, current_dir=bc)
        a = p.output_dict()
        run(p, 10.0, 0.5, current_speed=V, current_dir=bc)
        b = p.output_dict()
        vel = np.array([b["eta.n"] - a["eta.n"], b["eta.e"] - a["eta.e"]]) / 10.0
        np.testing.assert_allclose(vel, [V * math.cos(bc), V * math.sin(bc)], rtol=0.01, atol=1e-4)


def test_mismatch_scales():
    """D_scale = 2 halves the steady surge speed; M_scale = 2 doubles the time constant."""
    f = 3.0
    p = VesselPlant({**QUIET, "nonlinear": False, "mismatch.D_scale": 2.0})
    run(p, 200.0, 0.5, thrust_cmd=[f, f, 0.0])
    assert p.output_dict()["nu.u"] == pytest.approx(2 * f / (2 * CS3_D[0, 0]), rel=1e-3)
    p = VesselPlant({**QUIET, "nonlinear": False, "mismatch.M_scale": 2.0, "thr.T": 0.0})
    tau = 2 * CS3_M[0, 0] / CS3_D[0, 0]
    run(p, tau, 0.1, thrust_cmd=[f, f, 0.0])
    assert p.output_dict()["nu.u"] == pytest.approx(2 * f / CS3_D[0, 0] * (1 - math.exp(-1)), rel=1e-3)


def test_rk4_convergence_order():
    """Halving the internal step reduces the 100 s error ~16x: observed order ~4 (RK4)."""
    def traj(dt):
        p = VesselPlant({"dt": dt, "eta0.psi": 0.3, "nu0.u": 0.2, "nu0.v": -0.05, "nu0.r": 0.02, "thr.T": 0.3})
        out = []
        for _ in range(1000):
            p.step(0.1, [6.0, 4.0, 3.0], [0.0, 0.0, 0.0], current_speed=0.1, current_dir=1.0)
            out.append(list(p.x))
        return np.array(out)

    ref = traj(0.1 / 32)
    errs = [np.abs(traj(dt) - ref).max(axis=0) for dt in (0.05, 0.025, 0.0125)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print("RK4 observed orders (n, e, psi, u, v, r):", orders)
    assert np.all(orders > 3.7) and np.all(orders < 4.3), orders
    assert np.max(errs[0][:2]) < 1e-5  # and the default-ish step is accurate


def test_linear_mode_is_exactly_paper_model():
    """nonlinear=false, no environment: the state follows the exact solution of (1)-(2)
    (scipy expm of the LF model at constant heading 0 and thrust)."""
    from scipy.linalg import expm
    p = VesselPlant({**QUIET, "nonlinear": False, "thr.T": 0.0, "dt": 0.01})
    f = 2.0
    run(p, 5.0, 0.05, thrust_cmd=[f, f, 0.0])
    tau = np.array([2 * f, 0.0, 0.0])
    Mi = np.linalg.inv(CS3_M)
    A = -Mi @ CS3_D
    # nu(t) = A^-1 (e^{At} - I) Mi tau ; pure surge so psi stays 0 and n = int u
    nu = np.linalg.solve(A, (expm(A * 5.0) - np.eye(3)) @ Mi @ tau)
    o = p.output_dict()
    assert o["nu.u"] == pytest.approx(nu[0], rel=1e-9)
    n_exact = np.linalg.solve(A, np.linalg.solve(A, (expm(A * 5.0) - np.eye(3)) @ Mi @ tau) - 5.0 * Mi @ tau)[0]
    assert o["eta.n"] == pytest.approx(n_exact, rel=1e-8)


@settings(max_examples=10, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.2, 0.2))
def test_coriolis_terms_conserve_kinetic_energy(u, v, r, xg):
    """Without damping and forces, C_RB and C_A are skew-symmetric (Fossen 2011, Ch. 6 and 7),
    so the kinetic energy 1/2 nu' M nu is conserved while the velocities are exchanged."""
    prm = {**QUIET, "nu0.u": u, "nu0.v": v, "nu0.r": r, "x_g": xg, "dt": 0.01,
           "dnl.X_uu": 0.0, "dnl.Y_vv": 0.0, "dnl.N_rr": 0.0, "mismatch.D_scale": 0.0}
    p = VesselPlant(prm)
    nu0 = np.array([u, v, r])
    E0 = 0.5 * nu0 @ CS3_M @ nu0
    run(p, 20.0, 0.1)
    o = p.output_dict()
    nu = np.array([o["nu.u"], o["nu.v"], o["nu.r"]])
    assert 0.5 * nu @ CS3_M @ nu == pytest.approx(E0, rel=1e-7, abs=1e-12)
