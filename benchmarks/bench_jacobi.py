"""Station keeping under a Jacobi master (libcosim, SSP tools) against Gauss-Seidel,
and the loop's delay budget. Prints figures; asserts nothing.

    python3 -m benchmarks.bench_jacobi [--stop-time 60] [--table3] [--budget] [--controller dtvsc|pid]

1. Case 1, first ``--stop-time`` s (default 60): peak horizontal excursion
   max sqrt(e_n^2 + e_e^2) of the plant's true position (m) and peak heading
   error (deg), under Gauss-Seidel, under Jacobi as dpcosim runs it (the
   controller's ``delay.predict`` = 1, master.engine.execution.DELAY_PREDICT),
   and under Jacobi without the prediction (``delay.predict`` = 0, the
   behaviour before it existed: the cause).
2. ``--table3``: the Table 3 ISE (froude interpretation, against the step
   setpoint, full 2000 s cases) under both algorithms and their ratio.
3. ``--budget``: the delay budget. Case 1 under Gauss-Seidel, in-process, with
   ``d`` extra controller samples (0.1 s each) of transport delay on every
   controller output (a delay line between controller and plant/filter), for
   d = 0 .. --max-delay: peak excursion over the first half of the run (the
   start-up transient) and over the second half. *Stable*: the second-half peak
   < STABLE_M = 0.05 m, 5x the undelayed loop's ~0.01 m in calm Case 1 (a loop
   past its margin oscillates at decimetres to metres). *Held*: stable, and the
   whole run's peak < HELD_M = 0.1 m (the station-keeping bound of item 1).
   Once with ``delay.predict`` = 0 (no compensation) and once with
   ``delay.predict`` = d (the delay known to the controller; d <= 4).
"""
from __future__ import annotations

import argparse
import collections
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmus.common.delay import MAX_PREDICT_SAMPLES  # noqa: E402
from master.engine.api import Observer  # noqa: E402
from master.studies.runner import DEFAULT_FMU_DIR, ensure_built, run_scenario  # noqa: E402
from master.system.scenario import load_scenario  # noqa: E402

STABLE_M = 0.05  # m: second-half peak of a stable loop (module doc)
HELD_M = 0.1  # m: whole-run peak of a loop that held station (module doc)


class PeakObserver(Observer):
    """Peak |e_ne| (m) and |e_psi| (deg) of plant.eta against ctrl.eta_ref, per time window."""

    def __init__(self, edges):
        self.edges = list(edges)  # window boundaries, s
        self.peak_ne = [0.0] * (len(self.edges) - 1)
        self.peak_psi = [0.0] * (len(self.edges) - 1)

    def start(self, sim, t0):
        self.read = sim.reader([("plant", "eta.n"), ("plant", "eta.e"), ("plant", "eta.psi"),
                                ("ctrl", "eta_ref.n"), ("ctrl", "eta_ref.e"), ("ctrl", "eta_ref.psi")])

    def observe(self, sim, tick, t):
        n, e, psi, rn, re, rpsi = self.read()
        ne = math.hypot(n - rn, e - re)
        dpsi = abs(math.degrees(math.remainder(psi - rpsi, 2 * math.pi)))
        for w in range(len(self.edges) - 1):
            if self.edges[w] <= t <= self.edges[w + 1]:
                self.peak_ne[w] = max(self.peak_ne[w], ne)
                self.peak_psi[w] = max(self.peak_psi[w], dpsi)


def case1_peaks(fmu_dir, stop, out, system=None):
    rows = []
    for label, alg, pars in (("gauss-seidel", "gauss-seidel", None),
                             ("jacobi (delay.predict = 1)", "jacobi", None),
                             ("jacobi, no prediction (delay.predict = 0)", "jacobi", {"ctrl": {"delay.predict": 0}})):
        ob = PeakObserver([0.0, stop])
        run_scenario("case1", out / label.split()[0] / str(len(rows)), fmu_dir=fmu_dir, algorithm=alg,
                     stop_time=stop, parameters=pars, plots=False, extra_observers=[ob], system=system)
        rows.append((label, ob.peak_ne[0], ob.peak_psi[0]))
    gs = rows[0][1]
    print(f"Case 1, 0-{stop:g} s, controller {system or 'dtvsc'}: peak excursion of the true position from the setpoint")
    for label, ne, psi in rows:
        print(f"  {label:45s} {ne:8.4f} m  ({ne / gs:5.2f}x Gauss-Seidel)   heading {psi:6.3f} deg")


