"""FMU validation through FMI (fmpy), for every FMU of the checkout:

* the shared vessel parameters (M, D, thruster layout) are checked by one
  validator (fmus.common.vessel.VesselParams.validate), so a value refused by
  one FMU is refused by all (D[2,2] = -5 was refused by vessel_plant only);
* an absurd but finite input (+-1e300) is refused as NaN is: logged at
  fmi2SetReal naming the variable and its range, the next doStep discarded;
* inputs at the edge of their ranges give finite outputs and nothing on the
  host's stderr (numpy warnings included);
* a failed fmi2SetFMUstate (garbage bytes) returns fmi2Error, is logged at the
  call and leaves the instance as it was;
* what pythonfmu 0.7.0 does with a non-OK return of set_real,
  exit_initialization_mode and _set_fmu_state: it ignores it (fmi2OK), which is
  why our FMUs refuse at the next doStep (docs/FMI-NOTES.md). Pinned by a stock
  slave, so the day pythonfmu honours it this test says so.
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.common.errors import ParameterError
from fmus.common.variables import INPUT_LIMITS
from fmus.common.vessel import VesselParams
from tests.helpers import PRODUCT_FMUS, Fmu, assert_config_refused

NAMES = list(PRODUCT_FMUS)
VESSEL_FMUS = ["vessel_plant", "mr_ekf", "dtvsc", "dp_pid"]


def _h(f):
    return float(f.md.defaultExperiment.stepSize or 0.1)


def _real_inputs(f):
    return [v for v in f.md.modelVariables if v.causality == "input" and v.type == "Real"]


# ----------------------------------------------------------------- one vessel validator
@pytest.mark.parametrize("name", [n for n in VESSEL_FMUS if n in NAMES])
@pytest.mark.parametrize("params,needle", [
    ({"D[2,2]": -5.0}, "D[2,2]"),
    ({"D[1,2]": 100.0, "D[2,1]": 100.0}, "'D'"),  # diagonal fine, symmetric part indefinite
    ({"M[3,3]": -1.0}, "M[3,3]"),
    ({"thruster[2].x": float("nan")}, "thruster[2].x"),
], ids=["D-diagonal", "D-indefinite", "M-diagonal", "thruster-nan"])
def test_shared_vessel_parameters_are_refused_by_every_fmu(fmu_dir, name, params, needle):
    f = Fmu(fmu_dir / f"{name}.fmu", params=params, init=False, instance=f"v_{name}")
    try:
        assert_config_refused(f, needle, _h(f))
    finally:
        f.close()


def test_the_validator_names_the_entry_and_its_unit():
    D = VesselParams().D.copy()
    D[2, 2] = -5.0
    with pytest.raises(ParameterError, match=r"'D\[3,3\]' = -5 kg\.m2/s: must be >= 0"):
        VesselParams(D=D).validate()
    VesselParams(D=np.zeros((3, 3))).validate()  # no damping is allowed (it creates no energy)


# ----------------------------------------------------------------- absurd inputs
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bad", [1e300, -1e300], ids=["1e300", "-1e300"])
def test_absurd_finite_inputs_are_refused_as_nan_is(fmu_dir, name, bad):
    with Fmu(fmu_dir / f"{name}.fmu") as f:
        h = _h(f)
        for v in _real_inputs(f):
            f.messages.clear()
            f.set(v.name, bad)
            assert any(v.name in m and "allowed range" in m for m in f.messages), (v.name, f.messages)
            with pytest.raises(FMICallException):
                f.step(h)
            assert any(v.name in m and "doStep" in m for m in f.messages), (v.name, f.messages)
            f.set(v.name, float(v.start) if v.start is not None else 0.0)
            f.step(h)


def test_every_real_input_has_a_range(fmu_dir):
    """No Real input is left without bounds in the modelDescription: declared, or
    the plausibility limit of its unit."""
    for name in NAMES:
        with Fmu(fmu_dir / f"{name}.fmu", init=False) as f:
            for v in _real_inputs(f):
                assert v.min is not None and v.max is not None, (name, v.name)
                lim = INPUT_LIMITS.get(v.unit)
                if lim is not None and float(v.max) == lim:
                    assert float(v.min) == -lim


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("edge", ["max", "min"])
def test_inputs_at_their_limits_give_finite_outputs_and_nothing_on_stderr(fmu_dir, name, edge, capfd):
    with Fmu(fmu_dir / f"{name}.fmu") as f:
        h = _h(f)
        outs = [v.name for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
        capfd.readouterr()
        for v in _real_inputs(f):
            f.set(v.name, float(getattr(v, edge)))
        for _ in range(5):
            try:
                f.step(h)
            except FMICallException:  # a model may refuse such a step; it must say why
                assert f.messages
                break
            vals = f.get_many(outs)
            assert all(math.isfinite(x) for x in vals), [(o, x) for o, x in zip(outs, vals) if not math.isfinite(x)]
        err = capfd.readouterr().err
        assert err == "", err


# ----------------------------------------------------------------- FMU state
@pytest.mark.parametrize("name", NAMES)
def test_garbage_fmu_state_is_refused_with_an_error_and_the_instance_steps_on(fmu_dir, name):
    """fmi2SetFMUstate with garbage returns fmi2Error (pythonfmu alone said OK; the FMU's
    binary reads the adapter's verdict), logs why, and leaves the instance as it was: it
    steps on; a genuine state still restores (tests/test_fmi_states.py has the rest)."""
    with Fmu(fmu_dir / f"{name}.fmu") as f:
        h = _h(f)
        f.step(h)
        good = f.fmu.serializeFMUstate(f.fmu.getFMUstate())
        state = f.fmu.deSerializeFMUstate(b"\x00garbage" * 16)
        f.messages.clear()
        with pytest.raises(FMICallException, match="status 3"):
            f.fmu.setFMUstate(state)
        assert any("fmi2SetFMUstate refused" in m and "not a serialized dpcosim FMU state" in m
                   for m in f.messages), f.messages
        f.step(h)
        f.fmu.setFMUstate(f.fmu.deSerializeFMUstate(good))
        f.t = h
        f.step(h)


# ----------------------------------------------------------------- what pythonfmu 0.7.0 allows
STATUS_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status


class statusprobe(Fmi2Slave):
    """Every callback says "no"; which of those no's reach the host?"""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))

    def set_real(self, vrs, values):
        return Fmi2Status.error

    def exit_initialization_mode(self):
        return False

    def _set_fmu_state(self, state):
        return Fmi2Status.error

    def do_step(self, current_time, step_size):
        return False
'''

PROBE = '''
import sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="probe")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
def status(call):
    try:
        call()
        return "ok"
    except FMICallException as e:
        return str(e)
