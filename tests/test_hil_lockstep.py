"""The lockstep barrier of the HIL link (master.hil.udp, master.hil.roles),
without FMUs, over loopback: tick markers, what a tick may read, timeouts."""
from __future__ import annotations

import threading

import pytest

from master.hil.roles import LockstepPacer
from tests.helpers import udp_pair as _pair


def test_a_tick_reads_only_what_the_peer_sent_before_reaching_it():
    """The peer may run one of its steps ahead; what it sent then belongs to a
    later tick of ours and must not be read now (else the run would depend on
    scheduling)."""
    a, b = _pair()
    a.send(b"d1")
    a.send_tick(1.0)
    a.send(b"d2")  # sent after the peer reached 1.0
    a.send_tick(2.0)
    a.send(b"d3")
    b.wait_peer(1.0, timeout=5.0)
    assert b.recv_all() == [b"d1"]
    assert b.recv_all() == []  # d2 is still held
    b.wait_peer(2.0, timeout=5.0)
    assert b.recv_all() == [b"d2"]
    b.wait_peer(3.0 - 1.0, timeout=5.0)  # the same time again: nothing new
    assert b.recv_all() == []
    a.send_tick(3.0)
    b.wait_peer(3.0, timeout=5.0)
    assert b.recv_all() == [b"d3"]
    assert b.markers == 3
    a.close(); b.close()


def test_markers_are_never_handed_to_the_bridges_and_peer_time_only_advances():
    a, b = _pair()
    a.send_tick(5.0)
    a.send_tick(4.0)  # a late duplicate of an older marker
    a.send(b"x")
    b.wait_peer(5.0, timeout=5.0)
    assert b.peer_time == 5.0
    b.release = None  # real-time mode: everything, markers excepted
    assert b.recv_all() == [b"x"]
    a.close(); b.close()


def test_a_lost_marker_only_delays_the_peer():
    """A reached 1.0 but its marker was lost; A now waits for B's 1.5, which B
    cannot reach before it sees A's 1.0. A re-sends its last marker while it
    waits, so both proceed instead of deadlocking."""
    a, b = _pair()
    a._last_tick = 1.0  # A "sent" marker 1.0 ... and it was lost
    done = {}
    th = threading.Thread(target=lambda: done.setdefault("a", a.wait_peer(1.5, timeout=10.0, resend=0.05)))
    th.start()
    b.wait_peer(1.0, timeout=10.0)  # satisfied by A's re-sent marker
    b.send_tick(1.5)
    th.join(10.0)
    assert b.peer_time == 1.0 and a.peer_time == 1.5 and "a" in done
    a.close(); b.close()


def test_a_silent_peer_times_out_with_a_clear_error():
    a, b = _pair()
    with pytest.raises(TimeoutError, match="did not reach t = 1"):
        b.wait_peer(1.0, timeout=0.2)
    with pytest.raises(ValueError, match="tick_timeout"):
        LockstepPacer(b, tick_timeout=0.0)
    a.close(); b.close()
