"""The setpoint schedule, FMI-free: a piecewise-constant setpoint eta* = [n, e, psi]
(m, m, rad, earth frame {n}) that takes the value of point k from its time t_k on, as paper
Table 2 lists them (e.g. Case 1: (0, 0, 0 deg) from 0 s, (2 m, 2 m, 20 deg) from 1000 s).
Before the first point's time the first point holds. The setpoint is what a DP controller
receives as eta* (paper (18)); the controller's reference model makes a bounded trajectory
of it.

A switch at t_k counts as reached at a time t >= t_k - tol: a host's clock that adds up its
steps (t += h) reaches 1000 s as 999.9999999999 s, and the switch belongs to that step, not
the next one.
"""
from __future__ import annotations

import math

from ..common.errors import ParameterError

MAX_POINTS = 16  # points a schedule holds (Table 2 needs 3 at most)


class SetpointSchedule:
    """times: t_1 < t_2 < ... (s); points: (n m, e m, psi rad) per time."""

    def __init__(self, times, points):
        times = [float(t) for t in times]
        points = [tuple(float(x) for x in p) for p in points]
        if not 1 <= len(times) <= MAX_POINTS:
            raise ParameterError(f"'n_points' = {len(times)}: allowed range [1, {MAX_POINTS}]")
        if len(points) != len(times) or any(len(p) != 3 for p in points):
            raise ParameterError("one (n, e, psi) per point time")
        for k, t in enumerate(times, 1):
            if not (math.isfinite(t) and t >= 0.0):
                raise ParameterError(f"'point[{k}].t' = {t!r} s: must be finite and >= 0")
            if k > 1 and not t > times[k - 2]:
                raise ParameterError(f"'point[{k}].t' = {t!r} s: must be > 'point[{k - 1}].t' = {times[k - 2]!r} s "
                                     f"(the points in time order)")
        for k, p in enumerate(points, 1):
            for name, x in zip(("n", "e", "psi"), p):
                if not math.isfinite(x):
                    raise ParameterError(f"'point[{k}].{name}' = {x!r}: must be finite")
        self.times = times
        self.points = points

    def at(self, t: float, tol: float = 0.0) -> tuple[float, float, float]:
        """The setpoint (n m, e m, psi rad) at time t (s): the last point with t_k <= t + tol."""
        cur = self.points[0]
        for tk, p in zip(self.times, self.points):
            if tk <= t + tol:
                cur = p
            else:
                break
        return cur
