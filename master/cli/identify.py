"""``dpcosim identify timeseries.csv [--columns T,N,E,PSI] [--out DIR]``: offline wave-model
identification (Fossen & Perez 2009; fmus/mr_ekf/wave_id.py, docs/WAVE_ID.md).

Reads the measured motion eta_m from a CSV with a header row (the master's
``timeseries.csv``, or any file with a time column and n, e, psi columns), keeps the
sensor samples (rows where ``pos.count`` / ``head.count`` changed if those columns are
present, else the rows where the held value changed), fits the 2nd-order wave-response
spectrum per DOF, prints omega0, lambda, sigma with 95 % confidence half-widths, the fit
quality, the wave motion against the noise, Q_w from the prediction errors and, for refused
DOFs, the reason (NOT IDENTIFIABLE where the wave motion is not above the sensor noise); writes
``DIR/wave_id_psd.png`` (Welch PSD with the fit and the Table 1 band) and
``DIR/wave_id.json``. Exit status 0 if at least one DOF was accepted, 1 otherwise.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from fmus.mr_ekf import wave_id as W
from master.studies.timeseries import read_timeseries

_DEFAULT_COLS = {"time": ("time", "t"), "n": ("eta_m.n", "n"), "e": ("eta_m.e", "e"), "psi": ("eta_m.psi", "psi")}


def add_arguments(p) -> None:
    p.add_argument("csv", type=Path, help="time series with a header row (e.g. a run's timeseries.csv)")
    p.add_argument("--columns", default=None,
                   help="TIME,N,E,PSI column names (default: 'time' and the columns ending in eta_m.n/e/psi, "
                        "else n, e, psi); leave a name empty to skip that DOF, e.g. 'time,x,,'")
    p.add_argument("--out", type=Path, default=Path("."), help="folder for wave_id_psd.png and wave_id.json")
    p.add_argument("--sea-state", default="any", choices=W.SEA_STATES,
                   help="Table 1 band the spectral peak must lie in (default any)")
    p.add_argument("--scale", type=float, default=W.FROUDE_SCALE_DEFAULT,
                   help="Froude scale of the data: Table 1 bands x sqrt(scale) (default 30; 1 = full scale)")
    p.add_argument("--start", type=float, default=None, help="use data from this time (s) on")
    p.add_argument("--window", type=float, default=None, help="use this many seconds (default: all)")
    p.add_argument("--pos-std", type=float, default=None,
                   help="known position noise std (m); fixes the noise floor (default: fitted)")
    p.add_argument("--psi-std", type=float, default=None, help="known heading noise std (rad)")
    p.add_argument("--psi-deg", action="store_true", help="the heading column is in degrees")
    p.add_argument("--weighting", default="linear", choices=("linear", "log"), help="fit residual (default linear)")


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and rows of a recording, read as every time series of dpcosim is
    (:func:`master.studies.timeseries.read_timeseries`: a torn last line is
    dropped, any other malformed row refused naming the file and line)."""
    ts = read_timeseries(path)
    header = list(ts)
    return header, np.column_stack([ts[h] for h in header])


def _find(header: list[str], candidates) -> str | None:
    for c in candidates:
        if c in header:
            return c
        if "." not in c:  # a bare name ('n') must match exactly: 'ctrl.eta_ref.n' is not eta_m
            continue
        hits = [h for h in header if h.endswith("." + c)]
        if hits:
            return hits[0]
    return None


def _samples(t, x, count=None):
    """Sensor samples only: rows where the counter changed, else where the held value
    changed (a zero-order hold repeats values between samples)."""
    if count is not None:
        keep = np.r_[True, np.diff(count) != 0]
    else:
        keep = np.r_[True, np.diff(x) != 0]
        if keep.mean() > 0.9:  # not held: keep everything
            keep[:] = True
    return t[keep], x[keep]


