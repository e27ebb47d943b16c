"""The fault set and its robustness table: the study behind ``dpcosim robustness``
(:mod:`master.cli.robustness` documents the command and the files it writes).

Loads the scenarios of ``master/scenarios/faults/*.toml``, retimes them for
shortened runs, runs them through the FMUs, evaluates the fault metrics of
:mod:`master.studies.metrics` against the fault-free run (position and heading),
computes the thrust capacity left by each fault from what the run delivered,
and writes the JSON, markdown and plots.
"""
from __future__ import annotations

import copy
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

from master.studies import metrics as R
from master.studies.seeds import ise_stats, seed_list
from master.studies.timeseries import read_timeseries
from master.system.mapping import run_setup
from master.system.scenario import SCENARIO_DIR, Scenario, ScenarioError, load_scenario

FAULT_DIR = SCENARIO_DIR / "faults"


BASELINE = "none"


#: table order; other files in FAULT_DIR follow alphabetically
ORDER = ["none", "thruster1", "thruster2", "thruster3", "stuck_azimuth", "pos_dropout", "head_dropout", "outlier",
         "mismatch_Mp_Dp", "mismatch_Mp_Dm", "mismatch_Mm_Dp", "mismatch_Mm_Dm", "current_step"]


DOFS = ("n", "e", "psi")


# ---------------------------------------------------------------------------
# scenario set
# ---------------------------------------------------------------------------
def fault_names() -> list[str]:
    have = sorted(p.stem for p in FAULT_DIR.glob("*.toml"))
    return [n for n in ORDER if n in have] + [n for n in have if n not in ORDER]


def load_fault(name: str) -> Scenario:
    p = FAULT_DIR / f"{name}.toml"
    if not p.is_file():
        raise ScenarioError(p, "file", f"no fault scenario '{name}'; known: {fault_names()}")
    return load_scenario(p)


def fault_time(sc: Scenario) -> float | None:
    """Instant of the first fault event (s), None for a fault present all along."""
    return min(f[0] for f in sc.faults) if sc.faults else None


def retime(sc: Scenario, duration: float, t_fault: float | None = None) -> Scenario:
    """A copy running ``duration`` s with its fault events shifted by a whole
    number of seconds so that the first is at ``t_fault`` (default duration/2)
    to within 0.5 s; intervals between events
    (e.g. a 60 s dropout) are kept. Events that end up beyond the duration are
    refused (ScenarioError), never silently dropped."""
    s = copy.deepcopy(sc)
    if not (duration > 0) or not math.isfinite(duration):
        raise ScenarioError(sc.path, "duration", f"stop time {duration!r} s must be > 0")
    s.duration = float(duration)
    s.setpoints = [p for p in s.setpoints if p[0] <= duration]
    tf0 = fault_time(sc)
    if tf0 is not None:
        tf = duration / 2.0 if t_fault is None else float(t_fault)
        # whole seconds, so each event keeps its phase on the sensor sample grids
        # (k/5 s, k/10 s): the outlier's window still holds exactly one fix
        shift = float(round(tf - tf0))
        s.faults = [(t + shift, c, v, val) for t, c, v, val in sc.faults]
        last = max(f[0] for f in s.faults)
        if last > duration:
            raise ScenarioError(sc.path, "faults", f"with the fault at {tf:g} s the last event falls at {last:g} s, "
                                f"beyond the stop time {duration:g} s")
    return s


