"""From a scenario to what the FMUs of one system are given: the one mapping every entry point
uses (``dpcosim run`` and everything built on it, both HIL roles, the libcosim engine, the
benchmark).

:func:`run_setup` gives, for the components of a system (all of the paper system, or only
those of one HIL role):

* the **communication step** of each component: the scenario's ``[rates]``, else the
  system's ``osp:StepSizeHint``, else the FMU's ``DefaultExperiment`` (:func:`communication_steps`);
* the **parameter and start values**: the scenario's own (:meth:`Scenario.fmu_parameters`: sea
  state, seed, initial state, current, filter wave model, explicit ``[parameters]``), and the
  values that follow from how the system is run (:func:`master_parameters`): a sampled-data
  FMU's ``Ts`` is its communication step (the FMUs refuse another), and a controller's
  ``delay.predict`` is the feedback delay of the algorithm. A value the scenario gives
  explicitly wins;
* the **events** (setpoints and faults) on those components, in time order.

It refuses first, naming the scenario's file and key, whatever the system's FMUs do not
take, with the ranges the FMUs declare in their modelDescriptions
(:meth:`Scenario.check_against`): ranges are written once, in the FMUs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from master.system.ssd import SsdError, SystemDescription

if TYPE_CHECKING:
    from master.system.scenario import Scenario

#: the sampled-data FMUs' period (dtvsc, dp_pid, mr_ekf): "must equal the communication step"
SAMPLE_TIME_PARAMETER = "Ts"
#: the controllers' feedback predictor (fmus/common/delay.py; docs/TOOLS.md "Loop delay")
DELAY_PARAMETER = "delay.predict"
#: samples of feedback delay the predictor bridges under each algorithm: a Gauss-Seidel chain
#: plant -> filter -> controller hands the controller the estimate at the end of its step, a
#: Jacobi one (libcosim's coupling) the estimate at its start, one controller sample older
DELAY_PREDICT = {"gauss-seidel": 0, "jacobi": 1}


def communication_steps(system: SystemDescription, overrides: dict[str, float] | None = None) -> dict[str, float]:
    """Each component's communication step (s): ``overrides``, else the .ssd's
    ``osp:StepSizeHint``, else the FMU's DefaultExperiment stepSize. Refuses a component
    without a valid step and an override for a component the system does not have."""
    comps = system.components
    for c in overrides or {}:
        if c not in comps:
            raise SsdError(system.path, f"step size for '{c}'", f"no such component; components: {list(comps)}")
    steps: dict[str, float] = {}
    for c, comp in comps.items():
        h = (overrides or {}).get(c, comp.step_size)
        if h is None and comp.model_description is not None:
            de = comp.model_description.defaultExperiment
            h = float(de.stepSize) if de is not None and de.stepSize else None
        if h is None or not (h > 0) or not math.isfinite(h):
            raise SsdError(system.path, f"Component '{c}'", f"no valid communication step size (got {h!r} s)")
        steps[c] = float(h)
    return steps


def master_parameters(system: SystemDescription, algorithm: str, steps: dict[str, float]) -> dict[str, dict[str, Any]]:
    """The values that follow from how a master runs ``system``, for the components that
    declare them: ``Ts`` = the component's communication step in ``steps`` (s) unless the
    system file binds a ``Ts`` of its own (the filter may step a whole multiple of its period),
    and ``delay.predict`` = :data:`DELAY_PREDICT` of ``algorithm`` (over the system file's
    value, which is for the tools that couple the FMUs as libcosim does)."""
    if algorithm not in DELAY_PREDICT:
        raise ValueError(f"algorithm {algorithm!r} not in {tuple(DELAY_PREDICT)}")
    out: dict[str, dict[str, Any]] = {}
    for c, comp in system.components.items():
        if SAMPLE_TIME_PARAMETER in comp.variables and SAMPLE_TIME_PARAMETER not in comp.parameters and c in steps:
            out.setdefault(c, {})[SAMPLE_TIME_PARAMETER] = steps[c]
        if DELAY_PARAMETER in comp.variables:
            out.setdefault(c, {})[DELAY_PARAMETER] = DELAY_PREDICT[algorithm]
    return out


@dataclass
class RunSetup:
    """What one system's FMUs are given for a scenario (see the module doc)."""

    parameters: dict[str, dict[str, Any]]  # component -> FMI variable -> value
    rates: dict[str, float]  # s, the scenario's steps for this system's components (the others keep the system's)
    step_sizes: dict[str, float]  # s, the resulting step of every component of the system
    events: list[tuple[float, str, str, Any]]  # (t s, component, variable, value), in time order


def run_setup(scenario: "Scenario", system: SystemDescription, algorithm: str = "gauss-seidel",
              partial: bool = False) -> RunSetup:
    """The parameters, step sizes and events of ``scenario`` for ``system`` under ``algorithm``,
    checked against the system's FMUs first (:class:`~master.system.scenario.ScenarioError`).
    ``partial``: ``system`` holds only some of the scenario's components (a HIL role); the
    others' values and events are left to the system that has them."""
    scenario.check_against(system, partial=partial)
    comps = system.components
    rates = {c: h for c, h in scenario.rates.items() if c in comps}
    steps = communication_steps(system, rates)
    pars = {c: dict(p) for c, p in scenario.fmu_parameters().items() if c in comps}
    for c, derived in master_parameters(system, algorithm, steps).items():
        explicit = scenario.parameters.get(c, {})
        for var, val in derived.items():
            if var not in explicit:
                pars.setdefault(c, {})[var] = val
    events = [e for e in scenario.events() if e[1] in comps]
    return RunSetup(parameters=pars, rates=rates, step_sizes=steps, events=events)


__all__ = ["RunSetup", "run_setup", "communication_steps", "master_parameters", "DELAY_PREDICT", "DELAY_PARAMETER",
           "SAMPLE_TIME_PARAMETER"]
