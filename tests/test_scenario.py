"""Scenarios: strict validation (file, key, reason), the paper's cases, the
mapping onto FMI parameters, and short closed-loop runs writing a run folder."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from master.engine.api import Manipulator
from master.engine.execution import SimulationError
from master.studies.timeseries import read_timeseries
from master.studies.runner import run_scenario
from master.system.scenario import ScenarioError, load_scenario, parse_scenario
from master.system.ssd import load_ssd

GOOD = """
duration = 100.0
setpoints = [[0.0, 0.0, 0.0, 0.0], [50.0, 1.0, 1.0, 10.0]]
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,key,reason", [
    (GOOD + "bogus = 1\n", "bogus", "unknown key"),
    (GOOD + "[sea]\nHs = 'big'\n", "sea.Hs", "must be a number"),
    (GOOD + "[sea]\nheight = 1.0\n", "sea.height", "unknown key"),
    (GOOD + "[sea]\nomega0 = 1.0\nTp = 6.0\n", "sea.Tp", "not both"),
    (GOOD + "[sea]\nTp = -6.0\n", "sea.Tp", "outside (0, +inf) s"),
    (GOOD + "[sea]\nenable = 'no'\n", "sea.enable", "true or false"),
    (GOOD + "interpretation = 'metric'\n", "interpretation", "is not one of"),
    (GOOD.replace("100.0", "40.0"), "setpoints[1] time", "beyond the duration"),
    ("duration = 10.0\nsetpoints = [[1.0, 0, 0, 0]]\n", "setpoints[0] time", "first setpoint must be at t = 0"),
    ("duration = 10.0\nsetpoints = [[0.0, 0, 0, 0], [0.0, 1, 1, 1]]\n", "setpoints[1] time", "must increase"),
    ("duration = 10.0\nsetpoints = [[0.0, 0, 0]]\n", "setpoints[0]", "must be [time s"),
    (GOOD + "faults = [[200.0, 'plant', 'thruster_failed[1]', true]]\n", "faults[0] time", "beyond the duration"),
    (GOOD + "faults = [[20.0, 'plant', 'thruster_failed[1]', 'yes']]\n", "faults[0] value", "number or true/false"),
    ("setpoints = [[0.0, 0, 0, 0]]\n", "duration", "missing"),
    (GOOD + "seed = 1.5\n", "seed", "integer"),
    (GOOD + "[rates]\nplant = 0.0\n", "rates.plant", "outside (0, 100] s"),
    ("duration = 10.0\nsetpoints = [[0.0, 0, 0, 0]\n", "file", "not valid TOML"),
])
def test_malformed_scenarios_are_refused_with_file_key_reason(tmp_path, text, key, reason):
    p = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    e = ei.value
    assert e.path == str(p) and e.key == key and reason in e.reason, str(e)
    assert str(p) in str(e) and key in str(e)


def test_the_paper_cases_follow_tables_1_and_2():
    c1, c2, c3 = (load_scenario(c) for c in ("case1", "case2", "case3"))
    for c in (c1, c2, c3):
        assert c.duration == 2000.0 and c.interpretation == "froude" and c.sea["scale"] == 30.0
    # Table 1 bands (full scale): calm Hs [0, 0.1], omega0 [1.11, 1.8]; moderate Hs [0.1, 1.69], omega0 [0.74, 1.11]
    assert 0.0 <= c1.sea["Hs"] <= 0.1 and 1.11 <= c1.sea["omega0"] <= 1.8
    for c in (c2, c3):
        assert 0.1 <= c.sea["Hs"] <= 1.69 and 0.74 <= c.sea["omega0"] <= 1.11
    # Table 2
    for c in (c1, c2):
        assert [(t, n, e, round(math.degrees(p), 6)) for t, n, e, p in c.setpoints] == [
            (0.0, 0.0, 0.0, 0.0), (1000.0, 2.0, 2.0, 20.0)]
    # Case 3: psi = arctan(n/e) of each reference position (all in the first quadrant)
    assert [(t, n, e) for t, n, e, _ in c3.setpoints] == [(0.0, 2.5, 1.5), (800.0, 3.0, 1.5), (1400.0, 3.0, 3.5)]
    assert [round(math.degrees(p), 2) for *_, p in c3.setpoints] == [
        round(math.degrees(math.atan(n / e)), 2) for _, n, e, _ in c3.setpoints] == [59.04, 63.43, 40.6]


