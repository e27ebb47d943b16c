"""Writing the system as SSP 1.0 files.

* :func:`write_ssd` writes any wiring: components (name -> FMU file), the
  connections, per-component ``osp:StepSizeHint`` (OSP SSP annotation
  ``com.opensimulationplatform``, as read by libcosim's ``ssp_parser``), inline
  parameter values (``ssd:ParameterBindings`` / ``ssv:ParameterSet``) and the
  OSP fixed-step algorithm with the base step in ``ssd:DefaultExperiment``.
* :func:`write_ssp` packs a system as an SSP 1.0 archive (``.ssp``, a zip):
  ``SystemStructure.ssd`` at its root, the FMUs under ``resources/``, the
  ``.ssd``'s sources pointing there (SSP 1.0 section 4, "SSP archive").

Every ``.ssd`` has a ``DefaultExperiment`` with ``startTime`` and
``stopTime`` (some SSP readers need the stop time). Unless told otherwise a
system is wired as the paper's (:mod:`master.system.paper_system`).

SSP 1.0 has no standard step size; each tool reads its own annotation. Besides the OSP
ones (libcosim), the ``ssd:System`` carries OMSimulator's (``org.openmodelica``:
``oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster`` with ``stepSize``, the form
OMSimulator's own SSP 1.0 exports have) whenever one step suits every component
(:func:`single_step`): OMSimulator steps all FMUs with one step, 0.001 s unless told.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any
from xml.dom import minidom

from master.system.fmu_archive import read_md
from master.system.paper_system import DEFAULT_STOP_TIME, PAPER_STEP_SIZES, paper_connections
from master.system.ssp_names import NS, OMS_ANNOTATION_TYPE, OSP_ANNOTATION_TYPE
from master.system.ticks import base_step_of, ticks_of


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _md(fmu: Path):
    """The FMU's modelDescription, or None where there is no file (yet)."""
    return read_md(fmu) if fmu.is_file() else None


def _vars_of(md) -> dict[str, Any] | None:
    return None if md is None else {v.name: v for v in md.modelVariables}


def _variable_step(md) -> bool | None:
    """canHandleVariableCommunicationStepSize of a modelDescription, None where unknown."""
    return None if md is None or md.coSimulation is None else bool(md.coSimulation.canHandleVariableCommunicationStepSize)


_KIND = {"input": "input", "output": "output", "parameter": "parameter", "calculatedParameter": "calculatedParameter"}


def _guess_type(var: str) -> str:
    if var.endswith(".count") or var.endswith(".updates") or var.endswith(".rejected"):
        return "Integer"
    if "failed" in var or var.endswith(".dropout"):
        return "Boolean"
    return "Real"


