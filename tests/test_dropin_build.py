"""What other FMI tools read from the built modelDescription, checked against the
FMUs' actual behaviour (master/system/build.py, fmus/common/adapter.py):

* ``<InitialUnknowns>`` carry true ``dependencies``: no inputs (an SSP tool
  otherwise builds one algebraic loop over the whole system at initialization),
  and parameters where they matter;
* ``canHandleVariableCommunicationStepSize`` is "false" for the sampled-data
  FMUs, and a round-off step (h <= 1e-9 Ts), as left by a host that adds up its
  steps, is a no-op with status OK.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from master.system import crosscheck

from .helpers import Fmu

NAMES = ["vessel_plant", "mr_ekf", "dtvsc", "dp_pid"]
SAMPLED = ["mr_ekf", "dtvsc", "dp_pid"]  # a fixed sample time Ts


def _fmu(fmu_dir, name) -> Path:
    p = Path(fmu_dir) / f"{name}.fmu"
    if not p.is_file():
        pytest.skip(f"{name} not built")
    return p


def _other_value(v):
    """A valid input value other than the start value (inside [min, max])."""
    if v.type == "Boolean":
        return not (v.start in (True, "true", 1))
    lo = -math.inf if v.min is None else float(v.min)
    hi = math.inf if v.max is None else float(v.max)
    x0 = float(v.start or 0)
    if v.type == "Integer":
        return int(x0 + 1) if x0 + 1 <= hi else int(x0 - 1)
    x = x0 + 0.37 * (1.0 + abs(x0))
    if x > hi:
        x = 0.5 * (x0 + hi) if hi > x0 else 0.5 * (x0 + lo)
    return x


def _outputs(f: Fmu):
    return {v.name: f.get(v.name) for v in f.md.modelVariables if v.causality == "output"}


@pytest.mark.parametrize("name", NAMES)
def test_initial_outputs_do_not_depend_on_inputs(fmu_dir, name):
    """Set every input to another valid value in initialization mode: no output
    after exitInitializationMode changes (so declaring no input dependency is true)."""
    fmu = _fmu(fmu_dir, name)
    with Fmu(fmu) as f:
        ref = _outputs(f)
    with Fmu(fmu, init=False) as f:
        ins = [v for v in f.md.modelVariables if v.causality == "input"]
        assert ins
        for v in ins:
            x = _other_value(v)
            assert x != v.start, v.name
            f.set(v.name, x)
        f.fmu.exitInitializationMode()
        got = _outputs(f)
        assert not [m for m in f.messages if "refused" in m], f.messages
    assert got == ref


def _structure(fmu: Path):
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    return root, {i + 1: sv for i, sv in enumerate(svs)}


@pytest.mark.parametrize("name", NAMES)
def test_initial_unknowns_declare_dependencies_on_parameters_only(fmu_dir, name):
    root, by_index = _structure(_fmu(fmu_dir, name))
    unknowns = root.find("ModelStructure/InitialUnknowns").findall("Unknown")
    outputs = {i for i, sv in by_index.items() if sv.get("causality") == "output"}
    assert {int(u.get("index")) for u in unknowns} == outputs
    for u in unknowns:
        deps = u.get("dependencies")
        assert deps is not None, f"{by_index[int(u.get('index'))].get('name')}: no dependencies attribute"
        for d in deps.split():
            assert by_index[int(d)].get("causality") == "parameter", by_index[int(d)].get("name")


def _initial_deps(fmu: Path) -> dict[str, set[str]]:
    root, by_index = _structure(fmu)
    return {by_index[int(u.get("index"))].get("name"): {by_index[int(d)].get("name") for d in u.get("dependencies").split()}
            for u in root.find("ModelStructure/InitialUnknowns").findall("Unknown")}


def test_initial_dependencies_follow_the_physics(fmu_dir):
    """The plant starts at eta0, nu0 (its low-frequency position depends on eta0 and
    nothing else); a controller starts with thruster i at its parking angle alpha0_i
    and no thrust; the filter's first estimate is its eta0. Also through FMI: moving
    eta0.n moves the plant's initial eta_lf.n by exactly that much."""
    plant = _initial_deps(_fmu(fmu_dir, "vessel_plant"))
    assert plant["eta_lf.n"] == {"eta0.n"} and plant["nu.r"] == {"nu0.r"}
    assert plant["pos.count"] == set() and plant["thrust[1]"] == set()
    for ctrl in ("dtvsc", "dp_pid"):
        c = _initial_deps(_fmu(fmu_dir, ctrl))
        for i in range(1, 7):
            assert c[f"alpha_cmd[{i}]"] == {f"thruster[{i}].alpha0"}, (ctrl, i)
            assert c[f"thrust_cmd[{i}]"] == set()
    ekf = _initial_deps(_fmu(fmu_dir, "mr_ekf"))
    assert ekf["eta_hat.e"] == {"eta0.e"} and ekf["innov.n"] == set()
    with Fmu(_fmu(fmu_dir, "vessel_plant"), params={"eta0.n": 1.25}) as f:
        assert f.get("eta_lf.n") == 1.25
    with Fmu(_fmu(fmu_dir, "dtvsc"), params={"n_thrusters": 6, "thruster[5].alpha0": 0.5}) as f:
        assert f.get("alpha_cmd[5]") == 0.5


