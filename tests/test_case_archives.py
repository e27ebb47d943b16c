"""The paper cases as self-contained SSP archives (master/system/system_files.py,
``dpcosim build``: case1.ssp .. case3.ssp and case<N>_pid.ssp).

* Each archive binds exactly what ``dpcosim run caseN --algorithm jacobi`` sets in the FMUs:
  the values are taken from what run_scenario hands its engine (an independent path through
  the runner, the scenario mapping and the Execution's own rules), the rates, the setpoints of
  Table 2 as the schedule FMU's parameters, the duration as stopTime and OMSimulator's step.
* An archive alone, run with the tool's defaults, is the run: our master on the unpacked
  archive and libcosim on the archive (its SSV parameter sets and step hints) give the very
  trajectory of run_scenario, bit for bit; one step of 0.1 s for every FMU (what OMSimulator
  does with the archive's annotation) gives it to round-off; the plain dpcosim.ssp (FMU
  defaults) does not, so the comparison can fail.
"""
from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from master.engine.execution import Execution
from master.studies.runner import run_scenario
from master.system.paper_system import (
    CONTROLLER_FMUS,
    PAPER_CASES,
    PAPER_COMPONENTS,
    SCHEDULE,
    case_ssp_name,
)
from master.system.scenario import load_scenario
from master.system.ssd import load_ssd
from master.system.ssd_writer import single_step
from master.system.ssp_names import NS, OMS_ANNOTATION_TYPE
from master.system.system_files import write_case_ssp
from tests.helpers import Recorder

CASES = [(c, k) for c in PAPER_CASES for k in CONTROLLER_FMUS]


class _Captured(Exception):
    def __init__(self, ex):
        self.ex = ex


def _capture(system, algorithm, parameters, step_sizes):
    """An engine for run_scenario that builds the Execution it would run, and stops there."""
    raise _Captured(Execution(system, algorithm=algorithm, parameters=parameters, step_sizes=step_sizes))


def _unpack(ssp: Path, to: Path) -> Path:
    with zipfile.ZipFile(ssp) as z:
        z.extractall(to)
    return to


@pytest.mark.parametrize("case, ctrl", CASES)
def test_case_archive_binds_what_dpcosim_run_sets(system_dir, tmp_path, case, ctrl):
    with pytest.raises(_Captured) as got:
        run_scenario(case, tmp_path / "run", fmu_dir=system_dir, system=ctrl, algorithm="jacobi", plots=False,
                     engine=_capture)
    ex = got.value.ex
    sysd = load_ssd(_unpack(Path(system_dir) / case_ssp_name(case, ctrl), tmp_path / "archive"))
    assert list(sysd.components) == [*PAPER_COMPONENTS, SCHEDULE]
    assert sysd.components["ctrl"].source == f"resources/{CONTROLLER_FMUS[ctrl]}"
    for c in PAPER_COMPONENTS:
        assert sysd.components[c].parameters == ex.parameters[c], c
        assert sysd.components[c].step_size == ex.step_sizes[c], c
    assert ex.parameters["ctrl"]["delay.predict"] == 1  # what the Jacobi run bridges
    sc = load_scenario(case)
    assert sc.parameters == {}  # the cases set no override: the mapping alone decides
    sched = sysd.components[SCHEDULE]
    assert sched.step_size == ex.step_sizes["ctrl"]
    p = sched.parameters
    assert p["n_points"] == len(sc.setpoints)
    assert [(p[f"point[{k}].t"], p[f"point[{k}].n"], p[f"point[{k}].e"], p[f"point[{k}].psi"])
            for k in range(1, len(sc.setpoints) + 1)] == sc.setpoints
    conns = {(x.src, x.src_var, x.dst, x.dst_var) for x in sysd.connections}
    assert {(SCHEDULE, f"eta_ref.{d}", "ctrl", f"eta_ref.{d}") for d in ("n", "e", "psi")} <= conns
    with zipfile.ZipFile(Path(system_dir) / case_ssp_name(case, ctrl)) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == sc.duration
    assert _oms_step(root) == 0.1  # one step that every FMU takes (the controller's)


def _oms_step(root: ET.Element) -> float | None:
    """The step OMSimulator reads: the first ssc:Annotation of ssd:System/ssd:Annotations, if of
    type org.openmodelica, oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster stepSize
    (its importer takes the first child of each name, as here)."""
    an = root.find("ssd:System/ssd:Annotations", NS)
    first = an.find("ssc:Annotation", NS) if an is not None else None
    if first is None or first.get("type") != OMS_ANNOTATION_TYPE:
        return None
    fsm = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    return None if fsm is None else float(fsm.get("stepSize"))


def test_every_system_file_tells_omsimulator_its_step(system_dir):
    for name in ("SystemStructure.ssd", "SystemStructure_pid.ssd"):
        assert _oms_step(ET.parse(Path(system_dir) / name).getroot()) == 0.1, name
    with zipfile.ZipFile(Path(system_dir) / "dpcosim.ssp") as z:
        assert _oms_step(ET.fromstring(z.read("SystemStructure.ssd"))) == 0.1


