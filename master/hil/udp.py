"""Non-blocking UDP endpoints for HIL.

An :class:`UdpEndpoint` binds one local address (to receive) and sends to one
remote address. ``recv_all`` drains every datagram waiting in the socket
without blocking; ``send`` never blocks (a full socket buffer drops the
datagram, as the network would, and counts it). The default host is the
loopback 127.0.0.1; tests use only loopback.

Lockstep (``dpcosim hil ... --lockstep``): each role sends a tick marker
(``TICK_MAGIC`` + float64 sim time t) once everything it computed up to t
has been sent, and before reading at its tick t waits until the peer's
marker has reached t (:meth:`UdpEndpoint.wait_peer`). On one path (loopback,
one socket pair) datagrams arrive in the order sent, so the data of a tick
is in before its marker. Markers are consumed by the endpoint, never handed
to the bridges.
"""
from __future__ import annotations

import errno
import math
import select
import socket
import struct
import time

__all__ = ["UdpEndpoint", "parse_address", "LOOPBACK", "SYNC_MAGIC", "TICK_MAGIC", "sync_barrier"]

LOOPBACK = "127.0.0.1"
MAX_DATAGRAM = 65507  # bytes, the largest UDP payload over IPv4


def parse_address(text: str, default_host: str = LOOPBACK, resolve: bool = False) -> tuple[str, int]:
    """'HOST:PORT' or 'PORT' -> (host, port); a malformed one (or, with ``resolve``, a host
    that does not resolve to an IPv4 address) is a SpecError naming the address."""
    from master.system.spec import SpecError

    host, _, port = text.rpartition(":")
    host = host or default_host
    try:
        p = int(port)
    except ValueError:
        raise SpecError("address", text, "expected HOST:PORT or PORT, the port an integer") from None
    if not 0 <= p <= 65535:
        raise SpecError("address", text, f"port {p} out of range 0..65535")
    if resolve:
        try:
            socket.getaddrinfo(host, p, socket.AF_INET, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as e:
            raise SpecError("address", text, f"host {host!r} does not resolve: {e}") from None
    return host, p


class UdpEndpoint:
    """One non-blocking UDP socket: bound to ``local`` (``None`` = an
    ephemeral port on loopback, for send-only use), sending to ``remote``."""

    def __init__(self, local: tuple[str, int] | None = None, remote: tuple[str, int] | None = None,
                 *, rcvbuf: int = 1 << 20):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        where = local if local is not None else (LOOPBACK, 0)
        try:
            self.sock.bind(where)
        except OSError as e:  # in use, not an address of this host, no permission
            self.sock.close()
            from master.system.spec import SpecError

            raise SpecError("address", f"{where[0]}:{where[1]}", f"cannot listen there: {e.strerror or e}") from None
        self.sock.setblocking(False)
        self.remote = remote
        self.sent = 0
        self.send_errors = 0
        self.received = 0
        self.peer_time = -math.inf  # s, the newest tick marker of the peer (lockstep, see TICK_MAGIC)
        self.markers = 0
        self._held: list[tuple[bytes, float]] = []  # (data, peer_time when it arrived), not yet handed out
        self._last_tick: float | None = None
        self.release: float | None = None  # lockstep: hand out only data the peer sent before reaching this time

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, data: bytes, remote: tuple[str, int] | None = None) -> bool:
        to = remote or self.remote
        if to is None:
            raise ValueError("UdpEndpoint.send: no remote address")
        try:
            self.sock.sendto(data, to)
            self.sent += 1
            return True
        except (BlockingIOError, ConnectionRefusedError):
            self.send_errors += 1  # buffer full / nobody listening (ICMP): a lost datagram
            return False
        except OSError as e:
            if e.errno in (errno.ENOBUFS, errno.EAGAIN, errno.ECONNREFUSED):
                self.send_errors += 1
                return False
            raise

    def _read(self, limit: int = 10_000) -> list[tuple[bytes, float]]:
        """Every datagram waiting now, each with the peer's tick time when it
        arrived (it was sent after the peer reached that time); tick markers
        update ``peer_time`` and are not returned."""
        out = []
        for _ in range(limit):
            try:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # ICMP port unreachable of an earlier send
                continue
            if data.startswith(TICK_MAGIC) and len(data) == _TICK_SIZE:
                (t,) = struct.unpack_from("<d", data, len(TICK_MAGIC))
                if t > self.peer_time:
                    self.peer_time = t
                self.markers += 1
                continue
            out.append((data, self.peer_time))
        self.received += len(out)
        return out

    def recv_all(self, limit: int = 10_000) -> list[bytes]:
        """Every datagram received and not yet returned, in arrival order (tick
        markers excepted), without blocking. In lockstep (``release`` set by the
        pacer's wait) only those the peer sent before it reached ``release``:
        later ones belong to the peer's later ticks and are kept for those (a
        peer may run up to one of its steps ahead; what it sent then must not
        reach this tick, or the run would depend on scheduling)."""
        q = self._held + self._read(limit)
        r = self.release
        if r is None:
            self._held = []
            return [d for d, _ in q]
        self._held = [x for x in q if x[1] >= r]
        return [d for d, e in q if e < r]

    # -- lockstep (a barrier per tick in simulated time)
    def send_tick(self, t: float) -> None:
        """Tell the peer: everything this role computed up to sim time ``t`` (s) is sent."""
        self._last_tick = float(t)
        self.send(TICK_MAGIC + struct.pack("<d", float(t)))

    def wait_peer(self, t: float, timeout: float, resend: float = 0.2) -> float:
        """Block until the peer's tick marker reaches sim time ``t`` (s); returns
        the wall time waited (s). Data read meanwhile is kept for
        :meth:`recv_all`, which from now on hands out only what the peer sent
        before reaching ``t``. While waiting, our own last marker is re-sent every
        ``resend`` s (a lost marker only delays, never deadlocks). Raises
        TimeoutError after ``timeout`` s of wall time."""
        self.release = t
        if self.peer_time >= t:
            return 0.0
        w0 = time.monotonic()
        next_resend = w0 + resend
        while True:
            self._held += self._read()
            if self.peer_time >= t:
                return time.monotonic() - w0
            now = time.monotonic()
            if now - w0 > timeout:
                raise TimeoutError(f"HIL lockstep: the peer at {self.remote} did not reach t = {t:g} s within "
                                   f"{timeout:g} s (its last tick: {self.peer_time:g} s)")
            if now >= next_resend and self._last_tick is not None:
                self.send(TICK_MAGIC + struct.pack("<d", self._last_tick))
                next_resend = now + resend
            select.select([self.sock], [], [], min(resend, max(0.0, w0 + timeout - now)))

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


