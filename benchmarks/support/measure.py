"""One measured run of the system benchmark, each in a fresh process: wall and CPU time,
the breakdown and memory (:func:`measure`), or the instructions under callgrind
(:func:`count_instructions`).

``python -m benchmarks.support.measure --kind a --fmus DIR`` runs one and prints its figures
as JSON on a line starting with :data:`MARK` (used by ``python -m benchmarks.bench``).
"""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.support.timing import BreakdownTimer, LoopTimer, MemProbe, peak_rss_kb, rss_now_kb
from master.engine.threads import SINGLE_THREAD_ENV, limit_blas_threads

ROOT = Path(__file__).resolve().parents[2]
#: engine key -> what it is (the bench prints these)
KINDS = {
    "a": "(a) FMI, our master, gauss-seidel",
    "a-jacobi": "(a') FMI, our master, jacobi",
    "b": "(b) in-process models, no FMI",
    "b-adapter": "(b') in-process FMU adapters (Python FMI methods, no C/ctypes)",
    "b-jacobi": "(b-j) in-process models, no FMI, jacobi",
    "c": "(c) libcosim (libcosimpy 0.0.6)",
}


def measure(kind: str, fmu_dir, scenario: str = "case1", stop_time: float | None = None,
            out_dir=None, breakdown: bool = True) -> dict[str, Any]:
    """Run ``scenario`` once with engine ``kind`` (a key of :data:`KINDS`) in
    this process and return wall times (s), the breakdown and memory (kB).

    ``run_s``: from building the Execution to the end of the run (includes
    loading/instantiating the FMUs or models, excludes the interpreter start
    and FMU builds). ``loop_s``: the tick loop only. With ``out_dir`` the run
    goes through :func:`master.studies.runner.run_scenario` (streaming CSV recorder,
    ISE, summary.json; no plots), as a user's run does; otherwise only the
    ISE observer is attached (what every run has), as in the libcosim run."""
    from master.system.mapping import run_setup
    from master.system.scenario import load_scenario
    from master.system.ssd import load_ssd

    if kind not in KINDS:
        raise ValueError(f"engine {kind!r} not in {list(KINDS)}")
    fmu_dir = Path(fmu_dir)
    sc = load_scenario(scenario).with_overrides(duration=stop_time)
    res: dict[str, Any] = {"kind": kind, "what": KINDS[kind], "scenario": sc.name, "duration_s": sc.duration,
                           "rss_start_kb": rss_now_kb()}
    t0 = time.perf_counter()
    c0 = time.process_time()
    if kind == "c":
        from master.engine.libcosim import run_scenario_libcosim

        run_scenario_libcosim(fmu_dir / "SystemStructure.ssd", sc)
        res["run_s"] = time.perf_counter() - t0
        res["run_cpu_s"] = time.process_time() - c0
    else:
        from master.engine.execution import Execution
        from master.engine.observers import EventManipulator, IseObserver

        algorithm = "jacobi" if kind.endswith("jacobi") else "gauss-seidel"
        if kind.startswith("b"):
            from benchmarks.support.inprocess import InProcessExecution

            mode = "adapter" if kind == "b-adapter" else "model"

            def make(sysd, **kw):
                return InProcessExecution(sysd, mode=mode, **kw)
        else:
            make = Execution
        timer = BreakdownTimer() if breakdown else LoopTimer()
        mem = MemProbe()
        if out_dir is not None:
            from master.studies.runner import run_scenario

            run_scenario(sc, out_dir, fmu_dir=fmu_dir, algorithm=algorithm, plots=False, extra_observers=[mem, timer],
                         engine=make)  # a user's run, with the chosen engine
        else:
            sysd = load_ssd(fmu_dir / "SystemStructure.ssd")
            setup = run_setup(sc, sysd, algorithm)  # what every entry point gives the FMUs
            ex = make(sysd, algorithm=algorithm, parameters=setup.parameters, step_sizes=setup.rates or None)
            ex.add_manipulator(EventManipulator(setup.events))
            ex.add_observer(IseObserver())
            ex.add_observer(mem)
            ex.add_observer(timer)
            ex.run(sc.duration)
        res["run_s"] = time.perf_counter() - t0
        res["run_cpu_s"] = time.process_time() - c0
        res.update(timer.result(t0) if breakdown else {"loop_s": timer.loop_s, "loop_cpu_s": timer.loop_cpu_s,
                                                         "setup_s": timer.t_start - t0})
        res["rss_loop_start_kb"], res["rss_loop_end_kb"] = mem.first, mem.last
        res["rss_samples_kb"] = mem.samples
        res["chunks"] = mem.chunks  # (t_sim s, wall s since loop start, RSS kB)
    res["peak_rss_kb"] = peak_rss_kb()
    from fmus.common.jit import cache_counts

    # kernels loaded from the cache and compiled in this run (all FMUs' copies): a run that
    # compiled measured the compiler, and the report says so
    res["jit_cache_hits"], res["jit_compiled"] = cache_counts()
    res["real_time_factor"] = sc.duration / res["run_s"]
    return res


