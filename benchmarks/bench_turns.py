"""The wave filter through a turn and move at 10, 20 and 30 % of the thrust capability.

    python -m benchmarks.bench_turns [--scenario case1] [--fractions 0.1 0.2 0.3] [--window 300]
                                     [--t-move T] [--supply] [--param COMPONENT.NAME=VALUE ...]

Case 1 (station keeping, then at 1000 s the move to (2 m, 2 m, 20 deg)) runs once per share
``ctrl.ref.capability_fraction`` of each DOF's thrust capability that the controller's
reference may use (fmus/common/reference.py (R1)-(R4)), in-process (the models without FMI),
until ``--window`` seconds after the setpoint change (``--t-move T`` moves the change to T s, a
shorter station keeping before it). Over that window (the turn) it prints:

* refused position fixes and heading samples (``ekf.pos.rejected``, ``ekf.head.rejected``) and
  gate re-acquisitions (``ekf.gate.reacquired``);
* the mean NIS of every position fix (2 dof) and heading sample (1 dof) in the window, accepted
  or not (the gate statistics ``ekf.nis.pos``, ``ekf.nis.head``), with the chi-square 95 %
  band of the mean of that many samples of a consistent filter, chi2(k N) / N at 2.5 and
  97.5 %, k the dof and N the count (it takes the samples as independent: a consistent
  filter's innovations are white);
* the largest heading estimate error |psi_hat - psi_LF| (deg) against the plant's true LF
  heading, and the psi ISE over the window (deg^2, the heading setpoint against the plant's
  total heading, as master.engine.observers.IseObserver's "setpoint" variant).

``--supply`` runs the full-scale supply vessel of master/scenarios/supply_vessel.toml (its
plant, sea and current) through the same move scaled by the vessel's length (2 m ->
2 m x 76.2 / 2.27 m), after 600 s of station keeping, with the dtvsc controller as
``dpcosim vessel-id`` parametrizes it for this vessel (master/studies/vessel_id.py, with the
capability rule ref.derive = true so that the share applies) and the filter given only what
describes the vessel, its sensors and the sea from the scenario's [parameters.ekf] (M, D,
thrusters, Ts, R.*, wave.*): its noise model, covariances and hull damping at their defaults,
scaled to the vessel by scale.defaults.
``--parts`` also prints, per DOF over the station keeping before the move (from 100 s) and over
the window, what makes up S = H P- H^T + R of every sample, against what the innovation is
made of: the mean of y^2 / S, the RMS of the innovation y and of its parts from the plant's
truth (sensor noise eta_m - eta, LF error eta_lf - eta_hat-, WF error eta_wf - xi_hat-), and the
filter's own standard deviations for them (sqrt of the mean of R, of the prior P of eta_LF, of
xi's wave output and of H P- H^T), with the ratios e^2 / P per part (about 1 for a consistent
part, below 1 where the filter claims more than there is).
``--thrust`` also prints, over the same two intervals, how the filter's actuator model (its
thrusters' state, kernels.actuators, known at the filter's instants) matches the thrust the
plant delivers: the RMS and largest difference of the yaw moment
N = sum_i f_i (x_i sin alpha_i - y_i cos alpha_i) (N.m) of the plant at t against the filter's
model at t and at t + one base tick (the plant's step); the one that matches is the offset of
the instant a command takes effect in the plant from the filter's (docs/fmus/mr_ekf_model.md,
``thr.timing``).
Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: the filter's and the plant's signals recorded at every base tick
SIGNALS = [("ekf", "pos.rejected"), ("ekf", "head.rejected"), ("ekf", "gate.reacquired"), ("ekf", "nis.pos"),
           ("ekf", "nis.head"), ("ekf", "pos.updates"), ("ekf", "head.updates"), ("ekf", "eta_hat.psi"),
           ("plant", "eta_lf.psi"), ("plant", "eta.psi"), ("plant", "pos.count"), ("plant", "head.count"),
           ("ctrl", "eta_ref.psi")]
#: the supply vessel's filter parameters kept from its scenario: the vessel and its sensors, not tuning
SUPPLY_KEEP = ("M[", "D[", "n_thrusters", "thruster[", "Ts", "R.", "wave.")


class _Record:
    """Observer: SIGNALS at every tick."""

    def start(self, sim, t0):
        self.read = sim.reader(SIGNALS)
        self.t, self.rows = [], []

    def observe(self, sim, tick, t):
        self.t.append(float(t))
        self.rows.append([float(v) for v in self.read()])

    def stop(self, sim, t, error):
        pass


#: the plant's truth for the parts of the innovation (--parts)
TRUTH = [("plant", f"{b}.{k}") for b in ("eta_m", "eta", "eta_lf", "eta_wf") for k in ("n", "e", "psi")] + [
    ("plant", "pos.count"), ("plant", "head.count")]


class _Parts:
    """Observer (--parts): for every sample the filter took, the innovation y, its parts from the
    plant's truth and the parts of S of the prior it was tested on (the filter's x, P after its
    previous step: its outputs have no direct feedthrough, so that is the prior of this update).
    Rows: t, dof (0 n, 1 e, 2 psi), y, noise, e_LF, e_WF, P_WF, P_LF, 2 P_cross, R."""

    def start(self, sim, t0):
        self.read = sim.reader(TRUTH)
        self.ekf = sim._slaves["ekf"].adapter  # in-process: the filter object itself
        self.samples = {0: {}, 1: {}}  # sensor -> sample counter -> truth at that sample
        self.prior, self.count, self.rows = None, None, []

    def observe(self, sim, tick, t):
        v = self.read()
        for ch, cnt in ((0, int(v[12])), (1, int(v[13]))):
            self.samples[ch].setdefault(cnt, v[:12])
        m = self.ekf.model
        cnt = (m.pos_updates + m.pos_rejected, m.head_updates + m.head_rejected)
        if self.prior is not None:
            x, P = self.prior
            st = m.status_l
            for ch, dofs in ((0, (0, 1)), (1, (2,))):
                if cnt[ch] == self.count[ch]:
                    continue
                s = self.samples[ch][m.last_pos_count if ch == 0 else m.last_head_count]
                for d in dofs:
                    iw, ie = 2 * d + 1, 6 + d
                    e_lf = s[6 + d] - x[ie]
                    if d == 2:
                        e_lf = math.remainder(e_lf, 2.0 * math.pi)
                    self.rows.append((t, d, st[d], s[d] - s[3 + d], e_lf, s[9 + d] - x[iw], P[iw, iw], P[ie, ie],
                                      2.0 * P[iw, ie], m.Rdiag[d]))
        self.prior, self.count = (m.x.copy(), m.P.copy()), cnt

    def stop(self, sim, t, error):
        pass


class _Thrust:
    """Observer (--thrust): per base tick t, the yaw moment of the plant's delivered thrust at t,
    that of the filter's actuator model (its thrusters' state after its last step) and the time
    that state is for, the end of the filter's last step: the first filter instant >= t."""

    def start(self, sim, t0):
        self.ekf = sim._slaves["ekf"].adapter
        m = self.ekf.model
        nt = m.nt
        self.read = sim.reader([("plant", f"thrust[{i}]") for i in range(1, nt + 1)]
                               + [("plant", f"alpha[{i}]") for i in range(1, nt + 1)])
        v = m.p.vessel
        self.lx, self.ly, self.nt, self.Ts = np.asarray(v.x, float), np.asarray(v.y, float), nt, m.p.Ts
        self.rows = []

    def _moment(self, f, a):
        return float(np.sum(f * (self.lx * np.sin(a) - self.ly * np.cos(a))))

    def observe(self, sim, tick, t):
        v, nt = np.array(self.read()), self.nt
        st = self.ekf.model._status[0]
        t_model = math.ceil(t / self.Ts - 1e-9) * self.Ts
        self.rows.append((t, self._moment(v[:nt], v[nt:]), self._moment(st["f_thr"][:nt], st["a_thr"][:nt]), t_model))

    def stop(self, sim, t, error):
        pass


