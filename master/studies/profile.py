"""Where the wall time of a run goes: a timing observer for
:class:`master.engine.execution.Execution` and its in-process twin.

:class:`BreakdownTimer` is an ordinary :class:`~master.engine.api.Observer`. At
``start`` (after the FMUs are instantiated, before the first tick) it wraps,
per component, the slave's ``do_step`` (one fmi2DoStep, or one model step
in-process), ``push_inputs`` (the batched fmi2Set*) and ``pull_outputs``
(the batched fmi2Get*), and the ``observe`` / ``manipulate`` hooks of the
other observers and manipulators, with ``time.perf_counter`` accumulators.
At ``stop`` it has:

* ``loop_s``: wall time of the tick loop (start -> stop; excludes FMU
  loading/instantiation, which is ``setup_s`` when the caller gives the
  run's start time);
* per component: ``do_step_s``, ``set_s``, ``get_s`` and the call counts;
* ``observers_s`` / ``manipulators_s``;
* ``master_s`` = loop - everything above: the master itself (schedule,
  connection copies, publish, the Python loop) plus the timer's own cost
  (two ``perf_counter`` calls per wrapped call, about 0.1-0.2 us each,
  i.e. < 0.5 % of a step here).

The same wrapping is applied to FMI and in-process runs, so ratios compare
like with like. Add the timer *last* so it also times the observers added
before it.
"""
from __future__ import annotations

import time
from typing import Any

from master.engine.api import Observer


class BreakdownTimer(Observer):
    def __init__(self):
        self.acc: dict[str, dict[str, float]] = {}
        self.obs_s = 0.0
        self.man_s = 0.0
        self.t_start = self.t_stop = None

    def _wrap(self, obj, attr: str, slot: list) -> None:
        f = getattr(obj, attr)
        pc = time.perf_counter
        if len(slot) > 2:  # also CPU time of this thread (slot[2]): the per-model figure
            tt = time.thread_time  # that the other load on a shared machine disturbs least

            def timed(*a):
                t, c = pc(), tt()
                try:
                    return f(*a)
                finally:
                    slot[0] += pc() - t
                    slot[1] += 1
                    slot[2] += tt() - c
        else:
            def timed(*a):
                t = pc()
                try:
                    return f(*a)
                finally:
                    slot[0] += pc() - t
                    slot[1] += 1

        setattr(obj, attr, timed)

    def start(self, sim, t0):
        self._slots: dict[str, dict[str, list]] = {}
        for c, s in sim._slaves.items():
            d = {"do_step": [0.0, 0, 0.0], "set": [0.0, 0], "get": [0.0, 0]}
            self._wrap(s, "do_step", d["do_step"])
            self._wrap(s, "push_inputs", d["set"])
            self._wrap(s, "pull_outputs", d["get"])
            self._slots[c] = d
        self._obs = [0.0, 0]
        self._man = [0.0, 0]
        for o in sim.observers:
            if o is not self:
                self._wrap(o, "observe", self._obs)
        for m in sim.manipulators:
            self._wrap(m, "manipulate", self._man)
        self.t_start = time.perf_counter()
        self.cpu_start = time.process_time()

    def stop(self, sim, t, error):
        self.t_stop = time.perf_counter()
        self.cpu_stop = time.process_time()

    def result(self, run_start: float | None = None) -> dict[str, Any]:
        loop = (self.t_stop or time.perf_counter()) - self.t_start
        comps = {}
        inside = 0.0
        for c, d in self._slots.items():
            comps[c] = {"do_step_s": d["do_step"][0], "do_step_cpu_s": d["do_step"][2],
                        "set_s": d["set"][0], "get_s": d["get"][0],
                        "steps": d["do_step"][1], "set_calls": d["set"][1], "get_calls": d["get"][1]}
            inside += d["do_step"][0] + d["set"][0] + d["get"][0]
        out = {"loop_s": loop, "loop_cpu_s": self.cpu_stop - self.cpu_start, "components": comps,
               "observers_s": self._obs[0], "manipulators_s": self._man[0],
               "master_s": loop - inside - self._obs[0] - self._man[0]}
        if run_start is not None:
            out["setup_s"] = self.t_start - run_start
        return out


