"""mr_ekf.fmu through fmpy: validation, no feedthrough, FMU-state round trip, parameters,
equivalence with the in-process model."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.mr_ekf.ekf import MrEkf
from fmus.mr_ekf.fmu import MrEkfFmu
from master.system.build import build_fmu
from tests.helpers import Fmu, assert_config_refused

OUTS = ["eta_hat.n", "eta_hat.e", "eta_hat.psi", "nu_hat.u", "nu_hat.v", "nu_hat.r", "eta_wf_hat.n",
        "b_hat.n", "d_hat[1]", "innov.n", "innov.psi", "nis", "P.trace", "P.eta.n", "P.nu.r"]
INTS = ["pos.updates", "head.updates", "pos.rejected", "nis.dof"]


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    # built alone, so a half-written sibling FMU cannot break these tests
    return build_fmu("mr_ekf", tmp_path_factory.mktemp("ekf_fmu"))


def _drive(f: Fmu, k0: int, n: int):
    """A deterministic input sequence: pos at 5 Hz, heading at 10 Hz, varying thrust."""
    for k in range(k0, k0 + n):
        f.set("eta_m.n", 0.02 * math.sin(0.7 * k))
        f.set("eta_m.e", 0.01 * math.cos(0.3 * k))
        f.set("eta_m.psi", 0.01 * math.sin(0.2 * k))
        f.set("pos.count", k // 2 + 1)
        f.set("head.count", k + 1)
        f.set("thrust_cmd[1]", 2.0 + math.sin(0.1 * k))
        f.set("thrust_cmd[3]", -1.0)
        f.set("alpha_cmd[2]", 0.3)
        f.step(0.1)


def _outs(f: Fmu):
    return [f.get(n) for n in OUTS + INTS]


def test_fmpy_validate_is_clean(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_no_output_has_direct_feedthrough(fmu_path):
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    unknowns = root.find("ModelStructure/Outputs").findall("Unknown")
    declared = [v for v in MrEkfFmu.declare() if v.causality == "output"]
    assert len(unknowns) == len(declared) >= 36
    assert all(u.get("dependencies") == "" for u in unknowns)


def test_fmu_state_round_trip_is_bit_identical(fmu_path):
    with Fmu(fmu_path) as f:
        _drive(f, 0, 25)
        s = f.fmu.getFMUstate()
        t0 = f.t
        _drive(f, 25, 30)
        first = _outs(f)
        f.fmu.setFMUstate(s)
        f.t = t0
        _drive(f, 25, 30)
        assert _outs(f) == first
        # serialized state, restored into the same instance
        blob = f.fmu.serializeFMUstate(s)
        s2 = f.fmu.deSerializeFMUstate(blob)
        f.fmu.setFMUstate(s2)
        f.t = t0
        _drive(f, 25, 30)
        assert _outs(f) == first
        f.fmu.freeFMUstate(s)
        f.fmu.freeFMUstate(s2)


def test_fmu_equals_the_in_process_model(fmu_path):
    m = MrEkf()
    with Fmu(fmu_path) as f:
        _drive(f, 0, 40)
        for k in range(40):
            eta_m = [0.02 * math.sin(0.7 * k), 0.01 * math.cos(0.3 * k), 0.01 * math.sin(0.2 * k)]
            m.step(eta_m, k // 2 + 1, k + 1, [2.0 + math.sin(0.1 * k), 0.0, -1.0], [0.0, 0.3, 0.0], None, 0.1)
        assert [f.get(f"eta_hat.{d}") for d in "n e psi".split()] == m.x[6:9].tolist()
        assert f.get("P.trace") == float(np.trace(m.P))
        assert (f.get("pos.updates"), f.get("head.updates")) == (20, 40) == (m.pos_updates, m.head_updates)


def test_non_positive_initial_covariance_refused_at_init_with_its_name(fmu_path):
    f = Fmu(fmu_path, params={"P0.nu.v": 0.0}, init=False)
    try:
        assert_config_refused(f, "'P0.nu.v' = 0.0")
        assert any("allowed range" in m for m in f.messages), f.messages
    finally:
        f.close()  # safe: the adapter never raises into pythonfmu


def test_step_not_a_multiple_of_ts_is_discarded_with_a_message(fmu_path):
    with Fmu(fmu_path) as f:
        with pytest.raises(FMICallException):
            f.step(0.05)
        assert any("multiple" in m and "Ts" in m for m in f.messages), f.messages
        f.step(0.2)  # two filter periods in one communication step is fine
        assert math.isfinite(f.get("eta_hat.n"))


def test_tunable_wave_parameter_change_has_no_estimate_jump(fmu_path):
    with Fmu(fmu_path) as f:
        _drive(f, 0, 30)
        before = [f.get(n) for n in ("eta_hat.n", "eta_wf_hat.n", "nu_hat.u")]
        ref = MrEkf()
        for k in range(30):
            ref.step([0.02 * math.sin(0.7 * k), 0.01 * math.cos(0.3 * k), 0.01 * math.sin(0.2 * k)],
                     k // 2 + 1, k + 1, [2.0 + math.sin(0.1 * k), 0.0, -1.0], [0.0, 0.3, 0.0])
        assert before == [ref.x[6], ref.x[1], ref.x[ref.i_nu]]
        f.set("wave.omega0.n", 3.0)
        # the next step is one step of the same filter with the new model: no jump
        ref.set_wave_model([3.0, ref.omega0[1], ref.omega0[2]], ref.lam, ref.sigma)
        _drive(f, 30, 1)
        ref.step([0.02 * math.sin(0.7 * 30), 0.01 * math.cos(0.3 * 30), 0.01 * math.sin(0.2 * 30)],
                 16, 31, [2.0 + math.sin(3.0), 0.0, -1.0], [0.0, 0.3, 0.0])
        assert f.get("eta_hat.n") == ref.x[6]
        assert abs(f.get("eta_hat.n") - before[0]) < 0.01


def test_unconnected_delivered_thrust_is_logged_once_as_a_warning(monkeypatch):
    """thr.delivered = true with the delivered thrust[i] inputs left at 0 while thrust_cmd is not
    (a wiring error: the filter would work on zero thrust): one warning after ZERO_THRUST_STEPS
    steps, not repeated; none where the delivered thrust is connected, none with the commands
    at 0, none for a thruster known failed."""
    from fmus.common.adapter import Fmi2Status
    from fmus.mr_ekf import fmu as F
    from tests.helpers import inprocess_adapter

    def run(delivered, cmd, failed=False, steps=3 * F.ZERO_THRUST_STEPS):
        f, idx = inprocess_adapter(MrEkfFmu, "ekf", **{"thr.delivered": True})
        logged = []
        monkeypatch.setattr(f, "log", lambda msg, status=Fmi2Status.ok, *a, **k: logged.append((msg, status)))
        for k in range(steps):
            f.set_real([idx[f"thrust_cmd[{i}]"] for i in (1, 2, 3)], [cmd] * 3)
            f.set_real([idx[f"thrust[{i}]"] for i in (1, 2, 3)], [delivered] * 3)
            f.set_boolean([idx[f"thruster_failed[{i}]"] for i in (1, 2, 3)], [failed] * 3)
            assert f.do_step(0.1 * k, 0.1)
        return [(m, s) for m, s in logged if "thr.delivered" in m]

    warned = run(0.0, 2.0)
    assert len(warned) == 1 and warned[0][1] == Fmi2Status.warning and "connected" in warned[0][0]
    assert run(0.0, 2.0, steps=F.ZERO_THRUST_STEPS - 1) == []  # not before
    assert run(1.5, 2.0) == [] and run(0.0, 0.0) == [] and run(0.0, 2.0, failed=True) == []


def test_scaled_defaults_are_what_vessel_id_derives_and_given_values_stay():
    """scale.defaults: on the full-scale supply vessel (M, D and thrusters of
    master/scenarios/supply_vessel.toml) every dnl.*, Q.*, P0.* left at its CS3 default becomes
    the value ``dpcosim vessel-id`` derives for that vessel (master/studies/vessel_id.py, L =
    76.2 m); a value set by the host is kept; CS3 itself is unchanged; scale.defaults = false
    keeps the CS3 defaults."""
    import tomllib

    from fmus.common.vessel import VesselParams
    from master.studies.vessel_id import vessel_parameters

    root = Path(__file__).resolve().parents[1]
    sc = tomllib.loads((root / "master" / "scenarios" / "supply_vessel.toml").read_text())["parameters"]["ekf"]
    vessel = {k: v for k, v in sc.items() if k.startswith(("M[", "D[", "n_thrusters", "thruster["))}
    decl = {v.name: v for v in MrEkfFmu.declare()}
    start = {n: v.start for n, v in decl.items() if v.causality == "parameter"}
    p = {**start, **vessel}
    vp = VesselParams.from_fmi(p)
    th = [(t.x, t.y, t.f_max, t.azimuth, t.alpha0) for t in vp.thrusters]
    want = vessel_parameters(MrEkfFmu, vp.M, vp.D, th, L=76.2)
    got = MrEkfFmu.scaled_defaults(p, vp)
    names = [n for n in start if n.startswith(("dnl.", "Q.", "P0.")) and not n.startswith(("Q.d[", "P0.d["))]
    names += [f"{k}[{i}]" for k in ("Q.d", "P0.d") for i in range(1, vp.n_thrusters + 1)]
    assert len(names) == 3 + 3 + 3 + 3 + 3 + 3 + 2 * 6
    for n in names:  # vessel_id leaves out what does not scale (radians): the default stays
        assert got[n] == pytest.approx(want.get(n, start[n]), rel=1e-9), n
        assert (got[n] == start[n]) == (decl[n].unit in ("rad2",)), n
    kept = MrEkfFmu.scaled_defaults({**p, "Q.nu.u": 5.0e7}, vp)
    assert kept["Q.nu.u"] == 5.0e7 and kept["Q.nu.v"] == got["Q.nu.v"]
    assert MrEkfFmu.scaled_defaults({**p, "scale.defaults": False}, vp) == {**p, "scale.defaults": False}
    cs3 = MrEkfFmu.scaled_defaults(start, VesselParams.from_fmi(start))
    assert all(cs3[n] == start[n] for n in names)
