"""The vessel plant through FMI (fmpy): validation, step-size independence, state
round trip, error handling. Builds only vessel_plant, so other FMUs' states do not matter."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.vessel_plant.model import OUTPUT_NAMES, VesselPlant
from master.system.build import build_fmu

from tests.helpers import Fmu, assert_config_refused


TRAJ = ["eta.n", "eta.e", "eta.psi", "nu.u", "nu.v", "nu.r", "eta_m.n", "eta_m.e", "eta_m.psi", "eta_wf.n",
        "tau_env.X", "b.n"]


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory):
    return build_fmu("vessel_plant", tmp_path_factory.mktemp("plant_fmu"))


def test_validate_clean(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_no_direct_feedthrough_and_units(plant_fmu):
    f = Fmu(plant_fmu)
    try:
        for o in f.md.outputs:
            assert o.dependencies == [], o.variable.name
        for v in f.md.modelVariables:
            assert v.description
            if v.type == "Real":
                assert v.unit, v.name
        names = {v.name for v in f.md.modelVariables}
        for n in OUTPUT_NAMES + ["thrust_cmd[1]", "alpha_cmd[6]", "thruster_failed[3]", "pos.dropout",
                                 "head.dropout", "pos.offset.n", "pos.offset.e", "current.speed", "current.dir",
                                 "M[2,3]", "D[3,3]", "thruster[1].f_max"]:
            assert n in names, n
    finally:
        f.close()


def _cmd(t):
    """Piecewise-constant commands changing every 1 s (a multiple of every step tested)."""
    k = int(math.floor(t + 1e-9))
    return [3.0 + (k % 3), 2.0 - (k % 2), 1.0 * (k % 4 == 0)], [0.1 * (k % 5), -0.2, 0.5 * (k % 2)]


def _fmi_traj(path, h, t_end=12.0, params=None):
    f = Fmu(path, params=params or {"bias.enable": True, "bias.q.n": 0.01, "dt": 0.01})
    out = {}
    try:
        n = int(round(t_end / h))
        every = int(round(0.1 / h))
        for i in range(n):
            th, al = _cmd(i * h)
            for j in range(3):
                f.set(f"thrust_cmd[{j+1}]", th[j])
                f.set(f"alpha_cmd[{j+1}]", al[j])
            f.set("current.speed", 0.05)
            f.set("current.dir", 1.0)
            f.fmu.doStep(currentCommunicationPoint=i * h, communicationStepSize=h)
            if (i + 1) % every == 0:
                out[(i + 1) // every] = f.get_many(TRAJ) + [f.get("pos.count"), f.get("head.count")]
    finally:
        f.close()
    return out


def test_comm_steps_give_same_trajectory(plant_fmu):
    """h = 0.01, 0.05, 0.1 s with the same internal step: the same trajectory to 1e-9."""
    ref = _fmi_traj(plant_fmu, 0.1)
    for h in (0.05, 0.01):
        got = _fmi_traj(plant_fmu, h)
        assert got.keys() == ref.keys()
        for k in ref:
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-9, err_msg=f"h={h} at {k/10} s")
    assert ref[120][-2:] == [60, 120]


def test_fmu_matches_in_process_model(plant_fmu):
    """Both faces of the model give the same numbers."""
    f = Fmu(plant_fmu, params={"seed": 4, "nonlinear": True})
    p = VesselPlant({"seed": 4})
    try:
        for i in range(40):
            f.set("thrust_cmd[1]", 5.0)
            f.set("alpha_cmd[3]", 1.0)
            f.step(0.05)
            p.step(0.05, [5.0, 0.0, 0.0], [0.0, 0.0, 1.0])
        o = p.output_dict()
        for n in TRAJ:
            assert f.get(n) == o[n], n
    finally:
        f.close()


def test_state_get_set_roundtrip_bit_identical(plant_fmu):
    f = Fmu(plant_fmu, params={"bias.enable": True, "wave.mode": 2})
    try:
        f.set("thrust_cmd[1]", 4.0)
        for _ in range(30):
            f.step(0.05)
        s = f.fmu.getFMUstate()
        ser = f.fmu.serializeFMUstate(s)
        t0 = f.t

        def go():
            rows = []
            for i in range(30):
                f.set("thrust_cmd[2]", 1.0 + 0.1 * i)
                f.step(0.05)
                rows.append(f.get_many(TRAJ) + [f.get("pos.count")])
            return rows

        a = go()
        f.fmu.setFMUstate(s)
        f.t = t0
        b = go()
        s2 = f.fmu.deSerializeFMUstate(ser)
        f.fmu.setFMUstate(s2)
        f.t = t0
        c = go()
        assert a == b == c  # bit-identical
        f.fmu.freeFMUstate(s)
        f.fmu.freeFMUstate(s2)
    finally:
        f.close()


@pytest.mark.parametrize("name,value", [("thrust_cmd[1]", float("nan")), ("current.dir", float("inf")),
                                        ("pos.offset.e", float("-inf"))])
def test_nonfinite_input_discards_with_named_log(plant_fmu, name, value):
    f = Fmu(plant_fmu)
    try:
        f.step(0.05)
        f.set(name, value)
        assert any(name in m and "not finite" in m for m in f.messages)
        with pytest.raises(FMICallException):
            f.fmu.doStep(currentCommunicationPoint=f.t, communicationStepSize=0.05)
        f.set(name, 0.0)  # host recovers
        f.step(0.05)
        assert math.isfinite(f.get("eta.n"))
    finally:
        f.close()


@pytest.mark.parametrize("params,needle", [
    ({"M[1,1]": -84.6}, "M[1,1]"),
    ({"M[2,3]": 500.0, "M[3,2]": 500.0}, "'M'"),
    ({"m_rb": -75.0}, "m_rb"),
    ({"m_rb": 200.0}, "m_rb"),
    ({"sea.gamma": 0.2}, "sea.gamma"),
    ({"dt": 0.0}, "dt"),
    ({"rao.length": 0.3, "rao.beam": 0.4}, "rao.length"),
])
def test_bad_parameters_refused_with_named_log(plant_fmu, params, needle):
    f = Fmu(plant_fmu, params=params, init=False)
    try:
        assert_config_refused(f, needle, h=0.05)
    finally:
        f.close()  # safe: the adapter never raises into pythonfmu
    with Fmu(plant_fmu) as g:  # the host lives on: a fresh instance works
        g.step(0.05)


def test_sensor_counts_through_fmi(plant_fmu):
    f = Fmu(plant_fmu, params={"wave.mode": 0})
    try:
        for _ in range(2000):
            f.step(0.05)
        assert (f.get("pos.count"), f.get("head.count")) == (500, 1000)
    finally:
        f.close()


def test_outputs_do_not_feed_through(plant_fmu):
    """Setting inputs changes no output until the next doStep (dependencies = "")."""
    with Fmu(plant_fmu) as f:
        f.step(0.05)
        before = [f.get(n) for n in OUTPUT_NAMES]
        f.set("thrust_cmd[1]", 20.0)
        f.set("current.speed", 0.5)
        f.set("pos.offset.n", 3.0)
        assert [f.get(n) for n in OUTPUT_NAMES] == before
        f.step(0.05)
        assert f.get("tau.X") != before[OUTPUT_NAMES.index("tau.X")]