def settle_time(duration: float) -> float:
    """Start of the evaluation window: DEFAULT_SETTLE s, at most a fifth of the run."""
    return min(R.DEFAULT_SETTLE, 0.2 * duration)


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------
def _run(sc: Scenario, out: Path, fmu_dir: Path, seed: int | None) -> dict:
    from master.studies.runner import run_scenario

    t0 = time.perf_counter()
    try:
        s = run_scenario(sc, out, fmu_dir=fmu_dir, seed=seed, plots=False, progress=False)
        return {"name": sc.name, "seed": s["seed"], "dir": str(out), "ise": s["ise"], "error": None,
                "wall_s": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - a failed fault run is a result (recorded, reported)
        return {"name": sc.name, "seed": seed, "dir": str(out), "ise": None, "error": f"{type(e).__name__}: {e}",
                "wall_s": time.perf_counter() - t0}


def run_tasks(tasks: list[tuple[Scenario, Path, Path, int | None]], jobs: int, quiet: bool = False) -> list[dict]:
    res = []
    if jobs > 1 and len(tasks) > 1:
        from concurrent.futures import as_completed

        from master.studies.pool import process_pool

        with process_pool(jobs) as pool:
            futs = [pool.submit(_run, *t) for t in tasks]
            for f in as_completed(futs):
                r = f.result()
                res.append(r)
                if not quiet:
                    print(f"  done {r['name']} seed {r['seed']} ({r['wall_s']:.0f} s wall)"
                          + (f": {r['error'].splitlines()[0]}" if r["error"] else ""), file=sys.stderr, flush=True)
    else:
        for t in tasks:
            r = _run(*t)
            res.append(r)
            if not quiet:
                print(f"  done {r['name']} seed {r['seed']} ({r['wall_s']:.0f} s wall)"
                      + (f": {r['error'].splitlines()[0]}" if r["error"] else ""), file=sys.stderr, flush=True)
    return res


# ---------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------
def _thrusters() -> list[tuple]:
    from fmus.common.vessel import CS3_THRUSTERS

    return [tuple(t) for t in CS3_THRUSTERS]


def indicators(csv_path: Path, t_fault: float | None, t_start: float) -> dict:
    """Filter and allocation indicators of a run (after the fault, or over the window)."""
    import numpy as np

    ts = read_timeseries(csv_path)
    t = ts["time"]
    t1 = t_start if t_fault is None else t_fault
    a = t >= t1 - 1e-9
    out: dict[str, Any] = {}
    if "ekf.pos.rejected" in ts:
        out["pos_rejected"] = int(ts["ekf.pos.rejected"][-1])
    if "ekf.head.rejected" in ts:
        out["head_rejected"] = int(ts["ekf.head.rejected"][-1])
    if "ctrl.alloc.feasible" in ts and np.any(a):
        out["alloc_infeasible_fraction"] = float(np.mean(ts["ctrl.alloc.feasible"][a] < 0.5))
    if all(f"ctrl.tau_unmet.{k}" in ts for k in "XYN") and np.any(a):
        out["max_tau_unmet"] = [float(np.max(np.abs(ts[f"ctrl.tau_unmet.{k}"][a]))) for k in "XYN"]
    th = _thrusters()
    util = []
    for i, (_, _, fmax, _, _) in enumerate(th, 1):
        c = f"plant.thrust[{i}]"
        if c in ts and np.any(a):
            util.append(float(np.max(np.abs(ts[c][a])) / fmax))
    if util:
        out["max_thrust_utilisation"] = util
    if all(f"ekf.eta_hat.{k}" in ts and f"plant.eta_lf.{k}" in ts for k in ("n", "e")) and np.any(a):
        err = np.hypot(ts["ekf.eta_hat.n"][a] - ts["plant.eta_lf.n"][a], ts["ekf.eta_hat.e"][a] - ts["plant.eta_lf.e"][a])
        out["max_estimate_error_m"] = float(err.max())
    return out


def failed_thrusters(sc: Scenario) -> list[int]:
    """1-based indices of the thrusters the scenario fails in the plant
    (events ``plant.thruster_failed[i] = true``), sorted."""
    out = set()
    for _, comp, var, val in sc.faults:
        m = re.fullmatch(r"thruster_failed\[(\d+)\]", var)
        if comp == "plant" and m and val:
            out.add(int(m.group(1)))
    return sorted(out)


def fault_capacity(csv_path: Path, sc: Scenario, t_fault: float | None, loads: dict[str, list[float]]) -> dict | None:
    """Capacity (R6, R6b) of what a thruster fault leaves, from the run itself.

    Per thruster failed in the plant, the thrust and angle it actually delivers
    after the fault (``plant.thrust[i]``, ``plant.alpha[i]`` from one recorded
    sample after the fault to the end: 0 N for ``thr.fail_mode = 0``, the values
    frozen at the fault for ``thr.fail_mode = 1``) are held as a fixed force
    (R6b) while the other thrusters work; margins against ``loads`` (the
    fault-free run's required thrust). None for a scenario without a plant
    thruster failure; ``{"error": ...}`` if a failed thruster's output is not
    constant after the fault (then it is not frozen and no fixed force applies)."""
    idx = failed_thrusters(sc)
    if not idx or t_fault is None:
        return None
    ts = read_timeseries(csv_path, [f"plant.{v}[{i}]" for i in idx for v in ("thrust", "alpha")])
    t = ts["time"]
    after = t >= t_fault + _record_step(t) - 1e-9
    if not after.any():
        return {"error": f"no recorded sample after the fault at {t_fault:g} s"}
    frozen, per = {}, {}
    for i in idx:
        f, a = ts[f"plant.thrust[{i}]"][after], ts[f"plant.alpha[{i}]"][after]
        if not f.any():
            a = a[:1] * 0.0  # no thrust: its angle does not matter
        if f.max() != f.min() or a.max() != a.min():
            return {"error": f"thruster {i}: thrust or angle still changes after the fault (not frozen)"}
        frozen[i] = (float(f[0]), float(a[0]))
        per[str(i)] = {"thrust_N": float(f[0]), "alpha_deg": math.degrees(float(a[0])), "from_t_s": float(t[after][0])}
    th = _thrusters()
    return {"thrusters": per, "frozen_tau": R.frozen_tau(th, frozen).tolist(),
            "margin": {k: R.attainable_margin(th, tau, frozen=frozen) for k, tau in loads.items()}}


def _record_step(t) -> float:
    """Recorded sample interval (s) of a time column."""
    return float(t[1] - t[0]) if len(t) > 1 else 0.0


def capacity(base_csv: Path, t_start: float) -> dict:
    """Attainable-force margins (R6) of each single thruster failure against
    the fault-free run's environmental load (mean and 99 % quantile), and of the
    intact vessel."""
    load = R.env_load(base_csv, t_start=t_start)
    loads = {"mean": [-x for x in load["mean"]], "q99": [-x for x in load["q99"]]}
    th = _thrusters()
    fails = {"intact": ()}
    fails.update({f"thruster{i}": (i,) for i in range(1, len(th) + 1)})
    return {"env_load_tau_env": load, "required_thrust": loads, "margin": R.capacity_table(th, loads, fails),
            "note": "margin s: the largest multiple s * tau_req the working thrusters can produce (R6); "
                    "s >= 1: the load can be held"}


def plot_fault(name: str, title: str, run_csv: Path, base_csv: Path | None, m: dict, png: Path,
               radius: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    def errs(p):
        cols = [f"plant.eta.{k}" for k in DOFS] + [f"ctrl.eta_ref.{k}" for k in DOFS]
        return R.errors_from(read_timeseries(p, cols))

    t, en, ee, ep = errs(run_csv)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    th = np.linspace(0, 2 * np.pi, 200)
    if base_csv is not None and base_csv != run_csv:
        tb, bn, be, bp = errs(base_csv)
        ax[0].plot(-be, -bn, color="0.7", lw=0.7, label="fault-free")
        ax[1].plot(tb, np.hypot(bn, be), color="0.7", lw=0.7, label="fault-free")
        ax[2].plot(tb, bp, color="0.7", lw=0.7, label="fault-free")
    ax[0].plot(-ee, -en, lw=0.8, label=name)
    ax[0].plot(radius * np.cos(th), radius * np.sin(th), "r--", lw=1, label=f"watch circle {radius:g} m")
    ax[0].set_xlabel("east excursion eta_e - e_ref (m)")
    ax[0].set_ylabel("north excursion eta_n - n_ref (m)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(t, np.hypot(en, ee), lw=0.8, label=name)
    ax[1].axhline(R.RECOVER_POS, color="g", ls=":", lw=1, label=f"recovery band {R.RECOVER_POS:g} m")
    ax[1].axhline(radius, color="r", ls="--", lw=1, label="watch circle")
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("position error |e_ne| (m)")
    ax[2].plot(t, ep, lw=0.8, label=name)
    for s in (1, -1):
        ax[2].axhline(s * R.RECOVER_PSI_DEG, color="g", ls=":", lw=1)
        ax[2].axhline(s * m["heading_limit_deg"], color="r", ls="--", lw=1)
    ax[2].set_xlabel("time (s)")
    ax[2].set_ylabel("heading error (deg)")
    tf = m.get("t_fault")
    for a in ax[1:]:
        if tf is not None:
            a.axvline(tf, color="k", ls="-.", lw=0.8, label="fault")
        a.axvspan(t[0], m["t_start"], color="0.93", lw=0)
        a.legend(fontsize=7, loc="upper right")
    rec = m.get("recovery_time_s")
    fig.suptitle(f"{title}\nmax |e_ne| {m['max_pos_m']:.3f} m, max |e_psi| {m['max_psi_deg']:.2f} deg, "
                 f"recovery {'n/a' if tf is None else ('not recovered' if rec is None else f'{rec:.1f} s')}, "
                 f"watch circle {'kept' if m['in_watch_circle'] else 'LEFT'}, heading limit "
                 f"{m['heading_limit_deg']:g} deg {'kept' if m['within_heading_limit'] else 'LEFT'}", fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def evaluate(scenarios: dict[str, Scenario], runs: dict[str, dict], seed_runs: dict[str, list[dict]], out: Path,
             radius: float, plots: bool = True, heading_limit: float = R.DEFAULT_HEADING_LIMIT_DEG) -> dict:
    """Metrics, comparisons, capacity and plots of a finished set."""
    lim = {"radius": radius, "heading_limit_deg": heading_limit}
    res: dict[str, Any] = {"watch_radius_m": radius, "heading_limit_deg": heading_limit,
                           "recovery_band": {"pos_m": R.RECOVER_POS,
                           "psi_deg": R.RECOVER_PSI_DEG}, "faults": {}}
    base = runs.get(BASELINE)
    base_csv = Path(base["dir"]) / "timeseries.csv" if base and not base["error"] else None
    base_m = None
    for name, sc in scenarios.items():
        r = runs[name]
        tf = fault_time(sc)
        t_start = settle_time(sc.duration)
        entry: dict[str, Any] = {"description": sc.description, "file": str(sc.path), "seed": r["seed"],
                                 "duration_s": sc.duration, "t_fault": tf, "run_dir": r["dir"], "error": r["error"]}
        csv_path = Path(r["dir"]) / "timeseries.csv"
        if csv_path.is_file():
            try:
                m = R.run_metrics(csv_path, t_fault=tf, t_start=t_start, **lim)
                entry["metrics"] = m
                entry["indicators"] = indicators(csv_path, tf, t_start)
                if name == BASELINE:
                    base_m = m
                if plots:
                    entry["plot"] = str(plot_fault(name, sc.description, csv_path, base_csv, m,
                                                   out / "plots" / f"{name}.png", radius))
            except (ValueError, KeyError) as e:
                entry["metrics_error"] = str(e)
        sr = seed_runs.get(name, [])
        ok = [x["ise"] for x in sr if x["ise"] is not None]
        if ok:
            entry["ise_seeds"] = {"seeds": [x["seed"] for x in sr if x["ise"] is not None], "stats": ise_stats(ok),
                                  "failed_seeds": [x["seed"] for x in sr if x["ise"] is None]}
            per = {}
            for x in sr:
                p = Path(x["dir"]) / "timeseries.csv"
                if x["ise"] is not None and p.is_file():
                    try:
                        sm = R.run_metrics(p, t_fault=tf, t_start=t_start, **lim)
                        per[str(x["seed"])] = {k: sm[k] for k in ("max_pos_m", "max_psi_deg", "in_watch_circle",
                                                                   "within_heading_limit", "station_kept")}
                    except (ValueError, KeyError):
                        pass
            entry["ise_seeds"]["watch_circle_per_seed"] = per
        res["faults"][name] = entry
    if base_m is not None:
        # the fault-free run, measured from each fault's instant, for a like-for-like recovery time
        for name, e in res["faults"].items():
            if "metrics" in e:
                e["vs_fault_free"] = R.compare(e["metrics"], base_m)
                tf = e["t_fault"]
                if tf is not None and base_csv is not None and scenarios[BASELINE].duration >= e["duration_s"]:
                    bm = R.run_metrics(base_csv, t_fault=tf, t_start=settle_time(e["duration_s"]), **lim)
                    e["fault_free_recovery_time_s"] = bm["recovery_time_s"]
                    e["fault_free_after_fault"] = {k: bm.get(k) for k in (
                        "max_pos_after_fault_m", "max_psi_after_fault_deg", "recovery_time_s", "time_outside_band_s")}
    if base_csv is not None:
        res["capacity"] = capacity(base_csv, settle_time(scenarios[BASELINE].duration))
        # what each thruster fault leaves, with the thrust and angle the run actually delivered after it
        for name, e in res["faults"].items():
            csv_path = Path(e["run_dir"]) / "timeseries.csv"
            if "metrics" in e and csv_path.is_file():
                c = fault_capacity(csv_path, scenarios[name], e["t_fault"], res["capacity"]["required_thrust"])
                if c is not None:
                    e["capacity"] = c
    return res


# ---------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------
def _f(x, fmt="{:.3g}"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def verdict(name: str, e: dict, res: dict) -> str:
    """'yes' when station was kept: watch circle (R5) and heading limit (R5b)
    both held; otherwise 'NO' with what was exceeded and, for a thruster
    fault, the capacity margin of what the fault left (R6, R6b)."""
    m = e.get("metrics")
    if e.get("error") and m is None:
        return "run failed"
    if m is None:
        return "-"
    if m["in_watch_circle"] and m["within_heading_limit"]:
        v = "yes"
    else:
        why = []
        if not m["in_watch_circle"]:
            why.append(f"position {m['max_pos_m']:.3g} m > {m['watch_radius_m']:g} m")
        if not m["within_heading_limit"]:
            why.append(f"heading {m['max_psi_deg']:.3g} deg > {m['heading_limit_deg']:g} deg")
        v = "NO (" + ", ".join(why) + ")"
        cap = e.get("capacity") or {}
        if "margin" in cap:
            s = min(cap["margin"].values())
            left = _left(cap)
            v += (f"; the thrust left cannot hold the load: margin {s:.2f} ({left})" if s < 1
                  else f"; not for want of thrust: margin {s:.2f} with {left}")
    if e.get("error"):
        v += f"; run ended early: {e['error'].splitlines()[0][:80]}"
    return v


def _left(cap: dict) -> str:
    """The failed thrusters of a fault's capacity entry, as delivered after the fault."""
    return ", ".join(f"thruster {i} at {c['thrust_N']:.3g} N, {c['alpha_deg']:.0f} deg"
                     for i, c in cap["thrusters"].items())


def _after(e: dict, key: str, fmt: str) -> str:
    """Value after the fault (whole window for faults without an instant), with
    the fault-free run's value over the same interval in brackets."""
    m = e["metrics"]
    if e["t_fault"] is None or f"{key}_after_fault" + ("_m" if key == "max_pos" else "_deg") not in m:
        return fmt.format(m[f"{key}_m" if key == "max_pos" else f"{key}_deg"])
    k = f"{key}_after_fault_m" if key == "max_pos" else f"{key}_after_fault_deg"
    v = fmt.format(m[k])
    ff = e.get("fault_free_after_fault", {}).get(k)
    return v + (f" [{fmt.format(ff)}]" if ff is not None else "")


def markdown(res: dict) -> str:
    R_ = res["watch_radius_m"]
    H_ = res["heading_limit_deg"]
    L = ["# Robustness: fault set", "",
         "Station keeping at the origin in moderate sea (Case 2 sea state), fault at mid-run. "
         "Errors e = eta_ref - eta. Max excursions: of the true total position (LF + WF), after the fault "
         "(whole evaluation window for the mismatch runs), with the fault-free run over the same interval in "
         "[brackets]. ISE over the evaluation window. Recovery: time from the fault until the low-frequency "
         f"position is within {res['recovery_band']['pos_m']:g} m and {res['recovery_band']['psi_deg']:g} deg "
         "for the rest of the run (0 = never left the band; 'never' = still outside at the end), and the total "
         "time outside that band after the fault. "
         f"Station kept: the total position within the watch circle of radius {R_:g} m (model scale) around the "
         f"setpoint AND the total heading within {H_:g} deg of the setpoint, over the whole window.", "",
         "| fault | max pos (m) [fault-free] | max psi (deg) [fault-free] | ISE n (m2) | ISE e (m2) | ISE psi (deg2) "
         f"| recovery (s) [fault-free] | station kept ({R_:g} m, {H_:g} deg) | notes |",
         "|---|---|---|---|---|---|---|---|---|"]
    for name, e in res["faults"].items():
        m = e.get("metrics")
        if m is None:
            L.append(f"| {name} | - | - | - | - | - | - | {verdict(name, e, res)} | {(e.get('error') or '')[:60]} |")
            continue
        rec = "n/a" if e["t_fault"] is None else ("never" if m["recovery_time_s"] is None
                                                  else f"{m['recovery_time_s']:.1f}")
        if e["t_fault"] is not None:
            rec += f" ({m['time_outside_band_s']:.1f} s out)"
        if e["t_fault"] is not None and name != BASELINE and "fault_free_recovery_time_s" in e:
            fr = e["fault_free_recovery_time_s"]
            fo = e.get("fault_free_after_fault", {}).get("time_outside_band_s")
            rec += f" [{'never' if fr is None else f'{fr:.1f}'}" + (f" ({fo:.1f} s out)]" if fo is not None else "]")
        ind = e.get("indicators", {})
        notes = []
        if name == "outlier" and "pos_rejected" in ind:
            notes.append(f"gate rejected {ind['pos_rejected']} position fix(es)")
        if "head_rejected" in ind and ind["head_rejected"]:
            notes.append(f"{ind['head_rejected']} heading samples gated")
        if "max_estimate_error_m" in ind and name != BASELINE:
            notes.append(f"max abs(eta_hat - eta_lf) {ind['max_estimate_error_m']:.3f} m")
        L.append(f"| {name} | {_after(e, 'max_pos', '{:.3f}')} | {_after(e, 'max_psi', '{:.2f}')} "
                 f"| {_f(m['ise']['n'])} | {_f(m['ise']['e'])} "
                 f"| {_f(m['ise']['psi'])} | {rec} | {verdict(name, e, res)} | {'; '.join(notes)} |")
    seeds = {n: e["ise_seeds"] for n, e in res["faults"].items() if "ise_seeds" in e}
    if seeds and any(len(s["seeds"]) > 1 for s in seeds.values()):
        L += ["", "## ISE spread over seeds: mean +- std [min, max] (n, e: m2; psi: deg2)", "",
              "| fault | seeds | ISE n | ISE e | ISE psi | station kept (seeds) | max pos per seed (m) "
              "| max psi per seed (deg) |",
              "|---|---|---|---|---|---|---|---|"]
        for n, s in seeds.items():
            cells = [f"{s['stats'][d]['mean']:.3g} +- {s['stats'][d]['std']:.2g} [{s['stats'][d]['min']:.3g}, "
                     f"{s['stats'][d]['max']:.3g}]" for d in DOFS]
            wc = s.get("watch_circle_per_seed", {})
            kept = sum(1 for v in wc.values() if v["station_kept"])
            mp = ", ".join(f"{wc[k]['max_pos_m']:.3f}" for k in sorted(wc, key=int))
            mpsi = ", ".join(f"{wc[k]['max_psi_deg']:.1f}" for k in sorted(wc, key=int))
            L.append(f"| {n} | {s['seeds'][0]}..{s['seeds'][-1]} ({len(s['seeds'])}) | " + " | ".join(cells)
                     + f" | {kept} of {len(wc)} | {mp} | {mpsi} |")
    cap = res.get("capacity")
    if cap:
        L += ["", "## Thrust capacity against the environmental load (R6)", "",
              "Margin s = the largest multiple of the required thrust (minus the fault-free run's slowly varying "
              "environmental load tau_env, mean and 99 % quantile per DOF) that the working thrusters can produce; "
              "s >= 1: the load can be held.", "",
              f"Load tau_env mean (X N, Y N, N N.m): {', '.join(f'{x:.3g}' for x in cap['env_load_tau_env']['mean'])}; "
              f"99 % quantile: {', '.join(f'{x:.3g}' for x in cap['env_load_tau_env']['q99'])}", "",
              "| thrusters | margin (mean load) | margin (99 % load) |", "|---|---|---|"]
        for f, d in cap["margin"].items():
            L.append(f"| {f if f == 'intact' else f + ' failed'} | {_f(d['mean'], '{:.2f}')} | {_f(d['q99'], '{:.2f}')} |")
        # a thruster stuck at a force it keeps producing (R6b), as the run delivered it after the fault
        for name, e in res["faults"].items():
            c = e.get("capacity") or {}
            if "margin" in c and any(x["thrust_N"] != 0.0 for x in c["thrusters"].values()):
                L.append(f"| {name}: {_left(c)} (frozen) | {_f(c['margin']['mean'], '{:.2f}')} "
                         f"| {_f(c['margin']['q99'], '{:.2f}')} |")
    return "\n".join(L) + "\n"


def print_table(res: dict, stream=None) -> None:
    stream = stream or sys.stdout
    print(f"\n{'fault':16} {'max pos m [fault-free]':>22} {'max psi deg [f-f]':>18} {'ISE n':>9} {'ISE e':>9} "
          f"{'ISE psi':>9} {'recover s':>9}  station kept ({res['watch_radius_m']:g} m, "
          f"{res['heading_limit_deg']:g} deg)", file=stream)
    for name, e in res["faults"].items():
        m = e.get("metrics")
        if m is None:
            print(f"{name:16} {'-':>22} {'-':>18} {'-':>9} {'-':>9} {'-':>9} {'-':>9}  {verdict(name, e, res)}",
                  file=stream)
            continue
        rec = "n/a" if e["t_fault"] is None else ("never" if m["recovery_time_s"] is None
                                                  else f"{m['recovery_time_s']:.1f}")
        print(f"{name:16} {_after(e, 'max_pos', '{:.3f}'):>22} {_after(e, 'max_psi', '{:.2f}'):>18} "
              f"{m['ise']['n']:9.3g} {m['ise']['e']:9.3g} {m['ise']['psi']:9.3g} {rec:>9}  {verdict(name, e, res)}",
              file=stream)
        if "ise_seeds" in e and len(e["ise_seeds"]["seeds"]) > 1:
            st = e["ise_seeds"]["stats"]
            print(f"{'':16} {'':22} {'':18} " + " ".join(f"{st[d]['mean']:9.3g}" for d in DOFS)
                  + f"   mean over {len(e['ise_seeds']['seeds'])} seeds (std "
                  + ", ".join(f"{st[d]['std']:.2g}" for d in DOFS) + ")", file=stream)


def run_set(out: Path, names: list[str] | None = None, seeds: int = 1, stop_time: float | None = None,
            radius: float = R.DEFAULT_WATCH_RADIUS, jobs: int = 1, fmu_dir: Path | None = None,
            plots: bool = True, quiet: bool = True, reuse: bool = False,
            heading_limit: float = R.DEFAULT_HEADING_LIMIT_DEG) -> dict:
    """Run and evaluate the set; write robustness.json/.md and plots; return the result."""
    from master.studies.runner import ensure_built

    names = names or fault_names()
    if BASELINE not in names:
        names = [BASELINE] + names
    scen = {}
    for n in names:
        sc = load_fault(n)
        if stop_time is not None:
            sc = retime(sc, stop_time)
        scen[n] = sc
    if not (radius > 0):
        raise ValueError(f"--radius {radius!r}: must be > 0 m")
    if not (0.0 < heading_limit <= 180.0):
        raise ValueError(f"--heading-limit {heading_limit!r}: allowed range (0, 180] deg")
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = ensure_built(fmu_dir or out / "fmus", quiet=quiet, rebuild_stale=fmu_dir is None)  # a named folder is input
    from master.system.ssd import load_ssd

    sysd = load_ssd(fmu_dir / "SystemStructure.ssd")
    for sc in scen.values():
        run_setup(sc, sysd)  # refuse a bad scenario before any run
    tasks = []
    for n, sc in scen.items():
        for s in seed_list(sc.seed, seeds):
            d = out / "runs" / n if s == sc.seed else out / "seeds" / n / f"seed_{s}"
            tasks.append((sc, d, fmu_dir, s))
    t0 = time.perf_counter()
    done = [_reusable(*t) for t in tasks] if reuse else [None] * len(tasks)
    results = [d for d in done if d is not None]
    results += run_tasks([t for t, d in zip(tasks, done) if d is None], jobs, quiet=quiet)
    runs = {r["name"]: r for r in results if r["seed"] == scen[r["name"]].seed}
    seed_runs = {n: sorted([r for r in results if r["name"] == n], key=lambda r: r["seed"]) for n in scen}
    res = evaluate(scen, runs, seed_runs, out, radius, plots=plots, heading_limit=heading_limit)
    res["seeds"] = seeds
    res["stop_time"] = stop_time
    res["wall_time_s"] = time.perf_counter() - t0
    (out / "robustness.json").write_text(json.dumps(res, indent=2, default=_jd))
    (out / "robustness.md").write_text(markdown(res))
    return res


def _reusable(sc: Scenario, d: Path, fmu_dir: Path, seed: int) -> dict | None:
    """A finished run of this scenario, seed and duration in ``d`` (no error), or None."""
    try:
        s = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    ok = (s.get("error") is None and s.get("seed") == seed and s.get("scenario", {}).get("duration") == sc.duration
          and s.get("scenario", {}).get("file") == str(sc.path) and (d / "timeseries.csv").is_file())
    if not ok:
        return None
    return {"name": sc.name, "seed": seed, "dir": str(d), "ise": s["ise"], "error": None, "wall_s": 0.0,
            "reused": True}


def run_shortened(out: Path, specs: dict[str, tuple[float, float | None]], fmu_dir: Path, jobs: int = 1,
                  radius: float = R.DEFAULT_WATCH_RADIUS, plots: bool = True,
                  heading_limit: float = R.DEFAULT_HEADING_LIMIT_DEG) -> dict:
    """Run fault scenarios each with its own (duration s, fault time s | None),
    e.g. for tests: ``{"pos_dropout": (170.0, 85.0), "none": (90.0, None)}``;
    evaluate them like :func:`run_set` (the ``none`` entry, if present, is the
    fault-free reference). Writes nothing but the run folders and plots."""
    scen = {n: retime(load_fault(n), d, tf) for n, (d, tf) in specs.items()}
    from master.system.ssd import load_ssd

    sysd = load_ssd(Path(fmu_dir) / "SystemStructure.ssd")
    for sc in scen.values():
        run_setup(sc, sysd)
    results = run_tasks([(sc, out / "runs" / n, Path(fmu_dir), sc.seed) for n, sc in scen.items()], jobs, quiet=True)
    runs = {r["name"]: r for r in results}
    res = evaluate(scen, runs, {}, out, radius, plots=plots, heading_limit=heading_limit)
    res["scenarios"] = scen
    return res


def _jd(o):
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, float) and not math.isfinite(o):
        return None
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(type(o).__name__)
