"""The figures: the polar capability plot and the footprints."""
from __future__ import annotations

from pathlib import Path

from master.studies import dnv
from master.studies.capability.run import run_key
from master.studies.capability.spec import Spec


def plot_polar(res: dict, png: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(7.5, 7.5))
    ax = fig.add_subplot(111, projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    d = np.radians(res["directions_deg"] + res["directions_deg"][:1])
    styles = ["-", "--", "-.", ":"]
    for k, (case, c) in enumerate(res["cases"].items()):
        v = c["limit_wind_mps"] + c["limit_wind_mps"][:1]
        ax.plot(d, v, styles[k % 4], lw=2, marker="o", ms=3, label=f"{case} (time domain)")
        sv = c["static_limit_wind_mps"] + c["static_limit_wind_mps"][:1]
        ax.plot(d, sv, styles[k % 4], lw=0.8, color=ax.lines[-1].get_color(), alpha=0.6, label=f"{case} (static)")
    rings = [r for r in dnv.DNV_TABLE if r[0] > 0]
    ax.set_rgrids([r[1] for r in rings], labels=[f"DP{r[0]}" for r in rings], fontsize=7, angle=100)
    ax.set_ylim(0, dnv.DNV_TABLE[-1][1] * 1.02)
    ax.set_title(f"DP capability: {res['vessel']}\nlimiting wind speed (m/s, full scale) by environment direction "
                 f"(from, deg)", fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8, ncol=2)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def plot_footprints(spec: Spec, res: dict, records: dict, folder: Path) -> list[Path]:
    """Per direction: the LF footprint (n, e) of the run at each case's limiting wind speed,
    and of the first breached run above it, with the criteria circle (model-scale metres)."""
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
        for case, c in res["cases"].items():
            lim = c["limit_wind_mps"][i]
            rk = records.get(run_key(case, d, lim))
            above = sorted((r for r in records.values() if r["case"] == case and r["direction_deg"] == d
                            and r["wind_mps"] > lim + 1e-9), key=lambda r: r["wind_mps"])
            for r, ls, lab in ((rk, "-", "held"), (above[0] if above else None, ":", "breached")):
                if r is None or not r.get("trace"):
                    continue
                tr = np.array(r["trace"])
                w = tr[:, 0] >= spec.settle - 1e-9  # the settling part in grey
                ax.plot(tr[~w, 2], tr[~w, 1], ls, lw=0.5, color="0.75")
                ax.plot(tr[w, 2], tr[w, 1], ls, lw=0.8, label=f"{case} {r['wind_mps']:.1f} m/s ({lab})")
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
