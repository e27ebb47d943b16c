"""Wall and CPU time of two checkouts of dpcosim, run alternately: is the new code faster?

    python -m benchmarks.ab_trees BASE_DIR NEW_DIR [--engines a b] [--repeat 4] [--scenario case1]

On a shared machine the speed drifts by tens of per cent within minutes, so two benchmark
runs made one after the other compare the machine as much as the code. This runs each
engine of :mod:`benchmarks.support.measure` (``a``: FMI and our master, ``b``: the models
in-process, ...) for both checkouts in turn, swapping which goes first every round, each
in a fresh process with the checkout's own code (``PYTHONPATH``) and FMUs
(``DIR/build/fmus``, built there if missing or stale), and prints every run and, per engine,
the median run time and RTF, the median CPU time and the fastest run of each checkout.
A checkout of an older commit: ``git archive COMMIT | tar -x -C DIR``. For a figure that
does not drift at all, count instructions (``python -m benchmarks.bench --only-instructions``).
Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.support.measure import MARK, child_env  # noqa: E402  (this checkout's measurement protocol)

#: where a checkout keeps its one-run measurement, newest layout first (same options and output);
#: the second is where checkouts older than benchmarks/support kept it
MEASURE_MODULES = ("benchmarks/support/measure.py", str(Path("master", "studies", "profile.py")))


def _measure_module(tree: Path) -> str | None:
    for m in MEASURE_MODULES:
        if (tree / m).exists():
            return m.removesuffix(".py").replace("/", ".")
    return None


def _ensure_built(tree: Path) -> None:
    code = "from master.studies.runner import ensure_built; ensure_built('build/fmus', quiet=True)"
    subprocess.run([sys.executable, "-c", code], cwd=tree, env=child_env(tree), check=True)


def measure(tree: Path, kind: str, scenario: str, stop_time: float | None) -> dict:
    cmd = [sys.executable, "-m", _measure_module(tree), "--kind", kind, "--fmus", str(tree / "build" / "fmus"),
           "--scenario", scenario, "--no-breakdown"]
    if stop_time is not None:
        cmd += ["--stop-time", repr(stop_time)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=child_env(tree), cwd=tree)
    for line in p.stdout.splitlines():
        if line.startswith(MARK):
            return json.loads(line[len(MARK):])
    raise RuntimeError(f"{tree}: engine {kind} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.ab_trees", description=__doc__.split("\n\n")[0])
    ap.add_argument("base", type=Path, help="checkout of the old code")
    ap.add_argument("new", type=Path, help="checkout of the new code")
    ap.add_argument("--engines", nargs="+", default=["a", "b"])
    ap.add_argument("--repeat", type=int, default=4, help="rounds; each runs every engine once per checkout")
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--stop-time", type=float, default=None, help="shorter than the scenario (quick tries)")
    a = ap.parse_args(argv)
    trees = {"base": a.base.resolve(), "new": a.new.resolve()}
    for t in trees.values():
        if _measure_module(t) is None:
            ap.error(f"{t} is not a dpcosim checkout (none of {', '.join(MEASURE_MODULES)})")
        _ensure_built(t)
    runs: dict[tuple[str, str], list[dict]] = {(n, k): [] for n in trees for k in a.engines}
    for r in range(a.repeat):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        for k in a.engines:
            for name in order:
                m = measure(trees[name], k, a.scenario, a.stop_time)
                runs[(name, k)].append(m)
                print(f"  round {r + 1} engine {k:10s} {name:4s}  run {m['run_s']:6.2f} s  CPU {m['run_cpu_s']:6.2f} s  "
                      f"RTF {m['real_time_factor']:6.1f}", flush=True)
    print(f"{a.scenario}: medians of {a.repeat} alternating rounds (each engine, each checkout, a fresh process)")
    for k in a.engines:
        med = {}
        for name in trees:
            v = runs[(name, k)]
            med[name] = statistics.median(m["run_s"] for m in v)
            print(f"  {k:10s} {name:4s}  run {med[name]:6.2f} s (RTF {v[0]['duration_s'] / med[name]:6.1f})  "
                  f"CPU {statistics.median(m['run_cpu_s'] for m in v):6.2f} s  fastest {min(m['run_s'] for m in v):6.2f} s")
        print(f"  {k:10s} new / base, median run: {med['new'] / med['base']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
