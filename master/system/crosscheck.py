"""FMI cross-check material: a reference run per FMU in the layout of the
Modelica Association's ``fmi-cross-check`` repository.

For an FMU ``<Model>.fmu`` built into ``OUT``, :func:`write_crosscheck` writes
``OUT/crosscheck/fmus/2.0/cs/<platform>/dpcosim/<version>/<Model>/``::

    <Model>.fmu          the FMU itself (copied)
    <Model>_in.csv       input signals: "time" + one column per input, piecewise
                         constant: one row per communication point t_k (the values
                         for [t_k, t_k+1)), and every change stamped mid-step too
                         (two rows at t_k - h/2: old, then new values; see
                         :func:`stamped_rows`)
    <Model>_ref.csv      the reference result: "time" + every output, at t_0 (after
                         initialization) and after each step
    <Model>_ref.opt      StepSize, StartTime, StopTime, RelTol (cross-check rules)
    <Model>_cc.sh        how the FMI Compliance Checker would be called
    ReadMe.md            what the run is

Inputs are a deterministic, physically sensible excitation per FMU (steps inside
the allowed ranges; see :data:`PROFILES`); parameters are the defaults. The
reference is produced by :func:`replay`, a plain FMI 2.0 master on fmpy's
``FMU2Slave``: set inputs, doStep, get outputs. tests/test_crosscheck.py replays
``_in.csv`` through the FMU with ``fmpy.simulate_fmu`` (a different master) and
compares with ``_ref.csv`` (``fmpy.util.validate_result`` and a tolerance check).
"""
from __future__ import annotations

import csv
import math
import platform
import shutil
import tempfile
from pathlib import Path
from typing import Callable


STOP_TIME = 10.0  # s, length of every reference run
REL_TOL = 1e-9  # replay must agree to round-off (deterministic models, same binary)
PLATFORM = {"Linux": "linux64", "Windows": "win64", "Darwin": "darwin64"}.get(platform.system(), "linux64")


def _plant(t: float) -> dict:
    # thrusters 1, 2 (aft) push ahead from 1 s, bow thruster to starboard from 5 s, current from 10 s
    on = t >= 1.0
    return {"thrust_cmd[1]": 5.0 if on else 0.0, "thrust_cmd[2]": 5.0 if on else 0.0,
            "thrust_cmd[3]": 3.0 if t >= 5.0 else 0.0, "alpha_cmd[3]": math.pi / 2 if t >= 5.0 else 0.0,
            "current.speed": 0.02 if t >= 10.0 else 0.0, "current.dir": math.pi / 4}