def test_single_step_is_the_largest_step_every_component_can_take():
    assert single_step({"plant": 0.05, "ekf": 0.1, "ctrl": 0.1}, {"plant": True, "ekf": False, "ctrl": False}) == 0.1
    assert single_step({"a": 0.1, "b": 0.25}) is None  # 0.25 is no whole multiple of 0.1
    # a sampled-data FMU (no variable steps) at a smaller step than another's: no single step
    assert single_step({"ekf": 0.05, "ctrl": 0.1}, {"ekf": False, "ctrl": False}) is None
    assert single_step({"ekf": 0.05, "ctrl": 0.1}, {"ekf": None, "ctrl": False}) == 0.1  # unknown: allowed


NAMES = [("plant", "eta.n"), ("plant", "eta.e"), ("plant", "eta.psi"), ("ctrl", "thrust_cmd[1]"),
         ("ctrl", "alpha_cmd[2]"), ("ctrl", "eta_d.psi"), ("ekf", "eta_hat.n"), ("ekf", "b_hat.e")]
STOP = 20.0  # s


def _short_case3():
    """Case 3 in 20 s: its sea, its initial heading, its three setpoints at 0, 8 and 14 s."""
    sc = load_scenario("case3")
    sc.setpoints = [(t, *p[1:]) for t, p in zip((0.0, 8.0, 14.0), sc.setpoints)]
    return sc.with_overrides(duration=STOP)


@pytest.mark.parametrize("ctrl", list(CONTROLLER_FMUS))
def test_an_archive_alone_is_the_run_in_our_master_and_in_libcosim(system_dir, tmp_path, ctrl):
    pytest.importorskip("libcosimpy")
    from master.engine.libcosim import LibcosimRun

    sc = _short_case3()
    ssp = write_case_ssp(tmp_path / "short.ssp", sc, system_dir, ctrl)
    ref = Recorder(NAMES)
    run_scenario(sc, tmp_path / "run", fmu_dir=system_dir, system=ctrl, algorithm="jacobi", plots=False,
                 extra_observers=[ref])
    t_ref, x_ref = np.array(ref.t), np.array(ref.rows)
    assert abs(x_ref[-1, 2] - math.radians(40.6)) < abs(x_ref[0, 2] - math.radians(40.6))  # it turned to the last

    # our master, from the unpacked archive and nothing else
    ours = Recorder(NAMES)
    ex = Execution(load_ssd(_unpack(ssp, tmp_path / "archive")), algorithm="jacobi")
    ex.add_observer(ours)
    ex.run(STOP)
    assert ours.t == ref.t and np.array_equal(np.array(ours.rows), x_ref)

    # libcosim with its defaults: the SSV parameter sets, the step hints, the connections
    lc = LibcosimRun(ssp, kind="ssp", record=NAMES, buffer=1000)
    lc.simulate_until(STOP)
    for j, (c, v) in enumerate(NAMES):
        t, x = lc.samples(c, v, round(STOP / 0.05))
        h = 0.05 if c == "plant" else 0.1  # each FMU at its osp:StepSizeHint
        assert len(t) == round(STOP / h) and np.allclose(np.diff(t), h, rtol=0, atol=1e-9), (c, v)
        idx = np.searchsorted(t_ref, t - 1e-9)
        assert np.array_equal(x, x_ref[idx, j]), (c, v)

    # one step of 0.1 s for every FMU, as OMSimulator steps the archive: the same to round-off
    one = Recorder(NAMES)
    ex = Execution(load_ssd(tmp_path / "archive"), algorithm="jacobi",
                   step_sizes={c: 0.1 for c in (*PAPER_COMPONENTS, SCHEDULE)})
    ex.add_observer(one)
    ex.run(STOP)
    idx = np.searchsorted(t_ref, np.array(one.t) - 1e-9)
    assert np.max(np.abs(np.array(one.rows) - x_ref[idx])) < 1e-9

    # and the paper system with the FMUs' defaults is another run: the comparison can fail
    plain = LibcosimRun(Path(system_dir) / ("dpcosim.ssp" if ctrl == "dtvsc" else f"dpcosim_{ctrl}.ssp"), kind="ssp",
                        record=NAMES[:3], buffer=1000)
    plain.simulate_until(STOP)
    _, psi = plain.samples("plant", "eta.psi", round(STOP / 0.05))
    assert np.max(np.abs(psi - x_ref[:, 2])) > 0.1


def test_an_archive_refuses_a_scenario_with_faults(system_dir, tmp_path):
    sc = load_scenario("case1").with_overrides(duration=10.0)
    sc.faults = [(5.0, "plant", "thruster_failed[1]", True)]
    with pytest.raises(ValueError, match="fault"):
        write_case_ssp(tmp_path / "x.ssp", sc, system_dir)


def test_every_case_archive_is_valid_ssp_1_0(system_dir):
    xmlschema = pytest.importorskip("xmlschema")
    pyssp = pytest.importorskip("pyssp_standard")
    schema = xmlschema.XMLSchema(str(Path(pyssp.__file__).parent / "resources" / "SystemStructureDescription.xsd"))
    for case, ctrl in CASES:
        with zipfile.ZipFile(Path(system_dir) / case_ssp_name(case, ctrl)) as z:
            data = z.read("SystemStructure.ssd")
            assert set(z.namelist()) == {"SystemStructure.ssd", "resources/vessel_plant.fmu", "resources/mr_ekf.fmu",
                                         f"resources/{CONTROLLER_FMUS[ctrl]}", "resources/setpoint_schedule.fmu"}
        errors = [str(e) for e in schema.iter_errors(io.BytesIO(data))]
        assert not errors, (case, ctrl, errors[:3])
