"""Network impairment layer for HIL tests.

:class:`Impairment` models what a network does to a stream of datagrams:

* ``loss``: each datagram is lost with this probability (0..1), independently
  (Bernoulli loss; a burst loss is a silence window);
* ``delay``: a fixed one-way delay (s), plus ``jitter``: a uniform random extra
  delay in [0, jitter] (s); datagrams whose delays cross are delivered out of
  order (natural reordering);
* ``reorder``: additionally, this fraction of datagrams is held back by
  ``reorder_delay`` (s) so that later ones overtake it;
* ``silence``: windows [(t_start, t_end), ...] (s) in which everything is lost.

Time is whatever clock the owner passes to :meth:`push`/:meth:`pop_due`. The
bridges pass their **simulation time**, so an impairment means the same in
physical terms at any real-time factor (a 50 ms delay is 50 ms of model time
at RTF 1 and at RTF 10). A seeded ``random.Random`` makes a test reproducible.

The sending bridges (:mod:`master.hil.bridges`) take an ``Impairment``: what
they send goes through :meth:`push`, and on every tick what is due leaves
through :meth:`pop_due` to the UDP endpoint.
"""
from __future__ import annotations

import heapq
import math
import random

__all__ = ["Impairment", "parse_silence"]


def parse_silence(text: str) -> list[tuple[float, float]]:
    """'10:15,40:42' -> [(10, 15), (40, 42)] (s); a malformed window is a SpecError naming it."""
    from master.system.spec import SpecError

    out = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        a, sep, b = part.partition(":")
        try:
            w = (float(a), float(b))
        except ValueError:
            raise SpecError("silence window", part, "expected START:END in s") from None
        if not sep or not w[1] > w[0] or not all(math.isfinite(x) for x in w):
            raise SpecError("silence window", part, "expected START:END with END > START (s)")
        out.append(w)
    return out


class Impairment:
    def __init__(self, loss: float = 0.0, delay: float = 0.0, jitter: float = 0.0, reorder: float = 0.0,
                 reorder_delay: float = 0.1, silence=(), seed: int | None = 0):
        for name, v, hi in (("loss", loss, 1.0), ("reorder", reorder, 1.0)):
            if not (math.isfinite(v) and 0.0 <= v <= hi):
                raise ValueError(f"{name} = {v!r}: allowed 0..{hi}")
        for name, v in (("delay", delay), ("jitter", jitter), ("reorder_delay", reorder_delay)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} = {v!r} s: must be >= 0")
        self.loss, self.delay, self.jitter = float(loss), float(delay), float(jitter)
        self.reorder, self.reorder_delay = float(reorder), float(reorder_delay)
        self.silence = [tuple(map(float, w)) for w in silence]
        for a, b in self.silence:
            if not b > a:
                raise ValueError(f"silence window ({a}, {b}): end must be after start (s)")
        self.rng = random.Random(seed)
        self._heap: list = []
        self._n = 0
        self.stats = {"in": 0, "lost": 0, "silenced": 0, "reordered": 0, "out": 0}

    @property
    def active(self) -> bool:
        return bool(self.loss or self.delay or self.jitter or self.reorder or self.silence)

    def silent(self, now: float) -> bool:
        return any(a <= now < b for a, b in self.silence)

    def push(self, item, now: float) -> None:
        """Offer one datagram at time ``now``."""
        self.stats["in"] += 1
        if self.silent(now):
            self.stats["silenced"] += 1
            return
        if self.loss and self.rng.random() < self.loss:
            self.stats["lost"] += 1
            return
        d = self.delay + (self.rng.uniform(0.0, self.jitter) if self.jitter else 0.0)
        if self.reorder and self.rng.random() < self.reorder:
            d += self.reorder_delay
            self.stats["reordered"] += 1
        self._n += 1
        heapq.heappush(self._heap, (now + d, self._n, item))

    def pop_due(self, now: float) -> list:
        """Datagrams whose delivery time is <= now (small tolerance for float
        sim times), in delivery order."""
        out = []
        h = self._heap
        while h and h[0][0] <= now + 1e-9:
            out.append(heapq.heappop(h)[2])
        self.stats["out"] += len(out)
        return out

    def pending(self) -> int:
        return len(self._heap)