MARK = "@@dpcosim-measure@@ "


def child_env(root) -> dict[str, str]:
    """The environment of a measured process running the checkout at ``root``: single-threaded
    BLAS unless the caller chose otherwise, and that checkout first on the module path."""
    env = dict(os.environ)
    for k, v in SINGLE_THREAD_ENV.items():
        env.setdefault(k, v)
    env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def measure_subprocess(kind: str, fmu_dir, scenario: str = "case1", stop_time: float | None = None,
                       out_dir=None, breakdown: bool = True, timeout: float | None = None,
                       env: dict[str, str] | None = None) -> dict[str, Any]:
    """:func:`measure` in a fresh Python process (single-threaded BLAS), so
    that engines do not share imports, caches or peak-memory figures. ``env``: more
    environment variables for that process (e.g. an empty kernel cache)."""
    cmd = [sys.executable, "-m", "benchmarks.support.measure", "--kind", kind, "--fmus", str(fmu_dir), "--scenario", scenario]
    if stop_time is not None:
        cmd += ["--stop-time", repr(float(stop_time))]
    if out_dir is not None:
        cmd += ["--out", str(out_dir)]
    if not breakdown:
        cmd += ["--no-breakdown"]
    root = ROOT
    p = subprocess.run(cmd, capture_output=True, text=True, env={**child_env(root), **(env or {})}, timeout=timeout,
                        cwd=str(root))
    for line in p.stdout.splitlines():
        if line.startswith(MARK):
            return json.loads(line[len(MARK):])
    raise RuntimeError(f"measurement {kind} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")


def callgrind_total(path) -> int:
    """The total instruction count (event Ir) of a callgrind output file."""
    text = Path(path).read_text(errors="replace")
    for line in text.splitlines():
        if line.startswith(("summary:", "totals:")):
            return int(line.split()[1])
    raise RuntimeError(f"{path}: no 'summary:' or 'totals:' line (not a callgrind output file?)")


_MAGIC = ("from numba.core.registry import cpu_target; "
          "print(repr(cpu_target.target_context.codegen().magic_tuple()))")


def warm_jit_cache_for_valgrind(vg: str, py: str, kind: str, fmu_dir, scenario: str) -> None:
    """Compile the kernels for the CPU that valgrind presents, natively, before counting.

    valgrind emulates an older CPU (here 'haswell' for a host with AVX-512), so under it
    numba looks for kernels compiled for that CPU, finds none and compiles them under
    valgrind: about 30 minutes instead of seconds. numba keys its cache by (target, CPU
    name, CPU features); a native run with NUMBA_CPU_NAME / NUMBA_CPU_FEATURES set to what
    numba reports under valgrind fills exactly the entries the counted runs then load.
    Nothing to do when the kernels are interpreted."""
    from fmus.common import jit

    if not jit.enabled():
        return
    cpu = _valgrind_cpu(vg, py)
    if cpu is None:
        return  # unknown numba internals: the counted runs compile for themselves (slow, still correct)
    measure_subprocess(kind, fmu_dir, scenario, 1.0, breakdown=False,
                       env={"NUMBA_CPU_NAME": cpu[0], "NUMBA_CPU_FEATURES": cpu[1]})


@functools.cache
def _valgrind_cpu(vg: str, py: str) -> tuple[str, str] | None:
    """(CPU name, features) that numba reports under valgrind; asked once per process (about
    10 s under valgrind), whichever engines are counted."""
    import ast

    p = subprocess.run([vg, "-q", "--tool=none", py, "-c", _MAGIC], capture_output=True, text=True, timeout=900)
    try:
        _triple, cpu, features = ast.literal_eval(p.stdout.strip().splitlines()[-1])
    except (ValueError, SyntaxError, IndexError):
        return None
    return cpu, features


