"""The paper's three cases and its Table 3: the study behind ``dpcosim paper``
(:mod:`master.cli.paper` documents the command and the files it writes).

:data:`PAPER_TABLE3` holds the paper's ISE (Sim and Exp); :func:`run_all` runs
Cases 1-3 through the FMUs under the chosen readings of Table 1; :func:`tables`
and :func:`print_table` set our ISE beside the paper's.
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import as_completed
from pathlib import Path

from master.studies.pool import process_pool
from master.system.scenario import INTERPRETATIONS

CASES = ("case1", "case2", "case3")


DOFS = ("n", "e", "psi")


# Table 3 of Raspa et al. (2013): ISE, m^2 (n, e) and deg^2 (psi) as read in docs/PAPER.md#table-3
PAPER_TABLE3 = {
    "case1": {"sim": {"n": 0.023, "e": 0.021, "psi": 0.151}, "exp": {"n": 0.037, "e": 0.043, "psi": 0.232}},
    "case2": {"sim": {"n": 0.073, "e": 0.047, "psi": 0.364}, "exp": {"n": 0.113, "e": 0.079, "psi": 0.418}},
    "case3": {"sim": {"n": 0.057, "e": 0.052, "psi": 0.153}, "exp": {"n": 0.078, "e": 0.072, "psi": 0.214}},
}


FACTOR = 2.0  # reproduction aim: within x2 of the paper's Sim column (the paper itself claims "same order of magnitude")


#: The other readings of the paper's text, each one choice changed from the argued reading (the
#: case files' defaults, docs/RESULTS.md "Readings"), run under the Sim column's sea (unscaled
#: Table 1): name -> (what it changes, {case or "*": {component: {variable: value}}}[, the filter's
#: wave model of scenario_for, where the reading is one]). A case a
#: reading does not change (Case 3's start) is not run again: its row carries the argued cell.
_ORIGIN = {"plant": {"eta0.n": 0.0, "eta0.e": 0.0}, "ekf": {"eta0.n": 0.0, "eta0.e": 0.0},
           "ctrl": {"ref.eta0.n": 0.0, "ref.eta0.e": 0.0}}
READINGS = {
    "direct": ("reference: nu* = sat(R^T K (eta* - eta_hat)) of the setpoint, no track (ref.mode 0)",
               {"*": {"ctrl": {"ref.mode": 0}}}),
    "eta_m": ("(18) on the measurement eta_m as printed, not the filter's eta_hat (ref.eta_source 1)",
              {"*": {"ctrl": {"ref.eta_source": 1}}}),
    "prefilter": ("reference: pre-filter with fixed DP-move bounds, 0.055 m/s, 5 deg/s (ref.mode 1)",
                  {"*": {"ctrl": {"ref.mode": 1}}}),
    "case3-origin": ("Case 3 starts at the tank origin at 59.04 deg, not at its first setpoint",
                     {"case3": _ORIGIN}),
    "waves-150": ("waves travel towards 150 deg (30 deg off the bow at psi 0), not 180",
                  {"*": {"plant": {"sea.dir": 2.6179938779914944}}}),
    "waves-90": ("waves travel towards 90 deg (beam seas at psi 0), not 180",
                 {"*": {"plant": {"sea.dir": 1.5707963267948966}}}),
    "first-guess": ("the filter's wave model starts from the first guess 0.9 rad/s full scale (Table 1's "
                    "moderate mid-band) with the FMU's sigma, not from the case's sea-state class",
                    {"*": {}}, "first-guess"),
}
READINGS_SEA = "unscaled"  # the readings are set beside the Sim column, whose sea is Table 1 as printed


def reading_parameters(reading: str, case: str, base: dict | None = None) -> dict | None:
    """The FMI overrides of ``reading`` for ``case`` on top of ``base``; None if the reading
    does not change that case."""
    spec = READINGS[reading][1]
    add = spec.get(case, spec.get("*"))
    if add is None:
        return None
    out = {c: dict(v) for c, v in (base or {}).items()}
    for comp, pars in add.items():
        out.setdefault(comp, {}).update(pars)
    return out


# the filter's wave model (4): identified in the loop from the case's start | the sea's peak | identified
# from the fixed first guess (the scenario's wave_omega0 = "first-guess", scaled by its mapping)
WAVE_MODELS = ("identified", "true-peak", "first-guess")


def scenario_for(case: str, wave_model: str = "identified"):
    """The case's scenario; ``true-peak`` hands the filter the sea's true peak frequency with
    identification off (the project's reading before in-loop identification was the default)."""
    from master.system.scenario import load_scenario

    sc = load_scenario(case)
    if wave_model == "true-peak":
        sc.filter = {**sc.filter, "identify": False, "wave_omega0": "sea"}
    elif wave_model == "first-guess":
        sc.filter = {**sc.filter, "wave_omega0": "first-guess"}
    elif wave_model != "identified":
        raise ValueError(f"wave model {wave_model!r} not in {WAVE_MODELS}")
    return sc


def identification_status(run_dir: Path) -> dict[str, str]:
    """Per DOF, what the in-loop identification did over the run, from the filter's log
    (``fmu_log.txt``): 'identified' (at least one fit accepted), 'refused' (every fit refused,
    the starting model kept) or 'none' (no identification completed: off, or no full window, e.g.
    the window restarted by a heading change)."""
    log = Path(run_dir) / "fmu_log.txt"
    text = log.read_text() if log.is_file() else ""
    out = {}
    for d in DOFS:
        if f"wave model {d} identified" in text:
            out[d] = "identified"
        elif f"wave model {d} kept" in text:
            out[d] = "refused"
        else:
            out[d] = "none"
    return out


def _one(case, interp, out, fmu_dir, system, algorithm, stop_time, parameters=None, wave_model="identified"):
    from master.studies.runner import run_scenario

    s = run_scenario(scenario_for(case, wave_model), out, fmu_dir=fmu_dir, system=system, algorithm=algorithm,
                     stop_time=stop_time, interpretation=interp, parameters=parameters, progress=False)
    s["wave_id_status"] = identification_status(out)
    return case, interp, s


def check_cases(fmu_dir: Path, controller: str, interpretations, cases, stop_time, algorithm: str,
                parameters: dict | None, wave_model: str) -> None:
    """Refuse, before any run, what the system's FMUs would not take (a ScenarioError naming
    the case file and key, an SsdError naming the system file and element)."""
    from master.studies.runner import system_path
    from master.system.mapping import run_setup
    from master.system.ssd import load_ssd

    systems: dict[Path, object] = {}
    for c in cases:
        for i in interpretations:
            sc = scenario_for(c, wave_model).with_overrides(duration=stop_time, interpretation=i, parameters=parameters)
            ssd = system_path(sc, Path(fmu_dir), controller)
            if ssd not in systems:
                systems[ssd] = load_ssd(ssd)
            run_setup(sc, systems[ssd], algorithm)


def run_all(out: Path, controller: str = "dtvsc", interpretations=INTERPRETATIONS, cases=CASES,
            stop_time=None, algorithm="gauss-seidel", jobs=1, fmu_dir: Path | None = None, quiet=False,
            parameters: dict | None = None, wave_model: str = "identified") -> dict:
    """Run the cases; return {interp: {case: summary}}. ``wave_model`` "true-peak" runs
    into ``OUT/true_peak/``."""
    from master.studies.runner import ensure_built

    fmu_dir = ensure_built(fmu_dir or out / "fmus", quiet=quiet, rebuild_stale=fmu_dir is None)
    check_cases(fmu_dir, controller, interpretations, cases, stop_time, algorithm, parameters, wave_model)
    sub = out if controller == "dtvsc" else out / Path(controller).stem
    if wave_model != "identified":
        sub = sub / wave_model.replace("-", "_")
    tasks = [(c, i, sub / i / c, fmu_dir, controller, algorithm, stop_time, parameters, wave_model)
             for i in interpretations for c in cases]
    res: dict[str, dict[str, dict]] = {i: {} for i in interpretations}
    t0 = time.perf_counter()
    if jobs > 1 and len(tasks) > 1:
        with process_pool(jobs) as pool:
            futs = [pool.submit(_one, *t) for t in tasks]
            for f in as_completed(futs):
                c, i, s = f.result()
                res[i][c] = s
                if not quiet:
                    print(f"  done {i}/{c} ({s['wall_time_s']:.0f} s wall, {time.perf_counter() - t0:.0f} s total)",
                          file=sys.stderr, flush=True)
    else:
        for t in tasks:
            c, i, s = _one(*t)
            res[i][c] = s
            if not quiet:
                print(f"  done {i}/{c} ({s['wall_time_s']:.0f} s wall)", file=sys.stderr, flush=True)
    return res


def run_readings(out: Path, readings=tuple(READINGS), cases=CASES, stop_time=None, algorithm="gauss-seidel",
                 jobs=1, fmu_dir: Path | None = None, quiet=False, parameters: dict | None = None,
                 wave_model: str = "identified") -> dict:
    """Run each reading of :data:`READINGS` (under :data:`READINGS_SEA`) on the cases it changes, in
    parallel; return {reading: {case: summary}}. Folders ``OUT/readings/<reading>/<case>``."""
    from master.studies.runner import ensure_built

    fmu_dir = ensure_built(fmu_dir or out / "fmus", quiet=quiet, rebuild_stale=fmu_dir is None)
    tasks = []
    for r in readings:
        for c in cases:
            pars = reading_parameters(r, c, parameters)
            if pars is not None:
                wm = READINGS[r][2] if len(READINGS[r]) > 2 else wave_model
                tasks.append((r, (c, READINGS_SEA, out / "readings" / r / c, fmu_dir, "dtvsc", algorithm, stop_time,
                                  pars, wm)))
    res: dict[str, dict[str, dict]] = {r: {} for r in readings}
    t0 = time.perf_counter()
    with process_pool(jobs) as pool:
        futs = {pool.submit(_one, *t): r for r, t in tasks}
        for f in as_completed(futs):
            c, _, s = f.result()
            res[futs[f]][c] = s
            if not quiet:
                print(f"  done reading {futs[f]}/{c} ({s['wall_time_s']:.0f} s wall, {time.perf_counter() - t0:.0f} s "
                      "total)", file=sys.stderr, flush=True)
    return res


def readings_rows(allt: dict) -> list[dict]:
    """The readings table's rows from table3_all.json's content: the argued reading under the Sim
    sea and under the tank's, then one row per other reading (a case it does not change carries the
    argued cell, marked ``same``). Each row: name, label, column (the paper column it is set beside),
    cells {case: {"setpoint", "trajectory", "same"}}."""
    ours = allt["ours"]
    rows = []
    argued = ours.get(READINGS_SEA, {})
    for interp, col, label in ((READINGS_SEA, "sim", "argued reading, Sim sea (Table 1 unscaled)"),
                               ("froude", "exp", "argued reading, tank sea (Table 1 Froude-scaled to 1:30)")):
        if interp in ours:
            rows.append({"name": interp, "label": label, "column": col,
                         "cells": {c: {"setpoint": v["setpoint"], "trajectory": v.get("trajectory"), "same": False}
                                   for c, v in ours[interp].items()}})
    for name, cs in (allt.get("readings") or {}).items():
        cells = {}
        for c in CASES:
            if c in cs:
                cells[c] = {"setpoint": cs[c]["setpoint"], "trajectory": cs[c].get("trajectory"), "same": False}
            elif c in argued and reading_parameters(name, c) is None:
                cells[c] = {"setpoint": argued[c]["setpoint"], "trajectory": argued[c].get("trajectory"), "same": True}
        rows.append({"name": name, "label": READINGS.get(name, (name,))[0], "column": "sim", "cells": cells})
    return rows


def readings_markdown(allt: dict, key: str = "setpoint") -> list[str]:
    """The readings table (markdown): per row and case n, e, psi ISE with the ratio to the paper's
    column it is set beside; ``key`` "setpoint" or "trajectory" (ISE against the track eta_d)."""
    head = "| reading | beside | " + " | ".join(f"{c[-1]} {d}" for c in CASES for d in DOFS) + " | within x2 |"
    md = [head, "|" + "---|" * (3 + len(CASES) * len(DOFS))]
    for col in ("sim", "exp"):
        md.append(f"| paper {col.capitalize()} | | " + " | ".join(f"{PAPER_TABLE3[c][col][d]:.3g}" for c in CASES
                                                                  for d in DOFS) + " | |")
    for row in readings_rows(allt):
        cells, ok, n = [], 0, 0
        for c in CASES:
            v = row["cells"].get(c)
            for d in DOFS:
                if v is None or v.get(key) is None:
                    cells.append("")
                    continue
                x, ref = v[key][d], PAPER_TABLE3[c][row["column"]][d]
                n += 1
                ok += 1 / FACTOR <= x / ref <= FACTOR
                cells.append(("= " if v["same"] else "") + f"{x:.3g} ({x / ref:.2g})")
        md.append(f"| {row['name']}: {row['label']} | {row['column'].capitalize()} | " + " | ".join(cells)
                  + f" | {ok}/{n} |")
    return md


def print_readings(allt: dict, stream=None) -> None:
    """The readings table on the terminal (ISE against the step setpoint; ratio to the column)."""
    stream = stream or sys.stdout
    rows = readings_rows(allt)
    if not rows:
        return
    print("\nReadings: ISE against the step setpoint (n, e: m^2; psi: deg^2), (ratio to the paper's column);"
          " one choice changed per row", file=stream)
    print(f"{'reading':14} {'col':3} " + " ".join(f"{c[-1] + ' ' + d:>15}" for c in CASES for d in DOFS), file=stream)
    for col in ("sim", "exp"):
        print(f"{'paper':14} {col:3} " + " ".join(f"{PAPER_TABLE3[c][col][d]:15.3g}" for c in CASES for d in DOFS),
              file=stream)
    for row in rows:
        out = []
        for c in CASES:
            v = row["cells"].get(c)
            for d in DOFS:
                if v is None:
                    out.append(f"{'':>15}")
                    continue
                x = v["setpoint"][d]
                out.append(f"{x:.3g}({x / PAPER_TABLE3[c][row['column']][d]:.2g})".rjust(15))
        print(f"{row['name'][:14]:14} {row['column']:3} " + " ".join(out), file=stream)
    for row in rows[2:]:
        print(f"  {row['name']}: {row['label']}", file=stream)


def tables(res: dict, beside: str) -> tuple[dict, dict, str]:
    """(table3.json, table3_all.json, table3.md) contents; the page is :func:`markdown` of
    table3_all.json's content, so the page and the data cannot disagree."""
    t3 = {c: res[beside][c]["ise"] for c in CASES if c in res.get(beside, {})}
    allt = {"units": {"n": "m2", "e": "m2", "psi": "deg2"}, "beside_paper": {"interpretation": beside,
            "variant": "setpoint"}, "paper": PAPER_TABLE3, "ours": {}}
    for i, cs in res.items():
        allt["ours"][i] = {c: {"setpoint": s["ise"], "trajectory": s["ise_trajectory"],
                               "setpoint_lf": s.get("ise_setpoint_lf"), "wave_id": s.get("wave_id_status")}
                           for c, s in cs.items()}
    return t3, allt, markdown(allt)


def _runs(ours: dict) -> dict:
    """table3_all.json's ``{interp: {case: {setpoint, trajectory, wave_id}}}`` as run summaries."""
    return {i: {c: {"ise": v["setpoint"], "ise_trajectory": v.get("trajectory"), "wave_id_status": v.get("wave_id")}
                for c, v in cs.items()} for i, cs in ours.items()}


def results_table(allt: dict) -> str:
    """The table set beside the paper (interpretation ``beside_paper``, ISE against the step
    setpoint), from table3_all.json's content: the first table of table3.md and the README's."""
    return "\n".join(_md_table(_runs(allt["ours"]), allt["beside_paper"]["interpretation"], "ise"))


def markdown(allt: dict) -> str:
    """table3.md from table3_all.json's content (what ``dpcosim paper`` writes; ``dpcosim docs
    --check`` and the tests compare the committed page with it)."""
    res, beside = _runs(allt["ours"]), allt["beside_paper"]["interpretation"]
    md = ["# Table 3 reproduced: ISE per DOF (n, e in m^2; psi in deg^2)", "",
          f"Set beside the paper: interpretation **{beside}**, ISE against the **step setpoint** of Table 2, "
          "e = eta_ref - eta with eta the plant's true total position (LF + WF).", ""]
    md += [results_table(allt)]
    md += ["", "In-loop wave identification per DOF (n, e, psi): " + "; ".join(
        f"{c} " + ", ".join(f"{d} {st}" for d, st in (res[beside][c].get("wave_id_status") or {}).items())
        for c in CASES if c in res.get(beside, {})) + " ('refused': not identifiable at the default sensor "
        "noise, the starting model kept)."]
    for i in res:
        if i != beside:
            md += ["", f"## Other interpretation of Table 1: {i}", ""] + _md_table(res, i, "ise")
    for i in res:
        md += ["", f"## Against the bounded reference trajectory eta_d ({i})", ""] + _md_table(res, i, "ise_trajectory")
    if allt.get("readings") is not None:
        md += ["", "## Readings, one choice changed per row (ISE against the step setpoint; ratio to the column)", "",
               "Rows after the first two are run under the Sim column's sea (Table 1 unscaled); '=' marks a case "
               "the reading does not change (the argued cell carried).", ""] + readings_markdown(allt)
        md += ["", "## Readings against the reference trajectory eta_d (ratio to the column)", ""] + \
            readings_markdown(allt, "trajectory")
    for i, cs in allt.get("ours_true_peak", {}).items():
        tp = {i: {c: {"ise": v["setpoint"]} for c, v in cs.items()}}
        md += ["", f"## Filter handed the true sea peak, identification off ({i})", ""] + _md_table(tp, i, "ise")
    overrides = allt.get("parameter_overrides") or {}
    if overrides:
        md += ["", "Parameter overrides for every case: " + ", ".join(
            f"`{c}.{v} = {x}`" for c, d in overrides.items() for v, x in d.items())]
    return "\n".join(md) + "\n"


def _md_table(res, interp, key) -> list[str]:
    rows = ["| case | n ours | n Sim | n Exp | e ours | e Sim | e Exp | psi ours | psi Sim | psi Exp | all within x2 of Sim |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in CASES:
        s = res.get(interp, {}).get(c)
        if s is None or s.get(key) is None:
            continue
        v = s[key]
        p = PAPER_TABLE3[c]
        ok = all(p["sim"][d] / FACTOR <= v[d] <= p["sim"][d] * FACTOR for d in DOFS)
        cells = []
        for d in DOFS:
            cells += [f"{v[d]:.3g}", f"{p['sim'][d]:.3g}", f"{p['exp'][d]:.3g}"]
        rows.append(f"| {c} | " + " | ".join(cells) + f" | {'yes' if ok else 'no'} |")
    return rows


def print_table(res, beside, stream=None) -> None:
    stream = stream or sys.stdout
    print("\nTable 3: ISE (n, e: m^2; psi: deg^2), ours beside the paper's Sim and Exp", file=stream)
    interps = [beside] + [i for i in res if i != beside]
    hdr = f"{'case':6} {'DOF':4} " + " ".join(f"{'ours ' + i[:8]:>14}" for i in interps) + \
          f" {'paper Sim':>10} {'paper Exp':>10} {'ours/Sim':>9}"
    print(hdr, file=stream)
    for c in CASES:
        if c not in res.get(beside, {}):
            continue
        for d in DOFS:
            vals = []
            for i in interps:
                s = res.get(i, {}).get(c)
                vals.append(s["ise"][d] if s and s.get("ise") else float("nan"))
            p = PAPER_TABLE3[c]
            ratio = vals[0] / p["sim"][d]
            flag = "" if 1 / FACTOR <= ratio <= FACTOR else f"  (outside x{FACTOR:g})"
            print(f"{c:6} {d:4} " + " ".join(f"{v:14.4g}" for v in vals) +
                  f" {p['sim'][d]:10.3g} {p['exp'][d]:10.3g} {ratio:9.2f}{flag}", file=stream)
    print(f"('ours {beside}' is set beside the paper; ISE against the step setpoint, true total position.)",
          file=stream)
    b = res.get(beside, {})
    for c in CASES:
        st = b.get(c, {}).get("wave_id_status")
        if st:
            bad = [d for d, v in st.items() if v == "refused"]
            print(f"{c}: wave identification " + ", ".join(f"{d} {v}" for d, v in st.items())
                  + (f"  ({', '.join(bad)}: not identifiable at the default sensor noise; starting model kept)" if bad else ""),
                  file=stream)
    if all(c in b for c in ("case1", "case2")):
        gt = {d: b["case2"]["ise"][d] > b["case1"]["ise"][d] for d in DOFS}
        print(f"Case 2 > Case 1 ({beside}): " + ", ".join(f"{d}: {'yes' if g else 'NO'}" for d, g in gt.items()),
              file=stream)
