"""Reproducibility.

* The same scenario and seed give a bit-identical timeseries.csv across runs
  and processes: two independent ``dpcosim run`` subprocesses, started at the
  same time, and a third run in this process; and a fourth without the ISE
  observer (observing does not act).
* A different seed gives a different sea (the wave elevation and the measured
  position differ) of the same statistics (the wave elevation's std within
  the sampling spread of the same JONSWAP spectrum).
* ``master.studies.seeds.run_seeds`` reports the spread of the ISE over N seeds and
  the single seed, consistent with the per-seed run folders.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from master.studies.timeseries import read_timeseries
from master.studies.runner import run_scenario
from master.studies.seeds import run_seeds

ROOT = Path(__file__).resolve().parents[1]
STOP = 20.0  # s simulated; enough for 200 recorded rows and 100 position fixes


def _cli(system_dir, out: Path, seed: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED=str(seed + 11))  # hash seeds differ on purpose
    return subprocess.Popen([sys.executable, "-m", "master.cli", "run", "case2", "--stop-time", str(STOP),
                             "--seed", str(seed), "--fmus", str(system_dir), "--out", str(out), "--quiet",
                             "--no-plots"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.fixture(scope="module")
def runs(system_dir, tmp_path_factory):
    base = tmp_path_factory.mktemp("repro")
    procs = {"a": _cli(system_dir, base / "a", 5), "b": _cli(system_dir, base / "b", 5)}
    # meanwhile, in this process: the same seed again, and another seed
    run_scenario("case2", base / "c", fmu_dir=system_dir, stop_time=STOP, seed=5, plots=False)
    run_scenario("case2", base / "d", fmu_dir=system_dir, stop_time=STOP, seed=6, plots=False)
    # the same seed without the ISE observer (as the capability analysis runs): observing is not acting
    run_scenario("case2", base / "e", fmu_dir=system_dir, stop_time=STOP, seed=5, plots=False, ise=False)
    for k, p in procs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err.decode()[-3000:]
    return base


def test_same_seed_is_bit_identical_across_processes_and_runs(runs):
    a = (runs / "a" / "timeseries.csv").read_bytes()
    b = (runs / "b" / "timeseries.csv").read_bytes()
    c = (runs / "c" / "timeseries.csv").read_bytes()
    assert len(a) > 100_000
    assert a == b, "two processes, same scenario and seed: timeseries.csv differs"
    assert a == c, "subprocess and in-process run, same scenario and seed: timeseries.csv differs"
    sa = json.loads((runs / "a" / "summary.json").read_text())
    sc = json.loads((runs / "c" / "summary.json").read_text())
    assert sa["ise"] == sc["ise"] and sa["seed"] == 5
    assert (runs / "e" / "timeseries.csv").read_bytes() == a, "without the ISE observer: timeseries.csv differs"
    se = json.loads((runs / "e" / "summary.json").read_text())
    assert se["ise"] is None and se["max_abs_error"] is None and sc["ise"] is not None


def test_a_different_seed_gives_a_different_sea_of_the_same_statistics(runs):
    x = read_timeseries(runs / "c" / "timeseries.csv", ["plant.wave.zeta", "plant.eta_m.n", "plant.eta_wf.n"])
    y = read_timeseries(runs / "d" / "timeseries.csv", ["plant.wave.zeta", "plant.eta_m.n", "plant.eta_wf.n"])
    assert np.array_equal(x["time"], y["time"])
    zx, zy = x["plant.wave.zeta"], y["plant.wave.zeta"]
    assert np.std(zx) > 0 and np.std(zy) > 0
    # different realisations: not the same signal (independent phases: correlation near 0)
    assert abs(np.corrcoef(zx, zy)[0, 1]) < 0.6
    assert not np.array_equal(x["plant.eta_m.n"], y["plant.eta_m.n"])
    # same sea state: over 20 s (~ 60 peak periods at model scale) the std agree within a factor 1.6
    r = np.std(zx) / np.std(zy)
    assert 1 / 1.6 < r < 1.6, r


def test_seed_spread_of_the_ise(system_dir, tmp_path):
    res = run_seeds("case2", 3, tmp_path, fmu_dir=system_dir, stop_time=10.0, base_seed=21)
    assert res["seeds"] == [21, 22, 23]
    per = [res["per_seed"][str(s)] for s in res["seeds"]]
    for s, ise in zip(res["seeds"], per):
        summ = json.loads((tmp_path / f"seed_{s}" / "summary.json").read_text())
        assert summ["seed"] == s and summ["ise"] == ise
    for d in ("n", "e", "psi"):
        x = np.array([p[d] for p in per])
        assert len(set(x.tolist())) == 3, f"three seeds, identical ISE in {d}: the seed does not reach the sea"
        st = res["stats"][d]
        assert st["mean"] == pytest.approx(x.mean()) and st["std"] == pytest.approx(x.std(ddof=1))
        assert st["min"] == x.min() and st["max"] == x.max()
    assert res["single_seed"] == {"seed": 21, "ise": per[0]}


def test_run_command_seeds_option(system_dir, tmp_path):
    import contextlib
    import io

    from master import cli

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = cli.main(["run", "case2", "--stop-time", "5", "--seed", "4", "--seeds", "2", "--fmus", str(system_dir),
                       "--out", str(tmp_path), "--quiet", "--no-plots"])
    assert rc == 0
    sp = json.loads((tmp_path / "seeds.json").read_text())
    assert sp["seeds"] == [4, 5]
    main = json.loads((tmp_path / "summary.json").read_text())
    assert sp["per_seed"]["4"] == main["ise"]  # the main run is seed 4, not rerun
    assert not (tmp_path / "seeds" / "seed_4").exists() and (tmp_path / "seeds" / "seed_5" / "summary.json").is_file()
    assert "ISE over 2 seeds" in out.getvalue()