def count_instructions(kind: str, fmu_dir, scenario: str = "case1", span: tuple[float, float] = (10.0, 30.0),
                       valgrind: str | None = None, timeout: float | None = 3600.0) -> dict[str, Any]:
    """Instructions executed by one engine (callgrind's Ir count), for two stop times T1 < T2
    of the same scenario, each in a fresh process under ``valgrind --tool=callgrind``.

    The difference I(T2) - I(T1) is the cost of (T2 - T1) s of stepping, without the process
    start, the imports and the set-up, which both runs share; I(T1) - T1 x (that rate) is the
    start-up. Instruction counts repeat exactly for the same code, inputs and interpreter,
    whatever else the machine is doing, so this is the figure that compares two versions of
    the code on a shared machine (wall and CPU seconds drift there by tens of per cent).
    Seconds per instruction are not constant (memory, branches), so this is not an RTF.

    The interpreter is ``sys.executable`` resolved through symlinks: under a wrapper script
    (pyenv's shim) valgrind would count the shell instead."""
    import shutil
    import tempfile

    vg = valgrind or shutil.which("valgrind")
    if vg is None:
        raise RuntimeError("valgrind is not on PATH; install it (Debian: apt install valgrind) for --instructions")
    t1, t2 = float(span[0]), float(span[1])
    if not 0.0 < t1 < t2:
        raise ValueError(f"instruction span {span!r}: need 0 < T1 < T2 (s)")
    py = os.path.realpath(sys.executable)
    root = ROOT
    env = child_env(root)
    warm_jit_cache_for_valgrind(vg, py, kind, fmu_dir, scenario)
    totals = {}
    with tempfile.TemporaryDirectory(prefix="dpcosim_cg_") as tmp:
        for T in (t1, t2):
            out = Path(tmp) / f"cg_{kind}_{T:g}.out"
            cmd = [vg, "--tool=callgrind", f"--callgrind-out-file={out}", py, "-m", "benchmarks.support.measure",
                   "--kind", kind, "--fmus", str(fmu_dir), "--scenario", scenario, "--stop-time", repr(T),
                   "--no-breakdown"]
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=str(root))
            if p.returncode != 0 or not out.exists():
                raise RuntimeError(f"callgrind run of {kind} to {T:g} s failed (exit {p.returncode}):\n"
                                   f"{p.stderr[-3000:]}")
            totals[T] = callgrind_total(out)
    per_s = (totals[t2] - totals[t1]) / (t2 - t1)
    return {"kind": kind, "span_s": [t1, t2], "instructions": {f"{T:g}": n for T, n in totals.items()},
            "per_simulated_s": per_s, "startup": totals[t1] - t1 * per_s}


def print_instructions(res: dict[str, dict], out=None) -> None:
    out = out or sys.stdout
    print("instructions (callgrind Ir; exact for a given code and interpreter, whatever the load):", file=out)
    for k, r in res.items():
        t1, t2 = r["span_s"]
        print(f"  {KINDS[k]:64s} {r['per_simulated_s'] / 1e6:8.2f} M per simulated s ({t1:g}-{t2:g} s)   "
              f"start-up {r['startup'] / 1e9:6.2f} G", file=out)
    if "a" in res and "b" in res:
        print(f"  a/b, instructions per simulated s           {res['a']['per_simulated_s'] / res['b']['per_simulated_s']:6.3f}",
              file=out)
    if "a" in res and "c" in res:
        print(f"  c/a, instructions per simulated s           {res['c']['per_simulated_s'] / res['a']['per_simulated_s']:6.3f}",
              file=out)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m benchmarks.support.measure",
                                 description="one measured run (JSON on stdout); used by python -m benchmarks.bench")
    ap.add_argument("--kind", required=True, choices=list(KINDS))
    ap.add_argument("--fmus", type=Path, required=True)
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--stop-time", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-breakdown", action="store_true")
    a = ap.parse_args(argv)
    r = measure(a.kind, a.fmus, a.scenario, a.stop_time, a.out, breakdown=not a.no_breakdown)
    print(MARK + json.dumps(r), flush=True)
    return 0


if __name__ == "__main__":
    limit_blas_threads()
    sys.exit(main())