def test_fmu_parameters_and_events_mapping():
    s = parse_scenario({
        "duration": 100.0, "seed": 7, "interpretation": "unscaled",
        "sea": {"Hs": 1.0, "Tp": 7.0, "direction_deg": 90.0},
        "current": {"speed": 0.02, "direction_deg": 180.0},
        "initial": {"n": 1.0, "e": -1.0, "psi_deg": "first-setpoint"},
        "setpoints": [[0.0, 1.0, 2.0, 30.0], [10.0, 0.0, 0.0, 0.0]],
        "faults": [[5.0, "plant", "thruster_failed[2]", True]],
        "parameters": {"ctrl": {"K_I.n": 0.5}, "plant": {"seed": 9}},
    })
    p = s.fmu_parameters()
    assert p["plant"]["sea.froude"] is False and p["plant"]["sea.Tp"] == 7.0 and "sea.omega0" not in p["plant"]
    assert p["plant"]["sea.dir"] == pytest.approx(math.pi / 2)
    assert p["plant"]["current.dir"] == pytest.approx(math.pi)
    assert p["plant"]["eta0.psi"] == pytest.approx(math.radians(30.0))
    assert p["plant"]["seed"] == 9  # explicit override wins over the scenario seed
    # the one initial state also starts the filter (its prior) and the controller's reference
    eta0 = {"n": 1.0, "e": -1.0, "psi": math.radians(30.0)}
    assert p["ctrl"] == {"K_I.n": 0.5, "ref.start": 1, **{f"ref.eta0.{k}": pytest.approx(v) for k, v in eta0.items()}}
    assert all(p["ekf"][f"eta0.{k}"] == pytest.approx(v) for k, v in eta0.items())
    ev = s.events()
    assert [e[0] for e in ev] == sorted(e[0] for e in ev)
    assert (5.0, "plant", "thruster_failed[2]", True) in ev
    assert (10.0, "ctrl", "eta_ref.psi", 0.0) in ev
    short = s.with_overrides(duration=8.0)
    assert short.duration == 8.0 and all(e[0] <= 8.0 for e in short.events())


def test_scenario_checked_against_the_fmus(system_dir, tmp_path):
    sysd = load_ssd(system_dir / "SystemStructure.ssd")
    load_scenario("case1").check_against(sysd)
    bad = _write(tmp_path, GOOD + "[parameters.plant]\n'no.such' = 1.0\n")
    with pytest.raises(ScenarioError, match=r"parameters\.plant\.no\.such.*has no variable"):
        load_scenario(bad).check_against(sysd)
    bad = _write(tmp_path, GOOD + "[parameters.plant]\n'eta.n' = 1.0\n", "b2.toml")
    with pytest.raises(ScenarioError, match="is an output"):
        load_scenario(bad).check_against(sysd)
    bad = _write(tmp_path, GOOD + "faults = [[5.0, 'plant', 'thruster_failed[1]', 3.0]]\n", "b3.toml")
    with pytest.raises(ScenarioError, match="is Boolean"):
        load_scenario(bad).check_against(sysd)
    bad = _write(tmp_path, GOOD + "[current]\nspeed = 0.5\n[parameters.plant]\n'current.speed' = 20.0\n", "b4.toml")
    with pytest.raises(ScenarioError, match="outside its range"):
        load_scenario(bad).check_against(sysd)


