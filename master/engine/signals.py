"""SIGINT and SIGTERM during a run: a flag checked between two ticks, and the exception
that ends the run there (:class:`Stopped`)."""
from __future__ import annotations

import signal
import threading


class Stopped(KeyboardInterrupt):
    """The run was stopped by SIGINT or SIGTERM (``signum``) at ``time`` (s),
    between two ticks: observers flushed, nothing torn. A KeyboardInterrupt, so
    code that catches Ctrl-C catches it; the CLI prints one line and exits
    with 128 + signum (130 for SIGINT, 143 for SIGTERM), the shell convention."""

    def __init__(self, signum: int, time: float | None = None):
        self.signum = int(signum)
        self.time = time
        try:
            name = signal.Signals(self.signum).name
        except ValueError:
            name = f"signal {self.signum}"
        self.signal_name = name
        super().__init__(f"stopped by {name}" + ("" if time is None else f" at t = {time:g} s"))

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def defer_signals(restore: dict) -> list:
    """Turn SIGINT/SIGTERM during a run into a flag that :meth:`Execution.run`
    checks at each tick boundary (then it stops like a failing FMU: observers flushed,
    summary written). A KeyboardInterrupt raised while an FMU's own Python code runs
    (pythonfmu) left the instance unusable and fmi2Terminate segfaulted, losing
    summary.json. Main thread only; an ignored signal stays ignored. The previous
    handlers go into ``restore``."""
    flag: list = []
    if threading.current_thread() is not threading.main_thread():
        return flag
    for sg in (signal.SIGINT, signal.SIGTERM):
        try:
            old = signal.getsignal(sg)
            if old is signal.SIG_IGN or old is None:
                continue
            signal.signal(sg, lambda num, frame: flag.append(num))
            restore[sg] = old
        except (ValueError, OSError):  # pragma: no cover - not settable here
            pass
    return flag


__all__ = ["Stopped", "defer_signals"]