def main(args) -> int:
    header, data = _read_csv(args.csv)
    col = lambda name: data[:, header.index(name)]  # noqa: E731
    if args.columns:
        parts = [c.strip() for c in args.columns.split(",")]
        if len(parts) != 4:
            print("--columns needs 4 comma-separated names: TIME,N,E,PSI")
            return 2
        names = dict(zip(("time", "n", "e", "psi"), [p or None for p in parts]))
    else:
        names = {k: _find(header, v) for k, v in _DEFAULT_COLS.items()}
    for k, v in names.items():
        if v is not None and v not in header:
            print(f"column '{v}' ({k}) not in {args.csv}; columns: {', '.join(header)}")
            return 2
    if names["time"] is None:
        print(f"no time column in {args.csv}; use --columns")
        return 2
    t = col(names["time"])
    sel = np.ones(t.size, bool)
    if args.start is not None:
        sel &= t >= args.start
    if args.window is not None:
        t0 = t[sel][0] if sel.any() else 0.0
        sel &= t <= t0 + args.window
    pos_c = _find(header, ("pos.count",))
    head_c = _find(header, ("head.count",))
    series = {}
    for d in W.DOFS:
        if names[d] is None:
            continue
        x = col(names[d])[sel]
        if d == "psi" and args.psi_deg:
            x = np.radians(x)
        cnt = col(pos_c if d != "psi" else head_c)[sel] if (pos_c if d != "psi" else head_c) else None
        series[d] = _samples(t[sel], x, cnt)
    if not series:
        print("no DOF column found; use --columns")
        return 2
    cfg = W.IdConfig(sea_state=args.sea_state, scale=args.scale, weighting=args.weighting).validate()
    noise = {}
    if args.pos_std is not None:
        noise["n"] = noise["e"] = args.pos_std ** 2
    if args.psi_std is not None:
        noise["psi"] = args.psi_std ** 2
    fits = W.identify(series, cfg, noise)
    lo, hi = cfg.band
    print(f"wave-model identification of {args.csv} (Fossen & Perez 2009; docs/WAVE_ID.md)")
    print(f"band '{cfg.sea_state}' (paper Table 1, Froude 1:{cfg.scale:g}): [{lo:.3f}, {hi:.3f}] rad/s")
    print("sigma is Fossen's (sigma^2 = peak of the one-sided rad/s PSD); sigma_unit is for (4) driven by "
          "unit-intensity noise (the MR-EKF's convention) = sigma sqrt(pi)")
    out = {}
    for d, f in fits.items():
        u = W.DOF_UNIT[d]
        rec = f.summary()
        if f.ok:
            ci = f.ci95
            print(f"  {d:>3}: omega0 = {f.omega0:.4f} +- {ci['omega0']:.4f} rad/s   lambda = {f.lam:.4f} +- "
                  f"{ci['lam']:.4f}   sigma = {f.sigma:.4g} +- {ci['sigma']:.2g} {u}   (sigma_unit = "
                  f"{W.sigma_for_intensity(f.sigma, 1.0):.4g})   R^2 = {f.r2:.3f}, peak/floor = {f.peak_ratio:.3g}, "
                  f"wave motion std {f.wave_std:.3g} {u} = {f.snr:.3g} x the noise")
            try:
                _, xu = series[d]
                xu, _, _ = W.uniform_samples(series[d][0], xu if d != "psi" else np.unwrap(xu))
                q, sd = W.qw_from_fit(xu, f)
                rec["qw"] = q
                print(f"       Q_w from prediction errors (Sec. 2.2): {q:.4g} (Fossen convention: pi = {math.pi:.4g} "
                      f"if the tail is 2nd-order shaped); innovation sd {sd:.3g} {u}")
            except Exception as e:  # a Q_w failure must not hide the fit
                print(f"       Q_w not estimated: {e}")
        elif not f.identifiable:  # the wave motion is not above the sensor noise
            print(f"  {d:>3}: NOT IDENTIFIABLE: {f.reason.removeprefix('not identifiable: ')}")
        else:
            print(f"  {d:>3}: REFUSED: {f.reason}")
        out[d] = rec
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "wave_id.json").write_text(json.dumps(out, indent=2, default=float))
    _plot(fits, cfg, args.out / "wave_id_psd.png", args.csv.name)
    print(f"wrote {args.out / 'wave_id_psd.png'} and {args.out / 'wave_id.json'}")
    return 0 if any(f.ok for f in fits.values()) else 1


def _plot(fits, cfg, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = cfg.band
    fig, axs = plt.subplots(len(fits), 1, figsize=(7, 2.6 * len(fits)), squeeze=False)
    for ax, (d, f) in zip(axs[:, 0], fits.items()):
        if f.omega is not None:
            m = f.omega > 0
            ax.semilogy(f.omega[m], f.psd[m], color="0.4", lw=1, label="Welch PSD (detrended)")
            if math.isfinite(f.omega0):
                w = f.omega[f.fit_mask]
                ax.semilogy(w, f.model_psd(w), "r-", lw=1.5,
                            label=f"fit: w0={f.omega0:.3g} rad/s, lambda={f.lam:.3g}, sigma={f.sigma:.3g}")
        ax.axvspan(lo, hi, color="tab:blue", alpha=0.12, label=f"Table 1 {cfg.sea_state} band")
        ax.set_ylabel(f"{d}: {W.DOF_UNIT[d]}$^2$ s/rad")
        ax.set_title(f"{d}: {'accepted' if f.ok else 'REFUSED: ' + f.reason[:70]}", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, which="both", alpha=0.3)
    axs[-1, 0].set_xlabel("omega (rad/s)")
    fig.suptitle(f"wave-model identification: {title}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
