"""``python -m benchmarks.bench``: the system benchmark of Case 1 (2000 s).

Each engine runs in its own fresh process (single-threaded BLAS,
:mod:`benchmarks.support.measure`): (a) FMI with our master (Gauss-Seidel; Jacobi too),
(b) the same models in-process without FMI (:mod:`benchmarks.support.inprocess`), (b')
the FMU adapters in-process, (c) libcosim. It prints the ratios a/b and c/a, the real-time
factor, the breakdown (doStep / get / set per FMU, observers, master), the per-model cost
per step and peak memory; ``--long`` adds the 24 h run, ``--campaign`` the campaign
speed-up, ``--instructions`` the instruction counts under callgrind. Prints figures
only; nothing is asserted. See docs/PERFORMANCE.md.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.support.measure import KINDS, count_instructions, measure_subprocess, print_instructions
from master.engine.threads import SINGLE_THREAD_ENV, limit_blas_threads


def _loadavg() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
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
    out = out or sys.stdout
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


def main(argv=None) -> int:
    import argparse
    import platform

    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench",
                                 description="Case 1 figures of the benchmark: (a) FMI + our master, (b) in-process "
                                             "models, (c) libcosim, ratios, breakdown, peak memory")
    ap.add_argument("--fmus", type=Path, default=Path("build/fmus"), help="FMU folder (built if missing/stale)")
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
    ap.add_argument("--json", type=Path, default=None, help="also write all figures here")
    a = ap.parse_args(argv)
    limit_blas_threads()
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario

    fmu_dir = ensure_built(a.fmus, quiet=True).resolve()
    sc = load_scenario(a.scenario).with_overrides(duration=a.stop_time)
    report: dict[str, Any] = {"scenario": sc.name, "duration_s": sc.duration, "rates": sc.rates,
                              "host": {"machine": platform.machine(), "python": platform.python_version(),
                                       "cpus": os.cpu_count()},
                              "blas_threads": {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}}
    print(f"{sc.name}: {sc.duration:g} s simulated, rates {sc.rates}; {platform.machine()} Python "
          f"{platform.python_version()}, {os.cpu_count()} CPUs, load average {_loadavg()} (shared machine: "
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
        report["campaign"] = speedup_benchmark(fmu_dir, stop_time=a.campaign_stop_time)
    if a.json:
        a.json.write_text(json.dumps(report, indent=2, default=str))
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
    with tempfile.TemporaryDirectory(prefix="dpcosim_long_", dir=os.environ.get("DPCOSIM_LONG_DIR")) as tmp:
        for T in (short_duration, long_duration):
            out = Path(tmp) / f"run_{int(T)}"
            prog = Path(tmp) / f"progress_{int(T)}.txt"
            os.environ["DPCOSIM_PROGRESS_FILE"] = str(prog)
            print(f"  running {T:g} s (progress: {prog})", flush=True)
            try:
                r = measure_subprocess("a", fmu_dir, scenario, T, out_dir=out, breakdown=False)
            finally:
                os.environ.pop("DPCOSIM_PROGRESS_FILE", None)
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


def speedup_benchmark(fmu_dir: Path | str, n_scenarios: int = 8, stop_time: float = 200.0,
                      order: tuple[int, ...] = (1, 2, 2, 1)) -> dict[str, Any]:
    """Wall time of a campaign of ``n_scenarios`` (Case 1, seeds 1..n,
    ``stop_time`` s each) on 1 and on 2 local worker processes (FMUs built
    beforehand; worker start-up included), in the order ``order`` (ABBA by
    default, so a drift of the machine's other load cancels to first order).
    Speed-up = sum of the 1-worker times / sum of the 2-worker times. Prints
    and returns the figures, with the load average around each run and the
    summed CPU time of the tasks (which shows whether the work itself changed)."""
    import tempfile

    from master.studies.campaign import parse_campaign, run_campaign
    from master.system.scenario import load_scenario

    load = _loadavg

    base = load_scenario("case1")
    raw = {"description": "speed-up benchmark", "scenario": str(base.path), "duration": float(stop_time),
           "seeds": list(range(1, n_scenarios + 1))}
    camp = parse_campaign(raw, Path("<speedup>"))
    res: dict[str, Any] = {"n_scenarios": n_scenarios, "stop_time_s": stop_time, "runs": []}
    print(f"campaign speed-up: {n_scenarios} scenarios of {stop_time:g} s (Case 1, seeds 1..{n_scenarios}), "
          f"local processes, order {list(order)} workers", flush=True)
    with tempfile.TemporaryDirectory(prefix="dpcosim_speedup_") as tmp:
        for k, n in enumerate(order):
            l0 = load()
            t0 = time.perf_counter()
            rows = run_campaign(camp, Path(tmp) / f"r{k}_w{n}", workers=n, fmu_dir=fmu_dir)
            w = time.perf_counter() - t0
            errs = [r["error"] for r in rows if r.get("error")]
            cpu = sum(r.get("cpu_s") or 0.0 for r in rows)
            res["runs"].append({"workers": n, "wall_s": w, "tasks_cpu_s": cpu, "load_before": l0, "load_after": load()})
            print(f"  {n} worker(s): wall {w:7.1f} s, tasks' CPU {cpu:6.1f} s, load average {l0} -> {load()}"
                  + (f"  ERRORS: {errs[:2]}" if errs else ""), flush=True)
    w1 = sum(r["wall_s"] for r in res["runs"] if r["workers"] == 1)
    w2 = sum(r["wall_s"] for r in res["runs"] if r["workers"] == 2)
    if w1 and w2:
        res["speedup_2_vs_1"] = w1 / w2
        print(f"  speed-up 2 workers vs 1: {w1 / w2:.2f}x (target >= 1.7; the 2 cores are shared with other "
              f"work, see the load averages)", flush=True)
    return res


if __name__ == "__main__":
    limit_blas_threads()  # before numpy is imported by the models
    sys.exit(main())
