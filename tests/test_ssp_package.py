"""SSP packaging written by ``dpcosim build`` (master/system/ssd_writer.py): every
``.ssd`` is valid against the SSP 1.0 XML schema (as shipped by pyssp-standard)
and has a DefaultExperiment stopTime; ``dpcosim.ssp`` and ``dpcosim_pid.ssp``
are SSP archives (SystemStructure.ssd at the root, the FMUs under resources/)
that libcosim runs exactly like the loose ``.ssd``, packed or unpacked."""
from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from master.system.paper_system import PAPER_COMPONENTS
from master.system.ssd_writer import write_ssd, write_ssp
from master.system.ssp_names import NS

SSP_FILES = {"dpcosim.ssp": "dtvsc.fmu", "dpcosim_pid.ssp": "dp_pid.fmu"}


@pytest.fixture(scope="module")
def ssd_schema():
    xmlschema = pytest.importorskip("xmlschema")
    pyssp = pytest.importorskip("pyssp_standard", reason="pyssp-standard (test extra) ships the SSP 1.0 schema")
    xsd = Path(pyssp.__file__).parent / "resources" / "SystemStructureDescription.xsd"
    schema = xmlschema.XMLSchema(str(xsd))
    assert schema.target_namespace == NS["ssd"]  # the SSP 1.0 namespace our files use
    return schema


def _all_ssd(system_dir: Path, tmp_path: Path) -> dict[str, bytes]:
    docs = {p.name: p.read_bytes() for p in sorted(Path(system_dir).glob("*.ssd"))}
    for ssp in SSP_FILES:
        with zipfile.ZipFile(Path(system_dir) / ssp) as z:
            docs[f"{ssp}!SystemStructure.ssd"] = z.read("SystemStructure.ssd")
    # and the writer's other branches: inline parameter values, explicit stop time
    p = write_ssd(tmp_path / "params.ssd", {c: str(Path(system_dir) / f) for c, f in PAPER_COMPONENTS.items()},
                  parameters={"plant": {"seed": 7, "nonlinear": False, "eta0.n": 0.5}}, stop_time=60.0)
    docs["params.ssd"] = p.read_bytes()
    from master.hil.roles import write_role_ssd  # a HIL role's system (plant alone)

    docs["role.ssd"] = write_role_ssd(tmp_path / "role.ssd", {"plant": Path(system_dir) / "vessel_plant.fmu"}).read_bytes()
    return docs


def test_every_ssd_is_valid_ssp_1_0(system_dir, tmp_path, ssd_schema):
    docs = _all_ssd(system_dir, tmp_path)
    assert {"SystemStructure.ssd", "SystemStructure_pid.ssd"} <= set(docs)
    for name, data in docs.items():
        errors = [str(e) for e in ssd_schema.iter_errors(io.BytesIO(data))]
        assert not errors, f"{name}: {errors[:3]}"
        de = ET.fromstring(data).find("ssd:DefaultExperiment", NS)
        assert float(de.get("stopTime")) > float(de.get("startTime")), name


def test_the_schema_check_can_fail(ssd_schema, system_dir):
    """A .ssd without its required version attribute is refused by the same check."""
    root = ET.fromstring((Path(system_dir) / "SystemStructure.ssd").read_bytes())
    del root.attrib["version"]
    assert list(ssd_schema.iter_errors(io.BytesIO(ET.tostring(root))))


@pytest.mark.parametrize("ssp, ctrl_fmu", list(SSP_FILES.items()))
def test_ssp_archive_layout(system_dir, ssp, ctrl_fmu):
    with zipfile.ZipFile(Path(system_dir) / ssp) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        sources = {c.get("name"): c.get("source") for c in root.iter(f"{{{NS['ssd']}}}Component")}
        assert sources == {"plant": "resources/vessel_plant.fmu", "ekf": "resources/mr_ekf.fmu",
                           "ctrl": f"resources/{ctrl_fmu}"}
        assert names == {"SystemStructure.ssd", *sources.values()}
        for src in sources.values():  # the very FMUs the build made
            assert z.read(src) == (Path(system_dir) / Path(src).name).read_bytes()
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == 2000.0  # paper Case 1, Table 2


def test_write_ssd_refuses_a_bad_stop_time(tmp_path):
    with pytest.raises(ValueError, match="stop_time"):
        write_ssd(tmp_path / "x.ssd", {"a": "a.fmu"}, [], stop_time=0.0)


def test_libcosim_runs_the_ssp_archive_and_its_unpacked_folder_like_the_ssd(system_dir, tmp_path):
    """libcosim (a second engine) loads dpcosim.ssp, and the same archive
    unpacked; both give exactly the trajectories of the loose SystemStructure.ssd."""
    pytest.importorskip("libcosimpy")
    from master.engine.libcosim import LibcosimRun

    unpacked = tmp_path / "dpcosim"
    with zipfile.ZipFile(Path(system_dir) / "dpcosim.ssp") as z:
        z.extractall(unpacked)
    names = [("plant", "eta.n"), ("plant", "nu.u"), ("ekf", "eta_hat.n"), ("ctrl", "thrust_cmd[1]")]
    stop, n = 2.0, 40  # base step 0.05 s
    runs = {}
    for label, config in (("ssd", Path(system_dir) / "SystemStructure.ssd"), ("ssp", Path(system_dir) / "dpcosim.ssp"),
                          ("folder", unpacked)):
        run = LibcosimRun(config, kind="ssp", record=names, buffer=64)
        run.initial_value("plant", "eta0.n", 0.3)  # start off the setpoint, so the loop acts
        run.simulate_until(stop)
        runs[label] = [run.samples(c, v, n)[1] for c, v in names]
    assert np.ptp(runs["ssd"][3]) > 0, "the controller must act in this run"
    for label in ("ssp", "folder"):
        for (c, v), a, b in zip(names, runs[label], runs["ssd"]):
            assert len(a) > 0 and np.array_equal(a, b), f"{label}: {c}.{v}"


def test_write_ssp_packs_any_system(tmp_path, system_dir, ssd_schema):
    """write_ssp is not tied to the paper system: one FMU, no connections (and
    still valid SSP 1.0, which allows no empty <Connections>)."""
    p = write_ssp(tmp_path / "one.ssp", {"ctrl": Path(system_dir) / "dp_pid.fmu"}, connections=[],
                  step_sizes={"ctrl": 0.1}, stop_time=10.0)
    with zipfile.ZipFile(p) as z:
        assert set(z.namelist()) == {"SystemStructure.ssd", "resources/dp_pid.fmu"}
        data = z.read("SystemStructure.ssd")
    assert not list(ssd_schema.iter_errors(io.BytesIO(data)))
    assert ET.fromstring(data).find("ssd:DefaultExperiment", NS).get("stopTime") == "10.0"
