"""Extension points of the master, after libcosim's design.

The *execution* owns the FMUs and time (integer ticks of a base step). The
*algorithm* (Gauss-Seidel or Jacobi, with per-FMU decimation) decides who
steps when. Everything else plugs in as:

* :class:`Observer`: reads values after each base tick (CSV recorder, ISE
  metrics, plots, HIL sensor output, progress);
* :class:`Manipulator`: writes values before each base tick (scenario
  events, fault injection, HIL network input).

Both see the running simulation through :class:`SimAccess`. Variables are
addressed as ``("component", "variable")`` with the names of the .ssd
(components) and of the modelDescription (variables).
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class SimAccess(Protocol):
    base_step: float  # s, duration of one tick

    def get(self, component: str, variable: str) -> Any:
        """Latest value of an FMU variable (output, input or parameter)."""

    def set(self, component: str, variable: str, value: Any) -> None:
        """Set an input (or, before initialization, a parameter)."""

    def is_due(self, component: str, tick: int) -> bool:
        """True if ``component`` does a communication step starting at ``tick``."""


class Observer:
    """Reads the simulation. All hooks are optional."""

    def start(self, sim: SimAccess, t0: float) -> None:
        pass

    def observe(self, sim: SimAccess, tick: int, t: float) -> None:
        """Called after all FMUs due at ``tick - 1`` have stepped, i.e. with
        the state at time t = tick * base_step."""

    def stop(self, sim: SimAccess, t: float, error: BaseException | None) -> None:
        """Called once at the end of a run whose ``start`` was called, also when the run
        failed (then with the error), so recorders can flush what they have."""


class Manipulator:
    """Writes into the simulation. All hooks are optional."""

    def start(self, sim: SimAccess, t0: float) -> None:
        pass

    def manipulate(self, sim: SimAccess, tick: int, t: float) -> None:
        """Called before the FMUs due at ``tick`` step from t = tick*base_step."""

    def stop(self, sim: SimAccess, t: float, error: BaseException | None) -> None:
        pass
