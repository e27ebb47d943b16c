"""DP capability analysis (master/studies/capability.py, master/studies/dnv.py):
the DNV-ST-0111 environment, the static (Level-1-style) check against the plant's own
dynamics, the search against a known limit, and a --quick analysis end to end with
its physics checks (time domain within the static limit, failure never above intact)
and its resume."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fmus.vessel_plant.model import VesselPlant
from fmus.vessel_plant.params import default_params
from master.studies import dnv
from master.studies.capability import CapabilityError, Search, load_spec, parse_spec

QUICK_SPEC = Path(__file__).with_name("capability_quick.toml")


def test_environment_table_is_monotone_and_interpolates():
    winds = [r[1] for r in dnv.DNV_TABLE]
    assert winds == sorted(winds) and [r[0] for r in dnv.DNV_TABLE] == list(range(12))
    for lo, hi in zip(dnv.DNV_TABLE[1:], dnv.DNV_TABLE[2:]):
        assert dnv.environment(lo[1])["Hs"] == pytest.approx(lo[2])
        mid = dnv.environment(0.5 * (lo[1] + hi[1]))
        assert mid["Hs"] == pytest.approx(0.5 * (lo[2] + hi[2])) and lo[3] <= mid["Tp"] <= hi[3]
        assert dnv.number_of(lo[1]) == lo[0] and dnv.number_of(hi[1] - 1e-6) == lo[0]
    with pytest.raises(ValueError, match="wind speed"):
        dnv.environment(40.0)


def test_ten_minute_wind_is_the_npd_mean_of_the_one_hour_wind():
    """(E1): the NPD relation taken forward from the 1-hour mean gives back the table's 10-minute
    mean; the 1-hour mean is the lower one, by 4-9 % over the table."""
    for u10 in (0.5, 5.4, 13.8, 20.7, 32.6):
        u0 = dnv.mean_wind_1h(u10)
        iu = 0.06 * (1.0 + 0.043 * u0)
        assert u0 * (1.0 - 0.41 * iu * math.log(600.0 / 3600.0)) == pytest.approx(u10, rel=1e-12)
        assert 0.90 * u10 < u0 < 0.96 * u10
    assert dnv.mean_wind_1h(0.0) == 0.0


@pytest.mark.parametrize("direction", [0.0, 40.0, 90.0, 135.0])
def test_spreading_factors_are_the_mean_drift_of_a_cos2_spread_sea(direction):
    """(E2) against the plant itself: the mean drift (W5) of long-crested seas from direction
    + d, weighted by cos^2 d over |d| <= 90 deg (trapezoid, 1 deg apart), equals the drift of the
    one sea with the (E2) coefficients."""
    p = default_params()
    p["drift.frequency_dependent"] = False
    ds = np.linspace(-90.0, 90.0, 181)
    w = np.cos(np.radians(ds)) ** 2
    loads = np.array([VesselPlant(dnv._plant_params(p, 20.7, direction + d, spreading=False))._tau_env(
        0.0, 1.0, (0.0, 0.0, 0.0)) for d in ds])
    spread = (loads * w[:, None]).sum(axis=0) / w.sum()
    one = VesselPlant(dnv._plant_params(p, 20.7, direction))._tau_env(0.0, 1.0, (0.0, 0.0, 0.0))
    scale = max(abs(x) for x in loads.ravel())
    assert np.allclose(one, spread, atol=2e-3 * scale)


@pytest.mark.parametrize("direction", [30.0, 90.0, 210.0])
def test_static_mean_load_equals_the_plants_own_forces(direction):
    """(S1) against the plant's dynamics: a vessel at rest, no thrust, steady wind, mean
    drift (no slow variation), the current as the plant's input: M nu'(0) from one tiny
    RK4 step is the total force, which must be the static mean load."""
    p = default_params()
    wind = 13.8
    pp = dnv._plant_params(p, wind, direction)
    pp.update({"drift.slow": False, "wave.mode": 0})
    plant = VesselPlant(pp)
    env = dnv.environment(wind)
    h = 1e-4
    plant.step(h, current_speed=env["current"] / math.sqrt(30.0), current_dir=pp["sea.dir"])
    nu = np.array([plant.output_dict()[f"nu.{k}"] for k in "uvr"])
    force = plant.M @ (nu / h)
    expected = np.array(dnv.mean_load(p, wind, direction))
    assert np.allclose(force, expected, rtol=2e-3, atol=1e-4 * np.abs(expected).max())
    assert np.abs(expected).max() > 1.0  # N: a real load at model scale


def test_static_limit_is_where_the_margin_crosses_one_and_failure_lowers_it():
    p = default_params()
    # the reflecting-wall drift (no long-wave reduction (W6)) puts CS3's limit inside the table
    p["drift.frequency_dependent"] = False
    for d in (60.0, 90.0, 120.0):
        v = dnv.static_limit(p, d)
        assert 0 < v < dnv.DNV_TABLE[-1][1]
        assert dnv.static_margin(p, v, d) >= 1.0 > dnv.static_margin(p, v + 0.1, d)
        # a lost thruster can only shrink the attainable set
        assert dnv.static_limit(p, d, failed=[1]) <= v + 1e-9


@pytest.mark.parametrize("v_true", [0.7, 3.0, 6.0, 9.9, 12.5, 19.0, 27.0, 33.0])
@pytest.mark.parametrize("start", [1, 5, 11])
@pytest.mark.parametrize("steps", [0, 1, 3])
def test_search_finds_a_known_limit(v_true, start, steps):
    """Against an oracle 'held iff wind <= v_true': the number is number_of(v_true) (capped at
    11), and the limiting wind brackets v_true to within one bisection step."""
    s = Search("intact", 0.0, start, dnv.MAX_NUMBER, steps)
    tried = set()
    while (w := s.next()) is not None:
        assert w not in tried
        tried.add(w)
        s.feed(w <= v_true + 1e-12)
    n, lim, capped = s.result
    if v_true >= dnv.DNV_TABLE[-1][1]:
        assert capped and n == dnv.MAX_NUMBER
        return
    assert n == dnv.number_of(v_true)
    step = (dnv.wind_of(n + 1) - dnv.wind_of(n)) / 2**steps
    assert lim <= v_true + 1e-12 < lim + step + 1e-9


def test_spec_refuses_bad_keys_by_name(tmp_path):
    with pytest.raises(CapabilityError, match="criteria.radius_m"):
        parse_spec({"criteria": {"radius_m": -1.0}}, tmp_path / "x.toml")
    with pytest.raises(CapabilityError, match="unknown key"):
        parse_spec({"wind": 3}, tmp_path / "x.toml")
    with pytest.raises(CapabilityError, match="failures.bad"):
        parse_spec({"failures": {"bad": "no_such_fault"}}, tmp_path / "x.toml")


def test_default_specs_load():
    cs3 = load_spec()
    assert len(cs3.directions) == 36 and cs3.cases == ["intact", "thruster1"]
    assert cs3.duration == pytest.approx(cs3.settle + round(3600 / math.sqrt(30)))
    sv = load_spec(Path(__file__).parents[1] / "master" / "capability" / "supply_vessel.toml", quick=True)
    assert sv.scale == 1.0 and len(sv.directions) == 12 and sv.failed_thrusters("main5") == [5]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    from master.cli import main

    out = tmp_path_factory.mktemp("capability")
    rc = main(["capability", str(QUICK_SPEC), "--quick", "--out", str(out), "--workers", "2"])
    assert rc == 0
    return out


def test_quick_end_to_end_outputs(quick_run):
    res = json.loads((quick_run / "capability.json").read_text())
    assert set(res) >= {"vessel", "criteria", "directions_deg", "cases", "runs", "wall_s"}
    assert res["directions_deg"] == [0.0, 90.0, 150.0]
    for case in ("intact", "thruster1"):
        c = res["cases"][case]
        assert len(c["dp_number"]) == len(c["limit_wind_mps"]) == 3
        for n, v in zip(c["dp_number"], c["limit_wind_mps"]):
            assert dnv.wind_of(n) <= v + 1e-9
    assert res["runs"] == len(list((quick_run / "runs").glob("*.json")))
    for f in ("capability.png", "capability.md", "footprints/dir_000.png", "footprints/dir_090.png"):
        assert (quick_run / f).stat().st_size > 0


def test_quick_time_domain_within_static_and_failure_within_intact(quick_run):
    """The physics checks: the time-domain limit never exceeds the static limit by more
    than one bisection step, and a failure case never holds more than one bisection step
    above the intact vessel."""
    res = json.loads((quick_run / "capability.json").read_text())
    assert all(not dirs for dirs in res["checks"]["time_domain_above_static"].values())
    assert not res["checks"]["failure_above_intact"]["thruster1"]
    it, fl = res["cases"]["intact"], res["cases"]["thruster1"]
    for i in range(3):
        step = (dnv.wind_of(min(it["dp_number"][i] + 1, 11)) - dnv.wind_of(it["dp_number"][i])) / 2
        assert fl["limit_wind_mps"][i] <= it["limit_wind_mps"][i] + step + 1e-9
        assert it["limit_wind_mps"][i] <= it["static_limit_wind_mps"][i] + step + 1e-9


def test_quick_resume_reads_the_finished_runs(quick_run):
    """Started again on the same folder, the analysis runs nothing and gives the same answer."""
    from master.cli import main

    before = json.loads((quick_run / "capability.json").read_text())
    assert main(["capability", str(QUICK_SPEC), "--quick", "--out", str(quick_run), "--workers", "1"]) == 0
    after = json.loads((quick_run / "capability.json").read_text())
    assert after["runs_new"] == 0 and after["runs_resumed"] == before["runs"]
    assert after["cases"] == before["cases"]
