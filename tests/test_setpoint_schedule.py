"""The setpoint schedule FMU (fmus/setpoint_schedule): it switches to a point at the point's time
on a host's summed clock (not one step late), adds the operator's offset from the next step (no
direct feedthrough), and refuses points out of time order. Its FMI conformance is that of every
FMU (tests/test_conformance.py and the other per-FMU tests)."""
from __future__ import annotations

import math
from pathlib import Path

from tests.helpers import Fmu, assert_config_refused


def _schedule(fmu_dir) -> Path:
    return Path(fmu_dir) / "setpoint_schedule.fmu"


TABLE2_CASE1 = {"n_points": 2, "point[2].t": 1000.0, "point[2].n": 2.0, "point[2].e": 2.0,
                "point[2].psi": math.radians(20.0)}


def test_schedule_switches_at_the_point_time_on_a_summed_clock(fmu_dir):
    """100 steps of 0.1 s added up reach 10 s as 9.99999999999998 s (Case 3's switch at 1400 s
    comes as 1399.9999999998 s): the switch is in that step's outputs (the setpoint at t + h),
    not one step late; the outputs before it are the first point's."""
    with Fmu(_schedule(fmu_dir), params={**TABLE2_CASE1, "point[2].t": 10.0}) as f:
        assert [f.get(f"eta_ref.{d}") for d in ("n", "e", "psi")] == [0.0, 0.0, 0.0]
        for _ in range(99):
            f.step(0.1)
        assert f.t < 10.0 - 0.05 and f.get("eta_ref.n") == 0.0
        f.step(0.1)
        assert 10.0 - 1e-9 < f.t < 10.0  # the clock summed, as most hosts do, and fell short
        assert [f.get(f"eta_ref.{d}") for d in ("n", "e", "psi")] == [2.0, 2.0, math.radians(20.0)]


def test_schedule_adds_the_operators_offset_from_the_next_step(fmu_dir):
    with Fmu(_schedule(fmu_dir), params=TABLE2_CASE1) as f:
        f.step(0.1)
        f.set("offset.n", 0.5)
        assert f.get("eta_ref.n") == 0.0  # no direct feedthrough
        f.step(0.1)
        assert f.get("eta_ref.n") == 0.5


def test_schedule_refuses_points_out_of_time_order(fmu_dir):
    with Fmu(_schedule(fmu_dir), params={**TABLE2_CASE1, "point[2].t": 0.0}, init=False) as f:
        assert_config_refused(f, "point[2].t")
