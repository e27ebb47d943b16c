"""The search of one (case, direction) over the DP numbers and the wind speed."""
from __future__ import annotations

import math

from master.studies import dnv
from master.studies.capability.spec import Spec


class Search:
    """The limit of one (case, direction). Numbers: integer bisection on the bracket
    (held, failed) = (0, max + 1), first trying ``start`` (the static number), so a
    monotone outcome is found in about log2(12) runs; then ``steps`` wind bisections of
    [V_n, V_n+1]. ``next()`` gives the wind speed to try (None when done), ``feed(held)``
    its outcome."""

    def __init__(self, case: str, direction: float, start: int, max_number: int, steps: int):
        self.case, self.direction, self.max_number, self.steps = case, direction, max_number, steps
        self.held_n, self.fail_n = 0, max_number + 1  # number 0 (calm) holds; above max: not tested
        self.n = max(1, min(start, max_number))
        self.lo = self.hi = None  # wind bracket during bisection
        self.done_steps = 0
        self.result: tuple[int, float, bool] | None = None  # (number, limit wind, capped at max)
        self.tried = 0

    def next(self) -> float | None:
        if self.result is not None:
            return None
        if self.lo is None:
            return dnv.wind_of(self.n)
        return 0.5 * (self.lo + self.hi)

    def feed(self, held: bool) -> None:
        self.tried += 1
        if self.lo is None:  # number bisection
            if held:
                self.held_n = self.n
            else:
                self.fail_n = self.n
            if self.fail_n - self.held_n > 1:
                self.n = (self.held_n + self.fail_n) // 2
                return
            if self.held_n >= self.max_number:
                self.result = (self.held_n, dnv.wind_of(self.held_n), True)
                return
            self.lo, self.hi = dnv.wind_of(self.held_n), dnv.wind_of(self.held_n + 1)
            if self.steps == 0:
                self.result = (self.held_n, self.lo, False)
            return
        mid = 0.5 * (self.lo + self.hi)
        if held:
            self.lo = mid
        else:
            self.hi = mid
        self.done_steps += 1
        if self.done_steps >= self.steps:
            self.result = (self.held_n, self.lo, False)

    def remaining_estimate(self) -> int:
        if self.result is not None:
            return 0
        if self.lo is None:
            return max(1, math.ceil(math.log2(max(2, self.fail_n - self.held_n)))) + self.steps
        return self.steps - self.done_steps


def static_limits(spec: Spec) -> dict[str, list[float]]:
    """Level-1-style static limit (m/s, full scale) per case and direction."""
    return {case: [dnv.static_limit(spec.plant_params, d, spec.failed_thrusters(case)) for d in spec.directions]
            for case in spec.cases}


