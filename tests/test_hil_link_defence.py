"""The HIL link against poisoned and impossible messages (no FMUs, loopback).

* A datagram with a valid CRC and the next sequence number but a timestamp
  from the future (1e300 s, now + 1e6 s) is refused as ``future``, never
  becomes a reference, and the genuine commands after it are applied: the
  link recovers instead of locking the plant in its safe state.
* The same for an NMEA fix dated in the future.
* A thrust or angle no thruster can have (1e300 N, 1e300 rad, beyond
  THRUST_MARGIN x f_max) is refused as ``implausible``, counted and logged, at
  the receiver and already at the sender.
"""
from __future__ import annotations

import logging
import math

import pytest

from master.hil import datagram as dg
from master.hil.bridges import DpCommandBridge, DpSensorBridge, PlantCommandBridge, PlantSensorBridge
from master.hil.freshness import Freshness
from master.hil.nmea import TRONDHEIM, NmeaReceiver, gga, hdt, rmc, sim_datetime, zda
from tests.helpers import StandInSim
from tests.helpers import settle as _settle
from tests.helpers import udp_pair as _pair

F_MAX = (21.9, 21.9, 10.0)  # N, CyberShip III (paper Section 5)


def _cmd(seq, t, thrust=(1.0, 2.0, 3.0), alpha=(0.1, 0.2, 0.3)):
    return dg.encode(dg.COMMAND, seq, t, list(thrust), list(alpha))


@pytest.mark.parametrize("t_poison", [1e300, "now+1e6"])
def test_one_datagram_from_the_future_does_not_lock_the_link_out(t_poison):
    rx = dg.DatagramReceiver(dg.COMMAND, max_age=0.5, max_skew=0.5)
    assert rx.feed(_cmd(0, 0.0), now=0.05)
    now = 0.15
    t_bad = now + 1e6 if t_poison == "now+1e6" else t_poison
    assert rx.feed(_cmd(1, t_bad), now=now) is None  # valid CRC, next seq: refused all the same
    assert rx.dropped["future"] == 1 and "ahead of the receiver's clock" in rx.last_error
    assert rx.last.seq == 0  # it did not become the reference
    for k in range(1, 20):  # the genuine commands that follow, one of them with the poisoned seq
        assert rx.feed(_cmd(k, 0.1 * k), now=0.1 * k + 0.05), rx.last_error
    assert rx.accepted == 20 and rx.dropped["future"] == 1 and rx.dropped["stale"] == 0


def test_skew_within_the_tolerance_is_accepted():
    rx = dg.DatagramReceiver(dg.COMMAND, max_skew=0.5)
    assert rx.feed(_cmd(0, 1.4), now=1.0)  # 0.4 s ahead: a clock offset within max_skew
    assert rx.feed(_cmd(1, 1.6), now=1.0) is None and rx.dropped["future"] == 1  # 0.6 s ahead


