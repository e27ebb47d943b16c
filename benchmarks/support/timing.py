"""Where the wall time and memory of a run go: observers that time and sample an
:class:`master.engine.execution.Execution` or its in-process twin
(:mod:`benchmarks.support.inprocess`).

:class:`BreakdownTimer` is an ordinary :class:`~master.engine.api.Observer`. At
``start`` (after the FMUs are instantiated, before the first tick) it wraps,
per component, the slave's ``do_step`` (one fmi2DoStep, or one model step
in-process), ``push_inputs`` (the batched fmi2Set*) and ``pull_outputs``
(the batched fmi2Get*), and the ``observe`` / ``manipulate`` hooks of the
other observers and manipulators, with ``time.perf_counter`` accumulators.
At ``stop`` it has:

* ``loop_s``: wall time of the tick loop (start -> stop; excludes FMU
  loading/instantiation, which is ``setup_s`` when the caller gives the
  run's start time);
* per component: ``do_step_s``, ``set_s``, ``get_s`` and the call counts;
* ``observers_s`` / ``manipulators_s``;
* ``master_s`` = loop - everything above: the master itself (schedule,
  connection copies, publish, the Python loop) plus the timer's own cost
  (two ``perf_counter`` calls per wrapped call, about 0.1-0.2 us each,
  i.e. < 0.5 % of a step here).

The same wrapping is applied to FMI and in-process runs, so ratios compare
like with like. Add the timer *last* so it also times the observers added
before it.
"""
from __future__ import annotations

import os
import time
from typing import Any

from master.engine.api import Observer


class BreakdownTimer(Observer):
    def __init__(self):
        self.acc: dict[str, dict[str, float]] = {}
        self.obs_s = 0.0
        self.man_s = 0.0
        self.t_start = self.t_stop = None

    def _wrap(self, obj, attr: str, slot: list) -> None:
        f = getattr(obj, attr)
        pc = time.perf_counter
        if len(slot) > 2:  # also CPU time of this thread (slot[2]): the per-model figure
            tt = time.thread_time  # that the other load on a shared machine disturbs least

            def timed(*a):
                t, c = pc(), tt()
                try:
                    return f(*a)
                finally:
                    slot[0] += pc() - t
                    slot[1] += 1
                    slot[2] += tt() - c
        else:
            def timed(*a):
                t = pc()
                try:
                    return f(*a)
                finally:
                    slot[0] += pc() - t
                    slot[1] += 1

        setattr(obj, attr, timed)

    def start(self, sim, t0):
        self._slots: dict[str, dict[str, list]] = {}
        for c, s in sim._slaves.items():
            d = {"do_step": [0.0, 0, 0.0], "set": [0.0, 0], "get": [0.0, 0]}
            self._wrap(s, "do_step", d["do_step"])
            self._wrap(s, "push_inputs", d["set"])
            self._wrap(s, "pull_outputs", d["get"])
            self._slots[c] = d
        self._obs = [0.0, 0]
        self._man = [0.0, 0]
        for o in sim.observers:
            if o is not self:
                self._wrap(o, "observe", self._obs)
        for m in sim.manipulators:
            self._wrap(m, "manipulate", self._man)
        self.t_start = time.perf_counter()
        self.cpu_start = time.process_time()

    def stop(self, sim, t, error):
        self.t_stop = time.perf_counter()
        self.cpu_stop = time.process_time()

    def result(self, run_start: float | None = None) -> dict[str, Any]:
        loop = (self.t_stop or time.perf_counter()) - self.t_start
        comps = {}
        inside = 0.0
        for c, d in self._slots.items():
            comps[c] = {"do_step_s": d["do_step"][0], "do_step_cpu_s": d["do_step"][2],
                        "set_s": d["set"][0], "get_s": d["get"][0],
                        "steps": d["do_step"][1], "set_calls": d["set"][1], "get_calls": d["get"][1]}
            inside += d["do_step"][0] + d["set"][0] + d["get"][0]
        out = {"loop_s": loop, "loop_cpu_s": self.cpu_stop - self.cpu_start, "components": comps,
               "observers_s": self._obs[0], "manipulators_s": self._man[0],
               "master_s": loop - inside - self._obs[0] - self._man[0]}
        if run_start is not None:
            out["setup_s"] = self.t_start - run_start
        return out


__all__ = ["BreakdownTimer"]


class LoopTimer(Observer):
    """Wall and CPU time of the tick loop alone (``loop_s``, ``loop_cpu_s``)."""

    def start(self, sim, t0):
        self.t_start = time.perf_counter()
        self.cpu_start = time.process_time()

    def stop(self, sim, t, error):
        self.loop_s = time.perf_counter() - self.t_start
        self.loop_cpu_s = time.process_time() - self.cpu_start


class MemProbe(Observer):
    """RSS at loop start, every 20 000 ticks (1000 s at the 0.05 s base
    step) and at the end (kB). If the environment variable
    ``DPCOSIM_PROGRESS_FILE`` names a file, a line ``t_sim wall_s rss_kb``
    is appended there at each sample (so a long run can be watched, and the
    wall time per 1000 s chunk shows whether cost grows with time)."""

    def start(self, sim, t0):
        self.first = rss_now_kb()
        self.samples = [self.first]
        self.last = self.first
        self._t0 = t0
        self._w0 = time.perf_counter()
        self._pf = os.environ.get("DPCOSIM_PROGRESS_FILE")
        self.chunks: list[tuple[float, float, int]] = [(t0, 0.0, self.first)]

    def observe(self, sim, tick, t):
        if tick % 20000 == 0:
            r = rss_now_kb()
            self.samples.append(r)
            w = time.perf_counter() - self._w0
            self.chunks.append((t, w, r))
            if self._pf:
                with open(self._pf, "a") as f:
                    f.write(f"{t:.1f} {w:.3f} {r}\n")

    def stop(self, sim, t, error):
        self.last = rss_now_kb()
        self.samples.append(self.last)


def rss_now_kb() -> int:
    """Current resident set size of this process, kB (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)
    except OSError:
        return 0


def peak_rss_kb() -> int:
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # kB on Linux


__all__ = ["BreakdownTimer", "LoopTimer", "MemProbe", "rss_now_kb", "peak_rss_kb"]
