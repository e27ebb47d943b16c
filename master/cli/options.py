"""Command-line values checked as they are parsed: each converter gives argparse the value or
refuses it with the allowed range, which :class:`master.cli.Parser` prints as the one line
``dpcosim CMD: argument --OPT: REASON`` (exit status 2)."""
from __future__ import annotations

import argparse
import math
from typing import Callable


def _float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return x


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = False, unit: str = "",
           ) -> Callable[[str], float]:
    """A finite number in [lo, hi] (``lo_open``: lo excluded), ``unit`` for the message."""
    u = f" {unit}" if unit else ""

    def conv(text: str) -> float:
        x = _float(text)
        if lo is not None and (x < lo or (lo_open and x == lo)):
            raise argparse.ArgumentTypeError(f"{text} must be {'>' if lo_open else '>='} {lo:g}{u}")
        if hi is not None and x > hi:
            raise argparse.ArgumentTypeError(f"{text} must be <= {hi:g}{u}")
        return x

    conv.__name__ = "number"
    return conv


def integer(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An integer in [lo, hi]."""

    def conv(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if (lo is not None and n < lo) or (hi is not None and n > hi):
            raise argparse.ArgumentTypeError(f"{n} is outside [{'-inf' if lo is None else lo}, "
                                             f"{'+inf' if hi is None else hi}]")
        return n

    conv.__name__ = "integer"
    return conv


def priority(text: str) -> str | int:
    """Real-time scheduling: ``fifo`` (SCHED_FIFO, needs root or CAP_SYS_NICE) or an integer
    nice value (e.g. -10)."""
    if text == "fifo":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: 'fifo' or an integer nice value") from None


#: a duration or stop time, s
positive_seconds = number(0.0, lo_open=True, unit="s")
#: a real-time factor (simulated s per wall-clock s)
positive = number(0.0, lo_open=True)
#: a count of runs, seeds, workers or jobs
count = integer(1)
