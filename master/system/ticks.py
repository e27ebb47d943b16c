"""Integer-tick time: a step size as an exact fraction, the base step of several steps (their
greatest common divisor), and the number of base steps in a step."""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Iterable


def as_fraction(h: float) -> Fraction:
    """Exact rational value of a decimal step size (0.05 -> 1/20)."""
    return Fraction(repr(float(h))).limit_denominator(10**9)


def base_step_of(step_sizes: Iterable[float]) -> float:
    """Base step = greatest common divisor of the step sizes (s)."""
    fr = [as_fraction(h) for h in step_sizes]
    if not fr:
        raise ValueError("no step sizes")
    num = 0
    den = 1
    for f in fr:
        den = den * f.denominator // math.gcd(den, f.denominator)
    for f in fr:
        num = math.gcd(num, f.numerator * (den // f.denominator))
    return float(Fraction(num, den))


def ticks_of(h: float, base: float) -> int:
    """Number of base steps in a step h; refuses a step that is not a whole multiple."""
    r = as_fraction(h) / as_fraction(base)
    if r.denominator != 1 or r < 1:
        raise ValueError(f"step {h!r} s is not a whole multiple of the base step {base!r} s")
    return int(r)