# ---------------------------------------------------------------------------
# canHandleVariableCommunicationStepSize and the round-off step
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_variable_step_flag_is_declared_truthfully(fmu_dir, name):
    md = read_model_description(str(_fmu(fmu_dir, name)))
    assert md.coSimulation.canHandleVariableCommunicationStepSize == (name not in SAMPLED)
    if name in SAMPLED:  # and indeed: a step of 1.5 Ts is refused
        with Fmu(_fmu(fmu_dir, name)) as f:
            with pytest.raises(FMICallException):
                f.step(1.5 * float(md.defaultExperiment.stepSize))


def _drive(fmu: Path, times, steps, k_extra=None):
    """Run with the cross-check excitation (master/system/crosscheck.py) at the
    communication points ``times`` with steps ``steps``; return the outputs after
    each step. The input row is the one of the nearest tick."""
    names, _types, rows, h = crosscheck.input_table(fmu, 10.0)
    out = []
    with Fmu(fmu) as f:
        for t, dt in zip(times, steps):
            k = min(int(round(t / h)), len(rows) - 1)
            for n, x in zip(names, rows[k][1:]):
                f.set(n, x)
            f.t = t
            f.step(dt)
            out.append(_outputs(f))
    return out


@pytest.mark.parametrize("name", SAMPLED)
def test_a_summed_time_grid_with_a_round_off_last_step_runs_clean(fmu_dir, name):
    """A host that adds up its steps (t += h) to stop time 10 s ends with a step of
    2e-14 s. That step returns OK and changes nothing: the run equals the
    integer-tick run, and a further step equals that run's next step."""
    fmu = _fmu(fmu_dir, name)
    h = float(read_model_description(str(fmu)).defaultExperiment.stepSize)
    stop = 10.0
    times, steps, t = [], [], 0.0
    while t < stop:
        dt = min(h, stop - t)
        times.append(t)
        steps.append(dt)
        t += dt
    assert 0 < steps[-1] <= 1e-9 * h, f"this grid has no round-off step ({steps[-1]!r})"
    n = len(steps) - 1  # whole steps
    ticks = [k * h for k in range(n + 1)]
    summed = _drive(fmu, times + [t], steps + [h])  # ... and one more whole step
    exact = _drive(fmu, ticks, [h] * (n + 1))
    assert summed[:n] == exact[:n]
    assert summed[n] == summed[n - 1]  # the round-off step changed no output
    assert summed[n + 1] == exact[n]  # nor the state


@pytest.mark.parametrize("name", SAMPLED)
def test_a_small_but_not_round_off_step_is_still_refused(fmu_dir, name):
    fmu = _fmu(fmu_dir, name)
    h = float(read_model_description(str(fmu)).defaultExperiment.stepSize)
    with Fmu(fmu) as f:
        with pytest.raises(FMICallException):
            f.step(1e-6 * h)
        assert any("Ts" in m for m in f.messages), f.messages


def _import_bundle(root: Path, modules: list[str], extra: str = "") -> str:
    """Import bundled modules from an extracted FMU's resources in a fresh interpreter that
    writes no caches of its own, with -v (which names every cache file it loads code from)."""
    import os
    import subprocess
    import sys

    code = f"import sys; sys.path.insert(0, {str(root / 'resources')!r})\n" + "".join(
        f"import {m}\n" for m in modules) + extra
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run([sys.executable, "-v", "-c", code], capture_output=True, text=True, env=env, check=True)
    return out.stderr + out.stdout


@pytest.mark.parametrize("name", ["vessel_plant", "mr_ekf", "dtvsc"])
def test_bundled_modules_load_from_their_hash_checked_bytecode_wherever_extracted(fmu_dir, name, tmp_path):
    """Every load extracts an FMU into a new folder; the bundled checked-hash caches (PEP 552)
    are used there (not compiled again), and an edited source is compiled, never shadowed."""
    fmu = _fmu(fmu_dir, name)
    root = tmp_path / "x"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(root)
        names = z.namelist()
    pkg = next(n.split("/")[1] for n in names if n.startswith("resources/dpcosim_") and n.count("/") >= 2)
    sources = [n for n in names if n.startswith(f"resources/{pkg}/") and n.endswith(".py")
               and not n.endswith(f"{pkg}/__init__.py")]
    assert sources and all(f"{Path(n).parent}/__pycache__/{Path(n).stem}." in "".join(names) for n in sources)
    adapter = f"{pkg}.common.adapter"
    log = _import_bundle(root, [adapter])
    cached = [ln for ln in log.splitlines() if "code object from" in ln and pkg in ln]
    assert any("adapter.cpython" in ln for ln in cached), log[-2000:]
    # an edited source: its cache no longer matches, the source is what runs
    src = root / "resources" / pkg / "common" / "adapter.py"
    src.write_text(src.read_text() + "\nEDITED_AFTER_BUILD = 42\n")
    log = _import_bundle(root, [adapter], f"print('edited', {adapter}.EDITED_AFTER_BUILD)\n")
    assert "edited 42" in log