print("setReal", status(lambda: s.setReal([0], [1.0])))
print("exitInitializationMode", status(s.exitInitializationMode))
st = s.getFMUstate()
print("setFMUstate", status(lambda: s.setFMUstate(st)))
print("doStep", status(lambda: s.doStep(0.0, 0.1)))
'''


def test_pythonfmu_070_honours_only_do_step_s_verdict(tmp_path):
    (tmp_path / "statusprobe.py").write_text(textwrap.dedent(STATUS_SLAVE))
    exe = Path(sys.executable).with_name("pythonfmu")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "pythonfmu"]
    subprocess.run(cmd + ["build", "-f", str(tmp_path / "statusprobe.py"), "-d", str(tmp_path)], check=True,
                   capture_output=True, timeout=120)
    r = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path / "statusprobe.fmu")], capture_output=True,
                       text=True, timeout=120)
    got = dict(line.split(" ", 1) for line in r.stdout.splitlines() if " " in line)
    assert got.get("setReal") == "ok", r
    assert got.get("exitInitializationMode") == "ok", r
    assert got.get("setFMUstate") == "ok", r
    assert "status 2" in got.get("doStep", ""), r  # fmi2Discard: the one non-OK status a slave can give safely


def test_the_master_stops_at_initialization_when_an_fmu_refuses_its_parameters(system_dir, tmp_path):
    """fmi2ExitInitializationMode returns fmi2Error (the FMU's binary; a stock pythonfmu
    slave cannot, above); the master stops there, before any step, naming the parameter."""
    from master.engine.execution import SimulationError
    from master.studies.runner import run_scenario

    with pytest.raises(SimulationError) as ei:
        run_scenario("case1", tmp_path / "run", fmu_dir=system_dir, stop_time=1.0, plots=False,
                     parameters={"ekf": {"D[2,2]": -5.0}})
    e = ei.value
    assert e.component == "ekf" and e.time == 0.0
    assert "fmi2ExitInitializationMode" in e.what and "D[2,2]" in e.what


def test_a_step_is_quiet_on_numpy_errors_and_restores_the_hosts_error_state():
    """doStep runs the model as under np.errstate(all="ignore") and leaves the caller's
    numpy error state as it found it, also when the model raises."""
    import warnings

    from fmus.mr_ekf.fmu import MrEkfFmu
    from tests.helpers import inprocess_adapter

    f, _ = inprocess_adapter(MrEkfFmu, "ekf")
    real_step = f.step_model
    seen = {}

    def noisy(t, h, inputs):
        seen["inside"] = np.geterr()
        np.array([1.0]) / np.array([0.0])  # divide by zero: a RuntimeWarning unless ignored
        np.sqrt(np.array([-1.0]))  # invalid
        return real_step(t, h, inputs)

    f.step_model = noisy
    with np.errstate(divide="raise", invalid="warn"):
        before = np.geterr()
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            assert f.do_step(0.0, 0.1)
        assert not [x for x in w if issubclass(x.category, RuntimeWarning)]
        assert set(seen["inside"].values()) == {"ignore"}
        assert np.geterr() == before

        def broken(t, h, inputs):
            raise ValueError("model defect")

        f.step_model = broken
        assert f.do_step(0.1, 0.1) is False  # refused, logged, never raised
        assert np.geterr() == before


def test_the_quiet_error_state_falls_back_to_np_errstate_without_numpys_context_variable(monkeypatch):
    """Where numpy keeps its error state elsewhere (numpy < 2, or a changed private layout),
    the adapter uses np.errstate itself, with the same effect."""
    import builtins

    from fmus.common import adapter

    real_import = builtins.__import__

    def no_private_ufunc_config(name, *a, **kw):
        if name == "numpy._core._ufunc_config":
            raise ImportError("simulated: no numpy._core._ufunc_config")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_private_ufunc_config)
    enter, leave = adapter._quiet_numpy()
    monkeypatch.setattr(builtins, "__import__", real_import)
    with np.errstate(divide="raise"):
        token = enter()
        try:
            assert isinstance(token, np.errstate)  # the public form, not the context variable's token
            assert set(np.geterr().values()) == {"ignore"}
            np.array([1.0]) / np.array([0.0])  # would raise under the caller's state
        finally:
            leave(token)
        assert np.geterr()["divide"] == "raise"