def table3(fmu_dir, out, system=None):
    res = {}
    for alg in ("gauss-seidel", "jacobi"):
        for case in ("case1", "case2", "case3"):
            s = run_scenario(case, out / alg / case, fmu_dir=fmu_dir, algorithm=alg, interpretation="froude",
                             plots=False, system=system)
            res[(alg, case)] = s["ise"]
    print("Table 3 (froude, ISE vs step setpoint; n, e in m2, psi in deg2): jacobi / gauss-seidel")
    for case in ("case1", "case2", "case3"):
        g, j = res[("gauss-seidel", case)], res[("jacobi", case)]
        print(f"  {case}: " + "   ".join(f"{d} {g[d]:.4g} -> {j[d]:.4g} ({(j[d] / g[d] - 1) * 100:+.1f} %)"
                                          for d in ("n", "e", "psi")))


def _delayed(cls, d):
    """The controller adapter class with its outputs delayed by d more samples."""

    class Delayed(cls):
        def create_model(self, params):
            super().create_model(params)
            self._line = collections.deque(maxlen=d + 1)

        def step_model(self, t, h, inputs):
            outs = list(super().step_model(t, h, inputs))
            if not self._line:
                self._line.extend([list(self.initial_outputs())] * d)
            self._line.append(outs)
            return self._line[0]

    return Delayed


def budget(fmu_dir, stop, max_delay):
    import benchmarks.support.inprocess as ip
    from master.engine.observers import EventManipulator
    from master.system.ssd import load_ssd

    sc = load_scenario("case1").with_overrides(duration=stop)
    orig = ip.adapter_class
    half = stop / 2
    print(f"Delay budget: Case 1, Gauss-Seidel, in-process, {stop:g} s; d extra samples of 0.1 s on the controller "
          f"outputs; peak excursion over [0, {half:g}] and [{half:g}, {stop:g}] s; stable: the latter < {STABLE_M} m; held: stable and both < {HELD_M} m")
    for predict in ("0", "d"):
        for d in range(max_delay + 1):
            if predict == "d" and d > MAX_PREDICT_SAMPLES:
                break

            def patched(mid, d=d):
                c = orig(mid)
                return _delayed(c, d) if mid in ("dtvsc", "dp_pid") else c

            ip.adapter_class = patched
            try:
                pars = sc.fmu_parameters()
                pars.setdefault("ctrl", {})["delay.predict"] = d if predict == "d" else 0
                ex = ip.InProcessExecution(load_ssd(fmu_dir / "SystemStructure.ssd"), algorithm="gauss-seidel",
                                           parameters=pars, step_sizes=sc.rates or None)
                ob = PeakObserver([0.0, half, stop])
                ex.add_manipulator(EventManipulator(sc.events()))
                ex.add_observer(ob)
                try:
                    ex.run(stop)
                    p1, p2 = ob.peak_ne
                    stable = p2 < STABLE_M
                    held = stable and p1 < HELD_M
                    verdict = (f"{p1:8.4f} m {p2:8.4f} m  {'stable' if stable else 'UNSTABLE'}, "
                               f"{'held' if held else 'not held'}")
                except Exception as e:  # a diverging loop can fail a step (allocation, non-finite state)
                    verdict = f"failed: {type(e).__name__}: {str(e)[:80]}"
            finally:
                ip.adapter_class = orig
            print(f"  delay.predict = {predict}, d = {d} ({d * 0.1:.1f} s): {verdict}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--stop-time", type=float, default=60.0)
    ap.add_argument("--table3", action="store_true", help="also Table 3 under both algorithms (6 runs of 2000 s)")
    ap.add_argument("--budget", action="store_true", help="also the delay budget sweep")
    ap.add_argument("--budget-time", type=float, default=200.0)
    ap.add_argument("--max-delay", type=int, default=5)
    ap.add_argument("--fmus", type=Path, default=None)
    ap.add_argument("--controller", choices=["dtvsc", "pid"], default="dtvsc",
                    help="controller of items 1 and 2 (the budget sweep uses dtvsc)")
    a = ap.parse_args(argv)
    fmu_dir = ensure_built(a.fmus or DEFAULT_FMU_DIR, quiet=True, rebuild_stale=a.fmus is None)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        system = None if a.controller == "dtvsc" else a.controller
        case1_peaks(fmu_dir, a.stop_time, out, system)
        if a.table3:
            table3(fmu_dir, out, system)
        if a.budget:
            budget(fmu_dir, a.budget_time, a.max_delay)
    return 0


if __name__ == "__main__":
    sys.exit(main())