def test_freshness_refuses_bad_tolerances_by_name():
    for kw in ({"max_age": 0.0}, {"max_skew": -1.0}, {"max_skew": math.inf}, {"max_age": math.nan}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            Freshness(**kw)


def test_plant_recovers_after_a_poisoned_command_through_the_bridges(caplog):
    """Over UDP, through the plant's command bridge: commands every 0.1 s from
    the DP side, one poisoned datagram (timestamp 1e300, next seq) injected at
    t = 2 s. Every genuine command after it is applied on time, the plant never
    enters its safe state, and the refusal is counted."""
    a, b = _pair()
    dp = StandInSim({"ctrl": 2})
    plant = StandInSim({"plant": 1})
    tx = DpCommandBridge(a)
    rx = PlantCommandBridge(b, timeout=1.0, f_max=F_MAX)
    rx.start(plant, 0.0)
    applied = []
    for k in range(1, 121):  # 6 s
        t = k * 0.05
        dp.v[("ctrl", "thrust_cmd[1]")] = round(t, 6)
        tx.observe(dp, k, t)
        if k == 40:
            a.send(_cmd(tx._seq, 1e300))  # the forged datagram takes the next sequence number
        _settle()
        rx.manipulate(plant, k, t)
        applied.append((t, plant.v.get(("plant", "thrust_cmd[1]"))))
    st = rx.stats()
    assert st["commands"]["dropped"]["future"] == 1
    assert st["events"] == [] and not rx.safe
    # after the poison as before it: the newest command (sent every other plant tick, its
    # thrust the send time) is in force at every tick, none lost
    for t, thr in applied:
        assert t - 0.05 - 1e-9 <= thr <= t + 1e-9, (t, thr)
    a.close(); b.close()


def test_nmea_fix_from_the_future_is_refused_and_does_not_poison():
    rx = NmeaReceiver(max_age=0.5, max_skew=0.5)

    def fix(t):
        lat, lon = TRONDHEIM.to_latlon(1.0, 2.0)
        return (gga(sim_datetime(t), lat, lon) + "\r\n").encode()

    assert rx.feed(fix(1.0), now=1.02)[0]
    # a fix dated a year ahead (e.g. a wrong RMC/ZDA date), then genuine ones
    far = ("\r\n".join([zda(sim_datetime(1.2 + 365 * 86400.0)), hdt(0.3)]) + "\r\n").encode()
    assert rx.feed(far, now=1.22) == ([], [])
    lat, lon = TRONDHEIM.to_latlon(1.0, 2.0)
    assert not rx.feed((rmc(sim_datetime(1e6), lat, lon) + "\r\n").encode(), now=1.3)[0]  # RMC carries the date
    assert rx.dropped["future"] == 2
    for k in range(2, 20):
        p, _ = rx.feed(fix(1.0 + 0.2 * k), now=1.0 + 0.2 * k + 0.02)
        assert p, rx.last_error
    assert rx.dropped["stale"] == 0


# ----------------------------------------------------------------- impossible values
@pytest.mark.parametrize("thrust,alpha,what", [
    ((1e300, 0.0, 0.0), (0.0, 0.0, 0.0), "thrust"),
    ((0.0, -1e300, 0.0), (0.0, 0.0, 0.0), "thrust"),
    ((0.0, 0.0, 2.0 * 2 * 10.0 + 1.0), (0.0, 0.0, 0.0), "thrust"),  # beyond 2 x f_max of the bow thruster
    ((0.0, 0.0, 0.0), (0.0, 1e300, 0.0), "alpha"),
    ((0.0, 0.0, 0.0), (0.0, 0.0, -7.0), "alpha"),  # beyond 2 pi
])
def test_receiver_refuses_physically_impossible_commands(thrust, alpha, what):
    rx = dg.DatagramReceiver(dg.COMMAND, thrust_limit=dg.thrust_limits(F_MAX, 3))
    assert rx.feed(_cmd(0, 0.0, thrust, alpha), now=0.0) is None
    assert rx.dropped["implausible"] == 1 and what in rx.last_error and rx.last is None
    # at the limits themselves: accepted (saturated 21.9 N, a wrapped angle)
    assert rx.feed(_cmd(1, 0.1, (21.9, -21.9, 10.0), (math.pi, -math.pi, 2 * math.pi)), now=0.1)


def test_thrust_limits_follow_f_max_and_fall_back():
    assert dg.thrust_limits(F_MAX, 3) == pytest.approx((2 * 21.9, 2 * 21.9, 2 * 10.0))
    assert dg.thrust_limits([21.9, 0.0, None], 4) == pytest.approx((43.8, dg.THRUST_LIMIT, dg.THRUST_LIMIT,
                                                                    dg.THRUST_LIMIT))


def test_plant_bridge_never_applies_an_impossible_command():
    a, b = _pair()
    plant = StandInSim({"plant": 1})
    rx = PlantCommandBridge(b, timeout=1.0, f_max=F_MAX)
    rx.start(plant, 0.0)
    a.send(_cmd(0, 0.0, (1e300, 0.0, 0.0)))
    _settle()
    rx.manipulate(plant, 1, 0.05)
    assert ("plant", "thrust_cmd[1]") not in plant.v
    assert rx.rx.dropped["implausible"] == 1
    a.close(); b.close()


def test_senders_refuse_impossible_values_count_and_log(caplog):
    """The DP side does not send a command no thruster can deliver; the plant
    side does not send such feedback. Both count and log it (once, then every
    100th), and the next plausible command goes out with the next seq."""
    a, b = _pair()
    caplog.set_level(logging.WARNING, logger="dpcosim.hil")
    dp = StandInSim({"ctrl": 2})
    for i, f in enumerate(F_MAX, 1):
        dp.v[("ctrl", f"thruster[{i}].f_max")] = f
    tx = DpCommandBridge(a)
    tx.start(dp, 0.0)
    dp.v[("ctrl", "thrust_cmd[2]")] = 1e300
    for k in (1, 3, 5):  # the controller is due every other tick: it sends at odd ticks
        tx.observe(dp, k, 0.05 * k)
    dp.v[("ctrl", "thrust_cmd[2]")] = 5.0
    tx.observe(dp, 7, 0.35)
    _settle()
    got = [dg.decode(d) for d in b.recv_all()]
    assert [m.seq for m in got] == [0] and got[0].thrust[1] == 5.0
    st = tx.stats()
    assert st["commands_refused"]["implausible"] == 3 and "thruster 2" in st["commands_refused"]["last_error"]
    assert sum("not sent, implausible" in r.getMessage() for r in caplog.records) == 1

    plant = StandInSim({"plant": 1})
    for i, f in enumerate(F_MAX, 1):
        plant.v[("plant", f"thruster[{i}].f_max")] = f
    fb = PlantSensorBridge(a)
    fb.start(plant, 0.0)
    plant.v[("plant", "alpha[3]")] = 1e300
    fb.observe(plant, 1, 0.05)
    assert fb.stats()["feedback_refused"]["implausible"] == 1
    a.close(); b.close()


def test_dp_feedback_receiver_refuses_impossible_delivered_thrust():
    a, b = _pair()
    dp = StandInSim({"ekf": 2})
    rx = DpSensorBridge(b)
    rx.start(dp, 0.0)
    a.send(dg.encode(dg.FEEDBACK, 0, 0.0, [1e300, 0.0, 0.0], [0.0] * 3, [True, False, False]))
    _settle()
    rx.manipulate(dp, 1, 0.05)
    assert rx.fb.dropped["implausible"] == 1
    assert ("ekf", "thruster_failed[1]") not in dp.v  # nothing of it was used
    a.close(); b.close()
