"""The figures: the capability polars (the DP number, with the vessel outline at its centre, beside
the limiting wind; Level 1 and the time domain, intact and the worst single failure) and the footprints.

Conventions of DNV-ST-0111's plots ([2.4], [2.8.2], [A]): the environment's direction FROM, 0 deg
ahead at the top, clockwise; the curve closed back to the first direction, straight lines between
directions."""
from __future__ import annotations

import math
from pathlib import Path

from master.studies import dnv
from master.studies.capability.run import run_key
from master.studies.capability.spec import Spec

#: (label, result key, case key, line style, width): drawn on both polars
CURVES = (("Level 1, intact", "level1", "intact", "-", 1.0),
          ("Level 1, worst single failure", "level1", "worst", "--", 1.0),
          ("time domain, intact", "time_domain", "intact", "-", 2.2),
          ("time domain, worst single failure", "time_domain", "worst", "--", 2.2))
COLOURS = {"level1": "tab:blue", "time_domain": "tab:red"}


def outline(lpp: float, breadth: float) -> list[tuple[float, float]]:
    """A ship's waterline outline in {b} (x forward, y starboard, m): a square stern, parallel sides
    to 0.2 Lpp forward of midships, a bow tapering to the stem."""
    h, b = 0.5 * lpp, 0.5 * breadth
    pts = [(-h, -b), (0.2 * lpp, -b)]
    for k in range(1, 8):  # the bow's curve, from the shoulder to the stem
        u = k / 8.0
        pts.append((0.2 * lpp + u * (h - 0.2 * lpp), -b * math.cos(0.5 * math.pi * u) ** 0.8))
    pts.append((h, 0.0))
    pts += [(x, -y) for x, y in reversed(pts[1:-1])]
    return pts + [(-h, b), (-h, -b)]


def _draw_vessel(ax, res: dict, radius: float) -> None:
    """The outline (and the thrusters) at the centre, its length 2 x ``radius`` (plot units)."""
    hull = res["level1"]["hull"]
    k = radius / (0.5 * hull["lpp"])
    pts = outline(hull["lpp"], hull["breadth"])
    th = [math.atan2(y, x) for x, y in pts]
    r = [k * math.hypot(x, y) for x, y in pts]
    ax.fill(th, r, color="0.85", zorder=1)
    ax.plot(th, r, color="0.35", lw=0.8, zorder=2)
    for t in res["level1"]["thrusters"]:
        ax.plot([math.atan2(t["y"], t["x"])], [k * math.hypot(t["x"], t["y"])], "o", ms=2.5, color="0.2", zorder=3)
    ax.set_rorigin(0.0)


def _curve(res: dict, level: str, case: str, key: str) -> list | None:
    blk = res[level]
    row = blk["worst"] if case == "worst" else blk["cases"].get(case)
    if row is None:
        return None
    vals = row[key]
    if all(v is None for v in vals):
        return None
    return [float("nan") if v is None else v for v in vals]


def _rings(ax, radii: list[float], labels: list[str], angle_deg: float = 180.0) -> None:
    """Ring lines at ``radii`` and their labels along one ray pointing straight down (astern):
    successive labels are then apart by the rings' radial distance, which near the centre is
    still more than the font's height, so DP1-DP4 do not overlap."""
    ax.set_rgrids(radii, labels=[""] * len(radii))
    for r, lab in zip(radii, labels):
        ax.text(math.radians(angle_deg), r, " " + lab, fontsize=6.5, ha="left", va="center", color="0.3",
                bbox={"boxstyle": "square,pad=0.05", "fc": "white", "ec": "none", "alpha": 0.7}, zorder=6)


def plot_polar(res: dict, png: Path) -> Path:
    """capability.png: the DP number polar (left) beside the limiting wind polar (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(12.5, 6.8))
    d = np.radians(res["directions_deg"] + res["directions_deg"][:1])
    rows = [r for r in dnv.DNV_TABLE if r[0] > 0]
    for j, (key, top, title) in enumerate((("dp_number", 11.0, "DP capability number"),
                                           ("limit_wind_mps", dnv.DNV_TABLE[-1][1], "limiting wind speed (m/s)"))):
        ax = fig.add_subplot(1, 2, j + 1, projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        for lab, level, case, ls, lw in CURVES:
            v = _curve(res, level, case, key)
            if v is None:
                continue
            ax.plot(d, v + v[:1], ls, lw=lw, color=COLOURS[level], label=lab, zorder=5)
        if key == "dp_number":
            _rings(ax, [float(r[0]) for r in rows], [f"{r[0]}" for r in rows])
        else:
            _rings(ax, [r[1] for r in rows], [f"DP{r[0]}" for r in rows])
        ax.set_ylim(0, top * 1.02)
        ax.set_thetagrids(range(0, 360, 30))
        ax.tick_params(axis="x", labelsize=8)
        if key == "dp_number":  # the outline inside ring 1 (calm), clear of the curves and of the ring labels
            _draw_vessel(ax, res, 0.8)
        ax.set_title(title, fontsize=10, pad=12)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"DP capability: {res['vessel']}\n{res['notation']['level1']}    {res['notation']['level3']}    "
                 f"(environment from, deg; wind, waves and current coincident)", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.93))
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def plot_footprints(spec: Spec, res: dict, records: dict, folder: Path) -> list[Path]:
    """Per direction: the LF footprint (n, e) of the first run of each time-domain case at its
    limiting wind, and of the first failed run above it, with the criteria circle (model-scale m)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    R = spec.criteria.radius_m
    out = []
    for i, d in enumerate(res["directions_deg"]):
        fig, ax = plt.subplots(figsize=(5, 5))
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(R * np.sin(th), R * np.cos(th), "k--", lw=1, label=f"footprint {spec.criteria.radius_full_m:g} m full")
        for case, c in res["time_domain"]["cases"].items():
            tl = c["trials"][i]
            if not tl:
                continue
            lim = c["limit_wind_mps"][i]
            above = sorted((t for t in tl if not t["held"] and t["wind_mps"] > lim + 1e-9), key=lambda t: t["wind_mps"])
            picks = [(lim, 0, "-", "held")]
            if above:
                k = next((r_i for r_i, r in enumerate(above[0]["runs"]) if not r["held"]), 0)
                picks.append((above[0]["wind_mps"], k, ":", "lost"))
            for w, k, ls, lab in picks:
                rk = records.get(run_key(case, d, w, k))
                if rk is None or not rk.get("trace"):
                    continue
                tr = np.array([row[:4] for row in rk["trace"]])
                win = tr[:, 0] >= spec.settle - 1e-9  # the settling part in grey
                ax.plot(tr[~win, 2], tr[~win, 1], ls, lw=0.5, color="0.75")
                ax.plot(tr[win, 2], tr[win, 1], ls, lw=0.8, label=f"{case} {w:.1f} m/s ({lab})")
        ax.set_aspect("equal")
        ax.set_xlim(-2.5 * R, 2.5 * R)
        ax.set_ylim(-2.5 * R, 2.5 * R)
        ax.set_xlabel("east (m, model scale)" if spec.scale > 1 else "east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"{res['vessel']}: environment from {d:g} deg", fontsize=9)
        ax.legend(fontsize=6, loc="upper right")
        fig.tight_layout()
        p = folder / f"dir_{int(round(d)):03d}.png"
        fig.savefig(p, dpi=80)
        plt.close(fig)
        out.append(p)
    return out


__all__ = ["plot_polar", "plot_footprints", "outline"]