SYNC_MAGIC = b"DPSYNC1"  # start-barrier datagram; the bridges ignore it
TICK_MAGIC = b"DPTICK1"  # lockstep tick marker + float64 sim time; consumed by the endpoint itself
_TICK_SIZE = len(TICK_MAGIC) + 8


def sync_barrier(ep: UdpEndpoint, timeout: float = 60.0, linger: float = 0.05, period: float = 1e-3,
                 margin: float = 0.1) -> float:
    """Start barrier of two HIL processes; returns the agreed start time (UNIX s).

    Each side sends ``SYNC_MAGIC`` + its ready time (float64, ``time.time()``
    when it entered the barrier) to the peer every ``period`` s until the
    peer's has arrived, then keeps sending for ``linger`` s so that the peer
    sees ours too. Both sides then know both ready times and agree on
    ``max(ready_a, ready_b) + margin``, to be used as the pacers'
    ``start_at``. On one machine (one CLOCK_REALTIME) the two starts then
    coincide to within the sleep precision; across machines, to within their
    NTP offset. Other datagrams that arrive meanwhile are discarded (the peer
    has not started). Raises TimeoutError after ``timeout`` s."""
    import struct
    import time

    ready = time.time()
    msg = SYNC_MAGIC + struct.pack("<d", ready)
    t0 = time.monotonic()
    seen_at = None
    peer_ready = None
    while True:
        now = time.monotonic()
        if seen_at is not None and now - seen_at >= linger:
            return max(ready, peer_ready) + margin
        if now - t0 > timeout:
            raise TimeoutError(f"HIL start barrier: no peer at {ep.remote} within {timeout:g} s")
        ep.send(msg)
        for d in ep.recv_all():
            if d.startswith(SYNC_MAGIC) and len(d) == len(msg) and seen_at is None:
                seen_at = time.monotonic()
                (peer_ready,) = struct.unpack_from("<d", d, len(SYNC_MAGIC))
        time.sleep(period)
