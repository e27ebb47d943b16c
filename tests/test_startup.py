"""Start-up: one initial state for the whole system.

The scenario's ``[initial]`` state reaches the plant (``eta0.*``), the filter's
prior (``eta0.*``) and the reference's start (``ref.start = 1``,
``ref.eta0.*``), all through FMI parameters the master sets
(docs/INTERFACES.md, "Start-up").
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from master.studies.plots import read_timeseries
from master.studies.runner import run_scenario
from master.system.scenario import load_scenario

FORMER_PREFILTER = {"ref.mode": 1, "ref.derive": False, **{f"ref.Kp.{d}": 0.2 for d in ("n", "e", "psi")},
                    "V.u": 0.11, "V.v": 0.11, "V.r": math.radians(10.0),
                    **{f"rho_star.{d}": 0.005 for d in ("u", "v", "r")}}
PSI0 = math.degrees(math.atan2(2.5, 1.5))  # deg, Case 3's first setpoint heading (Table 2): 59.04


def test_one_initial_state_reaches_plant_filter_and_reference():
    sc = load_scenario("case3")
    p = sc.fmu_parameters()
    assert math.degrees(p["plant"]["eta0.psi"]) == pytest.approx(PSI0, abs=1e-9)
    for k in ("n", "e", "psi"):
        assert p["ekf"][f"eta0.{k}"] == p["plant"][f"eta0.{k}"]
        assert p["ctrl"][f"ref.eta0.{k}"] == p["plant"][f"eta0.{k}"]
    assert p["ctrl"]["ref.start"] == 1


def _max_heading_dev(system_dir, out, overrides) -> float:
    """Largest |psi - 59.04 deg| of the true heading (deg) over the first 60 s of Case 3, and the
    final distance to the first setpoint (m)."""
    run_scenario("case3", out, fmu_dir=system_dir, stop_time=60.0, plots=False, parameters=overrides)
    d = read_timeseries(out / "timeseries.csv")
    dev = np.abs(np.degrees(np.angle(np.exp(1j * (d["plant.eta.psi"] - math.radians(PSI0))))))
    return float(dev.max()), math.hypot(d["plant.eta.n"][-1] - 2.5, d["plant.eta.e"][-1] - 1.5)


def test_case3_started_at_first_heading_holds_it(system_dir, tmp_path):
    """Case 3 started at the tank origin with psi = 59.04 deg (the reading case3-origin), the
    direct-form reference (ref.mode 0, whose start-up this checks; the track's faster surge
    couples up to 4.5 deg into yaw in this move): the true heading stays within 3 deg of
    59.04 deg for the first 60 s while the vessel moves 2.9 m to the first setpoint."""
    origin = {"plant": {"eta0.n": 0.0, "eta0.e": 0.0}, "ekf": {"eta0.n": 0.0, "eta0.e": 0.0},
              "ctrl": {"ref.eta0.n": 0.0, "ref.eta0.e": 0.0, "ref.mode": 0}}
    dev, dist = _max_heading_dev(system_dir, tmp_path, origin)
    assert dev < 3.0, dev
    assert dist < 0.5  # the move itself happened (not a vessel that sat still)


def test_former_start_up_drags_the_heading(system_dir, tmp_path):
    """Contrast, with the former pre-filter controller in both runs: the former start-up (filter
    prior psi = 0, pre-filter eta_d from the filter's first estimate) first turns the vessel
    towards 0 and leaves the 3 deg band, several times further than the same controller started
    from the one initial state. So it is the start-up, not the controller, that drags it."""
    shared, _ = _max_heading_dev(system_dir, tmp_path / "shared", {"ctrl": dict(FORMER_PREFILTER)})
    former, _ = _max_heading_dev(system_dir, tmp_path / "former",
                                 {"ekf": {"eta0.psi": 0.0}, "ctrl": {**FORMER_PREFILTER, "ref.start": 0}})
    assert former > 3.0 and former > 3.0 * shared, (former, shared)