def thrust_lines(rows: np.ndarray, t0: float, t1: float) -> list[str]:
    """The --thrust figures over (t0, t1] (see the module doc): the plant's yaw moment at t
    against the filter's model at t and at t + one base tick."""
    t, n_pl, n_ek, t_m = (rows[:, i] for i in range(4))
    dt = float(np.min(np.diff(t)))
    w = (t > t0) & (t <= t1)
    out = []
    for shift, what in ((0.0, "at the same instant"), (dt, f"{dt:g} s later")):
        k = w & (np.abs(t_m - t - shift) < 1e-6 * max(dt, 1e-9))
        e = n_pl[k] - n_ek[k]
        out.append(f"filter's model {what}: yaw moment error RMS {math.sqrt(float(np.mean(e * e))):.3g} N.m, "
                   f"max {float(np.abs(e).max()):.3g} N.m" if k.any() else f"filter's model {what}: no sample")
    return ["    thrust: plant's yaw moment RMS " + f"{math.sqrt(float(np.mean(n_pl[w] ** 2))):.3g} N.m; "
            + "; ".join(out)]


def parts_lines(rows: np.ndarray, t0: float, t1: float) -> list[str]:
    """The --parts figures over (t0, t1] per DOF (see the module doc); psi in deg."""
    out = []
    for d, name in enumerate(("n", "e", "psi")):
        r = rows[(rows[:, 0] > t0) & (rows[:, 0] <= t1) & (rows[:, 1] == d)]
        if not len(r):
            continue
        y, noise, e_lf, e_wf, p_wf, p_lf, p_c, rr = (r[:, i] for i in range(2, 10))
        hph = p_wf + p_lf + p_c
        k = 1.0 if d < 2 else math.degrees(1.0)
        u = "m" if d < 2 else "deg"

        def rms(a):
            return k * math.sqrt(float(np.mean(a)))
        out.append(f"    {name:>3s} N {len(r):5d}  y^2/S {np.mean(y * y / (hph + rr)):.3f}  rms ({u}): y {rms(y * y):.3g},"
                   f" noise {rms(noise ** 2):.3g}, e_LF {rms(e_lf ** 2):.3g}, e_WF {rms(e_wf ** 2):.3g}  | filter sd:"
                   f" R {rms(rr):.3g}, P_LF {rms(p_lf):.3g}, P_WF {rms(p_wf):.3g}, HPH {rms(hph):.3g}  | e^2/P: noise"
                   f" {np.mean(noise ** 2 / rr):.2f}, LF {np.mean(e_lf ** 2 / p_lf):.2f},"
                   f" WF {np.mean(e_wf ** 2 / np.maximum(p_wf, 1e-300)):.2f}, LF+WF {np.mean((e_lf + e_wf) ** 2 / hph):.2f}")
    return out


