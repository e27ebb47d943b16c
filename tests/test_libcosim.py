"""Second engine: libcosim (libcosimpy 0.0.6) runs the very system files the
build wrote, and its trajectories match the master's Jacobi mode.

1. Probe FMUs with non-harmonic rates (1, 2 and 3 base steps) and Real and
   Integer connections: bit-identical per tick, through both the .ssd and the
   OspSystemStructure.xml, with a libcosim override at t > 0.
2. The paper system (plant, MR-EKF, DTVSC) on Case 1, shortened, with its
   setpoint schedule applied as initial values (t = 0) and through libcosim's
   override manipulator (the move, brought forward): match to 1e-6.
"""
from __future__ import annotations

import numpy as np
import pytest

from master.engine.execution import Execution
from master.engine.libcosim import LibcosimRun, run_scenario_libcosim
from master.engine.observers import EventManipulator
from master.system.scenario import load_scenario
from master.system.osp_config import write_osp_config
from master.system.ssd import load_ssd
from master.system.ssd_writer import write_ssd
from tests.fmus_testing import build_probe
from tests.helpers import Recorder

DT = 0.05


def _master(ssd, names, stop, events=(), parameters=None):
    ex = Execution(load_ssd(ssd), algorithm="jacobi", parameters=parameters)
    ex.add_manipulator(EventManipulator(list(events)))
    rec = Recorder(names)
    ex.add_observer(rec)
    ex.run(stop)
    return np.array(rec.t), np.array(rec.rows)


def _compare(lc: dict, names, tm, xm, tol):
    for j, (c, v) in enumerate(names):
        t_l, x_l = lc[f"{c}.{v}"]
        idx = np.searchsorted(tm, t_l - 1e-9)
        assert np.allclose(tm[idx], t_l, atol=1e-9), f"{c}.{v}: sample times differ"
        err = np.max(np.abs(xm[idx, j] - x_l))
        assert err <= tol, f"{c}.{v}: libcosim and master differ by {err}"


@pytest.fixture(scope="module")
def probe_system(tmp_path_factory):
    d = tmp_path_factory.mktemp("probe_lc")
    build_probe(d)
    comps = {"a": "probe.fmu", "b": "probe.fmu", "c": "probe.fmu"}
    conns = [("a", "y", "b", "x"), ("b", "y", "c", "x"), ("a", "steps", "c", "k_in")]
    steps = {"a": 0.05, "b": 0.1, "c": 0.15}
    pars = {"a": {"time_gain": 1.0}}
    return (write_ssd(d / "SystemStructure.ssd", comps, conns, step_sizes=steps, parameters=pars),
            write_osp_config(d / "OspSystemStructure.xml", comps, conns, step_sizes=steps, parameters=pars))


@pytest.mark.parametrize("which", ["ssd", "osp"])
def test_libcosim_and_master_jacobi_are_identical_on_a_nonharmonic_chain(probe_system, which):
    config = probe_system[0] if which == "ssd" else probe_system[1]
    names = [("b", "x_seen"), ("c", "x_seen"), ("c", "k_seen"), ("a", "y"), ("a", "x_seen")]
    stop = 1.5
    run = LibcosimRun(config, record=names, buffer=64)
    run.simulate_until(0.6)
    run.override("a", "x", 10.0)  # applied from the step at t = 0.6
    run.simulate_until(stop)
    n = round(stop / DT)
    lc = {f"{c}.{v}": run.samples(c, v, n) for c, v in names}
    tm, xm = _master(probe_system[0], names, stop, events=[(0.6, "a", "x", 10.0)])
    _compare(lc, names, tm, xm, tol=1e-12)  # times: libcosim counts integer ns, we k * dt
    assert xm[-1, 4] == 10.0  # the override reached a


def test_libcosim_runs_case1_from_the_built_ssd_and_matches_master_jacobi(system_dir):
    ssd = system_dir / "SystemStructure.ssd"
    sc = load_scenario("case1").with_overrides(duration=16.0)
    # Case 1 station keeping (setpoint 0, 0, 0 from t = 0, as initial values), and
    # its move to (2 m, 2 m, 20 deg) brought forward to t = 8 s (override manipulator)
    sc.setpoints.append((8.0, 2.0, 2.0, np.radians(20.0)))
    names = [("plant", "eta.n"), ("plant", "eta.e"), ("plant", "eta.psi"), ("plant", "nu.u"),
             ("plant", "thrust[1]"), ("plant", "thrust[3]"), ("plant", "alpha[2]"),
             ("ekf", "eta_hat.n"), ("ekf", "eta_hat.psi"), ("ctrl", "thrust_cmd[1]"), ("ctrl", "eta_d.n")]
    names = [(c, v) for c, v in names if v in load_ssd(ssd).components[c].variables]
    lc = run_scenario_libcosim(ssd, sc, record=names)
    tm, xm = _master(ssd, names, sc.duration, events=sc.events(), parameters=sc.fmu_parameters())
    _compare(lc, names, tm, xm, tol=1e-6)
    # and the vessel did move towards the new setpoint after t = 8 s (the override acted)
    j = names.index(("plant", "eta.n"))
    assert abs(xm[-1, j] - xm[np.searchsorted(tm, 8.0), j]) > 1e-3
