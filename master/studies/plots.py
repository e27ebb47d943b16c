"""PNG plots of one run folder (matplotlib, Agg backend), after the paper's
Fig. 3/4: the north-east path with the reference, heading against time with
the reference, a zoom on each move and turn (``zoom_<k>.png``: n, e and psi
over the first ``ZOOM_S`` seconds after the k-th setpoint change, where the
transients that set the ISE are); plus thrusts and the DTVSC sliding variables (23).

The setpoint lines are the scenario's setpoints (``summary.json``), a step
function from t = 0; the recorded input ``ctrl.eta_ref`` is 0 in the first row,
before the event at t = 0 is applied, and is used only without a summary.

Everything is read back from ``timeseries.csv`` so the plots can be remade
from any run folder (``python -m master.studies.plots RUN_DIR``)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from master.studies.timeseries import read_timeseries


def _wrapdeg(x):
    return (np.degrees(x) + 180.0) % 360.0 - 180.0


ZOOM_S = 120.0  # s shown after each setpoint change (a 2 m move at V, a 20 deg turn and their tails)
ZOOM_BEFORE_S = 10.0  # s shown before it


def scenario_setpoints(run_dir: Path) -> list[tuple[float, float, float, float]] | None:
    """The scenario's setpoints (t s, n m, e m, psi rad) from the run's summary.json, or None."""
    import json

    f = Path(run_dir) / "summary.json"
    try:
        sp = json.loads(f.read_text())["scenario"]["setpoints"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return [(float(t), float(n), float(e), float(np.radians(p))) for t, n, e, p in sp]


def setpoint_series(t, setpoints) -> np.ndarray:
    """The setpoint in force at each time of ``t``: rows (n m, e m, psi rad); the first
    setpoint from t = 0 (Table 2's segments start at 0)."""
    out = np.empty((len(t), 3))
    out[:] = setpoints[0][1:]
    for ts, n, e, psi in setpoints[1:]:
        out[np.asarray(t) >= ts] = (n, e, psi)
    return out


def plot_run(run_dir: Path | str, title: str = "") -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    d = read_timeseries(run_dir / "timeseries.csv")
    t = d["time"]
    out: list[Path] = []

    def col(name):
        return d.get(name)

    sps = scenario_setpoints(run_dir)
    if sps:  # the scenario's setpoints, not the recorded input's first row (0 before the t = 0 event)
        ref = setpoint_series(t, sps)
        d = {**d, "ctrl.eta_ref.n": ref[:, 0], "ctrl.eta_ref.e": ref[:, 1], "ctrl.eta_ref.psi": ref[:, 2]}

    # --- Fig. 3a/4a: north-east path
    fig, ax = plt.subplots(figsize=(6, 6))
    if col("plant.eta.n") is not None:
        ax.plot(d["plant.eta.e"], d["plant.eta.n"], "r--", lw=1.0, label="simulated (total eta)")
    if col("ekf.eta_hat.n") is not None:
        ax.plot(d["ekf.eta_hat.e"], d["ekf.eta_hat.n"], color="0.5", lw=0.6, label="MR-EKF estimate eta_hat")
    if col("ctrl.eta_d.n") is not None:
        ax.plot(d["ctrl.eta_d.e"], d["ctrl.eta_d.n"], "b-", lw=0.8, alpha=0.7, label="bounded reference eta_d")
    if col("ctrl.eta_ref.n") is not None:
        ax.plot(d["ctrl.eta_ref.e"], d["ctrl.eta_ref.n"], "ks", ms=7, mfc="none", label="setpoints (Table 2)")
    ax.set_xlabel("e (m)")
    ax.set_ylabel("n (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{title}\nnorth-east path", fontsize=9)
    p = run_dir / "path_ne.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    out.append(p)

    # --- Fig. 3b/4b: heading
    fig, ax = plt.subplots(figsize=(8, 3.5))
    if col("plant.eta.psi") is not None:
        ax.plot(t, _wrapdeg(d["plant.eta.psi"]), "r--", lw=0.8, label="simulated psi (total)")
    if col("ctrl.eta_d.psi") is not None:
        ax.plot(t, _wrapdeg(d["ctrl.eta_d.psi"]), "b-", lw=0.8, alpha=0.7, label="bounded reference psi_d")
    if col("ctrl.eta_ref.psi") is not None:
        ax.step(t, _wrapdeg(d["ctrl.eta_ref.psi"]), "k-", where="post", lw=0.8, label="setpoint")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("psi (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: heading", fontsize=9)
    p = run_dir / "heading.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    out.append(p)

    # --- zoom on each move and turn (after the paper's Figs. 3-4): n, e, psi around each change
    changes = [sp[0] for sp in (sps or [])[1:] if sp[0] < t[-1]]
    for k, tc in enumerate(changes, start=1):
        sel = (t >= tc - ZOOM_BEFORE_S) & (t <= tc + ZOOM_S)
        if sel.sum() < 2:
            continue
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for ax, dof, unit in zip(axs, ("n", "e", "psi"), ("m", "m", "deg")):
            f = _wrapdeg if dof == "psi" else (lambda x: x)
            for name, style, lab in (("plant.eta", "r--", "simulated (total)"), ("ekf.eta_hat", "0.5", "MR-EKF eta_hat"),
                                     ("ctrl.eta_d", "b-", "reference eta_d"), ("ctrl.eta_ref", "k-", "setpoint")):
                if col(f"{name}.{dof}") is not None or name == "ctrl.eta_ref":
                    y = d.get(f"{name}.{dof}")
                    if y is None:
                        continue
                    if style == "0.5":
                        ax.plot(t[sel], f(y[sel]), color=style, lw=0.6, label=lab)
                    elif name == "ctrl.eta_ref":
                        ax.step(t[sel], f(y[sel]), style, where="post", lw=0.8, label=lab)
                    else:
                        ax.plot(t[sel], f(y[sel]), style, lw=0.9, label=lab)
            ax.set_ylabel(f"{dof} ({unit})")
            ax.grid(True, alpha=0.3)
        axs[0].legend(fontsize=7, ncol=4)
        axs[-1].set_xlabel("t (s)")
        axs[0].set_title(f"{title}: zoom on setpoint change {k} at t = {tc:g} s", fontsize=9)
        p = run_dir / f"zoom_{k}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)

    # --- thrust per thruster
    thr = [k for k in d if k.startswith("plant.thrust[")]
    if not thr:
        thr = [k for k in d if k.startswith("ctrl.thrust_cmd[")]
    thr = [k for k in thr if np.any(d[k] != 0.0)] or thr[:3]
    if thr:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for k in thr:
            ax.plot(t, d[k], lw=0.6, label=k.split(".", 1)[1])
        ax.set_xlabel("t (s)")
        ax.set_ylabel("thrust (N)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
        ax.set_title(f"{title}: thrust delivered", fontsize=9)
        p = run_dir / "thrust.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)

    # --- sliding variables (23)
    sv = [k for k in ("ctrl.s.u", "ctrl.s.v", "ctrl.s.r") if k in d]
    if sv:
        fig, axs = plt.subplots(len(sv), 1, figsize=(8, 1.8 * len(sv) + 0.8), sharex=True)
        axs = np.atleast_1d(axs)
        for ax, k in zip(axs, sv):
            ax.plot(t, d[k], lw=0.6)
            ax.set_ylabel(k.split(".", 1)[1] + (" (rad/s)" if k.endswith("r") else " (m/s)"))
            ax.grid(True, alpha=0.3)
        axs[-1].set_xlabel("t (s)")
        axs[0].set_title(f"{title}: sliding variables s(k), eq. (23)", fontsize=9)
        p = run_dir / "sliding.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out


if __name__ == "__main__":  # pragma: no cover
    for p in plot_run(sys.argv[1]):
        print(p)
