"""The CLI's edges: a folder of FMUs given with ``--fmus`` is input only, and
SIGINT/SIGTERM end a run with one line and the shell's exit status.

* ``dpcosim run --fmus DIR`` with an FMU missing fails (exit 2), naming it,
  and writes nothing into DIR (no rebuild, no rewritten .ssd).
* A DIR with the FMUs but no .ssd runs: the system file goes into the run
  folder, DIR stays as it was.
* SIGINT and SIGTERM during a run: exit status 130 and 143 (128 + signum),
  exactly one line on stderr (no traceback), the CSV complete and summary.json
  naming the signal.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import check_csv_valid, wait_rows

ROOT = Path(__file__).resolve().parents[1]


def _snapshot(folder: Path) -> dict:
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def _cli(*args, timeout=300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "master.cli", *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("with_ssd", [True, False], ids=["with-ssd", "fmus-only"])
def test_run_with_an_fmu_missing_in_the_given_folder_fails_and_writes_nothing(system_dir, tmp_path, with_ssd):
    given = tmp_path / "given"
    given.mkdir()
    for p in system_dir.iterdir():
        if p.suffix == ".fmu" and p.name != "mr_ekf.fmu" or with_ssd and p.suffix == ".ssd":
            shutil.copy2(p, given / p.name)
    before = _snapshot(given)
    r = _cli("run", "case1", "--stop-time", "1", "--fmus", given, "--out", tmp_path / "out", "--quiet", "--no-plots")
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "mr_ekf.fmu" in r.stderr and "Traceback" not in r.stderr
    assert _snapshot(given) == before  # nothing built, nothing rewritten


def test_run_from_a_folder_of_fmus_without_system_files_writes_only_into_the_run_folder(system_dir, tmp_path):
    given = tmp_path / "given"
    given.mkdir()
    for p in system_dir.glob("*.fmu"):
        shutil.copy2(p, given / p.name)
    before = _snapshot(given)
    out = tmp_path / "out"
    r = _cli("run", "case1", "--stop-time", "1", "--fmus", given, "--out", out, "--quiet", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert _snapshot(given) == before
    assert (out / "SystemStructure.ssd").is_file() and (out / "timeseries.csv").is_file()


def _start_run(system_dir, out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "master.cli", "run", "case2", "--stop-time", "400",
                             "--fmus", str(system_dir), "--out", str(out), "--quiet", "--no-plots"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.mark.parametrize("sig,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_run_with_one_line_and_the_shell_exit_status(system_dir, tmp_path, sig, status):
    out = tmp_path / "stopped"
    proc = _start_run(system_dir, out)
    try:
        wait_rows(out / "timeseries.csv", proc, min_bytes=150_000)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == status, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert signal.Signals(sig).name in lines[0] and "t = " in lines[0]
    ts = check_csv_valid(out / "timeseries.csv")
    assert ts["time"][-1] < 400.0 and np.allclose(np.diff(ts["time"]), 0.1, atol=1e-9)
    summ = json.loads((out / "summary.json").read_text())
    assert signal.Signals(sig).name in summ["error"] and summ["timeseries_rows"] == len(ts["time"])