def run(sc, fmu_dir: Path, parts: bool = False, thrust: bool = False) -> dict[str, np.ndarray]:
    """Run a loaded scenario in-process; the SIGNALS by name, and "t" (with ``parts``, also
    "parts": the rows of :class:`_Parts`; with ``thrust``, "thrust": those of :class:`_Thrust`)."""
    from benchmarks.support.inprocess import InProcessExecution
    from master.engine.observers import EventManipulator
    from master.studies.runner import system_path
    from master.system.ssd import load_ssd

    ssd = system_path(sc, fmu_dir)
    pars = sc.fmu_parameters()
    for c, h in (sc.rates or {}).items():  # a sampled-data FMU's period follows its step (master.studies.runner)
        if c in ("ekf", "ctrl") and "Ts" not in sc.parameters.get(c, {}):
            pars.setdefault(c, {})["Ts"] = h
    ex = InProcessExecution(load_ssd(ssd), mode="model", algorithm="gauss-seidel", parameters=pars,
                            step_sizes=sc.rates or None)
    ex.add_manipulator(EventManipulator(sc.events()))
    rec = _Record()
    ex.add_observer(rec)
    pr = _Parts() if parts else None
    if pr is not None:
        ex.add_observer(pr)
    th = _Thrust() if thrust else None
    if th is not None:
        ex.add_observer(th)
    ex.run(sc.duration)
    data = np.array(rec.rows)
    out = {f"{c}.{v}": data[:, i] for i, (c, v) in enumerate(SIGNALS)}
    out["t"] = np.array(rec.t)
    if pr is not None:
        out["parts"] = np.array(pr.rows)
    if th is not None:
        out["thrust"] = np.array(th.rows)
    return out