def _pretty(root: ET.Element) -> bytes:
    return minidom.parseString(ET.tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _system_defaults(components, connections, step_sizes, parameters, base_step):
    """Defaults shared by the .ssd and OspSystemStructure.xml writers: the paper's
    connections, each component's step (paper default, else 0.1 s), and the base
    step as the gcd of the step sizes."""
    connections = paper_connections() if connections is None else list(connections)
    step_sizes = dict(step_sizes or {})
    parameters = parameters or {}
    for c in components:
        step_sizes.setdefault(c, PAPER_STEP_SIZES.get(c, 0.1))
    if base_step is None:
        base_step = base_step_of(step_sizes[c] for c in components)
    return connections, step_sizes, parameters, base_step


def single_step(step_sizes: dict[str, float], variable_step: dict[str, bool | None] | None = None) -> float | None:
    """The one communication step (s) a single-step master (OMSimulator's fixed-step
    master) can run a system with, or None: the largest of the components' steps, when
    every step divides it and every component with a smaller step declares
    ``canHandleVariableCommunicationStepSize="true"`` (``variable_step``: component ->
    that flag, None where unknown). The paper system: 0.1 s (the plant, 0.05 s in
    dpcosim's master, takes any step; its trajectory at 0.1 s is the same, docs/TOOLS.md)."""
    if not step_sizes:
        return None
    h = max(step_sizes.values())
    for c, hc in step_sizes.items():
        try:
            ticks_of(h, hc)
        except ValueError:
            return None
        if hc < h and (variable_step or {}).get(c) is False:
            return None
    return float(h)


def write_ssd(
    path: Path | str,
    components: dict[str, str],
    connections: list[tuple[str, str, str, str]] | None = None,
    step_sizes: dict[str, float] | None = None,
    parameters: dict[str, dict[str, Any]] | None = None,
    base_step: float | None = None,
    name: str = "dpcosim",
    description: str = "DP of CyberShip III: vessel plant, MR-EKF wave filter, DTVS controller (Raspa et al. 2013)",
    stop_time: float = DEFAULT_STOP_TIME,
) -> Path:
    """Write an SSP 1.0 ``.ssd`` for ``components`` (name -> FMU file, relative
    to the .ssd's folder or absolute) wired by ``connections``.

    Connector types and kinds come from the FMUs' modelDescriptions when the
    files exist (else from the naming scheme of docs/INTERFACES.md). The
    base step defaults to the gcd of the step sizes; ``stop_time`` (s) is the
    DefaultExperiment's stopTime."""
    path = Path(path)
    connections, step_sizes, parameters, base_step = _system_defaults(
        components, connections, step_sizes, parameters, base_step)
    for pre in ("ssd", "ssc", "ssv", "osp", "oms"):
        ET.register_namespace(pre, NS[pre])

    def q(pre, tag):
        return f"{{{NS[pre]}}}{tag}"

    models = {c: _md(Path(src) if Path(src).is_absolute() else path.parent / src) for c, src in components.items()}
    mds = {c: _vars_of(md) for c, md in models.items()}
    used: dict[str, dict[str, tuple[str, str]]] = {c: {} for c in components}
    for a, av, b, bv in connections:
        for comp, var, kind in ((a, av, "output"), (b, bv, "input")):
            if comp not in components:
                raise ValueError(f"connection {a}.{av} -> {b}.{bv}: no component {comp!r}")
            md = mds[comp]
            if md is not None and var in md:
                typ, k = md[var].type, _KIND.get(md[var].causality, md[var].causality)
            else:
                typ, k = _guess_type(var), kind
            used[comp][var] = (k, typ)

    root = ET.Element(q("ssd", "SystemStructureDescription"), {"name": name, "version": "1.0"})
    system = ET.SubElement(root, q("ssd", "System"), {"name": name, "description": description})
    elements = ET.SubElement(system, q("ssd", "Elements"))
    for comp, src in components.items():
        ce = ET.SubElement(elements, q("ssd", "Component"),
                           {"name": comp, "source": str(src), "type": "application/x-fmu-sharedlibrary"})
        if used[comp]:
            cs = ET.SubElement(ce, q("ssd", "Connectors"))
            for var, (kind, typ) in used[comp].items():
                ke = ET.SubElement(cs, q("ssd", "Connector"), {"name": var, "kind": kind})
                ET.SubElement(ke, q("ssc", typ))
        pars = parameters.get(comp) or {}
        if pars:
            pbs = ET.SubElement(ce, q("ssd", "ParameterBindings"))
            pb = ET.SubElement(pbs, q("ssd", "ParameterBinding"))
            pv = ET.SubElement(pb, q("ssd", "ParameterValues"))
            ps = ET.SubElement(pv, q("ssv", "ParameterSet"), {"version": "1.0", "name": "initialValues"})
            pl = ET.SubElement(ps, q("ssv", "Parameters"))
            md = mds[comp]
            for var, val in pars.items():
                if md is not None and var in md:
                    typ = md[var].type
                else:
                    typ = "Boolean" if isinstance(val, bool) else "Integer" if isinstance(val, int) else "Real"
                pe = ET.SubElement(pl, q("ssv", "Parameter"), {"name": var})
                cast = {"Real": float, "Integer": int, "Boolean": bool}[typ]
                ET.SubElement(pe, q("ssv", typ), {"value": _fmt(cast(val))})
        an = ET.SubElement(ce, q("ssd", "Annotations"))
        a = ET.SubElement(an, q("ssc", "Annotation"), {"type": OSP_ANNOTATION_TYPE})
        ET.SubElement(a, q("osp", "StepSizeHint"), {"value": _fmt(float(step_sizes[comp]))})
    # SSP 1.0 schema: <Connections> holds at least one <Connection>; none: leave it out
    conns = ET.SubElement(system, q("ssd", "Connections")) if connections else None
    for a, av, b, bv in connections:
        ET.SubElement(conns, q("ssd", "Connection"),
                      {"startElement": a, "startConnector": av, "endElement": b, "endConnector": bv})
    h_one = single_step({c: float(step_sizes[c]) for c in components},
                        {c: _variable_step(md) for c, md in models.items()})
    if h_one is not None:
        # OMSimulator reads the first ssc:Annotation of ssd:System's Annotations only: it is the one
        an = ET.SubElement(system, q("ssd", "Annotations"))
        a = ET.SubElement(an, q("ssc", "Annotation"), {"type": OMS_ANNOTATION_TYPE})
        si = ET.SubElement(ET.SubElement(a, q("oms", "Annotations")), q("oms", "SimulationInformation"))
        ET.SubElement(si, q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": _fmt(h_one)})
    if not (math.isfinite(stop_time) and stop_time > 0.0):
        raise ValueError(f"stop_time = {stop_time!r} s must be finite and > 0 (the start time is 0 s)")
    de = ET.SubElement(root, q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": _fmt(float(stop_time))})
    an = ET.SubElement(de, q("ssd", "Annotations"))
    a = ET.SubElement(an, q("ssc", "Annotation"), {"type": OSP_ANNOTATION_TYPE})
    alg = ET.SubElement(a, q("osp", "Algorithm"))
    ET.SubElement(alg, q("osp", "FixedStepAlgorithm"), {"baseStepSize": _fmt(float(base_step))})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_pretty(root))
    return path


def write_ssp(path: Path | str, components: dict[str, str | Path], **ssd_args) -> Path:
    """Write an SSP 1.0 archive: ``SystemStructure.ssd`` at the root, every FMU
    of ``components`` (name -> FMU file) under ``resources/``, the sources
    pointing there. ``ssd_args`` go to :func:`write_ssd`."""
    import os
    import shutil
    import tempfile
    import zipfile

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="dpc_ssp_") as d:
        d = Path(d)
        (d / "resources").mkdir()
        sources: dict[str, str] = {}
        for comp, fmu in components.items():
            fmu = Path(fmu)
            shutil.copyfile(fmu, d / "resources" / fmu.name)
            sources[comp] = f"resources/{fmu.name}"
        write_ssd(d / "SystemStructure.ssd", sources, **ssd_args)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # parallel builders; replace() is atomic
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(d / "SystemStructure.ssd", "SystemStructure.ssd")
            for f in sorted(set(sources.values())):
                z.write(d / f, f)
        tmp.replace(path)
    return path

