"""Two-process HIL closed loop on loopback, in lockstep.

The plant role and the dp role run as two subprocesses (``dpcosim hil plant``
and ``dpcosim hil dp``) with ``--lockstep``: a barrier per tick in simulated
time (master.hil.roles.LockstepPacer), talking NMEA and thruster datagrams
over 127.0.0.1 only. Each role then computes exactly what it would at a
perfect real time, whatever the machine's load, so every verdict here is
independent of scheduling: the same run gives the same bytes. Compared
against the in-process run (all three FMUs in one Execution, Gauss-Seidel,
the master's default) of the same scenario and seed. Network impairments are
clocked by simulated time, so they are deterministic too (seeded).

Real-time behaviour (the same loop paced by the wall clock at RTF 10, its
spread over repeated runs, a one-hour soak) is measured by
``python -m benchmarks.bench_hil``, which prints figures and asserts nothing.
Bounded: each run is 60-120 s of simulation, a few s of wall time in
lockstep plus FMU loading; every subprocess has a hard timeout."""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import pytest

from master.hil.pair import run_pair
from master.hil.roles import position_rms, run_inprocess
from tests.helpers import assert_command_path

RTF = 10.0
SEED = 1
# the paper's controller; DPCOSIM_HIL_CONTROLLER=pid runs the same tests with the PID FMU
CONTROLLER = os.environ.get("DPCOSIM_HIL_CONTROLLER", "dtvsc")
pytestmark = pytest.mark.slow
# "Holding station", judged as a DP operator would: position warning and alarm limits of
# 3 m and 5 m full scale. These are typical operator settings for a supply vessel (an
# assumption, not from the paper); at 1:30 they are 0.10 m and 0.167 m.
WARNING_LIMIT = 3.0 / 30.0  # m, model scale
ALARM_LIMIT = 5.0 / 30.0  # m, model scale


def run_two_process(fmus: Path, out: Path, stop: float, plant_args=(), dp_args=(), timeout=240, lockstep=True):
    """Both roles as subprocesses (master.hil.pair); ``lockstep`` (default), or
    paced at RTF 10 (``--priority fifo``; the benchmark's mode)."""
    common = ["--seed", str(SEED), "--controller", CONTROLLER, "--barrier-timeout", "120"]
    common += ["--lockstep"] if lockstep else ["--rtf", str(RTF), "--priority", "fifo"]
    # --no-build (run_pair): the session fixture built the FMUs; do not write into its folder
    return run_pair(fmus, out, stop, common=common, plant_args=plant_args, dp_args=dp_args, timeout=timeout)


def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def hil_fmus(fmu_dir):
    return fmu_dir


