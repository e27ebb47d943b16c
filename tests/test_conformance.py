"""FMI 2.0 conformance of every FMU of this checkout.

Each test runs per built FMU (the session fixture ``fmu_dir`` builds all that
exist). Independent expectations: fmpy's validator; the FMI 2.0 standard's rules
for <ModelStructure>, units and capability flags; and behaviour measured
through the FMI API (no direct feedthrough where none is declared; state
round trips reproduce a run bit for bit; instances do not share state).
"""
from __future__ import annotations

import math
import tomllib
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy.validation import validate_fmu

import pythonfmu
from master.system import build
from master.system.crosscheck import PROFILES

from .helpers import PRODUCT_FMUS, Fmu

REPO = Path(__file__).resolve().parent.parent
NAMES = list(PRODUCT_FMUS)


def _fmu(fmu_dir, name) -> Path:
    p = Path(fmu_dir) / f"{name}.fmu"
    assert p.is_file(), f"{name}.fmu was not built (the fmu_dir fixture builds every FMU of the checkout)"
    return p


def _md(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _inputs(f: Fmu, name: str, t: float) -> None:
    for k, v in PROFILES[name](t).items():
        if k in f.vars:
            f.set(k, v)


def _outputs(f: Fmu) -> list:
    return [f.get(n) for n, v in f.vars.items() if v.causality == "output"]


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_finds_no_problems(fmu_dir, name):
    assert validate_fmu(str(_fmu(fmu_dir, name))) == []


@pytest.mark.parametrize("name", NAMES)
def test_every_variable_has_unit_and_description(fmu_dir, name):
    root = _md(_fmu(fmu_dir, name))
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    # "1" is declared dimensionless: a BaseUnit with no exponent
    if "1" in units:
        assert dict(units["1"].find("BaseUnit").attrib) == {}
    for sv in root.iter("ScalarVariable"):
        nm = sv.get("name")
        assert (sv.get("description") or "").strip(), f"{nm} has no description"
        t = next(iter(sv))
        if t.tag == "Real":
            assert t.get("unit") in units, f"{nm}: unit {t.get('unit')!r} not in <UnitDefinitions>"
        else:
            assert t.tag in ("Integer", "Boolean"), f"{nm}: unexpected type {t.tag}"


@pytest.mark.parametrize("name", NAMES)
def test_model_structure_experiment_and_flags(fmu_dir, name):
    root = _md(_fmu(fmu_dir, name))
    svs = list(root.iter("ScalarVariable"))
    idx = {i + 1: sv for i, sv in enumerate(svs)}
    outs = {i for i, sv in idx.items() if sv.get("causality") == "output"}
    ins = {i for i, sv in idx.items() if sv.get("causality") == "input"}
    ms = root.find("ModelStructure")
    listed = [int(u.get("index")) for u in ms.find("Outputs")]
    assert sorted(listed) == sorted(outs) and len(listed) == len(set(listed))
    for u in ms.find("Outputs"):
        assert "dependencies" in u.attrib, "every output states its dependencies (empty = no feedthrough)"
        assert {int(d) for d in u.get("dependencies").split()} <= ins
    # FMI 2.0 §2.2.8: InitialUnknowns = outputs with initial approx/calculated (+ calculated parameters)
    need = {i for i in outs if idx[i].get("initial") in ("approx", "calculated")}
    need |= {i for i, sv in idx.items() if sv.get("causality") == "calculatedParameter"}
    got = [int(u.get("index")) for u in ms.find("InitialUnknowns")] if ms.find("InitialUnknowns") is not None else []
    assert sorted(got) == sorted(need)
    de = root.find("DefaultExperiment")
    assert de is not None and float(de.get("stepSize")) > 0 and float(de.get("stopTime")) > float(de.get("startTime"))
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"
    assert cs.get("needsExecutionTool") == "false"
    assert cs.get("providesDirectionalDerivative") == "false"  # not implemented: must not be claimed
    assert cs.get("canBeInstantiatedOnlyOncePerProcess") == "false"
    # generationTool records the pinned pythonfmu runtime
    pin = [d for d in tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
           if d.startswith("pythonfmu")]
    assert pin == [f"pythonfmu=={pythonfmu.__version__}"]
    assert f"PythonFMU {pythonfmu.__version__}" in root.get("generationTool")


@pytest.mark.parametrize("name", NAMES)
def test_no_direct_feedthrough_where_none_is_declared(fmu_dir, name):
    """An output without dependencies must not change when an input changes
    without a doStep (FMI 2.0 §2.2.8): measured through the API."""
    path = _fmu(fmu_dir, name)
    root = _md(path)
    svs = list(root.iter("ScalarVariable"))
    nofeed = {svs[int(u.get("index")) - 1].get("name") for u in root.find("ModelStructure").find("Outputs")
              if not u.get("dependencies")}
    with Fmu(path) as f:
        _inputs(f, name, 0.0)
        f.step(float(root.find("DefaultExperiment").get("stepSize")))
        before = {n: f.get(n) for n in nofeed}
        for n, v in f.vars.items():
            if v.causality != "input":
                continue
            if v.type == "Real":
                lo = float(v.min) if v.min is not None else -math.inf
                hi = float(v.max) if v.max is not None else math.inf
                f.set(n, min(max(0.37, lo), hi))
            elif v.type == "Integer":
                f.set(n, 3)
            else:
                f.set(n, True)
        after = {n: f.get(n) for n in nofeed}
    assert after == before


def _run(f: Fmu, name: str, h: float, k0: int, n: int) -> list:
    out = []
    for k in range(k0, k0 + n):
        _inputs(f, name, k * h)
        f.step(h)
        out.append(_outputs(f))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_state_get_set_and_serialize_round_trips_are_bit_identical(fmu_dir, name):
    path = _fmu(fmu_dir, name)
    h = float(_md(path).find("DefaultExperiment").get("stepSize"))
    with Fmu(path, instance="a") as f:
        _run(f, name, h, 0, 30)
        t_saved = f.t
        st = f.fmu.getFMUstate()
        ser = f.fmu.serializeFMUstate(st)
        ref = _run(f, name, h, 30, 40)
        # get/set: rewind and re-run
        f.fmu.setFMUstate(st)
        f.t = t_saved
        again = _run(f, name, h, 30, 40)
        f.fmu.freeFMUstate(st)
    assert again == ref  # exact equality of every output, every step
    assert any(r != ref[0] for r in ref[1:]), "the run must actually evolve, or the test proves nothing"
    # serialize/deserialize into a fresh instance
    with Fmu(path, instance="b") as g:
        st2 = g.fmu.deSerializeFMUstate(ser)
        g.fmu.setFMUstate(st2)
        g.t = t_saved
        restored = _run(g, name, h, 30, 40)
        g.fmu.freeFMUstate(st2)
    assert restored == ref


@pytest.mark.parametrize("name", NAMES)
def test_several_instances_in_one_process_are_independent(fmu_dir, name):
    path = _fmu(fmu_dir, name)
    h = float(_md(path).find("DefaultExperiment").get("stepSize"))
    with Fmu(path, instance="solo") as s:
        solo = _run(s, name, h, 0, 25)
    insts = [Fmu(path, instance=f"i{k}") for k in range(3)]
    try:
        runs = [[], [], []]
        for k in range(25):
            for j, f in enumerate(insts):
                if j == 1:  # a different excitation: inputs at their start values
                    f.step(h)
                    runs[j].append(_outputs(f))
                else:
                    _inputs(f, name, k * h)
                    f.step(h)
                    runs[j].append(_outputs(f))
    finally:
        for f in insts:
            f.close()
    assert runs[0] == solo and runs[2] == solo
    assert runs[1] != solo