__all__ = ["BreakdownTimer"]


# ---------------------------------------------------------------------------
# One measured run (used by ``python -m master.bench``, each in its own process)
# ---------------------------------------------------------------------------
import functools as _functools
import json as _json
import os as _os
import subprocess as _subprocess
import sys as _sys
from pathlib import Path as _Path
from master.engine.threads import SINGLE_THREAD_ENV, limit_blas_threads  # noqa: E402

#: engine key -> what it is (the bench prints these)
KINDS = {
    "a": "(a) FMI, our master, gauss-seidel",
    "a-jacobi": "(a') FMI, our master, jacobi",
    "b": "(b) in-process models, no FMI",
    "b-adapter": "(b') in-process FMU adapters (Python FMI methods, no C/ctypes)",
    "b-jacobi": "(b-j) in-process models, no FMI, jacobi",
    "c": "(c) libcosim (libcosimpy 0.0.6)",
}

#: environment for measured processes: single-threaded BLAS (see docs/PERFORMANCE.md:
#: on a loaded 2-core machine threaded OpenBLAS makes the small LAPACK calls of
#: the filter and controller several times slower)


def rss_now_kb() -> int:
    """Current resident set size of this process, kB (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * (_os.sysconf("SC_PAGE_SIZE") // 1024)
    except OSError:
        return 0


def peak_rss_kb() -> int:
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # kB on Linux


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
    from master.system.scenario import load_scenario
    from master.system.ssd import load_ssd

    if kind not in KINDS:
        raise ValueError(f"engine {kind!r} not in {list(KINDS)}")
    fmu_dir = _Path(fmu_dir)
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
            from master.engine.inprocess import InProcessExecution

            mode = "adapter" if kind == "b-adapter" else "model"

            def make(sysd, **kw):
                return InProcessExecution(sysd, mode=mode, **kw)
        else:
            make = Execution
        timer = BreakdownTimer() if breakdown else _LoopTimer()
        mem = _MemProbe()
        if out_dir is not None:
            from master.studies import runner

            orig = runner.Execution
            runner.Execution = make  # the same run_scenario, with the chosen engine
            try:
                runner.run_scenario(sc, out_dir, fmu_dir=fmu_dir, algorithm=algorithm, plots=False,
                                    extra_observers=[mem, timer])
            finally:
                runner.Execution = orig
        else:
            ex = make(load_ssd(fmu_dir / "SystemStructure.ssd"), algorithm=algorithm,
                      parameters=sc.fmu_parameters(), step_sizes=sc.rates or None)
            ex.add_manipulator(EventManipulator(sc.events()))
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


class _LoopTimer(Observer):
    def start(self, sim, t0):
        self.t_start = time.perf_counter()
        self.cpu_start = time.process_time()

    def stop(self, sim, t, error):
        self.loop_s = time.perf_counter() - self.t_start
        self.loop_cpu_s = time.process_time() - self.cpu_start


class _MemProbe(Observer):
    """RSS at loop start, every 20 000 ticks (1000 s at the 0.05 s base
    step) and at the end (kB). If the environment variable
    ``DPCOSIM_PROGRESS_FILE`` names a file, a line ``t_sim wall_s rss_kb``
    is appended there at each sample (so a long run can be watched, and the
    wall time per 1000 s chunk shows whether cost grows with time)."""

    def start(self, sim, t0):
        self.first = rss_now_kb()
        self.samples = [self.first]
        self.last = self.first
        self._t0 = t0
        self._w0 = time.perf_counter()
        self._pf = _os.environ.get("DPCOSIM_PROGRESS_FILE")
        self.chunks: list[tuple[float, float, int]] = [(t0, 0.0, self.first)]

    def observe(self, sim, tick, t):
        if tick % 20000 == 0:
            r = rss_now_kb()
            self.samples.append(r)
            w = time.perf_counter() - self._w0
            self.chunks.append((t, w, r))
            if self._pf:
                with open(self._pf, "a") as f:
                    f.write(f"{t:.1f} {w:.3f} {r}\n")

    def stop(self, sim, t, error):
        self.last = rss_now_kb()
        self.samples.append(self.last)


MARK = "@@dpcosim-measure@@ "


def child_env(root) -> dict[str, str]:
    """The environment of a measured process running the checkout at ``root``: single-threaded
    BLAS unless the caller chose otherwise, and that checkout first on the module path."""
    env = dict(_os.environ)
    for k, v in SINGLE_THREAD_ENV.items():
        env.setdefault(k, v)
    env["PYTHONPATH"] = str(root) + (_os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def measure_subprocess(kind: str, fmu_dir, scenario: str = "case1", stop_time: float | None = None,
                       out_dir=None, breakdown: bool = True, timeout: float | None = None,
                       env: dict[str, str] | None = None) -> dict[str, Any]:
    """:func:`measure` in a fresh Python process (single-threaded BLAS), so
    that engines do not share imports, caches or peak-memory figures. ``env``: more
    environment variables for that process (e.g. an empty kernel cache)."""
    cmd = [_sys.executable, "-m", "master.studies.profile", "--kind", kind, "--fmus", str(fmu_dir), "--scenario", scenario]
    if stop_time is not None:
        cmd += ["--stop-time", repr(float(stop_time))]
    if out_dir is not None:
        cmd += ["--out", str(out_dir)]
    if not breakdown:
        cmd += ["--no-breakdown"]
    root = _Path(__file__).resolve().parents[2]
    p = _subprocess.run(cmd, capture_output=True, text=True, env={**child_env(root), **(env or {})}, timeout=timeout,
                        cwd=str(root))
    for line in p.stdout.splitlines():
        if line.startswith(MARK):
            return _json.loads(line[len(MARK):])
    raise RuntimeError(f"measurement {kind} failed (exit {p.returncode}):\n{p.stderr[-3000:]}")


def _callgrind_total(path) -> int:
    """The total instruction count (event Ir) of a callgrind output file."""
    text = _Path(path).read_text(errors="replace")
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


@_functools.cache
def _valgrind_cpu(vg: str, py: str) -> tuple[str, str] | None:
    """(CPU name, features) that numba reports under valgrind; asked once per process (about
    10 s under valgrind), whichever engines are counted."""
    import ast

    p = _subprocess.run([vg, "-q", "--tool=none", py, "-c", _MAGIC], capture_output=True, text=True, timeout=900)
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
    py = _os.path.realpath(_sys.executable)
    root = _Path(__file__).resolve().parents[2]
    env = child_env(root)
    warm_jit_cache_for_valgrind(vg, py, kind, fmu_dir, scenario)
    totals = {}
    with tempfile.TemporaryDirectory(prefix="dpcosim_cg_") as tmp:
        for T in (t1, t2):
            out = _Path(tmp) / f"cg_{kind}_{T:g}.out"
            cmd = [vg, "--tool=callgrind", f"--callgrind-out-file={out}", py, "-m", "master.studies.profile",
                   "--kind", kind, "--fmus", str(fmu_dir), "--scenario", scenario, "--stop-time", repr(T),
                   "--no-breakdown"]
            p = _subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=str(root))
            if p.returncode != 0 or not out.exists():
                raise RuntimeError(f"callgrind run of {kind} to {T:g} s failed (exit {p.returncode}):\n"
                                   f"{p.stderr[-3000:]}")
            totals[T] = _callgrind_total(out)
    per_s = (totals[t2] - totals[t1]) / (t2 - t1)
    return {"kind": kind, "span_s": [t1, t2], "instructions": {f"{T:g}": n for T, n in totals.items()},
            "per_simulated_s": per_s, "startup": totals[t1] - t1 * per_s}


def print_instructions(res: dict[str, dict], out=None) -> None:
    out = out or _sys.stdout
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


def _main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m master.studies.profile",
                                 description="one measured run (JSON on stdout); used by python -m master.bench")
    ap.add_argument("--kind", required=True, choices=list(KINDS))
    ap.add_argument("--fmus", type=_Path, required=True)
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--stop-time", type=float, default=None)
    ap.add_argument("--out", type=_Path, default=None)
    ap.add_argument("--no-breakdown", action="store_true")
    a = ap.parse_args(argv)
    r = measure(a.kind, a.fmus, a.scenario, a.stop_time, a.out, breakdown=not a.no_breakdown)
    print(MARK + _json.dumps(r), flush=True)
    return 0


if __name__ == "__main__":
    limit_blas_threads()
    _sys.exit(_main())


# ---------------------------------------------------------------------------
# The report of ``python -m master.bench``
# ---------------------------------------------------------------------------
def _loadavg() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in _os.getloadavg())
    except OSError:
        return "?"


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _pick(runs: list[dict]) -> dict:
    """The run with the median run_s (all its figures come from that one run)."""
    runs = sorted(runs, key=lambda r: r["run_s"])
    return runs[(len(runs) - 1) // 2]


def print_breakdown(r: dict, label: str, out=None) -> None:
    out = out or _sys.stdout
    loop = r["loop_s"]
    print(f"  breakdown of {label}: loop {loop:.2f} s (+ setup {r.get('setup_s', 0):.2f} s)", file=out)
    for c, d in r["components"].items():
        n = max(1, d["steps"])
        print(f"    {c:6s} doStep {d['do_step_s']:7.2f} s ({100 * d['do_step_s'] / loop:4.1f} %, "
              f"{1e6 * d['do_step_s'] / n:6.1f} us/step, CPU {1e6 * d.get('do_step_cpu_s', 0) / n:6.1f})   set {d['set_s']:5.2f} s ({1e6 * d['set_s'] / n:5.1f} us)"
              f"   get {d['get_s']:5.2f} s ({1e6 * d['get_s'] / n:5.1f} us)   {d['steps']} steps", file=out)
    print(f"    observers {r['observers_s']:.2f} s ({100 * r['observers_s'] / loop:.1f} %), manipulators "
          f"{r['manipulators_s']:.3f} s, master itself {r['master_s']:.2f} s ({100 * r['master_s'] / loop:.1f} %)",
          file=out)


def bench_main(argv=None) -> int:
    import argparse
    import platform

    ap = argparse.ArgumentParser(prog="python -m master.bench",
                                 description="Case 1 figures of the benchmark: (a) FMI + our master, (b) in-process "
                                             "models, (c) libcosim, ratios, breakdown, peak memory")
    ap.add_argument("--fmus", type=_Path, default=_Path("build/fmus"), help="FMU folder (built if missing/stale)")
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--stop-time", type=float, default=None, help="shorter than the scenario's 2000 s (testing)")
    ap.add_argument("--engines", nargs="+", default=["a", "b", "b-adapter", "a-jacobi", "b-jacobi", "c"], choices=list(KINDS))
    ap.add_argument("--repeat", type=int, default=1, help="runs per engine, interleaved; the median run is shown")
    ap.add_argument("--long", action="store_true",
                    help="also: 24 h simulated (86 400 s) vs 2000 s through run_scenario (CSV streamed): "
                         "time per simulated second and peak memory")
    ap.add_argument("--long-duration", type=float, default=86400.0)
    ap.add_argument("--only-long", action="store_true", help="only the --long figures")
    ap.add_argument("--campaign", action="store_true",
                    help="also: campaign of 8 scenarios on 1 vs 2 local worker processes (speed-up)")
    ap.add_argument("--only-campaign", action="store_true", help="only the --campaign figures")
    ap.add_argument("--campaign-stop-time", type=float, default=200.0, help="duration of each campaign scenario, s")
    ap.add_argument("--instructions", action="store_true",
                    help="also: instructions per simulated second of each engine under callgrind (valgrind), from "
                         "two runs to --instructions-span T1 T2; exact on a shared machine (minutes per engine)")
    ap.add_argument("--only-instructions", action="store_true", help="only the --instructions figures")
    ap.add_argument("--instructions-span", type=float, nargs=2, default=(10.0, 30.0), metavar=("T1", "T2"),
                    help="stop times (s) of the two callgrind runs; their difference is measured (default 10 30)")
    ap.add_argument("--jit-cold", action="store_true",
                    help="also: the start-up of (a) with an empty kernel cache (numba compiles every kernel) "
                         "against a warm one, 10 s simulated")
    ap.add_argument("--json", type=_Path, default=None, help="also write all figures here")
    a = ap.parse_args(argv)
    limit_blas_threads()
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario

    fmu_dir = ensure_built(a.fmus, quiet=True).resolve()
    sc = load_scenario(a.scenario).with_overrides(duration=a.stop_time)
    report: dict[str, Any] = {"scenario": sc.name, "duration_s": sc.duration, "rates": sc.rates,
                              "host": {"machine": platform.machine(), "python": platform.python_version(),
                                       "cpus": _os.cpu_count()},
                              "blas_threads": {k: _os.environ.get(k) for k in SINGLE_THREAD_ENV}}
    print(f"{sc.name}: {sc.duration:g} s simulated, rates {sc.rates}; {platform.machine()} Python "
          f"{platform.python_version()}, {_os.cpu_count()} CPUs, load average {_loadavg()} (shared machine: "
          f"absolute times drift, ratios count); BLAS threads 1; each engine in a fresh process", flush=True)
    from fmus.common import jit

    report["jit"] = jit.status()
    print(f"  {jit.status()}; DPCOSIM_JIT=0 measures the interpreted path", flush=True)
    if jit.enabled():  # untimed: compile what the cache lacks, so that no measured run pays for it
        for k in sorted({"c" if k == "c" else "a" if k.startswith("a") else "b" for k in a.engines}):
            measure_subprocess(k, fmu_dir, a.scenario, 1.0, breakdown=False)
    if a.jit_cold and jit.enabled():
        report["jit_cold"] = jit_cold_start(fmu_dir, a.scenario)
    only = a.only_long or a.only_campaign or a.only_instructions
    if not only:
        runs: dict[str, list[dict]] = {k: [] for k in a.engines}
        for i in range(a.repeat):
            for k in a.engines:
                r = measure_subprocess(k, fmu_dir, a.scenario, a.stop_time)
                runs[k].append(r)
                loop = (f"loop {r['loop_s']:7.2f} s (CPU {r['loop_cpu_s']:7.2f} s)" if "loop_s" in r
                        else "loop      -   (CPU       -  )")
                jc = (f"  COMPILED {r['jit_compiled']} kernel(s) in this run: not a warm-cache figure"
                      if r.get("jit_compiled") else "")
                print(f"  {KINDS[k]:64s} run {r['run_s']:7.2f} s (CPU {r['run_cpu_s']:7.2f} s)  {loop}  "
                      f"RTF {r['real_time_factor']:6.1f}  peak RSS {r['peak_rss_kb'] / 1024:6.1f} MB{jc}", flush=True)
        med = {k: _pick(v) for k, v in runs.items()}
        report["engines"] = med
        report["all_runs"] = runs
        ratios = {}
        for x, y, label in (("a", "b", "a/b"), ("a", "b-adapter", "a/b'"), ("a-jacobi", "b-jacobi", "a'/b-j")):
            if x in med and y in med:
                ratios[f"{label} run, wall"] = med[x]["run_s"] / med[y]["run_s"]
                ratios[f"{label} run, CPU"] = med[x]["run_cpu_s"] / med[y]["run_cpu_s"]
                ratios[f"{label} loop, wall"] = med[x]["loop_s"] / med[y]["loop_s"]
                ratios[f"{label} loop, CPU"] = med[x]["loop_cpu_s"] / med[y]["loop_cpu_s"]
        for x, label in (("a", "c/a"), ("a-jacobi", "c/a' (jacobi: libcosim's algorithm)"),
                         ("b-jacobi", "c/b-j (libcosim vs the models alone, same trajectory)")):
            if x in med and "c" in med:
                ratios[f"{label} run, wall"] = med["c"]["run_s"] / med[x]["run_s"]
                ratios[f"{label} run, CPU"] = med["c"]["run_cpu_s"] / med[x]["run_cpu_s"]
        report["ratios"] = ratios
        print(f"  load average now {_loadavg()}")
        print("ratios (target a/b <= 1.15, c/a >= 3; CPU time = the process's own user+sys time, less "
              "sensitive to the other load on the machine than wall time):")
        for k, v in ratios.items():
            print(f"  {k:45s} {v:6.3f}")
        if "a" in med:
            print(f"real-time factor of (a): {med['a']['real_time_factor']:.1f} (run), "
                  f"{sc.duration / med['a']['loop_s']:.1f} (loop only); target 400")
        for k in ("a", "b"):
            if k in med and "components" in med[k]:
                print_breakdown(med[k], KINDS[k])
        if "a" in med and "b" in med:
            ca, cb = med["a"]["components"], med["b"]["components"]
            print("  per-model cost per step, (b) doStep (the models alone; target about 50 us each for RTF 400):")
            for c, d in cb.items():
                n = max(1, d["steps"])
                print(f"    {c:6s} CPU {1e6 * d.get('do_step_cpu_s', 0.0) / n:7.1f} us/step   wall "
                      f"{1e6 * d['do_step_s'] / n:7.1f} us/step")
            print("  FMI cost per FMU step, (a) - (b), doStep + set + get:")
            for c in ca:
                n = max(1, ca[c]["steps"])
                fa = ca[c]["do_step_s"] + ca[c]["set_s"] + ca[c]["get_s"]
                fb = cb[c]["do_step_s"] + cb[c]["set_s"] + cb[c]["get_s"]
                print(f"    {c:6s} {1e6 * (fa - fb) / n:7.1f} us/step  (model {1e6 * fb / n:7.1f} us/step)")
        print("peak memory (RSS of each engine's process, includes Python + numpy + scipy):")
        for k, r in med.items():
            extra = ""
            if r.get("rss_loop_start_kb"):
                extra = (f", RSS at loop start {r['rss_loop_start_kb'] / 1024:.1f} MB, at end "
                         f"{r['rss_loop_end_kb'] / 1024:.1f} MB")
            print(f"  {KINDS[k]:64s} peak {r['peak_rss_kb'] / 1024:6.1f} MB{extra}")
    if a.instructions or a.only_instructions:
        ins = {}
        for k in a.engines:
            print(f"  callgrind: {KINDS[k]} to {a.instructions_span[0]:g} s and {a.instructions_span[1]:g} s ...",
                  flush=True)
            ins[k] = count_instructions(k, fmu_dir, a.scenario, tuple(a.instructions_span))
        report["instructions"] = ins
        print_instructions(ins)
    if a.long or a.only_long:
        report["long"] = long_run(fmu_dir, a.scenario, a.long_duration)
    if a.campaign or a.only_campaign:
        from master.studies.campaign import speedup_benchmark

        report["campaign"] = speedup_benchmark(fmu_dir, stop_time=a.campaign_stop_time)
    if a.json:
        a.json.write_text(_json.dumps(report, indent=2, default=str))
    return 0


def jit_cold_start(fmu_dir, scenario: str = "case1", stop_time: float = 10.0) -> dict[str, Any]:
    """(a) over ``stop_time`` with an empty kernel cache (every kernel compiled) and then with
    the cache that run filled: what a first use costs, and what a later one does."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="dpcosim-jit-cold-") as d:
        env = {"DPCOSIM_JIT_CACHE": d}
        cold = measure_subprocess("a", fmu_dir, scenario, stop_time, breakdown=False, env=env)
        warm = measure_subprocess("a", fmu_dir, scenario, stop_time, breakdown=False, env=env)
    out = {"stop_time_s": stop_time, "cold_run_s": cold["run_s"], "cold_setup_s": cold.get("setup_s"),
           "warm_run_s": warm["run_s"], "warm_setup_s": warm.get("setup_s")}
    print(f"  kernel compilation, (a) over {stop_time:g} s: empty cache run {out['cold_run_s']:.2f} s "
          f"(setup {out['cold_setup_s'] or 0:.2f} s), warm cache run {out['warm_run_s']:.2f} s "
          f"(setup {out['warm_setup_s'] or 0:.2f} s)", flush=True)
    return out