def turn_figures(d: dict[str, np.ndarray], t0: float, t1: float) -> dict[str, float]:
    """The figures of the module doc over [t0, t1]."""
    from scipy.stats import chi2

    t = d["t"]
    w = (t >= t0) & (t <= t1)
    i0, i1 = int(np.argmax(w)), int(np.flatnonzero(w)[-1])
    out = {k: d[f"ekf.{k}"][i1] - d[f"ekf.{k}"][max(i0 - 1, 0)]
           for k in ("pos.rejected", "head.rejected", "gate.reacquired")}
    for ch, dof in (("pos", 2), ("head", 1)):  # one NIS per new sample: where the filter's counts moved
        seen = d[f"ekf.{ch}.updates"] + d[f"ekf.{ch}.rejected"]
        new = np.r_[False, np.diff(seen) > 0] & w
        nis = d[f"ekf.nis.{ch}"][new]
        n = len(nis)
        out[f"nis.{ch}"] = float(nis.mean()) if n else math.nan
        out[f"nis.{ch}.n"] = n
        out[f"nis.{ch}.band"] = tuple(chi2.ppf([0.025, 0.975], dof * n) / n) if n else (math.nan, math.nan)
    err = np.angle(np.exp(1j * (d["ekf.eta_hat.psi"] - d["plant.eta_lf.psi"])))
    out["psi_err_max_deg"] = float(np.degrees(np.abs(err[w]).max()))
    e = np.degrees(np.angle(np.exp(1j * (d["ctrl.eta_ref.psi"] - d["plant.eta.psi"]))))[w]
    out["psi_ise_deg2"] = float(np.trapezoid(e * e, t[w]) / (t[w][-1] - t[w][0]))
    return out


