"""Campaigns stop on a signal and resume.

* SIGTERM to ``dpcosim campaign`` stops it within seconds: the running scenarios between two
  ticks, and no queued scenario starts (checked on disk: with ``--keep-runs`` a scenario that
  starts makes its run folder first, so there are at most as many folders as finished
  scenarios plus workers). The bound on the time (20 s, generous for a slow shared machine)
  is what a stop may take; that queued scenarios never started does not depend on speed.
* The finished scenarios' results are on disk as they finish, and the same command resumes:
  it runs only the rest, leaving the stored results as they were.
* A stored result that fails its integrity check (or belongs to another spec) is run again,
  with a message naming it.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from master.studies.campaign import ROWS_DIR, parse_campaign, run_campaign
from tests.helpers import ROOT, cli

STOP_BOUND_S = 20.0  # s from SIGTERM to the command's exit, on a slow machine


def _spec(path: Path, seeds: int, duration: float) -> Path:
    path.write_text(f'scenario = "case1"\nduration = {duration}\nseeds = {list(range(1, seeds + 1))}\n')
    return path


def _rows(out: Path) -> dict[str, bytes]:
    return {p.stem: p.read_bytes() for p in sorted((out / ROWS_DIR).glob("*.json"))}


def test_sigterm_stops_the_campaign_and_the_same_command_resumes(system_dir, tmp_path):
    spec = _spec(tmp_path / "c.toml", seeds=6, duration=60.0)
    out = tmp_path / "out"
    args = ["campaign", spec, "--workers", "2", "--out", out, "--fmus", system_dir, "--keep-runs"]
    proc = subprocess.Popen([sys.executable, "-m", "master.cli", *map(str, args)], cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        t_wait = time.monotonic()
        while not list((out / ROWS_DIR).glob("*.json")):  # the first scenario finished
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t_wait < 900, "no scenario finished"
            time.sleep(0.1)
        t_sig = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        took = time.monotonic() - t_sig
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "SIGTERM" in lines[0] and "the same command resumes" in lines[0], err
    print(f"stop took {took:.1f} s, kept {len(_rows(out))}")
    assert took < STOP_BOUND_S, took
    kept = _rows(out)
    assert 1 <= len(kept) < 6, list(kept)
    started = sorted(p.name for p in (out / "runs").iterdir())
    assert set(kept) <= set(started) and len(started) <= len(kept) + 2, (started, list(kept))  # none queued began
    for name in set(started) - set(kept):  # stopped mid-run: its record up to then is complete
        assert "stopped by SIGTERM" in json.loads((out / "runs" / name / "summary.json").read_text())["error"]
    with open(out / "results.csv") as f:
        assert sorted(r["id"] for r in csv.DictReader(f)) == sorted(kept)  # results on disk as they finished

    r = cli(*args, timeout=1800)
    assert r.returncode == 0, r.stderr
    assert f"{len(kept)} of 6 scenarios finished before" in r.stdout
    again = _rows(out)
    assert sorted(again) == [f"s{i:03d}" for i in range(6)]
    assert all(again[k] == v for k, v in kept.items())  # nothing finished was run again
    with open(out / "results.csv") as f:
        assert [r["id"] for r in csv.DictReader(f)] == [f"s{i:03d}" for i in range(6)]


def test_a_stored_result_that_fails_its_check_is_run_again_with_a_message(system_dir, tmp_path):
    camp = parse_campaign({"scenario": "case1", "duration": 2.0, "seeds": [1, 2, 3]}, tmp_path / "c.toml")
    out = tmp_path / "out"
    first = run_campaign(camp, out, workers=1, fmu_dir=system_dir)
    assert all(r["error"] is None for r in first)
    rows = out / ROWS_DIR
    rec = json.loads((rows / "s001.json").read_text())
    rec["row"]["ise_n"] = 0.0  # an edit the checksum does not cover
    (rows / "s001.json").write_text(json.dumps(rec))
    (rows / "s002.json").write_text((rows / "s002.json").read_text()[:40])  # torn
    said = []
    second = run_campaign(camp, out, workers=1, fmu_dir=system_dir, say=said.append)
    assert second[0] == first[0]  # read back as stored, not run again (same wall time, same worker)
    for i in (1, 2):
        assert second[i]["worker"] != first[i]["worker"] or second[i]["wall_s"] != first[i]["wall_s"]
        assert second[i]["ise_n"] == pytest.approx(first[i]["ise_n"], rel=1e-12)  # deterministic: the same result
    bad = [m for m in said if "fails its integrity check" in m]
    assert len(bad) == 2 and "s001" in bad[0] and "s002" in bad[1], said
    assert any("1 of 3 scenarios finished before" in m for m in said), said

    # the same folder for another spec: its stored results are not this spec's
    other = parse_campaign({"scenario": "case1", "duration": 4.0, "seeds": [1, 2, 3]}, tmp_path / "c.toml")
    said.clear()
    run_campaign(other, out, workers=1, fmu_dir=system_dir, say=said.append)
    assert sum("stored for another spec" in m for m in said) == 3, said
