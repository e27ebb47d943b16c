"""Reading an SSP 1.0 ``.ssd`` into a :class:`SystemDescription`.

:func:`load_ssd` parses an ``.ssd`` and validates it against the FMUs'
modelDescriptions *before* any run: missing FMU file, unknown connector or
variable, type mismatch, causality mismatch, an input fed twice, bad step sizes
and bad parameter values are refused with :class:`SsdError` naming the file,
the element and the reason.

The system's other files have their own modules: the writers
(:mod:`master.system.ssd_writer`, :mod:`master.system.osp_config`), the paper's
system (:mod:`master.system.paper_system`) and the files ``dpcosim build`` writes
(:mod:`master.system.system_files`); integer-tick time is :mod:`master.system.ticks`.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.system.fmu_archive import read_md
from master.system.spec import SpecError
from master.system.ssp_names import NS, OSP_ANNOTATION_TYPE, TYPES


class SsdError(SpecError):
    """A system description that cannot be run: file, element and reason
    (:class:`master.system.spec.SpecError`)."""

    @property
    def element(self) -> str:
        """The element of the system description (the ``key`` of :class:`SpecError`)."""
        return self.key


@dataclass
class Connector:
    name: str
    kind: str  # "input" | "output" | "parameter" | ...
    type: str  # "Real" | "Integer" | "Boolean"


@dataclass
class Component:
    name: str
    source: str  # as written in the .ssd (relative to it)
    path: Path  # resolved FMU file
    step_size: float | None  # s, osp:StepSizeHint
    connectors: dict[str, Connector] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)  # inline ssv parameter values
    variables: dict[str, Any] = field(default_factory=dict)  # modelDescription ScalarVariables by name
    model_description: Any = None


@dataclass
class Connection:
    src: str
    src_var: str
    dst: str
    dst_var: str
    type: str = "Real"

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass
class SystemDescription:
    name: str
    path: Path
    components: dict[str, Component]  # in document order (= default Gauss-Seidel order)
    connections: list[Connection]
    base_step: float | None = None  # s, osp:FixedStepAlgorithm baseStepSize, if given
    start_time: float = 0.0

    @property
    def fmu_paths(self) -> dict[str, Path]:
        return {n: c.path for n, c in self.components.items()}

    @property
    def step_sizes(self) -> dict[str, float | None]:
        return {n: c.step_size for n, c in self.components.items()}


def _parse_value(path, where, typ, text):
    try:
        if typ == "Real":
            v = float(text)
            if not math.isfinite(v):
                raise ValueError
            return v
        if typ == "Integer":
            return int(text)
        if typ == "Boolean":
            if text in ("true", "1"):
                return True
            if text in ("false", "0"):
                return False
            raise ValueError
    except (TypeError, ValueError):
        pass
    raise SsdError(path, where, f"value {text!r} is not a valid {typ}")


def load_ssd(path: Path | str, check_fmus: bool = True) -> SystemDescription:
    """Parse and validate an SSP 1.0 ``.ssd`` (or a folder holding
    ``SystemStructure.ssd``). With ``check_fmus`` every component's FMU must
    exist and every connector, connection and parameter is checked against
    its modelDescription."""
    path = Path(path)
    if path.is_dir():
        path = path / "SystemStructure.ssd"
    if not path.is_file():
        raise SsdError(path, "file", "no such .ssd file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise SsdError(path, "file", f"not well-formed XML: {e}") from None
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise SsdError(path, root.tag, "root element must be ssd:SystemStructureDescription (SSP 1.0)")
    system = root.find("ssd:System", NS)
    if system is None:
        raise SsdError(path, "ssd:SystemStructureDescription", "no ssd:System element")
    elements = system.find("ssd:Elements", NS)
    if elements is None or not list(elements):
        raise SsdError(path, "ssd:System", "no ssd:Elements/ssd:Component")

    comps: dict[str, Component] = {}
    for ce in elements:
        if ce.tag != f"{{{NS['ssd']}}}Component":
            raise SsdError(path, ce.tag, "only ssd:Component elements (FMUs) are supported in ssd:Elements")
        name = ce.get("name")
        src = ce.get("source")
        where = f"Component '{name}'"
        if not name:
            raise SsdError(path, "ssd:Component", "missing attribute 'name'")
        if name in comps:
            raise SsdError(path, where, "duplicate component name")
        if not src:
            raise SsdError(path, where, "missing attribute 'source'")
        fmu = Path(src) if Path(src).is_absolute() else path.parent / src
        comp = Component(name=name, source=src, path=fmu, step_size=None)
        if check_fmus:
            if not fmu.is_file():
                raise SsdError(path, where, f"FMU file '{src}' not found (looked for {fmu})")
            try:
                md = read_md(fmu)
            except SpecError as e:  # not an archive, truncated, no readable modelDescription
                raise SsdError(path, where, f"FMU '{src}': {e.key}: {e.reason}") from None
            if md.coSimulation is None:
                raise SsdError(path, where, f"FMU '{src}' does not support FMI 2.0 co-simulation")
            comp.model_description = md
            comp.variables = {v.name: v for v in md.modelVariables}
        # connectors
        cs = ce.find("ssd:Connectors", NS)
        for k in (cs if cs is not None else []):
            cname, kind = k.get("name"), k.get("kind")
            cwhere = f"{where}, Connector '{cname}'"
            typ = next((t for t in TYPES if k.find(f"ssc:{t}", NS) is not None), None)
            if typ is None:
                raise SsdError(path, cwhere, "connector type must be ssc:Real, ssc:Integer or ssc:Boolean")
            if comp.variables:
                v = comp.variables.get(cname)
                if v is None:
                    raise SsdError(path, cwhere, f"unknown variable: FMU '{src}' has no variable '{cname}'")
                if v.type != typ:
                    raise SsdError(path, cwhere, f"type mismatch: connector is {typ}, FMU variable is {v.type}")
                if kind != v.causality:
                    raise SsdError(path, cwhere,
                                   f"causality mismatch: connector kind '{kind}', FMU variable causality '{v.causality}'")
            comp.connectors[cname] = Connector(cname, kind, typ)
        # parameter values (inline)
        for ps in ce.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if ps.get("source"):
                raise SsdError(path, where, "external parameter files (ParameterBinding source=) are not supported")
            for p in ps.findall("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
                pname = p.get("name")
                pwhere = f"{where}, Parameter '{pname}'"
                typ = next((t for t in TYPES if p.find(f"ssv:{t}", NS) is not None), None)
                if typ is None:
                    raise SsdError(path, pwhere, "parameter type must be ssv:Real, ssv:Integer or ssv:Boolean")
                val = _parse_value(path, pwhere, typ, p.find(f"ssv:{typ}", NS).get("value"))
                if comp.variables:
                    v = comp.variables.get(pname)
                    if v is None:
                        raise SsdError(path, pwhere, f"unknown variable: FMU '{src}' has no variable '{pname}'")
                    if v.type != typ:
                        raise SsdError(path, pwhere, f"type mismatch: value is {typ}, FMU variable is {v.type}")
                    if v.causality not in ("parameter", "input"):
                        raise SsdError(path, pwhere,
                                       f"causality mismatch: '{pname}' is an {v.causality}; only parameters and "
                                       "inputs take values")
                comp.parameters[pname] = val
        # step size hint
        for a in ce.findall("ssd:Annotations/ssc:Annotation", NS):
            if a.get("type") == OSP_ANNOTATION_TYPE:
                h = a.find("osp:StepSizeHint", NS)
                if h is not None:
                    hv = _parse_value(path, f"{where}, osp:StepSizeHint", "Real", h.get("value"))
                    if hv <= 0:
                        raise SsdError(path, f"{where}, osp:StepSizeHint", f"step size {hv!r} s must be > 0")
                    comp.step_size = hv
        comps[name] = comp

    conns: list[Connection] = []
    fed: dict[tuple[str, str], Connection] = {}
    ce = system.find("ssd:Connections", NS)
    for c in (ce if ce is not None else []):
        a, av, b, bv = (c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
        where = f"Connection {a}.{av} -> {b}.{bv}"
        for comp, var in ((a, av), (b, bv)):
            if comp not in comps:
                raise SsdError(path, where, f"unknown component '{comp}'")
            if var not in comps[comp].connectors:
                raise SsdError(path, where, f"unknown connector: component '{comp}' declares no connector '{var}'")
        ka, kb = comps[a].connectors[av], comps[b].connectors[bv]
        if ka.kind not in ("output", "parameter", "calculatedParameter"):
            raise SsdError(path, where, f"causality mismatch: start connector {a}.{av} is an '{ka.kind}', not an output")
        if kb.kind != "input":
            raise SsdError(path, where, f"causality mismatch: end connector {b}.{bv} is an '{kb.kind}', not an input")
        if ka.type != kb.type:
            raise SsdError(path, where, f"type mismatch: {ka.type} output connected to {kb.type} input")
        if (b, bv) in fed:
            raise SsdError(path, where, f"input {b}.{bv} is already fed by {fed[(b, bv)]}")
        conn = Connection(a, av, b, bv, ka.type)
        fed[(b, bv)] = conn
        conns.append(conn)

    base = None
    start = 0.0
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = _parse_value(path, "ssd:DefaultExperiment startTime", "Real", de.get("startTime", "0.0"))
        fsa = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if fsa is not None:
            base = _parse_value(path, "osp:FixedStepAlgorithm baseStepSize", "Real", fsa.get("baseStepSize"))
            if base <= 0:
                raise SsdError(path, "osp:FixedStepAlgorithm", f"baseStepSize {base!r} s must be > 0")
    return SystemDescription(name=root.get("name", ""), path=path, components=comps, connections=conns,
                             base_step=base, start_time=start)
