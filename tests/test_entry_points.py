"""One scenario means the same system in every entry point.

Case 1 shortened, at rates other than the paper's (plant 0.1 s, filter and controller 0.2 s),
through each way of running it: a run folder (``dpcosim run``), the campaign and robustness
runs built on it, the benchmark's measured runs (FMI and in-process), the libcosim engine and
the lockstep HIL pair. Each must run at those rates, with the sampled-data FMUs' ``Ts`` at
their communication step (a controller refuses every step otherwise), and where two engines
couple the FMUs the same way they must agree: libcosim with the master's Jacobi run, the
in-process benchmark engine with FMI bit for bit. The two-process HIL loop couples the FMUs
its own way (over the network, at each role's ticks), and is checked exactly on its command
path.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from master.engine.api import Observer
from master.studies.runner import run_scenario
from master.studies.timeseries import read_timeseries
from master.system.scenario import load_scenario

RATES = {"plant": 0.1, "ekf": 0.2, "ctrl": 0.2}
STOP = 40.0  # s, with the move at 20 s


@pytest.fixture(scope="module")
def rates_scenario(tmp_path_factory) -> Path:
    """Case 1 with its move at 20 s, 40 s long, at :data:`RATES`."""
    text = (Path(load_scenario("case1").path).read_text()
            .replace("duration = 2000.0", f"duration = {STOP}")
            .replace("[1000.0, 2.0, 2.0, 20.0]", "[20.0, 0.3, 0.3, 10.0]")
            .replace("plant = 0.05", f"plant = {RATES['plant']}")
            .replace("ekf = 0.1", f"ekf = {RATES['ekf']}")
            .replace("ctrl = 0.1", f"ctrl = {RATES['ctrl']}"))
    p = tmp_path_factory.mktemp("rates") / "case1_rates.toml"
    p.write_text(text)
    sc = load_scenario(p)
    assert sc.rates == RATES and sc.duration == STOP
    return p


class _Seen(Observer):
    """What the sampled-data FMUs were given (read back from them at the start)."""

    def start(self, sim, t0):
        self.ts = {c: sim.get(c, "Ts") for c in ("ekf", "ctrl")}
        self.delay = sim.get("ctrl", "delay.predict")


def _steps(duration: float) -> dict[str, int]:
    return {c: round(duration / h) for c, h in RATES.items()}


def test_run_folder_at_the_scenarios_rates(system_dir, rates_scenario, tmp_path):
    seen = _Seen()
    s = run_scenario(rates_scenario, tmp_path / "run", fmu_dir=system_dir, plots=False, extra_observers=[seen])
    assert s["error"] is None
    assert s["run"]["step_sizes"] == RATES and s["run"]["steps"] == _steps(STOP)
    assert seen.ts == {"ekf": 0.2, "ctrl": 0.2} and seen.delay == 0  # Gauss-Seidel: no delay to bridge
    assert s["scenario"]["fmu_parameters"]["plant"]["seed"] == 1
    d = read_timeseries(tmp_path / "run" / "timeseries.csv")
    assert np.allclose(np.diff(d["time"]), 0.1)  # recorded every 0.1 s
    n = d["plant.eta_lf.n"]
    assert n[-1] - n[np.searchsorted(d["time"], 20.0)] > 0.1  # after the setpoint's step at 20 s it heads for 0.3 m


def test_the_cli_runs_it(system_dir, rates_scenario, tmp_path):
    from tests.helpers import cli

    r = cli("run", rates_scenario, "--fmus", system_dir, "--out", tmp_path / "cli", "--stop-time", "4", "--quiet",
            "--no-plots")
    assert r.returncode == 0, r.stderr
    summ = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summ["run"]["steps"] == _steps(4.0)


def test_campaign_and_robustness_runs_at_the_scenarios_rates(system_dir, rates_scenario, tmp_path):
    from master.studies.campaign import parse_campaign, run_campaign
    from master.studies.faults import load_fault, retime, run_tasks

    camp = parse_campaign({"scenario": str(rates_scenario), "seeds": [2], "duration": 10.0}, tmp_path / "c.toml")
    rows = run_campaign(camp, tmp_path / "campaign", workers=1, fmu_dir=system_dir, keep_runs=True)
    assert rows[0]["error"] is None and math.isfinite(rows[0]["ise_n"])
    summ = json.loads((tmp_path / "campaign" / "runs" / "s000" / "summary.json").read_text())
    assert summ["run"]["steps"] == _steps(10.0) and summ["seed"] == 2

    sc = retime(load_fault("thruster3"), 10.0)
    sc.rates = dict(RATES)
    (r,) = run_tasks([(sc, tmp_path / "fault", system_dir, None)], jobs=1, quiet=True)
    assert r["error"] is None, r["error"]
    summ = json.loads((tmp_path / "fault" / "summary.json").read_text())
    assert summ["run"]["steps"] == _steps(10.0)


def test_benchmark_engines_run_it_and_in_process_is_fmi_bit_for_bit(system_dir, rates_scenario, tmp_path):
    from benchmarks.support.measure import measure

    got = {}
    for kind in ("a", "b"):
        r = measure(kind, system_dir, str(rates_scenario), stop_time=6.0, out_dir=tmp_path / kind)
        assert {c: d["steps"] for c, d in r["components"].items()} == _steps(6.0), kind
        got[kind] = (tmp_path / kind / "timeseries.csv").read_bytes()
    assert got["a"] == got["b"]  # the same models by the same schedule: the same CSV


def _libcosim_names():
    return [("plant", "eta.n"), ("plant", "eta.e"), ("plant", "eta.psi"), ("plant", "thrust[1]"),
            ("ekf", "eta_hat.n"), ("ctrl", "thrust_cmd[2]")]


def test_libcosim_runs_it_as_the_masters_jacobi_does(system_dir, rates_scenario, tmp_path):
    from master.engine.libcosim import run_scenario_libcosim

    sc = load_scenario(rates_scenario).with_overrides(duration=24.0)
    names = _libcosim_names()
    lc = run_scenario_libcosim(system_dir / "SystemStructure.ssd", sc, record=names)
    run_scenario(sc, tmp_path / "jacobi", fmu_dir=system_dir, algorithm="jacobi", plots=False, record_interval=None)
    m = read_timeseries(tmp_path / "jacobi" / "timeseries.csv")
    for c, v in names:
        t, x = lc[f"{c}.{v}"]
        assert len(t) == round(24.0 / RATES[c]), (c, v)  # one sample per step of that FMU, at its rate
        assert np.allclose(np.diff(t), RATES[c])
        idx = np.searchsorted(m["time"], t - 1e-9)
        assert np.allclose(m["time"][idx], t, atol=1e-9)
        assert np.allclose(x, m[f"{c}.{v}"][idx], rtol=1e-6, atol=1e-9), (c, v)
    assert np.ptp(lc["plant.eta.n"][1]) > 0.1  # the move at 20 s happened


def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_lockstep_hil_pair_runs_it_at_its_rates(fmu_dir, rates_scenario, tmp_path):
    """Both roles at the scenario's rates (the dp role's controller refuses every step unless
    its Ts is its 0.2 s step). The command path is exact in lockstep: at every plant row t (the
    state after the plant's step [t - h_p, t]) the applied thrust is, bit for bit, the command
    the controller computed at the newest t_cmd <= t - 2 h_p (its step [t_cmd, t_cmd + h_c],
    recorded at t_cmd + h_c in the dp CSV): a command computed at t acts from the plant's next
    step, whatever the two rates."""
    from master.hil.pair import run_pair
    from tests.helpers import assert_command_path

    stop, h_p, h_c = 30.0, RATES["plant"], RATES["ctrl"]
    r = run_pair(fmu_dir, tmp_path, stop, scenario=str(rates_scenario), common=["--lockstep"], timeout=600)
    assert r["plant"]["realtime"]["ticks"] == round(stop / h_p)
    assert r["dp"]["realtime"]["ticks"] == round(stop / h_c)
    plant, dp = _rows(tmp_path / "hil_plant.csv"), _rows(tmp_path / "hil_dp.csv")
    assert len(plant) == round(stop / h_p) + 1 and len(dp) == round(stop / h_c) + 1
    assert assert_command_path(plant, dp, h_p, h_c) > 0
    assert float(plant[-1]["plant.eta_lf.n"]) - float(plant[round(20.0 / h_p)]["plant.eta_lf.n"]) > 0.05
