"""The system files that ``dpcosim build`` writes beside the FMUs: the paper system
(plant -> filter -> controller, docs/INTERFACES.md) as ``SystemStructure.ssd`` and
``OspSystemStructure.xml`` and, for every alternative controller FMU found beside it (e.g.
``dp_pid.fmu``), a variant ``SystemStructure_<controller>.ssd``: swapping the controller is
another file, not a code change. Each also as an archive: ``dpcosim.ssp``,
``dpcosim_<controller>.ssp``."""
from __future__ import annotations

from pathlib import Path

from master.system.osp_config import write_osp_config
from master.system.paper_system import (
    CONTROLLER,
    CONTROLLER_FMUS,
    PAPER_COMPONENTS,
    STANDARD_MASTER_PARAMETERS,
    controller_ssd_name,
    ssp_name,
)
from master.system.ssd_writer import write_ssd, write_ssp


def write_system_files(out_dir: Path | str, step_sizes: dict[str, float] | None = None) -> list[Path]:
    """Write the paper system beside the FMUs in ``out_dir`` (``dpcosim build``):
    ``SystemStructure.ssd``, ``OspSystemStructure.xml`` and one
    ``SystemStructure_<controller>.ssd`` per alternative controller FMU
    present in ``out_dir``; and each system as an SSP archive
    (:func:`ssp_name`) when all its FMUs are there."""
    out_dir = Path(out_dir)
    pars = STANDARD_MASTER_PARAMETERS
    written = [write_osp_config(out_dir / "OspSystemStructure.xml", PAPER_COMPONENTS, step_sizes=step_sizes,
                                parameters=pars)]
    for ctrl, fmu in CONTROLLER_FMUS.items():
        if ctrl != "dtvsc" and not (out_dir / fmu).is_file():
            continue
        comps = dict(PAPER_COMPONENTS)
        comps[CONTROLLER] = fmu
        desc = {} if ctrl == "dtvsc" else {"description": f"DP of CyberShip III with controller {fmu}"}
        written.append(write_ssd(out_dir / controller_ssd_name(ctrl), comps, step_sizes=step_sizes, parameters=pars,
                                 **desc))
        if all((out_dir / f).is_file() for f in comps.values()):
            written.append(write_ssp(out_dir / ssp_name(ctrl), {c: out_dir / f for c, f in comps.items()},
                                     step_sizes=step_sizes, parameters=pars, **desc))
    return written
