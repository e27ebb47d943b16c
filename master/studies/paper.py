"""The paper's three cases and its Table 3: the study behind ``dpcosim paper``
(:mod:`master.cli.paper` documents the command and the files it writes).

:data:`PAPER_TABLE3` holds the paper's ISE (Sim and Exp); :func:`run_all` runs
Cases 1-3 through the FMUs under the chosen readings of Table 1; :func:`tables`
and :func:`print_table` set our ISE beside the paper's.
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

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


WAVE_MODELS = ("identified", "true-peak")  # the filter's wave model (4): identified in the loop | the sea's peak


def scenario_for(case: str, wave_model: str = "identified"):
    """The case's scenario; ``true-peak`` hands the filter the sea's true peak frequency with
    identification off (the project's reading before in-loop identification was the default)."""
    from master.system.scenario import load_scenario

    sc = load_scenario(case)
    if wave_model == "true-peak":
        sc.filter = {**sc.filter, "identify": False, "wave_omega0": "sea"}
    elif wave_model != "identified":
        raise ValueError(f"wave model {wave_model!r} not in {WAVE_MODELS}")
    return sc


def identification_status(run_dir: Path) -> dict[str, str]:
    """Per DOF, what the in-loop identification did over the run, from the filter's log
    (``fmu_log.txt``): 'identified' (at least one fit accepted), 'refused' (every fit refused,
    the first guess kept) or 'none' (no identification completed: off, or no full window, e.g.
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


def run_all(out: Path, controller: str = "dtvsc", interpretations=INTERPRETATIONS, cases=CASES,
            stop_time=None, algorithm="gauss-seidel", jobs=1, fmu_dir: Path | None = None, quiet=False,
            parameters: dict | None = None, wave_model: str = "identified") -> dict:
    """Run the cases; return {interp: {case: summary}}. ``wave_model`` "true-peak" runs
    into ``OUT/true_peak/``."""
    from master.studies.runner import ensure_built

    fmu_dir = ensure_built(fmu_dir or out / "fmus", quiet=quiet, rebuild_stale=fmu_dir is None)
    sub = out if controller == "dtvsc" else out / Path(controller).stem
    if wave_model != "identified":
        sub = sub / wave_model.replace("-", "_")
    tasks = [(c, i, sub / i / c, fmu_dir, controller, algorithm, stop_time, parameters, wave_model)
             for i in interpretations for c in cases]
    res: dict[str, dict[str, dict]] = {i: {} for i in interpretations}
    t0 = time.perf_counter()
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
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
        "noise, the first guess kept)."]
    for i in res:
        if i != beside:
            md += ["", f"## Other interpretation of Table 1: {i}", ""] + _md_table(res, i, "ise")
    for i in res:
        md += ["", f"## Against the bounded reference trajectory eta_d ({i})", ""] + _md_table(res, i, "ise_trajectory")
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
                  + (f"  ({', '.join(bad)}: not identifiable at the default sensor noise; first guess kept)" if bad else ""),
                  file=stream)
    if all(c in b for c in ("case1", "case2")):
        gt = {d: b["case2"]["ise"][d] > b["case1"]["ise"][d] for d in DOFS}
        print(f"Case 2 > Case 1 ({beside}): " + ", ".join(f"{d}: {'yes' if g else 'NO'}" for d, g in gt.items()),
              file=stream)
