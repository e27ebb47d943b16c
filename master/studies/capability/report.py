"""capability.json's dict and capability.md."""
from __future__ import annotations

import json
import math
from pathlib import Path

from master.studies import dnv
from master.studies.capability.plots import plot_footprints, plot_polar
from master.studies.capability.search import Search
from master.studies.capability.spec import Spec


def summarise(spec: Spec, searches: list[Search], statics: dict, records: dict, wall: float, n_new: int,
              resumed: int) -> dict:
    cases: dict[str, dict] = {}
    step = {}
    for case in spec.cases:
        ss = [s for s in searches if s.case == case]
        cases[case] = {"dp_number": [s.result[0] for s in ss], "limit_wind_mps": [round(s.result[1], 4) for s in ss],
                       "capped": [s.result[2] for s in ss],
                       "static_dp_number": [dnv.number_of(v) for v in statics[case]],
                       "static_limit_wind_mps": [round(v, 4) for v in statics[case]],
                       "failed_thrusters": spec.failed_thrusters(case)}
        step[case] = [(dnv.wind_of(min(s.result[0] + 1, dnv.MAX_NUMBER)) - dnv.wind_of(s.result[0]))
                      / 2 ** spec.bisection_steps for s in ss]
    checks = {"time_domain_above_static": {}, "failure_above_intact": {}}
    for case in spec.cases:
        c = cases[case]
        checks["time_domain_above_static"][case] = [
            spec.directions[i] for i in range(len(spec.directions))
            if c["limit_wind_mps"][i] > c["static_limit_wind_mps"][i] + step[case][i] + 1e-9]
        if case != "intact":
            it = cases["intact"]
            checks["failure_above_intact"][case] = [
                spec.directions[i] for i in range(len(spec.directions))
                if c["limit_wind_mps"][i] > it["limit_wind_mps"][i] + step["intact"][i] + 1e-9]
    return {"vessel": spec.vessel, "description": spec.description, "criteria": spec.criteria.to_dict(),
            "directions_deg": spec.directions, "direction_convention": "environment coming FROM, relative to the bow, "
            "clockwise (0 head, 90 starboard beam); wind, waves and current collinear",
            "cases": cases, "runs": len(records), "runs_new": n_new, "runs_resumed": resumed, "wall_s": round(wall, 2),
            "scale": spec.scale, "duration_s_model": spec.duration, "settle_s_model": spec.settle,
            "duration_s_full": spec.duration * math.sqrt(spec.scale), "bisection_steps": spec.bisection_steps,
            "quick": spec.quick, "environment": [list(r) for r in dnv.DNV_TABLE],
            "environment_columns": ["dp_number", "wind_mps", "Hs_m", "Tp_s", "current_mps"], "checks": checks,
            "spec": str(spec.path)}


def write_outputs(spec: Spec, res: dict, records: dict, out: Path) -> None:
    """capability.json, capability.md, capability.png and footprints/dir_XXX.png."""
    (out / "capability.json").write_text(json.dumps(res, indent=2))
    (out / "capability.md").write_text(markdown(res))
    plot_polar(res, out / "capability.png")
    plot_footprints(spec, res, records, out / "footprints")


def markdown(res: dict) -> str:
    cases = list(res["cases"])
    c = res["criteria"]
    lines = [f"# DP capability: {res['vessel']}\n", res.get("description", "") + "\n",
             f"Time-domain (DNV-ST-0111 Level 3 style); criteria: footprint {c['radius_m_full_scale']:g} m (full scale), "
             f"heading {c['heading_deg']:g} deg, mean thruster utilisation <= {c['utilisation']:g}; "
             f"{res['duration_s_full']:.0f} s full scale per run ({res['duration_s_model']:g} s model scale), "
             f"{res['bisection_steps']} wind bisection step(s) between numbers. {res['runs']} runs "
             f"({res['runs_new']} new), {res['wall_s']:.0f} s wall.\n",
             "Direction: environment coming from (deg, relative to the bow, clockwise). Each cell: DP number "
             "(limiting wind speed m/s, full scale); static = Level-1-style balance of the same force models.\n"]
    head = ["direction (deg)"]
    for case in cases:
        head += [f"{case}", f"{case} static"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for i, d in enumerate(res["directions_deg"]):
        row = [f"{d:g}"]
        for case in cases:
            cc = res["cases"][case]
            cap = ">=" if cc["capped"][i] else ""
            row += [f"{cc['dp_number'][i]} ({cap}{cc['limit_wind_mps'][i]:.1f})",
                    f"{cc['static_dp_number'][i]} ({cc['static_limit_wind_mps'][i]:.1f})"]
        lines.append("| " + " | ".join(row) + " |")
    ch = res["checks"]
    lines.append("")
    for case, dirs in ch["time_domain_above_static"].items():
        lines.append(f"- {case}: time-domain limit above the static limit by more than one bisection step at: "
                     f"{', '.join(f'{d:g}' for d in dirs) if dirs else 'no direction'}")
    for case, dirs in ch["failure_above_intact"].items():
        lines.append(f"- {case}: holds more than one bisection step above the intact vessel at: "
                     f"{', '.join(f'{d:g}' for d in dirs) if dirs else 'no direction'}")
    return "\n".join(lines) + "\n"


