"""Record a scenario's full-precision trajectory, or compare two recordings.

The performance work changes numerical kernels, not models. This tool checks that
the trajectories stay the same: record at one commit, record at another, compare.

    python -m benchmarks.trajectory record OUT.npz [--scenario case1] [--stop-time 100] [--engine b|a]
    python -m benchmarks.trajectory compare BASE.npz NEW.npz [--rtol 1e-9] [--ise-digits 3]

``record`` runs the scenario (in-process models "b" by default, or FMI "a", which are
bit-identical, see docs/PERFORMANCE.md) with every column of the CSV recorder
(:meth:`master.engine.observers.CsvRecorder.default_columns`) at every base tick, and
stores them as float64 (the CSV keeps only 9 digits). ``compare`` prints, per column,
the largest difference relative to the column's scale (max |value| over the run, so a
signal crossing zero does not blow up the ratio) and exits 1 if any exceeds ``--rtol``.
``record`` also stores the run's ISE (:class:`master.engine.observers.IseObserver`, every
variant and DOF); ``compare`` prints both and, with ``--ise-digits N``, exits 1 unless
every ISE agrees to N significant digits (the check for kernels that change numerics at
round-off level, docs/PERFORMANCE.md). ``--rtol inf`` compares the ISE only.
To record a base commit, export it (``git archive BASE | tar -x -C DIR``) and run this
file with ``PYTHONPATH=DIR``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


class _Rec:
    """Observer storing every column at every tick (float64)."""

    def __init__(self):
        self.rows: list[list[float]] = []
        self.times: list[float] = []

    def start(self, sim, t0):
        from master.engine.observers import CsvRecorder

        self.columns = CsvRecorder.default_columns(sim)
        self.read = sim.reader(self.columns) if hasattr(sim, "reader") else (
            lambda: [sim.get(c, v) for c, v in self.columns])

    def observe(self, sim, tick, t):
        self.times.append(float(t))
        self.rows.append([float(x) for x in self.read()])

    def stop(self, sim, t, error):
        pass


def record(out: Path, scenario: str, stop_time: float, engine: str, fmu_dir: Path) -> None:
    from master.engine.execution import Execution
    from benchmarks.support.inprocess import InProcessExecution
    from master.engine.observers import EventManipulator, IseObserver
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario
    from master.system.ssd import load_ssd

    sc = load_scenario(scenario).with_overrides(duration=stop_time)
    fmu_dir = ensure_built(fmu_dir, quiet=True)  # the .ssd (and, for "a", the FMUs)
    make = Execution
    if engine == "b":
        def make(sysd, **kw):  # noqa: F811
            return InProcessExecution(sysd, mode="model", **kw)
    ex = make(load_ssd(fmu_dir / "SystemStructure.ssd"), algorithm="gauss-seidel",
              parameters=sc.fmu_parameters(), step_sizes=sc.rates or None)
    ex.add_manipulator(EventManipulator(sc.events()))
    ise = IseObserver()
    ex.add_observer(ise)
    rec = _Rec()
    ex.add_observer(rec)
    ex.run(sc.duration)
    names = np.array([f"{c}.{v}" for c, v in rec.columns])
    ise_names, ise_vals = [], []
    for variant, res in ise.results().items():
        for dof, v in (res or {}).items():
            ise_names.append(f"{variant}.{dof}")
            ise_vals.append(float(v))
    np.savez_compressed(out, time=np.array(rec.times), data=np.array(rec.rows), names=names,
                        ise_names=np.array(ise_names), ise=np.array(ise_vals))
    print(f"{out}: {len(rec.times)} ticks x {len(names)} columns ({sc.name}, {sc.duration:g} s, engine {engine})")


def _sig(x: float, digits: int) -> str:
    return f"{x:.{digits - 1}e}"


def compare_ise(a, b, digits: int | None) -> int:
    """Print each ISE of both recordings; with ``digits``, 1 unless all agree to that many
    significant digits (rounded in scientific notation)."""
    if "ise" not in a or "ise" not in b:
        print("no ISE in one recording (recorded before ISE was stored)")
        return 1 if digits else 0
    ia = dict(zip(a["ise_names"].tolist(), a["ise"].tolist()))
    ib = dict(zip(b["ise_names"].tolist(), b["ise"].tolist()))
    bad = 0
    for k in sorted(set(ia) & set(ib)):
        x, y = ia[k], ib[k]
        same = digits is None or _sig(x, digits) == _sig(y, digits)
        bad += not same
        rel = abs(y - x) / abs(x) if x else abs(y - x)
        print(f"  ISE {k:28s} base {x:.9g}  new {y:.9g}  rel {rel:.2e}{'' if same else '  DIFFERS'}")
    if digits:
        print(f"ISE verdict: {'FAIL' if bad else 'ok'} to {digits} significant digits ({bad} differ)")
    return 1 if bad else 0


def compare(base: Path, new: Path, rtol: float, ise_digits: int | None = None) -> int:
    a, b = np.load(base), np.load(new)
    ise_bad = compare_ise(a, b, ise_digits)
    na, nb = list(a["names"]), list(b["names"])
    common = [n for n in na if n in nb]
    only = sorted(set(na) ^ set(nb))
    if only:
        print(f"columns in one recording only (not compared): {only}")
    if a["time"].shape != b["time"].shape or not np.array_equal(a["time"], b["time"]):
        print("the two recordings have different time grids")
        return 1
    worst = []
    for n in common:
        x, y = a["data"][:, na.index(n)], b["data"][:, nb.index(n)]
        scale = max(float(np.max(np.abs(x))), 1e-300)
        d = float(np.max(np.abs(x - y)))
        worst.append((d / scale, d, n))
    worst.sort(reverse=True)
    bad = [w for w in worst if w[0] > rtol]
    identical = sum(1 for w in worst if w[1] == 0.0)
    print(f"{len(common)} columns x {a['time'].size} ticks: {identical} bit-identical; "
          f"largest relative differences (|new - base| / max|base|):")
    for r, d, n in worst[:8]:
        print(f"  {n:32s} {r:10.3e}  (abs {d:.3e})")
    print(f"verdict: {'FAIL' if bad else 'ok'} at rtol {rtol:g} ({len(bad)} columns above)")
    return 1 if bad or ise_bad else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.trajectory", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--scenario", default="case1")
    r.add_argument("--stop-time", type=float, default=100.0)
    r.add_argument("--engine", choices=("a", "b"), default="b")
    r.add_argument("--fmus", type=Path, default=Path("build/fmus"))
    c = sub.add_parser("compare")
    c.add_argument("base", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--rtol", type=float, default=1e-9)
    c.add_argument("--ise-digits", type=int, default=None, help="fail unless every ISE agrees to N significant digits")
    args = p.parse_args(argv)
    if args.cmd == "record":
        record(args.out, args.scenario, args.stop_time, args.engine, args.fmus)
        return 0
    return compare(args.base, args.new, args.rtol, args.ise_digits)


if __name__ == "__main__":
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    sys.exit(main())
