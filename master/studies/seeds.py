"""Run one scenario over N seeds and report the spread of its ISE.

The plant's seed drives every random stream of a run (wave phases and
frequencies, slow drift, bias and sensor noise; fmus/vessel_plant/rng.py),
so seeds ``s0, s0+1, ..., s0+N-1`` are N independent realisations of the same
sea state. Per DOF we report the mean, the sample standard deviation
(``ddof = 1``; 0 for N = 1), the minimum and the maximum of the ISE
(m^2, m^2, deg^2; definition in :mod:`master.engine.observers`), beside the ISE of
the single seed ``s0``.

Used by ``dpcosim robustness --seeds N``, ``dpcosim run --seeds N`` and
``dpcosim paper --seeds N``.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

DOFS = ("n", "e", "psi")


def seed_list(base: int, n: int) -> list[int]:
    """``n`` consecutive seeds from ``base`` (the scenario's seed)."""
    from master.system.spec import SpecError

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError("--seeds", n, "the number of seeds must be an integer >= 1")
    if not 0 <= base < 2**31 or base + n > 2**31:
        raise SpecError("--seeds", n, f"seeds {base}..{base + n - 1} leave the plant's range [0, 2^31)")
    return [base + i for i in range(n)]


def ise_stats(values: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per DOF: mean, std (sample, ddof=1; 0 for one value), min, max, n."""
    if not values:
        raise ValueError("no ISE values")
    out = {}
    for d in DOFS:
        x = [float(v[d]) for v in values]
        n = len(x)
        mean = math.fsum(x) / n
        var = math.fsum((a - mean) ** 2 for a in x) / (n - 1) if n > 1 else 0.0
        out[d] = {"mean": mean, "std": math.sqrt(var), "min": min(x), "max": max(x), "n": n}
    return out


def _run_one(scenario, out, fmu_dir, stop_time, seed, key, kw):
    from master.studies.runner import run_scenario

    s = run_scenario(scenario, out, fmu_dir=fmu_dir, stop_time=stop_time, seed=seed, plots=False, **kw)
    return seed, s[key], s


def run_seeds(scenario, n_seeds: int, out_dir: Path | str, fmu_dir: Path | str, stop_time: float | None = None,
              base_seed: int | None = None, jobs: int = 1, key: str = "ise", quiet: bool = True,
              known: dict[int, dict] | None = None, **run_kw: Any) -> dict:
    """Run ``scenario`` (a Scenario, name or path) for seeds base..base+N-1 into
    ``out_dir/seed_<s>/`` and return ``{"seeds", "per_seed", "stats",
    "single_seed"}`` for the summary key ``key`` ("ise" against the step
    setpoint, or "ise_trajectory"). ``jobs`` > 1 runs seeds in parallel processes.
    ``known``: {seed: ISE dict} of runs already done with the same settings
    (e.g. the caller's own run of the base seed); those seeds are not rerun.
    ``run_kw`` go to :func:`master.studies.runner.run_scenario` (system, algorithm,
    interpretation, parameters)."""
    from master.system.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    base = sc.seed if base_seed is None else int(base_seed)
    seeds = seed_list(base, n_seeds)
    out_dir = Path(out_dir)
    per: dict[int, dict] = {int(k): v for k, v in (known or {}).items() if int(k) in seeds}
    tasks = [(sc, out_dir / f"seed_{s}", fmu_dir, stop_time, s, key, run_kw) for s in seeds if s not in per]
    if jobs > 1 and len(tasks) > 1:
        from master.studies.pool import process_pool

        with process_pool(jobs) as pool:
            for seed, ise, _ in pool.map(_run_one, *zip(*tasks)):
                per[seed] = ise
                if not quiet:
                    print(f"  {sc.name} seed {seed}: done", file=sys.stderr, flush=True)
    else:
        for t in tasks:
            seed, ise, _ = _run_one(*t)
            per[seed] = ise
            if not quiet:
                print(f"  {sc.name} seed {seed}: done", file=sys.stderr, flush=True)
    values = [per[s] for s in seeds]
    return {"scenario": sc.name, "seeds": seeds, "per_seed": {str(s): per[s] for s in seeds},
            "single_seed": {"seed": base, key: per[base]}, "stats": ise_stats(values), "key": key,
            "units": {"n": "m2", "e": "m2", "psi": "deg2"}}


def format_stats(name: str, res: dict) -> list[str]:
    """Text lines: mean +- std [min, max] per DOF, and the single seed."""
    st, one = res["stats"], res["single_seed"]
    lines = [f"{name}: ISE over {len(res['seeds'])} seeds {res['seeds'][0]}..{res['seeds'][-1]} "
             f"(n, e: m^2; psi: deg^2)"]
    for d in DOFS:
        s = st[d]
        lines.append(f"  {d:3}: seed {one['seed']}: {one[res['key']][d]:.4g}   mean {s['mean']:.4g} +- {s['std']:.3g} "
                     f"(std)   min {s['min']:.4g}   max {s['max']:.4g}")
    return lines


def default_jobs() -> int:
    return min(2, os.cpu_count() or 1)


__all__ = ["seed_list", "ise_stats", "run_seeds", "format_stats", "default_jobs"]
