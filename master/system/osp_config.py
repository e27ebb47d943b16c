"""Writing the system as libcosim's own ``OspSystemStructure.xml``
(``<Algorithm>fixedStep</Algorithm>``, ``<BaseStepSize>``, ``<Simulators>`` with
``stepSize``, ``<Connections>/<VariableConnection>``), the same system as the ``.ssd``."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from master.system.ssd_writer import _fmt, _md_vars, _pretty, _system_defaults
from master.system.ssp_names import OSP_CONFIG_NS


def write_osp_config(
    path: Path | str,
    components: dict[str, str],
    connections: list[tuple[str, str, str, str]] | None = None,
    step_sizes: dict[str, float] | None = None,
    parameters: dict[str, dict[str, Any]] | None = None,
    base_step: float | None = None,
) -> Path:
    """Write libcosim's ``OspSystemStructure.xml`` for the same system."""
    path = Path(path)
    connections, step_sizes, parameters, base_step = _system_defaults(
        components, connections, step_sizes, parameters, base_step)
    ET.register_namespace("", OSP_CONFIG_NS)

    def q(tag):
        return f"{{{OSP_CONFIG_NS}}}{tag}"

    root = ET.Element(q("OspSystemStructure"), {"version": "0.1"})
    ET.SubElement(root, q("StartTime")).text = "0.0"
    ET.SubElement(root, q("BaseStepSize")).text = _fmt(float(base_step))
    ET.SubElement(root, q("Algorithm")).text = "fixedStep"
    sims = ET.SubElement(root, q("Simulators"))
    for comp, src in components.items():
        se = ET.SubElement(sims, q("Simulator"), {"name": comp, "source": str(src),
                                                  "stepSize": _fmt(float(step_sizes[comp]))})
        pars = parameters.get(comp) or {}
        if pars:
            md = _md_vars(Path(src) if Path(src).is_absolute() else path.parent / src)
            ivs = ET.SubElement(se, q("InitialValues"))
            for var, val in pars.items():
                typ = md[var].type if md is not None and var in md else (
                    "Boolean" if isinstance(val, bool) else "Integer" if isinstance(val, int) else "Real")
                iv = ET.SubElement(ivs, q("InitialValue"), {"variable": var})
                cast = {"Real": float, "Integer": int, "Boolean": bool}[typ]
                ET.SubElement(iv, q(typ), {"value": _fmt(cast(val))})
    cons = ET.SubElement(root, q("Connections"))
    for a, av, b, bv in connections:
        vc = ET.SubElement(cons, q("VariableConnection"))
        ET.SubElement(vc, q("Variable"), {"simulator": a, "name": av})
        ET.SubElement(vc, q("Variable"), {"simulator": b, "name": bv})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_pretty(root))
    return path