def long_run(fmu_dir, scenario: str = "case1", long_duration: float = 86400.0, short_duration: float = 2000.0):
    """2000 s and 86 400 s through :func:`master.studies.runner.run_scenario` (CSV
    streamed to disk, ISE, summary; no plots), engine (a), each in its own
    process: wall time per simulated second and peak RSS."""
    import tempfile

    print(f"long run: {short_duration:g} s vs {long_duration:g} s simulated through run_scenario "
          f"(timeseries.csv streamed every 0.1 s), engine (a), load average {_loadavg()}", flush=True)
    res = {}
    with tempfile.TemporaryDirectory(prefix="dpcosim_long_", dir=_os.environ.get("DPCOSIM_LONG_DIR")) as tmp:
        for T in (short_duration, long_duration):
            out = _Path(tmp) / f"run_{int(T)}"
            prog = _Path(tmp) / f"progress_{int(T)}.txt"
            _os.environ["DPCOSIM_PROGRESS_FILE"] = str(prog)
            print(f"  running {T:g} s (progress: {prog})", flush=True)
            try:
                r = measure_subprocess("a", fmu_dir, scenario, T, out_dir=out, breakdown=False)
            finally:
                _os.environ.pop("DPCOSIM_PROGRESS_FILE", None)
            ch = r.get("chunks") or []
            if len(ch) >= 3:
                walls = [b[1] - a_[1] for a_, b in zip(ch, ch[1:])]
                r["chunk_wall_s"] = walls
                print(f"    wall per 1000 s chunk: first {walls[0]:.1f} s, median {_median(walls):.1f} s, "
                      f"last {walls[-1]:.1f} s, max {max(walls):.1f} s", flush=True)
            csv = out / "timeseries.csv"
            r["csv_bytes"] = csv.stat().st_size if csv.exists() else 0
            res[T] = r
            print(f"  {T:8g} s: run {r['run_s']:8.1f} s, loop {r['loop_s']:8.1f} s, {1e3 * r['loop_s'] / T:.2f} ms "
                  f"wall per simulated s, peak RSS {r['peak_rss_kb'] / 1024:.1f} MB, RSS samples (MB) "
                  f"{[round(x / 1024, 1) for x in r['rss_samples_kb']]}, CSV {r['csv_bytes'] / 1e6:.0f} MB",
                  flush=True)
            import shutil

            shutil.rmtree(out, ignore_errors=True)
    s, l_ = res[short_duration], res[long_duration]
    lin = (l_["loop_s"] / long_duration) / (s["loop_s"] / short_duration)
    mem = l_["peak_rss_kb"] / s["peak_rss_kb"]
    print(f"  time per simulated second, long / short: {lin:.3f} (1.0 = linear)   peak RSS long / short: "
          f"{mem:.3f} (target <= 1.20)   load average {_loadavg()}")
    return {"short": s, "long": l_, "time_per_sim_s_ratio": lin, "peak_rss_ratio": mem}
