"""Cost of one step of each model (plant, filter, controller) on the inputs of a real run.

    python -m benchmarks.bench_models [--scenario case1] [--stop-time 300] [--repeat 5]
    python -m benchmarks.bench_models --capture FILE [--stop-time 20]    # then, e.g. under callgrind:
    python -m benchmarks.bench_models --replay FILE --only plant [--steps N]

A model's trajectory depends only on its own inputs, so replaying the inputs that a
closed-loop run (in-process, :class:`benchmarks.support.inprocess.InProcessExecution`) fed to
each model, on a copy of the model taken before its first step, repeats that model's
work exactly, alone, without the master or the other models. Each replay also checks
that it reproduces the outputs of the run (it must, bit for bit: same code, same
inputs).

Figures: thread CPU time (``time.thread_time``, less disturbed by the other load on a
shared machine than wall time) per step, median and minimum over ``--repeat`` replays.
Instruction counts are immune to the load: ``--replay`` with ``--steps 0`` and with
``--steps N`` under ``valgrind --tool=callgrind`` give the instructions of N steps as
the difference (docs/PERFORMANCE.md). Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import copy
import pickle
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: component -> (module, class, method) of the model step that is replayed: the method
#: the FMU's adapter calls once per step (the controller's step on plain floats,
#: DtvscController.step_floats; ``--method step`` replays its array interface instead)
MODELS = {
    "plant": ("fmus.vessel_plant.model", "VesselPlant", "step"),
    "ekf": ("fmus.mr_ekf.ekf", "MrEkf", "step"),
    "ctrl": ("fmus.dtvsc.controller", "DtvscController", "step_floats"),
}
#: other methods an FMU may call per step instead (its model's compiled path): captured too, and
#: replayed by default when they are what the run called (the record's "method")
ALSO = {"ctrl": ("step_outputs",), "plant": ("step_inputs",)}


def _cls(comp):
    import importlib

    mod, name, _ = MODELS[comp]
    return getattr(importlib.import_module(mod), name)


def _plain(v):
    """Outputs as comparable plain values (lists, floats, dataclass fields)."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(v):
        return [_plain(getattr(v, f.name)) for f in dataclasses.fields(v)]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def capture(scenario: str, stop_time: float, fmu_dir: Path, identify: bool | None = None) -> dict:
    """Run the scenario in-process and record, per model: a deep copy before its first
    step, the arguments of every step and what each returned (and, for the filter,
    whose step returns nothing, the state after it). ``identify`` False: the filter's
    in-loop wave identification off (its wave-model changes between steps are not steps,
    so a replay of the steps alone is then the run)."""
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario

    fmu_dir = ensure_built(fmu_dir, quiet=True)
    sc = load_scenario(scenario).with_overrides(duration=stop_time)
    if identify is False:
        sc.filter = {**sc.filter, "identify": False, "wave_omega0": "first-guess"}
    rec: dict = {}
    originals = {}
    for comp in MODELS:
        cls = _cls(comp)
        for meth in (MODELS[comp][2], *ALSO.get(comp, ())):
            originals[comp, meth] = getattr(cls, meth)

            def wrapped(self, *args, _comp=comp, _meth=meth, _f=originals[comp, meth], **kw):
                r = rec.setdefault(_comp, {"model": None, "calls": [], "out": [], "method": _meth})
                if r["model"] is None:
                    r["model"] = copy.deepcopy(self)
                r["calls"].append((copy.deepcopy(args), copy.deepcopy(kw)))
                out = _f(self, *args, **kw)
                r["out"].append(_plain(out) if out is not None else (self.x.tolist(), self.P.tolist()))
                return out

            setattr(cls, meth, wrapped)
    try:
        run_inprocess(sc, fmu_dir)
    finally:
        for (comp, meth), f in originals.items():
            setattr(_cls(comp), meth, f)
    return rec


def _method(r: dict, comp: str, method: str | None = None) -> str:
    """The method to replay: the one asked for, else the one the run called."""
    return method or r.get("method") or MODELS[comp][2]


def run_inprocess(sc, fmu_dir: Path) -> None:
    """Run a loaded scenario in-process (model mode, as the captures are made)."""
    from benchmarks.support.inprocess import InProcessExecution
    from master.engine.observers import EventManipulator, IseObserver
    from master.system.ssd import load_ssd

    ex = InProcessExecution(load_ssd(fmu_dir / "SystemStructure.ssd"), mode="model", algorithm="gauss-seidel",
                            parameters=sc.fmu_parameters(), step_sizes=sc.rates or None)
    ex.add_manipulator(EventManipulator(sc.events()))
    ex.add_observer(IseObserver())
    ex.run(sc.duration)


def replay(r: dict, steps: int | None = None, method: str = "step") -> float:
    """Thread CPU seconds of replaying the (first ``steps``) steps on a copy of the model."""
    m = copy.deepcopy(r["model"])
    calls = r["calls"] if steps is None else r["calls"][:steps]
    step = getattr(m, method)
    c0 = time.thread_time()
    for args, kw in calls:
        step(*args, **kw)
    return time.thread_time() - c0


def reproduces(r: dict, method: str = "step") -> bool:
    """Replay once more and compare every step's outputs with the run's (untimed)."""
    m = copy.deepcopy(r["model"])
    step = getattr(m, method)
    for (args, kw), want in zip(r["calls"], r["out"]):
        out = step(*args, **kw)
        got = _plain(out) if out is not None else (m.x.tolist(), m.P.tolist())
        if got != want:
            return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_models", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--stop-time", type=float, default=300.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fmus", type=Path, default=Path("build/fmus"))
    ap.add_argument("--capture", type=Path, default=None, help="only record the run's model inputs into FILE")
    ap.add_argument("--replay", type=Path, default=None, help="replay a --capture FILE (no timing loop)")
    ap.add_argument("--only", choices=list(MODELS), default=None)
    ap.add_argument("--steps", type=int, default=None, help="with --replay: replay only the first N steps")
    ap.add_argument("--method", default=None,
                    help="with --replay: replay this method of the model on the captured arguments "
                         "(e.g. step, the controller's array interface)")
    a = ap.parse_args(argv)
    comps = [a.only] if a.only else list(MODELS)
    if a.replay:
        rec = pickle.loads(a.replay.read_bytes())
        for c in comps:
            cpu = replay(rec[c], a.steps, _method(rec[c], c, a.method))
            n = len(rec[c]["calls"]) if a.steps is None else min(a.steps, len(rec[c]["calls"]))
            print(f"{c}: {n} steps replayed, {cpu:.3f} s CPU")
        return 0
    rec = capture(a.scenario, a.stop_time, a.fmus)
    if a.capture:
        a.capture.write_bytes(pickle.dumps(rec))
        print(f"{a.capture}: " + ", ".join(f"{c} {len(rec[c]['calls'])} steps" for c in rec))
        return 0
    print(f"{a.scenario}, {a.stop_time:g} s: per-model step cost on the run's own inputs "
          f"(thread CPU time, {a.repeat} replays: median / min)")
    for c in comps:
        r = rec[c]
        n = len(r["calls"])
        per = [replay(r, None, _method(r, c)) / n * 1e6 for _ in range(a.repeat)]
        ok = reproduces(r, _method(r, c))
        print(f"  {c:6s} {statistics.median(per):7.1f} / {min(per):7.1f} us per step  ({n} steps; "
              f"outputs {'reproduced' if ok else 'DIFFER'})")
    return 0


if __name__ == "__main__":
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    sys.exit(main())
