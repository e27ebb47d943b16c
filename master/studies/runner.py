"""Run one scenario through the FMUs and write its run folder:

* ``timeseries.csv``: time, every connected signal, the plant's ground truth,
  the controller's setpoint inputs and outputs, the filter's outputs
  (streamed, constant memory, valid after a failure);
* ``summary.json``: ISE per DOF (m^2, m^2, deg^2) against the step setpoint
  (``"ise"``, the variant set beside the paper's Table 3) and against the
  controller's bounded reference trajectory (``"ise_trajectory"``), the
  Table-1 interpretation, seed, algorithm, wall time, step counts, and
  ``"error"`` if the run failed;
* PNG plots (:mod:`master.studies.plots`).
"""
from __future__ import annotations

import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

from master.engine.execution import Execution, SimulationError
from master.engine.observers import (
    CsvRecorder,
    EventManipulator,
    IseObserver,
    ProgressObserver,
)
from master.system import build as _build
from master.system.scenario import Scenario, ScenarioError, load_scenario
from master.system.mapping import run_setup
from master.system.paper_system import CONTROLLER_FMUS, controller_ssd_name
from master.system.ssd import load_ssd

DEFAULT_FMU_DIR = _build.DEFAULT_OUT
RECORD_INTERVAL = 0.1  # s, rows of timeseries.csv (ISE uses every base tick)


def _fmu_stale(path: Path, name: str, unreadable: bool = True) -> bool:
    """True if ``path`` is missing or was built from other sources than this checkout's;
    ``unreadable`` is the answer for a file that is not a readable FMU."""
    if not path.is_file():
        return True
    try:
        import uuid

        from fmpy import read_model_description

        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"dpcosim:{name}:{_build.source_hash(name)}")) + "}"
        return read_model_description(str(path), validate=False).guid != guid
    except Exception:  # noqa: BLE001 - unreadable: rebuild
        return unreadable


def ensure_built(fmu_dir: Path | str = DEFAULT_FMU_DIR, names: list[str] | None = None, quiet: bool = False,
                 rebuild_stale: bool = True) -> Path:
    """Build the FMUs of this checkout into ``fmu_dir`` if they are missing
    or, with ``rebuild_stale``, stale (built from other sources: the source
    hash is in the GUID); then (re)write the system files if anything was
    built. The CLI passes ``rebuild_stale=False`` for a folder the user named
    (``--fmus``): FMUs given on purpose are used as they are, with a warning on stderr for each
    that this checkout would build otherwise."""
    fmu_dir = Path(fmu_dir)
    names = names or [n for n in ("vessel_plant", "mr_ekf", "dtvsc", "dp_pid") if n in _build.FMU_SPECS]
    if rebuild_stale:
        todo = [n for n in names if _fmu_stale(fmu_dir / f"{n}.fmu", n)]
    else:
        todo = [n for n in names if not (fmu_dir / f"{n}.fmu").is_file()]
        for n in names:  # used as given, but never silently: results from other sources say so
            if n not in todo and _fmu_stale(fmu_dir / f"{n}.fmu", n, unreadable=False):  # unreadable: its load says
                print(f"warning: {fmu_dir / (n + '.fmu')} was built from other sources than this "
                      "checkout's; used as given (rebuild: dpcosim build --out "
                      f"{fmu_dir})", file=sys.stderr)
    for n in todo:
        try:
            _build.build_fmu(n, fmu_dir)
            if not quiet:
                print(f"built {fmu_dir / (n + '.fmu')}")
        except Exception as e:  # noqa: BLE001 - an optional FMU that does not build is skipped
            if n in ("vessel_plant", "mr_ekf", "dtvsc"):
                raise
            if not quiet:
                print(f"skipped {n}: {e}")
    from master.system.system_files import write_system_files

    if todo or not (fmu_dir / "SystemStructure.ssd").is_file():
        write_system_files(fmu_dir)
    return fmu_dir


def system_path(scenario: Scenario, fmu_dir: Path, system: str | Path | None = None) -> Path:
    """The .ssd to run: explicit argument > scenario ``system`` > the paper system.
    A controller name ("dtvsc", "pid") selects ``SystemStructure_<name>.ssd``."""
    sel = system if system is not None else scenario.system
    if sel is None:
        return fmu_dir / "SystemStructure.ssd"
    sel = str(sel)
    if sel in CONTROLLER_FMUS:
        return fmu_dir / controller_ssd_name(sel)
    p = Path(sel)
    return p if p.is_absolute() or p.exists() else fmu_dir / p


def _ise_block(res: dict | None) -> dict | None:
    return None if res is None else {k: float(v) for k, v in res.items()}