@pytest.mark.parametrize("table,key,var", [
    ("[sea]\nHs = -1.0\n", "sea.Hs", "sea.Hs"), ("[sea]\nHs = 25.0\n", "sea.Hs", "sea.Hs"),
    ("[sea]\ngamma = 0.5\n", "sea.gamma", "sea.gamma"), ("[sea]\ngamma = 12.0\n", "sea.gamma", "sea.gamma"),
    ("[current]\nspeed = -0.1\n", "current.speed", "current.speed"),
    ("[parameters.plant]\n'sea.Hs' = 30.0\n", "parameters.plant.sea.Hs", "sea.Hs"),
])
def test_ranges_are_the_fmus_own_and_the_error_names_the_scenario_key(system_dir, tmp_path, table, key, var):
    """A value the scenario hands an FMU is checked against the range that FMU declares in its
    modelDescription (read here independently, from the built archive), under the key the
    scenario wrote it with. (A peak frequency the plant takes may still be refused: the filter's
    wave model gets it Froude-scaled, and its own range is checked too.)"""
    from fmpy import read_model_description

    md = {v.name: v for v in read_model_description(str(system_dir / "vessel_plant.fmu")).modelVariables}
    lo, hi = float(md[var].min), float(md[var].max)
    sc = load_scenario(_write(tmp_path, GOOD + table))  # well-formed: only the FMU knows the range
    with pytest.raises(ScenarioError) as ei:
        sc.check_against(load_ssd(system_dir / "SystemStructure.ssd"))
    e = ei.value
    assert e.key == key and "outside its range" in e.reason and f"[{lo:g}, {hi:g}]" in e.reason, str(e)
    # the bounds themselves are accepted
    for edge in (lo, hi):
        ok = GOOD + table.replace(table.split("=")[-1].strip(), repr(edge))
        load_scenario(_write(tmp_path, ok, "edge.toml")).check_against(load_ssd(system_dir / "SystemStructure.ssd"))


