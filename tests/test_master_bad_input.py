"""Bad input to the master.

* Refused BEFORE the run, with file, key/element and reason: a missing FMU, a
  wrong .ssd (unknown connector, type mismatch), a malformed scenario (unknown
  key, wrong type, a time beyond the stop time, an event on a variable the FMU
  does not have). "Before the run" is checked by the absence of any
  timeseries.csv in the run folder.
* An FMU failing mid-run (a NaN injected into an FMU input) ends the run with
  SimulationError naming the FMU, the time and the variable, and everything
  recorded so far on disk and valid (CSV rows complete and finite, summary.json
  with "error").
* A run killed by a signal in the middle: SIGINT leaves a complete CSV and a
  summary.json with the error; SIGKILL (no cleanup possible) leaves a CSV whose
  every complete line is a valid row up to the last flush.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from master import cli
from master.engine.api import Manipulator
from master.studies.runner import run_scenario
from master.system.scenario import ScenarioError, load_scenario
from master.system.ssd import SsdError, load_ssd
from tests.helpers import check_csv_valid, wait_rows

ROOT = Path(__file__).resolve().parents[1]

GOOD = """
description = "bad-input test scenario"
duration = 20.0
seed = 3
setpoints = [[0.0, 0.0, 0.0, 0.0]]
[sea]
Hs = 0.895
omega0 = 0.925
"""


def _run_cli(args) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main(args)
    return rc, err.getvalue()


def _abs_ssd(system_dir: Path, dst: Path, edit=None) -> Path:
    """A copy of the built SystemStructure.ssd with absolute FMU paths, optionally edited."""
    text = (system_dir / "SystemStructure.ssd").read_text()
    for f in ("vessel_plant.fmu", "mr_ekf.fmu", "dtvsc.fmu"):
        text = text.replace(f'source="{f}"', f'source="{system_dir / f}"')
    if edit:
        new = edit(text)
        assert new != text, "the edit did not change the .ssd"
        text = new
    dst.write_text(text)
    return dst


def _refused_before_run(system_dir, tmp_path, scenario: Path, system: Path | None = None):
    out = tmp_path / "run"
    args = ["run", str(scenario), "--fmus", str(system_dir), "--out", str(out), "--quiet", "--no-plots"]
    if system is not None:
        args += ["--system", str(system)]
    rc, err = _run_cli(args)
    assert rc == 2, err
    assert not (out / "timeseries.csv").exists(), "the run started before the input was refused"
    return err


# ---------------------------------------------------------------- .ssd
def test_missing_fmu_is_refused_with_file_component_and_reason(system_dir, tmp_path):
    ssd = _abs_ssd(system_dir, tmp_path / "missing.ssd",
                   lambda t: t.replace(f'source="{system_dir / "mr_ekf.fmu"}"', f'source="{tmp_path / "nope.fmu"}"'))
    with pytest.raises(SsdError) as ei:
        load_ssd(ssd)
    e = ei.value
    assert e.path == str(ssd) and "ekf" in e.element and "not found" in e.reason and "nope.fmu" in e.reason
    (tmp_path / "s.toml").write_text(GOOD)
    err = _refused_before_run(system_dir, tmp_path, tmp_path / "s.toml", ssd)
    assert str(ssd) in err and "nope.fmu" in err


def test_unknown_connector_is_refused(system_dir, tmp_path):
    # a connector the FMU does not have
    ssd = _abs_ssd(system_dir, tmp_path / "unknown_var.ssd",
                   lambda t: t.replace('<ssd:Connector name="head.count" kind="input">',
                                       '<ssd:Connector name="head.kount" kind="input">', 1))
    with pytest.raises(SsdError) as ei:
        load_ssd(ssd)
    assert "head.kount" in ei.value.element and "no variable 'head.kount'" in ei.value.reason
    # a connection to a connector the component does not declare
    ssd2 = _abs_ssd(system_dir, tmp_path / "unknown_conn.ssd",
                    lambda t: t.replace('endElement="ekf" endConnector="pos.count"',
                                        'endElement="ekf" endConnector="pos.kount"', 1))
    with pytest.raises(SsdError) as ei:
        load_ssd(ssd2)
    assert "pos.kount" in ei.value.element and "unknown connector" in ei.value.reason
    (tmp_path / "s.toml").write_text(GOOD)
    err = _refused_before_run(system_dir, tmp_path, tmp_path / "s.toml", ssd2)
    assert "unknown connector" in err and str(ssd2) in err


def test_type_mismatch_is_refused(system_dir, tmp_path):
    # pos.count is an Integer in the FMU; declare the plant's connector Real
    def edit(t):
        i = t.index('<ssd:Connector name="pos.count" kind="output">')
        j = t.index("<ssc:Integer/>", i)
        return t[:j] + "<ssc:Real/>" + t[j + len("<ssc:Integer/>"):]

    ssd = _abs_ssd(system_dir, tmp_path / "type.ssd", edit)
    with pytest.raises(SsdError) as ei:
        load_ssd(ssd)
    assert "pos.count" in ei.value.element and "type mismatch" in ei.value.reason
    assert "Real" in ei.value.reason and "Integer" in ei.value.reason


# ---------------------------------------------------------------- scenario
@pytest.mark.parametrize("edit,key,reason", [
    (lambda s: s.replace("Hs = 0.895", "Hs = 0.895\nHss = 1.0"), "sea.Hss", "unknown key"),
    (lambda s: "speed_of_light = 3e8\n" + s, "speed_of_light", "unknown key"),
    (lambda s: s.replace("duration = 20.0", 'duration = "twenty"'), "duration", "must be a number"),
    (lambda s: s.replace("seed = 3", "seed = 3.5"), "seed", "integer"),
    (lambda s: s.replace("Hs = 0.895", 'Hs = "high"'), "sea.Hs", "must be a number"),
    (lambda s: s.replace("setpoints = [[0.0, 0.0, 0.0, 0.0]]",
                         "setpoints = [[0.0, 0.0, 0.0, 0.0], [25.0, 1.0, 1.0, 0.0]]"), "setpoints[1] time",
     "beyond the duration"),
    (lambda s: s.replace("seed = 3", 'seed = 3\nfaults = [[30.0, "plant", "pos.dropout", true]]'), "faults[0] time",
     "beyond the duration"),
], ids=["unknown-sea-key", "unknown-top-key", "duration-type", "seed-type", "Hs-type", "setpoint-time",
        "fault-time"])
def test_malformed_scenario_is_refused_with_file_key_and_reason(system_dir, tmp_path, edit, key, reason):
    p = tmp_path / "bad.toml"
    p.write_text(edit(GOOD))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    e = ei.value
    assert e.path == str(p) and e.key == key and reason in e.reason, str(e)
    err = _refused_before_run(system_dir, tmp_path, p)
    assert str(p) in err and key in err


@pytest.mark.parametrize("fault,reason", [
    ('[5.0, "plant", "thruster_failed[7]", true]', "no variable 'thruster_failed[7]'"),
    ('[5.0, "plant", "eta.n", 1.0]', "events can only write inputs"),
    ('[5.0, "plant", "pos.dropout", 1.5]', "is Boolean"),
    ('[5.0, "rudder", "angle", 1.0]', "no component 'rudder'"),
], ids=["unknown-variable", "output", "type", "component"])
def test_fault_event_that_the_system_cannot_take_is_refused_before_the_run(system_dir, tmp_path, fault, reason):
    p = tmp_path / "bad_fault.toml"
    p.write_text(GOOD.replace("seed = 3", f"seed = 3\nfaults = [{fault}]"))
    sc = load_scenario(p)  # well-formed: only the system knows it is wrong
    with pytest.raises(ScenarioError) as ei:
        sc.check_against(load_ssd(system_dir / "SystemStructure.ssd"))
    assert reason in ei.value.reason and ei.value.path == str(p)
    err = _refused_before_run(system_dir, tmp_path, p)
    assert reason in err


# ---------------------------------------------------------------- failure mid-run
class _InjectNaN(Manipulator):
    """Writes NaN into an FMU input at ``t_at`` (a fault no scenario can express:
    the scenario format refuses non-finite values)."""

    def __init__(self, comp, var, t_at):
        self.comp, self.var, self.t_at, self.done = comp, var, t_at, False

    def manipulate(self, sim, tick, t):
        if not self.done and t >= self.t_at - 1e-9:
            self.done = True
            sim.set(self.comp, self.var, float("nan"))


@pytest.mark.parametrize("comp,var", [("ctrl", "eta_ref.n"), ("plant", "current.speed")])
def test_fmu_failing_mid_run_keeps_everything_recorded(system_dir, tmp_path, comp, var):
    from master.engine.execution import SimulationError

    out = tmp_path / "run"
    with pytest.raises(SimulationError) as ei:
        run_scenario("case2", out, fmu_dir=system_dir, stop_time=20.0, plots=False,
                     extra_manipulators=[_InjectNaN(comp, var, 6.0)])
    e = ei.value
    assert e.component == comp and 5.9 <= e.time <= 6.1
    assert any(var in m for m in e.log) or var in e.what, (e.what, e.log)
    ts = check_csv_valid(out / "timeseries.csv", t_max=6.0 + 1e-9)
    assert ts["time"][-1] >= 5.8  # recorded up to the failure (rows every 0.1 s)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["error"] and comp in summ["error"]
    assert summ["timeseries_rows"] == len(ts["time"])
    assert summ["error_detail"]["component"] == comp


def _start_run(system_dir, out: Path, stop: float = 400.0) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "master.cli", "run", "case2", "--stop-time", str(stop),
                             "--fmus", str(system_dir), "--out", str(out), "--quiet", "--no-plots"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            # a host that started us in the background may ignore SIGINT; the child must not
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_run_killed_by_a_signal_leaves_a_valid_csv(system_dir, tmp_path, sig):
    out = tmp_path / "killed"
    csv_path = out / "timeseries.csv"
    proc = _start_run(system_dir, out)
    try:
        # the recorder flushes every 200 rows (20 s simulated): wait for the 2nd flush
        wait_rows(csv_path, proc, min_bytes=300_000)
        size_at_kill = csv_path.stat().st_size
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0
    ts = check_csv_valid(csv_path)
    assert ts["time"][-1] < 400.0  # it was really stopped in the middle
    assert np.allclose(np.diff(ts["time"]), 0.1, atol=1e-9)  # no row lost or torn
    if sig == signal.SIGINT:
        # KeyboardInterrupt: observers flush and summary.json records the error
        assert csv_path.read_text().endswith("\n")
        assert csv_path.stat().st_size >= size_at_kill
        summ = json.loads((out / "summary.json").read_text())
        assert summ["error"] is not None and summ["timeseries_rows"] == len(ts["time"])