def run_scenario(scenario: Scenario | str | Path, out_dir: Path | str, fmu_dir: Path | str = DEFAULT_FMU_DIR,
                 system: str | Path | None = None, algorithm: str = "gauss-seidel",
                 stop_time: float | None = None, seed: int | None = None, interpretation: str | None = None,
                 parameters: dict[str, dict[str, Any]] | None = None,
                 progress: bool = False, plots: bool = True, record_interval: float | None = RECORD_INTERVAL,
                 extra_observers: list | None = None, extra_manipulators: list | None = None,
                 pacer=None, engine: Callable[..., Execution] = Execution, ise: bool = True) -> dict[str, Any]:
    """Run a scenario and write its folder; return the summary dict. An FMU
    failure writes ``summary.json`` with ``"error"`` and re-raises.

    ``ise=False``: no ISE observer (the summary's ISE and largest-error blocks are None), for
    runs judged by other observers only, such as the capability analysis's.

    ``engine``: what runs the system, called as :class:`~master.engine.execution.Execution`
    is (the system, then ``algorithm``, ``parameters``, ``step_sizes``); the benchmark passes
    its in-process twin here."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.with_overrides(duration=stop_time, seed=seed, interpretation=interpretation, parameters=parameters)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    ssd = system_path(sc, fmu_dir, system)
    sysd = load_ssd(ssd)
    setup = run_setup(sc, sysd, algorithm)  # checked against the FMUs before anything runs
    ex = engine(sysd, algorithm=algorithm, parameters=setup.parameters, step_sizes=setup.rates or None)
    ise = IseObserver() if ise else None
    rec = CsvRecorder(out / "timeseries.csv", interval=record_interval)
    ev = EventManipulator(setup.events)
    ex.add_manipulator(ev)
    ex.add_observer(rec)
    if ise is not None:
        ex.add_observer(ise)
    for o in extra_observers or []:
        ex.add_observer(o)
    for m in extra_manipulators or []:
        ex.add_manipulator(m)
    if progress:
        ex.add_observer(ProgressObserver(sc.duration, label=sc.name))
    summary: dict[str, Any] = {
        "scenario": sc.to_dict(),
        "system": str(ssd),
        "components": {c: comp.source for c, comp in sysd.components.items()},
        "interpretation": sc.interpretation,
        "seed": sc.seed,
        "algorithm": algorithm,
        "ise_units": {"n": "m2", "e": "m2", "psi": "deg2"},
        "ise_definition": ("ISE = (tf - t0)^-1 int e^T e dt per DOF (trapezoid over every base tick); "
                           "e = eta_des - eta with eta the plant's true total position (LF + WF); "
                           "'ise': eta_des = step setpoint (Table 2, controller input eta_ref), set beside "
                           "Table 3; 'ise_trajectory': eta_des = the controller's bounded reference eta_d; "
                           "'ise_setpoint_lf': step setpoint against the low-frequency position eta_lf"),
        "host": {"python": platform.python_version(), "machine": platform.machine()},
    }
    err: BaseException | None = None
    wall0 = time.perf_counter()
    result = None
    try:
        result = ex.run(sc.duration, pacer=pacer)
    except BaseException as e:  # noqa: BLE001 - written down, then re-raised
        err = e
        result = getattr(e, "result", None)
    wall = time.perf_counter() - wall0
    r = ise.results() if ise is not None and ise.variants else {}
    summary["ise"] = _ise_block(r.get("setpoint"))
    summary["ise_trajectory"] = _ise_block(r.get("trajectory"))
    summary["ise_setpoint_lf"] = _ise_block(r.get("setpoint_lf"))
    summary["max_abs_error"] = (None if ise is None else
                                {k: dict(zip(("n", "e", "psi"), v)) for k, v in ise.max_abs.items()})
    summary["wall_time_s"] = wall
    summary["events_applied"] = [list(a) for a in ev.applied]
    summary["timeseries_rows"] = rec.rows
    if result is not None:
        summary["run"] = result.to_dict()
        if result.realtime is not None:
            summary["realtime"] = result.realtime
    logs = ex.all_log_messages()
    if any(logs.values()):
        # what the FMUs logged (identifications, refused fits, gate re-acquisitions, warnings):
        # the last messages of each, one file per run
        with open(out / "fmu_log.txt", "w") as fh:
            for comp, msgs in logs.items():
                for m in msgs:
                    fh.write(f"{comp}: {m}\n")
    summary["fmu_log_lines"] = {comp: len(msgs) for comp, msgs in logs.items()}
    summary["error"] = None if err is None else str(err)
    if isinstance(err, SimulationError):
        summary["error_detail"] = {"component": err.component, "time": err.time, "what": err.what, "log": err.log}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    if plots and rec.rows > 1:
        try:
            from master.studies.plots import plot_run

            summary["plots"] = [str(p) for p in plot_run(out, title=sc.description or sc.name)]
            (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
        except Exception as e:  # noqa: BLE001 - plots are a by-product; never lose the run for them
            summary["plot_error"] = str(e)
            (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    if err is not None:
        raise err
    return summary


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


__all__ = ["run_scenario", "ensure_built", "system_path", "ScenarioError", "SimulationError"]