@pytest.fixture(scope="module")
def reference(hil_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("hil_inprocess")
    ref = {}
    for a in ("gauss-seidel", "jacobi"):
        path = run_inprocess("case1", hil_fmus, out, stop_time=120.0, seed=SEED, controller=CONTROLLER, algorithm=a,
                             build=False)
        ref[a] = position_rms(path, "case1")
        ref[a]["csv"] = path
    return ref


def test_two_process_closed_loop_matches_in_process(hil_fmus, reference, tmp_path):
    """Real sensor precision (lat/lon to 7 decimals of minutes, heading to 0.001 deg)."""
    r = run_two_process(hil_fmus, tmp_path, 120.0)
    got = position_rms(tmp_path / "hil_plant.csv", "case1")
    print(f"two-process RMS {got['rms']:.5f} m; in-process gauss-seidel {reference['gauss-seidel']['rms']:.5f} m, "
          f"jacobi {reference['jacobi']['rms']:.5f} m")
    ref = reference["gauss-seidel"]  # the master's default
    assert got["rows"] == ref["rows"]  # the same 120 s at the same base step
    # Real NMEA precision quantizes position to 0.2 mm and heading to 0.001 deg. The exact path is
    # the fine-precision lockstep test below; here the loop must hold station as in-process does.
    # Quantization moves the trajectory: with the allocation's angle hold (the default) the RMS
    # over 120 s is within -1.6 .. +2.1 % of fine precision over seeds 1-5 (lockstep,
    # `python -m benchmarks.bench_hil_precision --seeds 1 2 3 4 5 --configs default`); without
    # the hold's turning cost it was -5.5 .. +35 %. The bound keeps that margin (30 %) for the
    # two processes, with the operator's warning limit on the excursion.
    assert abs(got["rms"] - ref["rms"]) <= 0.30 * ref["rms"], (got, reference)
    assert got["max"] < WARNING_LIMIT, got
    # the sensor path: every fix the plant made reached the filter (5 Hz / 10 Hz), nothing dropped
    nmea = r["dp"]["bridges"]["sensor_in"]["nmea"]
    assert nmea["dropped_total"] == 0
    # the dp's last tick (119.9 s) reads what the plant sent up to 119.9 s
    plant_rows = {round(float(r["time"]), 6): r for r in _rows(tmp_path / "hil_plant.csv")}
    first, last = plant_rows[0.0], plant_rows[119.9]
    for kind, col in (("position", "plant.pos.count"), ("heading", "plant.head.count")):
        assert nmea["accepted"][kind] == int(last[col]) - int(first[col]), (kind, nmea)
    assert nmea["accepted"]["position"] >= 120 * 5 - 1 and nmea["accepted"]["heading"] >= 120 * 10 - 1
    assert r["plant"]["events"] == []  # never in the safe state
    assert r["plant"]["realtime"]["mode"] == "lockstep" and r["plant"]["realtime"]["ticks"] == 2400
    assert r["dp"]["realtime"]["ticks"] == 1200


def test_lockstep_two_process_timing_is_the_in_process_timing(hil_fmus, reference, tmp_path):
    """With (unrealistically) fine NMEA precision, the two-process loop in
    lockstep reproduces the in-process Gauss-Seidel run.

    * The command path is exact: at every plant row t (the state after the
      plant's tick t - h_p) the applied thrust is, bit for bit, the command
      the controller computed at the newest t_cmd <= t - 2 h_p (its step
      [t_cmd, t_cmd + 0.1], recorded at t_cmd + 0.1 in the dp CSV): the
      command computed at t acts from the next plant step, as in Gauss-Seidel.
    * The trajectory differs from Gauss-Seidel only by the sensor
      quantization (1.9e-7 m, 1.7e-10 rad): it is at least 100 times closer to
      Gauss-Seidel than the Jacobi run is (Jacobi: one controller step more
      delay, the scale of a timing error)."""
    run_two_process(hil_fmus, tmp_path, 120.0, plant_args=["--decimals", "10", "--heading-decimals", "8"])
    plant = _rows(tmp_path / "hil_plant.csv")
    assert_command_path(plant, _rows(tmp_path / "hil_dp.csv"), h_p=0.05, h_c=0.1)
    gs, jac = _rows(reference["gauss-seidel"]["csv"]), _rows(reference["jacobi"]["csv"])
    assert len(plant) == len(gs) == len(jac)

    def max_dev(a, b):
        return max(math.hypot(float(x["plant.eta_lf.n"]) - float(y["plant.eta_lf.n"]),
                              float(x["plant.eta_lf.e"]) - float(y["plant.eta_lf.e"])) for x, y in zip(a, b))

    d_two, d_jac = max_dev(plant, gs), max_dev(jac, gs)
    got = position_rms(tmp_path / "hil_plant.csv", "case1")
    print(f"lockstep two-process vs gauss-seidel: max |d eta_lf| {d_two:.3g} m; jacobi vs gauss-seidel {d_jac:.3g} m; "
          f"RMS {got['rms']:.6f} vs {reference['gauss-seidel']['rms']:.6f} m")
    assert d_two <= 0.01 * d_jac, (d_two, d_jac)


def test_lockstep_runs_are_identical(hil_fmus, tmp_path):
    """The same lockstep run twice: the same bytes, whatever the scheduling."""
    a, b = tmp_path / "a", tmp_path / "b"
    run_two_process(hil_fmus, a, 30.0)
    run_two_process(hil_fmus, b, 30.0)
    for name in ("hil_plant.csv", "hil_dp.csv"):
        ra, rb = _rows(a / name), _rows(b / name)
        assert [{k: v for k, v in x.items() if k != "wall_s"} for x in ra] == \
               [{k: v for k, v in x.items() if k != "wall_s"} for x in rb], name


def test_loss_and_delay_still_hold_station(hil_fmus, reference, tmp_path):
    """10 % loss and 50 ms delay (model time) on both links."""
    imp = ["--impair-loss", "0.1", "--impair-delay", "0.05", "--impair-seed", "7"]
    r = run_two_process(hil_fmus, tmp_path, 120.0, plant_args=imp, dp_args=imp)
    got = position_rms(tmp_path / "hil_plant.csv", "case1")
    ref = reference["gauss-seidel"]
    print(f"impaired two-process RMS {got['rms']:.5f} m, max {got['max']:.4f} m; in-process {ref['rms']:.5f} m")
    # holding station: never beyond the alarm limit, RMS within the warning limit, no safe state
    assert got["max"] < ALARM_LIMIT, got
    assert got["rms"] < WARNING_LIMIT, got
    assert r["plant"]["events"] == []
    cmd = r["plant"]["bridges"]["command_in"]["commands"]
    sent = r["dp"]["bridges"]["command_out"]["commands_sent"]
    assert 0.8 * sent < cmd["accepted"] < 0.97 * sent  # ~10 % lost, the rest used
    imp_stats = r["plant"]["bridges"]["sensor_out"]["impairment"]
    assert 0.07 < imp_stats["lost"] / imp_stats["in"] < 0.13


def test_command_silence_triggers_safe_state_and_recovery(hil_fmus, tmp_path):
    """A 5 s silence on the command link (dp -> plant) from t = 30 s."""
    r = run_two_process(hil_fmus, tmp_path, 60.0, dp_args=["--impair-silence", "30:35"])
    ev = r["plant"]["events"]
    assert [e["event"] for e in ev] == ["enter_safe_state", "leave_safe_state"], ev
    # exact in lockstep: the last command before the silence is sent at 29.9 s (the end of the
    # controller step from 29.8 s) and reaches the plant's tick 29.85 s; the timeout of 1.0 s is
    # exceeded at the first tick more than 1.0 s later, 30.9 s. The first command after it is
    # sent at 35.0 s (computed at 34.9 s) and applied at the plant's tick 34.95 s.
    assert ev[0]["t"] == pytest.approx(30.9, abs=1e-6), ev
    assert ev[1]["t"] == pytest.approx(34.95, abs=1e-6), ev
    assert "enter safe state" in r["plant_log"] and "leave safe state" in r["plant_log"]
    rows = list(csv.DictReader(open(tmp_path / "hil_plant.csv")))
    safe = [row for row in rows if row["safe_state"] == "1"]
    assert safe
    for row in safe:  # zero thrust, held angles
        assert [float(row[f"plant.thrust_cmd[{i}]"]) for i in (1, 2, 3)] == [0.0, 0.0, 0.0]
        assert [float(row[f"plant.alpha_cmd[{i}]"]) for i in (1, 2, 3)] == \
            [float(safe[0][f"plant.alpha_cmd[{i}]"]) for i in (1, 2, 3)]
    # recovery: the position is held again at the end
    whole = position_rms(tmp_path / "hil_plant.csv", "case1")
    assert whole["max"] < ALARM_LIMIT, whole  # 5 s without thrust in calm water: a small drift
    end = position_rms(tmp_path / "hil_plant.csv", "case1", t_from=50.0)
    assert end["max"] < WARNING_LIMIT, end  # and back on station