def test_short_case_run_writes_the_run_folder_and_its_ise_is_the_mean_squared_error(system_dir, tmp_path):
    out = tmp_path / "run"
    s = run_scenario("case1", out, fmu_dir=system_dir, stop_time=12.0, record_interval=None)
    for f in ("timeseries.csv", "summary.json", "path_ne.png", "heading.png", "thrust.png"):
        assert (out / f).is_file(), f
    summ = json.loads((out / "summary.json").read_text())
    assert summ["error"] is None and summ["interpretation"] == "froude" and summ["seed"] == 1
    assert summ["run"]["steps"] == {"plant": 240, "ekf": 120, "ctrl": 120}
    assert set(summ["ise"]) == {"n", "e", "psi"} and summ["ise_units"] == {"n": "m2", "e": "m2", "psi": "deg2"}
    # independent recomputation from the CSV: trapezoidal mean of the squared error
    d = read_timeseries(out / "timeseries.csv")
    t = d["time"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(12.0) and np.allclose(np.diff(t), 0.05)
    T = t[-1] - t[0]
    for dof, scale in (("n", 1.0), ("e", 1.0), ("psi", 180.0 / math.pi)):
        e = d[f"ctrl.eta_ref.{dof}"] - d[f"plant.eta.{dof}"]
        if dof == "psi":
            e = (e + math.pi) % (2 * math.pi) - math.pi
        ise = np.trapezoid((e * scale) ** 2, t) / T
        assert summ["ise"][dof] == pytest.approx(ise, rel=1e-5, abs=1e-12), dof
        if "ctrl.eta_d.n" in d:
            ed = d[f"ctrl.eta_d.{dof}"] - d[f"plant.eta.{dof}"]
            if dof == "psi":
                ed = (ed + math.pi) % (2 * math.pi) - math.pi
            assert summ["ise_trajectory"][dof] == pytest.approx(np.trapezoid((ed * scale) ** 2, t) / T,
                                                                rel=1e-5, abs=1e-12)
    # the CSV carries every connected signal and the plant's ground truth
    header = open(out / "timeseries.csv").readline().strip().split(",")
    for c in load_ssd(system_dir / "SystemStructure.ssd").connections:
        assert f"{c.src}.{c.src_var}" in header
    for v in ("plant.eta.n", "plant.eta_lf.psi", "plant.eta_wf.e", "plant.nu.r", "plant.tau.X", "plant.thrust[2]"):
        assert v in header


def test_fault_event_reaches_the_plant(system_dir, tmp_path):
    p = _write(tmp_path, """
duration = 6.0
setpoints = [[0.0, 0.0, 0.0, 0.0]]
faults = [[2.0, "plant", "pos.dropout", true], [3.0, "plant", "thruster_failed[3]", true],
          [3.0, "ctrl", "thruster_failed[3]", true]]
""")
    out = tmp_path / "fault"
    s = run_scenario(p, out, fmu_dir=system_dir, record_interval=None, plots=False)
    assert [(a[0], a[1], a[2], a[3]) for a in s["events_applied"] if a[3] != "eta_ref.n" and
            not a[3].startswith("eta_ref")] == [(2.0, 2.0, "plant", "pos.dropout"),
                                                (3.0, 3.0, "plant", "thruster_failed[3]"),
                                                (3.0, 3.0, "ctrl", "thruster_failed[3]")]
    d = read_timeseries(out / "timeseries.csv")
    t = d["time"]
    after = t > 3.0 + 0.05
    assert np.all(d["plant.thrust[3]"][after] == 0.0)  # a failed thruster delivers nothing
    cnt = d["plant.pos.count"]
    assert cnt[t > 2.0].max() == cnt[np.searchsorted(t, 2.0)]  # no new position fix during the dropout


class _BadInput(Manipulator):
    """Writes an out-of-range input at t = 1 s, as a broken HIL bridge would."""

    def manipulate(self, sim, tick, t):
        if abs(t - 1.0) < 1e-9:
            sim.set("plant", "current.speed", 100.0)


def test_failing_fmu_keeps_the_record_and_writes_the_error(system_dir, tmp_path):
    out = tmp_path / "fail"
    with pytest.raises(SimulationError) as ei:
        run_scenario("case1", out, fmu_dir=system_dir, stop_time=5.0, extra_manipulators=[_BadInput()],
                     record_interval=None, plots=False)
    e = ei.value
    assert e.component == "plant" and e.time == pytest.approx(1.0)
    assert any("current.speed" in m for m in e.log)
    summ = json.loads((out / "summary.json").read_text())
    assert "plant" in summ["error"] and summ["error_detail"]["time"] == pytest.approx(1.0)
    assert any("current.speed" in m for m in summ["error_detail"]["log"])
    rows = list(csv.reader(open(out / "timeseries.csv")))
    assert float(rows[-1][0]) == pytest.approx(1.0) and len(rows) == 1 + 21
    assert len({len(r) for r in rows}) == 1


def test_cli_run_shortened(system_dir, tmp_path, capsys):
    from master.cli import main

    rc = main(["run", "case2", "--out", str(tmp_path / "c2"), "--stop-time", "4", "--fmus", str(system_dir),
               "--algorithm", "jacobi", "--seed", "3", "--no-plots", "--quiet"])
    assert rc == 0
    summ = json.loads((tmp_path / "c2" / "summary.json").read_text())
    assert summ["algorithm"] == "jacobi" and summ["seed"] == 3 and summ["run"]["end_time"] == pytest.approx(4.0)
    assert "ISE vs setpoint" in capsys.readouterr().out
    bad = _write(tmp_path, GOOD + "oops = 1\n")
    assert main(["run", str(bad), "--fmus", str(system_dir), "--quiet"]) == 2


def test_scenario_rates_set_the_step_sizes_and_the_sampled_fmus_periods(system_dir, tmp_path):
    from master.engine.api import Observer

    p = _write(tmp_path, """
duration = 4.0
setpoints = [[0.0, 0.0, 0.0, 0.0]]
[rates]
plant = 0.05
ekf = 0.2
ctrl = 0.2
""")
    seen = {}

    class Ts(Observer):
        def start(self, sim, t0):
            seen.update({c: sim.get(c, "Ts") for c in ("ekf", "ctrl")})

    s = run_scenario(p, tmp_path / "rates", fmu_dir=system_dir, plots=False, extra_observers=[Ts()])
    assert s["run"]["steps"] == {"plant": 80, "ekf": 20, "ctrl": 20}
    assert s["run"]["step_sizes"] == {"plant": 0.05, "ekf": 0.2, "ctrl": 0.2}
    assert seen == {"ekf": 0.2, "ctrl": 0.2}