def _supply(fmu_dir: Path, t_move: float):
    """The supply vessel's scenario with dtvsc, the filter's tuning removed, a move at t_move."""
    from fmus.common.vessel import CS3_LENGTH, VesselParams
    from fmus.dtvsc.fmu import DtvscFmu
    from master.studies.vessel_id import vessel_parameters
    from master.system.scenario import load_scenario

    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(root / "master" / "scenarios" / "supply_vessel.toml")
    sc.parameters["ekf"] = {k: v for k, v in sc.parameters["ekf"].items() if k.startswith(SUPPLY_KEEP)}
    vp = VesselParams.from_fmi(sc.parameters["ekf"])
    th = [(t.x, t.y, t.f_max, t.azimuth, t.alpha0) for t in vp.thrusters]
    sc.parameters["ctrl"] = {**vessel_parameters(DtvscFmu, vp.M, vp.D, th, L=76.2), "Ts": 0.1, "ref.derive": True}
    sc.system = "dtvsc"
    k = 76.2 / CS3_LENGTH
    sc.setpoints = [[0.0, 0.0, 0.0, 0.0], [t_move, 2.0 * k, 2.0 * k, 20.0]]
    return sc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_turns", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="case1")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.2, 0.3])
    ap.add_argument("--window", type=float, default=300.0, help="s after the setpoint change")
    ap.add_argument("--t-move", type=float, default=None, help="s, the setpoint change (default: the scenario's)")
    ap.add_argument("--supply", action="store_true", help="the full-scale supply vessel instead (see the doc)")
    ap.add_argument("--param", action="append", default=[], help="COMPONENT.NAME=VALUE, an extra FMU parameter")
    ap.add_argument("--parts", action="store_true", help="also the parts of S and of the innovations (see the doc)")
    ap.add_argument("--thrust", action="store_true", help="also the filter's actuator model against the plant's "
                    "delivered thrust (see the doc)")
    ap.add_argument("--fmus", type=Path, default=Path("build/fmus"))
    a = ap.parse_args(argv)
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario

    fmu_dir = ensure_built(a.fmus, quiet=True)
    extra: dict[str, dict] = {}
    for p in a.param:
        key, _, val = p.partition("=")
        comp, _, name = key.partition(".")
        v = {"true": True, "false": False}.get(val.lower(), None)
        extra.setdefault(comp, {})[name] = v if v is not None else float(val)
    if a.supply:
        t_move = 600.0
        base = _supply(fmu_dir, t_move)
    else:
        base = load_scenario(a.scenario)
        t_move = max(p[0] for p in base.setpoints)
        if a.t_move is not None:
            base.setpoints = [[a.t_move if p[0] == t_move else p[0], *p[1:]] for p in base.setpoints]
            t_move = a.t_move
    print(f"{'supply vessel' if a.supply else a.scenario}: setpoint change at {t_move:g} s, window "
          f"{t_move:g}-{t_move + a.window:g} s; NIS: mean over every sample in the window [chi2 95 % band]")
    print(f"  {'share':>5s} {'refused pos':>11s} {'refused head':>12s} {'reacq':>5s} "
          f"{'NIS pos (2 dof)':>26s} {'NIS head (1 dof)':>27s} {'|psi err| max':>13s} {'psi ISE':>9s}")
    for f in a.fractions:
        pars = {c: dict(v) for c, v in extra.items()}
        pars.setdefault("ctrl", {})["ref.capability_fraction"] = f
        sc = base.with_overrides(duration=t_move + a.window, parameters=pars)
        d = run(sc, fmu_dir, parts=a.parts, thrust=a.thrust)
        r = turn_figures(d, t_move, t_move + a.window)
        nis = []
        for ch in ("pos", "head"):
            lo, hi = r[f"nis.{ch}.band"]
            inside = "in" if lo <= r[f"nis.{ch}"] <= hi else "OUT"
            nis.append(f"{r[f'nis.{ch}']:6.2f} [{lo:.2f}, {hi:.2f}] {inside:>3s}")
        print(f"  {f:5.2f} {r['pos.rejected']:11.0f} {r['head.rejected']:12.0f} {r['gate.reacquired']:5.0f} "
              f"{nis[0]:>26s} {nis[1]:>27s} {r['psi_err_max_deg']:10.2f} deg {r['psi_ise_deg2']:9.4f}", flush=True)
        if a.parts:
            sk = turn_figures(d, 100.0, t_move)
            print(f"    station keeping 100-{t_move:g} s: NIS pos {sk['nis.pos']:.2f} [{sk['nis.pos.band'][0]:.2f}, "
                  f"{sk['nis.pos.band'][1]:.2f}], NIS head {sk['nis.head']:.2f} [{sk['nis.head.band'][0]:.2f}, "
                  f"{sk['nis.head.band'][1]:.2f}], refused {sk['pos.rejected']:.0f} pos, {sk['head.rejected']:.0f} head")
            print("\n".join(parts_lines(d["parts"], 100.0, t_move)))
            print(f"    turn {t_move:g}-{t_move + a.window:g} s:")
            print("\n".join(parts_lines(d["parts"], t_move, t_move + a.window)), flush=True)
        if a.thrust:
            print(f"    station keeping 100-{t_move:g} s:")
            print("\n".join(thrust_lines(d["thrust"], 100.0, t_move)))
            print(f"    turn {t_move:g}-{t_move + a.window:g} s:")
            print("\n".join(thrust_lines(d["thrust"], t_move, t_move + a.window)), flush=True)
    return 0


if __name__ == "__main__":
    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    sys.exit(main())
