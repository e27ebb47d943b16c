"""Figures of the paper cases as archives (docs/TOOLS.md, "The paper cases as archives"): per
case, the ISE against the step setpoint (Table 3's) of

* ``dpcosim run caseN --algorithm jacobi``,
* libcosim running ``caseN.ssp`` with its defaults (nothing set through its API), and
* our master running the unpacked archive with every FMU at the archive's one step
  (0.1 s: what OMSimulator does with it),

each from its own samples of the plant's true position and of the schedule's setpoint, by
the same trapezoid (master.engine.observers.IseObserver), and the largest difference of the
position from the first run's. Two readings of the setpoint at a sample time t:

* "as dpcosim run samples it" (what its summary.json holds): the controller's setpoint input
  as the master's observer reads it at t, before the events of t are written: the last
  setpoint before t, and at t = 0 the input's start value (0, 0, 0);
* "at its own time": the setpoint in force at t (Table 2: from its time on), the first one
  at t = 0.

They differ by one sample at t = 0 (Case 3's first setpoint is 2.5 m, 1.5 m, 59 deg away
from the start values) and at each switch.
Prints; asserts nothing (tests/test_case_archives.py asserts on short runs).

    python3 -m tests.case_archive_report [--fmus build/fmus] [--cases case1 case2 case3] [--controller dtvsc]
        [--stop-time T]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from master.engine.api import Observer
from master.engine.execution import Execution
from master.engine.observers import IseObserver
from master.studies.runner import DEFAULT_FMU_DIR, run_scenario
from master.system import build
from master.system.paper_system import PAPER_CASES, PAPER_COMPONENTS, SCHEDULE, case_ssp_name
from master.system.ssd import load_ssd
from master.system.system_files import write_system_files

ETA = [("plant", f"eta.{d}") for d in ("n", "e", "psi")]
REF = [("ctrl", f"eta_ref.{d}") for d in ("n", "e", "psi")]


class _Eta(Observer):
    def __init__(self):
        self.t, self.x = [], []

    def observe(self, sim, tick, t):
        self.t.append(t)
        self.x.append([float(sim.get(c, v)) for c, v in ETA])


class _Series:
    """What IseObserver reads, served from recorded series: the plant's eta at its samples,
    the controller's setpoint input from the schedule's samples (``before``: the last one
    before t and ``start`` at the first time; else the one in force at t)."""

    def __init__(self, eta_t, eta, ref_t, ref, before: bool, start=(0.0, 0.0, 0.0)):
        self.eta_t, self.eta, self.ref_t, self.ref = eta_t, eta, ref_t, ref
        self.before, self.start = before, start
        self.k = 0

    def variable(self, comp, var):
        if (comp, var) in ETA or (comp, var) in REF:
            return True
        raise KeyError(var)

    def get(self, comp, var):
        if (comp, var) in ETA:
            return self.eta[self.k, ETA.index((comp, var))]
        t = self.eta_t[self.k]
        if self.before:
            if self.k == 0:
                return self.start[REF.index((comp, var))]
            j = int(np.searchsorted(self.ref_t, t - 1e-9, side="left")) - 1
        else:
            j = int(np.searchsorted(self.ref_t, t + 1e-9, side="right")) - 1
        return self.ref[j, REF.index((comp, var))]


def _ise_of_series(eta_t, eta, ref_t, ref, before: bool) -> dict:
    sim = _Series(eta_t, eta, ref_t, ref, before)
    ise = IseObserver()
    ise.start(sim, eta_t[0])
    for k in range(len(eta_t)):
        sim.k = k
        ise.observe(sim, k, eta_t[k])
    return ise.results()["setpoint"]


def _libcosim(ssp: Path, stop: float):
    from master.engine.libcosim import LibcosimRun

    sched = [(SCHEDULE, f"eta_ref.{d}") for d in ("n", "e", "psi")]
    run = LibcosimRun(ssp, kind="ssp", record=ETA + sched, buffer=int(stop / 0.05) + 16)
    run.simulate_until(stop)

    def series(names):
        cols = []
        for c, v in names:
            i, var = run._var(c, v)
            get = run.obs.time_series_real_samples
            tp0, steps0, v0 = get(i, var.reference, 0, 3)  # step 0: the values after initialization (t = 0)
            tp, _, vals = get(i, var.reference, 1, int(stop / 0.05) + 8)  # after each step
            tp0, v0 = [x for x, k in zip(tp0, steps0) if k == 0], [x for x, k in zip(v0, steps0) if k == 0]
            cols.append((np.asarray(list(tp0) + list(tp), float) * 1e-9, np.asarray(list(v0) + list(vals), float)))
        return cols[0][0], np.column_stack([x for _, x in cols])

    return series(ETA), series(sched)


def _fmt(ise: dict) -> str:
    return ", ".join(f"{k} {ise[k]:.6g}" for k in ("n", "e", "psi"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmus", type=Path, default=None, help="a `dpcosim build` folder (default: build one)")
    ap.add_argument("--cases", nargs="*", default=list(PAPER_CASES))
    ap.add_argument("--controller", default="dtvsc", choices=["dtvsc", "pid"])
    ap.add_argument("--stop-time", type=float, default=None, help="s, a shorter run (default: the case's)")
    a = ap.parse_args(argv)
    fmus = a.fmus
    if fmus is None:
        fmus = DEFAULT_FMU_DIR
        build.build_all(fmus)
    write_system_files(fmus)
    with tempfile.TemporaryDirectory() as tmp:
        for case in a.cases:
            ssp = Path(fmus) / case_ssp_name(case, a.controller)
            rec = _Eta()
            w = time.perf_counter()
            s = run_scenario(case, Path(tmp) / case, fmu_dir=fmus, system=a.controller, algorithm="jacobi",
                             stop_time=a.stop_time, plots=False, extra_observers=[rec])
            wall = time.perf_counter() - w
            stop = s["scenario"]["duration"]
            t_m, x_m = np.array(rec.t), np.array(rec.x)

            w = time.perf_counter()
            (t_l, x_l), (r_t, r_x) = _libcosim(ssp, stop)
            wall_l = time.perf_counter() - w
            def both(t, x):
                return (f"as dpcosim run samples it: {_fmt(_ise_of_series(t, x, r_t, r_x, True))}; "
                        f"at its own time: {_fmt(_ise_of_series(t, x, r_t, r_x, False))}")

            print(f"{case}: dpcosim run --algorithm jacobi: summary.json ISE {_fmt(s['ise'])} ({wall:.0f} s wall)")
            print(f"{case}:   ISE of its samples {both(t_m, x_m)}")
            idx = np.searchsorted(t_m, t_l - 1e-9)
            print(f"{case}: libcosim, {ssp.name} with its defaults ({wall_l:.0f} s wall): max |eta - run| "
                  f"{np.max(np.abs(x_l - x_m[idx])):.3g}; ISE {both(t_l, x_l)}")

            w = time.perf_counter()
            folder = Path(tmp) / f"{case}_archive"
            with zipfile.ZipFile(ssp) as z:
                z.extractall(folder)
            one = _Eta()
            ex = Execution(load_ssd(folder), algorithm="jacobi",
                           step_sizes={c: 0.1 for c in (*PAPER_COMPONENTS, SCHEDULE)})
            ex.add_observer(one)
            ex.run(stop)
            t_o, x_o = np.array(one.t), np.array(one.x)
            idx = np.searchsorted(t_m, t_o - 1e-9)
            print(f"{case}: our master on the archive, every FMU at 0.1 s ({time.perf_counter() - w:.0f} s wall): "
                  f"max |eta - run| {np.max(np.abs(x_o - x_m[idx])):.3g}; ISE {both(t_o, x_o)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
