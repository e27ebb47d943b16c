"""The system files that ``dpcosim build`` writes beside the FMUs: the paper system
(plant -> filter -> controller, docs/INTERFACES.md) as ``SystemStructure.ssd`` and
``OspSystemStructure.xml`` and, for every alternative controller FMU found beside it (e.g.
``dp_pid.fmu``), a variant ``SystemStructure_<controller>.ssd``: swapping the controller is
another file, not a code change. Each also as an archive: ``dpcosim.ssp``,
``dpcosim_<controller>.ssp``.

And the paper's cases as self-contained archives, ``case1.ssp`` .. ``case3.ssp`` (and
``case<N>_<controller>.ssp``, :func:`write_case_ssp`): a tool that loads one with its
defaults runs that case, as ``dpcosim run caseN --algorithm jacobi`` does."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from master.system.osp_config import write_osp_config
from master.system.paper_system import (
    CONTROLLER,
    CONTROLLER_FMUS,
    PAPER_CASES,
    PAPER_COMPONENTS,
    PAPER_STEP_SIZES,
    SCHEDULE,
    SCHEDULE_FMU,
    STANDARD_MASTER_PARAMETERS,
    case_ssp_name,
    controller_ssd_name,
    paper_connections,
    schedule_connections,
    ssp_name,
)
from master.system.mapping import run_setup
from master.system.scenario import Scenario, load_scenario
from master.system.ssd import SystemDescription, load_ssd
from master.system.ssd_writer import write_ssd, write_ssp


def write_system_files(out_dir: Path | str, step_sizes: dict[str, float] | None = None) -> list[Path]:
    """Write the paper system beside the FMUs in ``out_dir`` (``dpcosim build``):
    ``SystemStructure.ssd``, ``OspSystemStructure.xml`` and one
    ``SystemStructure_<controller>.ssd`` per alternative controller FMU
    present in ``out_dir``; and each system as an SSP archive
    (:func:`ssp_name`) when all its FMUs are there, and per paper case and
    controller a case archive (:func:`write_case_ssp`) when the setpoint
    schedule's FMU is there too."""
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
            if (out_dir / SCHEDULE_FMU).is_file():
                for case in PAPER_CASES:
                    written.append(write_case_ssp(out_dir / case_ssp_name(case, ctrl), load_scenario(case), out_dir,
                                                  ctrl))
    return written


def schedule_parameters(scenario: Scenario) -> dict[str, Any]:
    """The setpoint schedule FMU's parameters for the scenario's setpoints (Table 2)."""
    p: dict[str, Any] = {"n_points": len(scenario.setpoints)}
    for k, (t, n, e, psi) in enumerate(scenario.setpoints, 1):
        p.update({f"point[{k}].t": t, f"point[{k}].n": n, f"point[{k}].e": e, f"point[{k}].psi": psi})
    return p


def case_parameters(scenario: Scenario, system: SystemDescription) -> dict[str, dict[str, Any]]:
    """What ``dpcosim run`` sets in the FMUs of the paper ``system`` for ``scenario`` under the
    Jacobi algorithm, the one that libcosim and OMSimulator couple the FMUs by: the one mapping
    of a scenario onto a system's FMUs, :func:`master.system.mapping.run_setup` (the scenario's
    own values, each sampled-data FMU's ``Ts`` at its step, the controller's ``delay.predict``
    of one sample), checked against the FMUs first. tests/test_case_archives.py checks the
    result against what ``dpcosim run`` hands its engine."""
    return {c: p for c, p in run_setup(scenario, system, "jacobi").parameters.items() if p}


def write_case_ssp(path: Path | str, scenario: Scenario, fmu_dir: Path | str, controller: str = "dtvsc") -> Path:
    """Write ``scenario`` (a paper case) as a self-contained SSP archive: the paper system
    with ``controller`` plus the setpoint schedule FMU wired to ``ctrl.eta_ref.*``; every
    value ``dpcosim run`` sets (:func:`case_parameters`) and the schedule's points as SSV
    parameter sets in the .ssd; the scenario's rates as ``osp:StepSizeHint`` (the schedule at
    the controller's), OMSimulator's one step, and the duration as stopTime.

    A scenario with faults is refused (ValueError): they are timed events, which an SSP
    1.0 system cannot carry."""
    if scenario.faults:
        raise ValueError(f"scenario '{scenario.name}': {len(scenario.faults)} fault event(s); an SSP archive "
                         "carries parameters and connections, not timed events")
    fmu_dir = Path(fmu_dir)
    comps = dict(PAPER_COMPONENTS)
    comps[CONTROLLER] = CONTROLLER_FMUS[controller]
    comps[SCHEDULE] = SCHEDULE_FMU  # last: a Gauss-Seidel master steps it after the controller read it
    fmus = {c: fmu_dir / f for c, f in comps.items()}
    steps = {c: float(scenario.rates.get(c, PAPER_STEP_SIZES[c])) for c in PAPER_COMPONENTS}
    steps[SCHEDULE] = steps[CONTROLLER]
    paper = fmu_dir / controller_ssd_name(controller)
    if not paper.is_file():
        raise ValueError(f"{paper}: no paper system beside the FMUs (write_system_files writes it)")
    pars = case_parameters(scenario, load_ssd(paper))
    pars[SCHEDULE] = schedule_parameters(scenario)
    desc = f"{scenario.description} (controller {comps[CONTROLLER]}; paper system, Raspa et al. 2013)"
    return write_ssp(path, fmus, connections=paper_connections() + schedule_connections(), step_sizes=steps,
                     parameters=pars, name=scenario.name, description=desc, stop_time=scenario.duration)
