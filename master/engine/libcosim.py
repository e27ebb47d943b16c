"""A second engine: run a scenario in libcosim (libcosimpy 0.0.6) on the very
system files that ``dpcosim build`` wrote (``SystemStructure.ssd`` through
``CosimExecution.from_ssp_file``, or ``OspSystemStructure.xml`` through
``from_osp_config_file``).

The scenario means here what it means in the master (:func:`master.system.mapping.run_setup`):
its parameter values become libcosim initial values, its rates the step sizes
(:func:`scenario_system`), its events (setpoints, faults) are applied through
libcosim's override manipulator at their times: the execution is simulated up
to the event time, the override is set, and it takes effect from the next
step, as in the master.

libcosim's fixed-step algorithm is what the master's ``jacobi`` mode
reproduces (see master/engine/execution.py), so the two trajectories match.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from master.system.mapping import RunSetup, run_setup
from master.system.scenario import Scenario
from master.system.ssd import load_ssd
from master.system.ssd_writer import write_ssd
from master.system.ticks import as_fraction, base_step_of


def _s(x):
    return x.decode() if isinstance(x, bytes) else x


class LibcosimRun:
    """One libcosim execution of a system file, with initial values, the
    override manipulator and (optionally) a time-series observer of chosen
    variables. (libcosim's last-value observer exposes *every* variable of
    every FMU for reading after each step, which costs ~10x the models here,
    so it is not used.)"""

    def __init__(self, config: Path | str, kind: str | None = None, log_level: str = "warning",
                 record: list[tuple[str, str]] | None = None, buffer: int = 200_000):
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver

        log_output_level(getattr(CosimLogLevel, log_level.upper()))
        config = Path(config)
        kind = kind or ("osp" if config.name.lower().startswith("osp") or config.suffix == ".xml" else "ssp")
        if kind == "osp":
            self.ex = CosimExecution.from_osp_config_file(str(config))
        else:
            self.ex = CosimExecution.from_ssp_file(str(config))
        self.index = {_s(s.name): s.index for s in self.ex.slave_infos()}
        self.vars: dict[str, dict[str, Any]] = {}
        for name, i in self.index.items():
            self.vars[name] = {_s(v.name): v for v in self.ex.slave_variables(i)}
        self.manip = CosimManipulator.create_override()
        self.ex.add_manipulator(self.manip)
        self.record = list(record or [])
        self.obs = None
        if self.record:
            from libcosimpy.CosimEnums import CosimVariableType

            self.obs = CosimObserver.create_time_series(buffer)
            self.ex.add_observer(self.obs)
            for c, v in self.record:
                i, var = self._var(c, v)
                k = self._kind(var)
                if k == "String":
                    raise TypeError(f"{c}.{v}: cannot record strings")
                typ = CosimVariableType.REAL if k == "Real" else CosimVariableType.INTEGER if k == "Integer" \
                    else CosimVariableType.BOOLEAN
                if not self.obs.start_time_series(i, var.reference, typ):
                    raise RuntimeError(f"libcosim cannot observe {c}.{v}")

    def _var(self, comp: str, var: str):
        try:
            return self.index[comp], self.vars[comp][var]
        except KeyError:
            raise KeyError(f"libcosim system has no variable {comp}.{var}") from None

    @staticmethod
    def _kind(v) -> str:
        t = int(getattr(v, "type", 0))
        return {0: "Real", 1: "Integer", 2: "String", 3: "Boolean"}.get(t, "Real")

    def initial_value(self, comp: str, var: str, value) -> None:
        i, v = self._var(comp, var)
        k = self._kind(v)
        if k == "Real":
            ok = self.ex.real_initial_value(i, v.reference, float(value))
        elif k == "Integer":
            ok = self.ex.integer_initial_value(i, v.reference, int(value))
        elif k == "Boolean":
            ok = self.ex.boolean_initial_value(i, v.reference, bool(value))
        else:
            raise TypeError(f"{comp}.{var}: unsupported type {k}")
        if ok is False:
            raise RuntimeError(f"libcosim refused the initial value {comp}.{var} = {value!r}")

    def override(self, comp: str, var: str, value) -> None:
        i, v = self._var(comp, var)
        k = self._kind(v)
        if k == "Real":
            self.manip.slave_real_values(i, [v.reference], [float(value)])
        elif k == "Integer":
            self.manip.slave_integer_values(i, [v.reference], [int(value)])
        elif k == "Boolean":
            self.manip.slave_boolean_values(i, [v.reference], [bool(value)])

    def samples(self, comp: str, var: str, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """(times s, values) of a recorded variable after steps 1..n_steps."""
        i, v = self._var(comp, var)
        k = self._kind(v)
        get = self.obs.time_series_real_samples if k == "Real" else self.obs.time_series_integer_samples
        tp, steps, vals = get(i, v.reference, 1, n_steps)
        return np.asarray(tp, dtype=float) * 1e-9, np.asarray(vals, dtype=float)

    def simulate_until(self, t: float) -> None:
        ns = int(round(float(as_fraction(t) * 1_000_000_000)))
        if not self.ex.simulate_until(ns):
            from libcosimpy._internal import get_last_error_message  # pragma: no cover

            raise RuntimeError(f"libcosim simulate_until({t}) failed: {get_last_error_message()}")


def scenario_system(ssd: Path | str, scenario: Scenario, out_dir: Path | str) -> tuple[Path, RunSetup]:
    """The system file libcosim runs for ``scenario``, and what its FMUs are given
    (:func:`master.system.mapping.run_setup`, libcosim's coupling being the master's Jacobi
    algorithm). libcosim takes the step sizes from the file, so when the scenario's rates
    differ from the file's, the same system with those rates is written into ``out_dir``
    (the FMUs where they are)."""
    sysd = load_ssd(ssd)
    setup = run_setup(scenario, sysd, "jacobi")
    if all(sysd.components[c].step_size == h for c, h in setup.step_sizes.items()):
        return Path(ssd), setup
    comps = sysd.components
    path = write_ssd(Path(out_dir) / "SystemStructure.ssd", {c: str(comp.path.resolve()) for c, comp in comps.items()},
                     connections=[(k.src, k.src_var, k.dst, k.dst_var) for k in sysd.connections],
                     step_sizes=setup.step_sizes, parameters={c: comp.parameters for c, comp in comps.items()},
                     name=sysd.name or "dpcosim", description=f"{sysd.path.name} at the rates of {scenario.name}")
    return path, setup


def run_scenario_libcosim(ssd: Path | str, scenario: Scenario, record: list[tuple[str, str]] | None = None
                          ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Run ``scenario`` (its duration) in libcosim on the system file ``ssd``, with what the
    scenario gives its FMUs (:func:`scenario_system`). With ``record``, return
    ``{"comp.var": (times s, values)}``, sampled by libcosim's time-series observer at the end
    of each step of that variable's FMU; without, just run (for benchmarks)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="dpcosim_libcosim_") as tmp:
        config, setup = scenario_system(ssd, scenario, tmp)
        n_steps = int(round(scenario.duration / base_step_of(setup.step_sizes.values())))
        run = LibcosimRun(config, record=record, buffer=n_steps + 16)
        for comp, pars in setup.parameters.items():
            for var, val in pars.items():
                run.initial_value(comp, var, val)
        events = setup.events
        # events at t = 0 are initial values (before libcosim's initialization)
        for _, c, v, val in [e for e in events if e[0] <= 0.0]:
            run.initial_value(c, v, val)
        later = [e for e in events if e[0] > 0.0]
        stops = sorted({e[0] for e in later} | {scenario.duration})
        ei = 0
        for ts in stops:
            run.simulate_until(ts)
            while ei < len(later) and later[ei][0] <= ts + 1e-12:
                _, c, v, val = later[ei]
                run.override(c, v, val)
                ei += 1
        return {f"{c}.{v}": run.samples(c, v, n_steps) for c, v in record or []}


__all__ = ["LibcosimRun", "run_scenario_libcosim", "scenario_system"]
