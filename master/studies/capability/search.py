"""The search of one (case, direction) over the DP numbers and the wind speed, and the verdict of
a trial over its seeds.

Trial (one environment: case, direction, wind speed): ``seeds`` runs with different seeds
(:meth:`Spec.seed_of`). **Verdict: the trial holds if every run holds** (all held); the runs go
one after the other and the first that does not hold decides, so a trial that fails costs as
few runs as it can. n runs of a window W each that all hold are the exposure of one run of n W
(the maximum excursion over n independent windows), so 3 seeds of the standard's 3 h test the
vessel for 9 h of the environment, from 3 independent starts.

Search (spec ``search``):

* ``"ascending"``: the standard's [2.4.4] ([A], [B]): numbers 1, 2, ... until the first that is not
  held; the number is the one before it;
* ``"from_static"``: from a start number (the Level-1 number for the intact case; the intact
  case's time-domain number for a failure case) downwards while not held, or upwards while held;
  the number is the highest held one whose next is not held. Where the outcome is monotone in
  the number the two give the same number (measured: docs/CAPABILITY.md, "Search"); this one
  runs far fewer held trials (a held trial costs ``seeds`` full windows, a failed one usually
  ends early).

A failure case is searched once the intact case of its direction has its number, and not above
it (a failure does not add capability; a failure-case run at a higher number would mostly test
the intact vessel before its failure).

Then ``steps`` halvings of [V_n, V_n+1] give the limiting wind (0: the table's wind of the
number, as Level 1's).
"""
from __future__ import annotations

from master.studies import dnv


class Trial:
    """The runs of one environment and their verdict (all held)."""

    def __init__(self, n_runs: int):
        self.n = n_runs
        self.results: dict[int, bool] = {}

    def feed(self, k: int, held: bool) -> None:
        self.results[k] = bool(held)

    @property
    def verdict(self) -> bool | None:
        """True when every run held, False at the first that did not (in run order), else None."""
        for k in range(self.n):
            if k not in self.results:
                return None
            if not self.results[k]:
                return False
        return True

    def needed(self) -> int | None:
        """The next run this trial needs (the first without a result), None when decided."""
        if self.verdict is not None:
            return None
        return next(k for k in range(self.n) if k not in self.results)


class Search:
    """The limit of one (case, direction). ``next()`` gives the wind speed to try (None when
    done), ``feed(held)`` the trial's verdict; ``result`` = (number, limit wind m/s, capped)."""

    def __init__(self, case: str, direction: float, start: int, max_number: int, steps: int,
                 mode: str = "from_static"):
        if mode not in ("from_static", "ascending"):
            raise ValueError(f"search mode {mode!r}")
        self.case, self.direction, self.max_number, self.steps, self.mode = case, direction, max_number, steps, mode
        self.n = 1 if mode == "ascending" else max(1, min(int(start), max_number))
        self.held_n: int | None = None  # highest number held
        self.fail_n: int | None = None  # lowest number not held
        self.lo = self.hi = None  # wind bracket during the bisection
        self.done_steps = 0
        self.result: tuple[int, float, bool] | None = None
        self.history: list[tuple[float, bool]] = []
        if max_number < 1:  # nothing above calm to try
            self.number = 0
            self.result = (0, 0.0, True)

    def next(self) -> float | None:
        if self.result is not None:
            return None
        if self.lo is None:
            return dnv.wind_of(self.n)
        return 0.5 * (self.lo + self.hi)

    def _number_found(self, n: int) -> None:
        if n >= self.max_number:
            self.result = (n, dnv.wind_of(n), True)
            return
        self.lo, self.hi = dnv.wind_of(n), dnv.wind_of(n + 1)
        if n == 0:
            self.lo = 0.0
        if self.steps == 0:
            self.result = (n, self.lo, False)

    def feed(self, held: bool) -> None:
        w = self.next()
        self.history.append((w, bool(held)))
        if self.lo is not None:  # wind bisection
            if held:
                self.lo = w
            else:
                self.hi = w
            self.done_steps += 1
            if self.done_steps >= self.steps:
                self.result = (self.number, self.lo, False)
            return
        if held:
            self.held_n = self.n if self.held_n is None else max(self.held_n, self.n)
        else:
            self.fail_n = self.n if self.fail_n is None else min(self.fail_n, self.n)
        if self.mode == "ascending":
            if not held:
                self.number = self.n - 1
                self._number_found(self.number)
            elif self.n >= self.max_number:
                self.number = self.n
                self._number_found(self.n)
            else:
                self.n += 1
            return
        # from_static: down while failing, up while holding
        if held and self.fail_n is None and self.n < self.max_number:
            self.n += 1
        elif not held and self.held_n is None and self.n > 1:
            self.n -= 1
        else:
            self.number = self.held_n if self.held_n is not None else 0
            self._number_found(self.number)

    def remaining_estimate(self) -> int:
        """Trials still to come, roughly (for the progress line)."""
        if self.result is not None:
            return 0
        if self.lo is None:
            return 2 + self.steps
        return self.steps - self.done_steps


__all__ = ["Trial", "Search"]
