"""Bad input through FMI, for every FMU of the checkout.

Driven by each FMU's own modelDescription, so a new input or parameter is
covered without editing this file. Every case must give a non-OK FMI status
(Discard for a bad input or step; a configuration refused at exitInitializationMode
returns fmi2Error there, is logged with status Error, and every doStep then returns
fmi2Error, see fmus/common/adapter.py), a log line naming the variable or the call, and
leave the host process alive with a fresh instance working afterwards.
"""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from master.system import build
from tests.helpers import PRODUCT_FMUS, Fmu

NAMES = list(PRODUCT_FMUS)
H = 0.1


def _path(fmu_dir, name):
    return fmu_dir / f"{name}.fmu"


def _step_size(fmu):
    return fmu.md.defaultExperiment.stepSize and float(fmu.md.defaultExperiment.stepSize) or H


def _fresh_instance_works(fmu_dir, name):
    with Fmu(_path(fmu_dir, name), instance="fresh") as f:
        h = _step_size(f)
        for _ in range(3):
            f.step(h)
        outs = [v.name for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
        assert all(math.isfinite(f.get(o)) for o in outs)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
def test_non_finite_real_inputs_are_refused_and_named(fmu_dir, name, bad):
    with Fmu(_path(fmu_dir, name)) as f:
        h = _step_size(f)
        inputs = [v for v in f.md.modelVariables if v.causality == "input" and v.type == "Real"]
        assert inputs, f"{name} has no Real inputs"
        for v in inputs:
            f.messages.clear()
            f.set(v.name, bad)
            with pytest.raises(FMICallException) as ei:
                f.step(h)
            assert "status 2" in str(ei.value) or "discard" in str(ei.value).lower()
            assert any(v.name in m for m in f.messages), (v.name, f.messages)
            # restoring a valid value makes the instance usable again
            f.set(v.name, float(v.start) if v.start is not None else 0.0)
            f.step(h)
    _fresh_instance_works(fmu_dir, name)


@pytest.mark.parametrize("name", NAMES)
def test_out_of_range_parameters_are_refused_at_initialization(fmu_dir, name):
    with Fmu(_path(fmu_dir, name), init=False) as probe:
        params = [v for v in probe.md.modelVariables
                  if v.causality == "parameter" and v.type in ("Real", "Integer") and (v.min is not None or v.max is not None)]
    assert params, f"{name}: no parameter declares a range"
    for v in params:
        value = (float(v.min) - 1.0) if v.min is not None else (float(v.max) + 1.0)
        if v.type == "Integer":
            value = int(value)
        f = Fmu(_path(fmu_dir, name), init=False, instance=f"bad_{v.name}")
        try:
            f.set(v.name, value)
            with pytest.raises(FMICallException, match="status 3"):  # fmi2Error (the FMU's binary)
                f.fmu.exitInitializationMode()
            assert any(v.name in m and "refused" in m for m in f.messages), (v.name, f.messages)
            with pytest.raises(FMICallException):
                f.step(_step_size(f))
            assert any(v.name in m and "doStep" in m for m in f.messages), (v.name, f.messages)
        finally:
            f.close()
    _fresh_instance_works(fmu_dir, name)


@pytest.mark.parametrize("name", NAMES)
def test_non_finite_parameter_is_refused(fmu_dir, name):
    with Fmu(_path(fmu_dir, name), init=False) as probe:
        v = next(v for v in probe.md.modelVariables if v.causality == "parameter" and v.type == "Real")
    f = Fmu(_path(fmu_dir, name), init=False)
    try:
        f.set(v.name, float("nan"))
        with pytest.raises(FMICallException, match="status 3"):
            f.fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            f.step(_step_size(f))
        assert any(v.name in m for m in f.messages)
    finally:
        f.close()


@pytest.mark.parametrize("name", NAMES)
def test_dostep_before_initialization_is_refused(fmu_dir, name):
    f = Fmu(_path(fmu_dir, name), init=False)
    try:
        with pytest.raises(FMICallException):
            f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        assert any("exitInitializationMode" in m for m in f.messages), f.messages
        f.fmu.exitInitializationMode()
        f.step(_step_size(f))  # and it works once initialized
    finally:
        f.close()


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("h", [0.0, -0.1, float("nan")], ids=["zero", "negative", "nan"])
def test_bad_step_size_is_refused(fmu_dir, name, h):
    with Fmu(_path(fmu_dir, name)) as f:
        with pytest.raises(FMICallException):
            f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        assert any("communication step" in m for m in f.messages), f.messages
        f.step(_step_size(f))


@pytest.mark.parametrize("name", NAMES)
def test_step_that_does_not_continue_is_refused(fmu_dir, name):
    with Fmu(_path(fmu_dir, name)) as f:
        h = _step_size(f)
        f.step(h)
        with pytest.raises(FMICallException):
            f.fmu.doStep(currentCommunicationPoint=f.t + 5 * h, communicationStepSize=h)
        assert any("does not continue" in m for m in f.messages), f.messages
        f.step(h)  # the right time still works


@pytest.mark.parametrize("name", NAMES)
def test_terminate_reinstantiate_and_reset(fmu_dir, name):
    path = _path(fmu_dir, name)

    def run(f, n=5):
        h = _step_size(f)
        for _ in range(n):
            f.step(h)
        return [f.get(v.name) for v in f.md.modelVariables if v.causality == "output"]

    with Fmu(path, instance="a") as a:
        ref = run(a)
    with Fmu(path, instance="b") as b:  # re-instantiated after terminate/free
        assert run(b) == ref
        b.fmu.reset()
        b.fmu.setupExperiment(startTime=0.0)
        b.fmu.enterInitializationMode()
        b.fmu.exitInitializationMode()
        b.t = 0.0
        assert run(b) == ref  # reset returns to the initial state exactly


_UNLOAD_LOOP = r"""
import shutil, sys
from tests.helpers import Fmu
for k in range(8):
    f = Fmu(sys.argv[1], init=False, instance=f"u{k}")
    out = next(v.name for v in f.md.modelVariables if v.causality == "output")
    f.set(out, 1.0)  # an output cannot be set: the FMU logs an error
    f.fmu.exitInitializationMode()
    f.fmu.terminate()
    f.fmu.freeInstance()  # fmpy: fmi2FreeInstance *and* dlclose of the binary
    shutil.rmtree(f.dir)
print("survived")
"""


@pytest.mark.parametrize("name", NAMES)
def test_logging_then_unloading_the_library_does_not_corrupt_the_host(fmu_dir, name):
    """Regression: with pythonfmu 0.7.0, log + freeInstance + dlclose corrupted
    the heap (about half of such runs segfaulted); the adapter now pins the
    binary with RTLD_NODELETE. Run in a child process so a regression cannot
    take the test session down."""
    import subprocess
    import sys
    from pathlib import Path

    for _ in range(2):
        r = subprocess.run([sys.executable, "-c", _UNLOAD_LOOP, str(_path(fmu_dir, name))],
                           capture_output=True, text=True, timeout=300,
                           cwd=str(Path(__file__).resolve().parent.parent))
        assert r.returncode == 0 and "survived" in r.stdout, (r.returncode, r.stderr[-2000:])