def _filter(t: float) -> dict:
    # a vessel drifting north at 0.01 m/s with a slow yaw; position fixes at 5 Hz, heading at 10 Hz
    k = int(round(t / 0.1))
    return {"eta_m.n": 0.01 * t, "eta_m.e": 0.0, "eta_m.psi": 0.002 * t,
            "pos.count": k // 2, "head.count": k, "thrust_cmd[1]": 1.0, "thrust_cmd[2]": 1.0}


def _controller(t: float) -> dict:
    # vessel at rest at the origin; a setpoint step to (0.5 m, 0.2 m, 10 deg) at 2 s
    on = t >= 2.0
    return {"eta_ref.n": 0.5 if on else 0.0, "eta_ref.e": 0.2 if on else 0.0,
            "eta_ref.psi": math.radians(10.0) if on else 0.0}


def _offset(t: float) -> dict:
    # the default schedule (one point at the origin) moved by an operator: 0.5 m north at 2 s, 10 deg at 5 s
    return {"offset.n": 0.5 if t >= 2.0 else 0.0, "offset.psi": math.radians(10.0) if t >= 5.0 else 0.0}


PROFILES: dict[str, Callable[[float], dict]] = {
    "vessel_plant": _plant, "mr_ekf": _filter, "dtvsc": _controller, "dp_pid": _controller,
    "setpoint_schedule": _offset,
}


def _md(fmu: Path):
    from fmpy import read_model_description

    return read_model_description(str(fmu))


def input_table(fmu: Path, stop_time: float = STOP_TIME):
    """(names, types, rows) of the input signals, one row per communication point."""
    md = _md(fmu)
    h = md.defaultExperiment.stepSize
    n = int(round(stop_time / float(h)))
    ins = [v for v in md.modelVariables if v.causality == "input"]
    prof = PROFILES.get(md.coSimulation.modelIdentifier, lambda t: {})
    rows = []
    for k in range(n + 1):
        t = k * float(h)
        p = prof(t)
        row = [t]
        for v in ins:
            val = p.get(v.name, v.start)
            row.append({"Real": float, "Integer": int, "Boolean": lambda x: int(bool(x in (True, 1, "true")))}[v.type](val)
                       if val is not None else 0)
        rows.append(row)
    return [v.name for v in ins], [v.type for v in ins], rows, float(h)


def stamped_rows(rows, h: float, stop_time: float):
    """The rows of ``<Model>_in.csv`` from the per-tick ``rows`` of
    :func:`input_table` (row k holds the inputs for [t_k, t_k+1), t_k = k h).

    Every row is kept, and a change at t_k is stamped mid-step as well: two
    rows at (k - 1/2) h, the old values then the new ones (a jump, in the
    cross-check CSV convention). So the signal is piecewise constant with its
    jumps between communication points. A host that samples it at t_k, be it
    k h or a sum of steps (t += h, off by round-off either way), by sample and
    hold or by linear interpolation, reads the values meant for [t_k, t_k+1).
    (A change stamped at t_k alone, written as 0.7000000000000001, was missed by
    a summing host at 0.6999999999999999.)"""
    out = [list(rows[0])]
    for k in range(1, len(rows)):
        if rows[k][1:] != rows[k - 1][1:]:
            t = (k - 0.5) * h
            out.append([t, *rows[k - 1][1:]])
            out.append([t, *rows[k][1:]])
        out.append(list(rows[k]))
    if out[-1][0] < stop_time:
        out.append([float(stop_time), *rows[-1][1:]])
    return out


def sample(table, t: float):
    """Input values at time ``t`` of a stamped table (sample and hold: the last
    row at or before t; of two rows at one time, the later)."""
    row = table[0]
    for r in table:
        if r[0] > t:
            break
        row = r
    return row[1:]


def replay(fmu: Path, table, in_names, stop_time: float, step: float, summed: bool = False):
    """Run ``fmu`` with the inputs of the stamped ``table`` (:func:`stamped_rows`),
    sampled at each communication point; return (output names, rows: time +
    outputs). Communication points are k * step, or with ``summed`` the running
    sum t += step as many hosts compute it."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = _md(fmu)
    vars_ = {v.name: v for v in md.modelVariables}
    outs = [v for v in md.modelVariables if v.causality == "output"]
    d = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="dpc_cc_"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cc")
    rows = []
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()

        def get_outs():
            r = []
            for v in outs:
                if v.type == "Real":
                    r.append(s.getReal([v.valueReference])[0])
                elif v.type == "Integer":
                    r.append(s.getInteger([v.valueReference])[0])
                else:
                    r.append(int(s.getBoolean([v.valueReference])[0]))
            return r

        rows.append([0.0] + get_outs())
        n = int(round(stop_time / step))
        t = 0.0
        for k in range(n):
            if not summed:
                t = k * step
            for name, val in zip(in_names, sample(table, t)):
                v = vars_[name]
                if v.type == "Real":
                    s.setReal([v.valueReference], [float(val)])
                elif v.type == "Integer":
                    s.setInteger([v.valueReference], [int(val)])
                else:
                    s.setBoolean([v.valueReference], [bool(val)])
            s.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            t += step
            rows.append([(k + 1) * step] + get_outs())
        s.terminate()
    finally:
        s.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return [v.name for v in outs], rows


def _write_csv(path: Path, names, rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, quoting=csv.QUOTE_MINIMAL)
        f.write(",".join(f'"{n}"' for n in ["time", *names]) + "\n")
        for r in rows:
            w.writerow([repr(float(r[0]))] + [repr(x) if isinstance(x, float) else str(x) for x in r[1:]])


def crosscheck_dir(out_dir: Path | str, model: str) -> Path:
    from master import __version__ as DPCOSIM_VERSION

    return Path(out_dir) / "crosscheck" / "fmus" / "2.0" / "cs" / PLATFORM / "dpcosim" / DPCOSIM_VERSION / model


def write_crosscheck(fmu: Path | str, out_dir: Path | str | None = None, stop_time: float = STOP_TIME) -> Path:
    """Write the cross-check folder of ``fmu``; return it."""
    fmu = Path(fmu)
    model = fmu.stem
    d = crosscheck_dir(out_dir if out_dir is not None else fmu.parent, model)
    d.mkdir(parents=True, exist_ok=True)
    names, _types, in_rows, h = input_table(fmu, stop_time)
    table = stamped_rows(in_rows, h, stop_time)
    out_names, ref_rows = replay(fmu, table, names, stop_time, h)
    shutil.copyfile(fmu, d / f"{model}.fmu")
    _write_csv(d / f"{model}_in.csv", names, table)
    _write_csv(d / f"{model}_ref.csv", out_names, ref_rows)
    (d / f"{model}_ref.opt").write_text(f"StepSize,{h!r}\nStartTime,0.0\nStopTime,{float(stop_time)!r}\nRelTol,{REL_TOL!r}\n")
    (d / f"{model}_cc.sh").write_text(
        "#!/bin/bash\n# FMI Compliance Checker call (the FMU's binary finds its Python; set DPCOSIM_PYTHON to choose one, "
        "see docs/TOOLS.md)\n"
        f"FMU_NAME={model}\n"
        f"./fmuCheck.{PLATFORM} -i ${{FMU_NAME}}_in.csv -o ${{FMU_NAME}}_cc.csv -l 3 -h {h!r} -s {float(stop_time)!r} "
        "${FMU_NAME}.fmu\n")
    (d / "ReadMe.md").write_text(
        f"# {model}: dpcosim cross-check reference\n\n"
        f"Reference run of `{model}.fmu` with default parameters over {stop_time:g} s at the default "
        f"communication step {h:g} s. `{model}_in.csv` holds the inputs, piecewise constant (sample and hold); "
        f"every change is stamped mid-step (two rows of one time: old, then new values), so a host that adds up "
        f"its time steps samples the same values as one that computes k*h. `{model}_ref.csv` holds every output "
        f"at t = 0 (after initialization) and after each step. Produced by `master/system/crosscheck.py` "
        f"(fmpy FMU2Slave master).\n\n"
        "Running the FMU needs Python 3.11 with numpy and scipy; on Linux the FMU's binary finds one "
        "($DPCOSIM_PYTHON, the Python it was built with, python3.11/python3 on PATH; docs/TOOLS.md of dpcosim).\n")
    return d


def write_all(out_dir: Path | str, fmus) -> list[Path]:
    return [write_crosscheck(f, out_dir) for f in fmus]
