"""FMI adapter of setpoint_schedule: parameters ``n_points`` and ``point[k].t/n/e/psi``
(k = 1..16), outputs ``eta_ref.n/e/psi`` for a controller's setpoint inputs (docs/INTERFACES.md,
docs/fmus/setpoint_schedule_model.md).

After doStep(t, h) the outputs are the setpoint at t + h plus the inputs ``offset.n/e/psi`` as
they were during the step (no direct feedthrough); at initialization, the setpoint at the start
time plus the offsets' start values. The offsets are an operator's relative move on top of the
schedule (a DP console's "move setpoint"), for a tool, a scenario event or a HIL bridge to write
while a system runs: the controller's own eta_ref inputs are then connected to this FMU, and a
connected input is overwritten at every step. A switch within 1e-6 h of the step's end counts as
reached (a summing host's clock, fmus/setpoint_schedule/schedule.py). Any communication step
h > 0 is accepted.
"""
from __future__ import annotations

import math

from ..common.adapter import FmuAdapter
from ..common.variables import Var
from .schedule import MAX_POINTS, SetpointSchedule

SWITCH_TOL = 1e-6  # relative to the step h: a switch this close to the step's end is reached in the step
_OUT = (("n", "m", "north"), ("e", "m", "east"), ("psi", "rad", "heading"))


class SetpointScheduleFmu(FmuAdapter):
    MODEL_NAME = "setpoint_schedule"
    DESCRIPTION = ("Setpoint schedule: piecewise-constant setpoint eta* = [n, e, psi] from a table of up to "
                   f"{MAX_POINTS} timed points (paper Table 2), for a DP controller's eta_ref inputs")
    DEFAULT_STEP = 0.1
    DEFAULT_STOP = 2000.0

    @classmethod
    def declare(cls):
        v = [Var(f"offset.{d}", causality="input", unit=u,
                 description=f"operator's offset of the setpoint {what}, added to the schedule's (0: the schedule)")
             for d, u, what in _OUT]
        v += [Var(f"eta_ref.{d}", causality="output", unit=u, depends_on=[],
                  description=f"setpoint {what} in {{n}}: the last point whose time is reached, plus offset.{d}")
              for d, u, what in _OUT]
        v.append(Var("n_points", type="Integer", causality="parameter", start=1, min=1, max=MAX_POINTS,
                     description="points of the schedule in use (point[1] .. point[n_points], in time order)"))
        for k in range(1, MAX_POINTS + 1):
            v.append(Var(f"point[{k}].t", causality="parameter", unit="s", min=0.0,
                         description=f"time from which point {k} holds (times increase with k; before point 1's "
                                     "time, point 1 holds)"))
            for d, u, what in _OUT:
                v.append(Var(f"point[{k}].{d}", causality="parameter", unit=u,
                             min=-2.0 * math.pi if d == "psi" else None, max=2.0 * math.pi if d == "psi" else None,
                             description=f"setpoint {what} of point {k}"))
        return v

    def create_model(self, p):
        n = int(p["n_points"])
        self.model = SetpointSchedule([p[f"point[{k}].t"] for k in range(1, n + 1)],
                                      [tuple(p[f"point[{k}].{d}"] for d, _, _ in _OUT) for k in range(1, n + 1)])

    def initial_outputs(self):
        return self._plus(self.model.at(self._start_time), self.input_values())

    def step_model(self, t, h, u):
        return self._plus(self.model.at(t + h, SWITCH_TOL * h), u)

    @staticmethod
    def _plus(point, offset) -> list:
        return [float(p) + float(o) for p, o in zip(point, offset)]
