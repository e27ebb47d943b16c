"""Figures of the foreign-vessel drop-in (docs/TOOLS.md, "A new vessel"): the identified M
and D of the test hull (also with its environment on, ``environment=True``), and per
controller the footprint and the move in libcosim, from the very system
tests/test_foreign_vessel.py asserts on, with either identification's M and D. Prints;
asserts nothing.

    python3 -m tests.foreign_vessel_report [--fmus build/fmus]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from master.engine.libcosim import LibcosimRun
from master.studies.runner import DEFAULT_FMU_DIR, ensure_built
from master.studies.vessel_id import identify
from tests import test_foreign_vessel as T


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmus", type=Path, default=None)
    a = ap.parse_args(argv)
    fmus = ensure_built(a.fmus or DEFAULT_FMU_DIR, quiet=True, rebuild_stale=a.fmus is None)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        T.build_hull100(d)
        for n in ("mr_ekf", "dtvsc", "dp_pid"):
            shutil.copy(fmus / f"{n}.fmu", d)
        r = identify(d / "hull100.fmu", T.IFACE)
        print("identified M diag", np.array2string(np.diag(r.M), precision=4), "hull's", T.H.M_DIAG)
        print("identified D diag", np.array2string(np.diag(r.D), precision=4), "at speeds",
              np.array2string(r.speed, precision=4))
        r_env = identify(d / "hull100.fmu", dataclasses.replace(T.IFACE, start_values={}), environment=True)
        print("environment on: M diag", np.array2string(np.diag(r_env.M), precision=4), "D diag",
              np.array2string(np.diag(r_env.D), precision=4), "environment found",
              np.array2string(r_env.env, precision=4), "N, N, N.m")
        n_steps = int(round(T.STOP / T.STEP_VESSEL))
        for c, ident, label in (("dtvsc", r, ""), ("dp_pid", r, ""), ("dtvsc", r_env, " [environment fit]"),
                                ("dp_pid", r_env, " [environment fit]")):
            run = LibcosimRun(T._system(d, c, ident), buffer=n_steps + 16,
                              record=[("vessel", "true.north"), ("vessel", "true.east"), ("vessel", "true.heading")])
            run.simulate_until(T.T_MOVE)
            for var, val in zip(("eta_ref.n", "eta_ref.e", "eta_ref.psi"), (T.MOVE[0], T.MOVE[1], math.radians(T.MOVE[2]))):
                run.override("ctrl", var, val)
            run.simulate_until(T.STOP)
            t, n = run.samples("vessel", "true.north", n_steps)
            _, e = run.samples("vessel", "true.east", n_steps)
            _, p = run.samples("vessel", "true.heading", n_steps)
            for lo, hi, ref in ((T.T_SETTLE, T.T_MOVE, (0, 0, 0)), (T.T_MOVE + T.T_MOVE_SETTLE, T.STOP, T.MOVE)):
                m = (t >= lo) & (t <= hi)
                ne, dpsi = np.hypot(n[m] - ref[0], e[m] - ref[1]), np.degrees(np.abs(p[m] - math.radians(ref[2])))
                print(f"{c}{label} [{lo:g}, {hi:g}] s: max |e_ne| {ne.max():.3f} m, max |e_psi| {dpsi.max():.3f} deg; "
                      f"rms |e_ne| {np.sqrt(np.mean(ne ** 2)):.3f} m, rms e_psi {np.sqrt(np.mean(dpsi ** 2)):.3f} deg")
            m = t >= T.T_MOVE
            print(f"{c}{label} move: peak heading {np.degrees(p[m]).max():.2f} deg, end at n {n[-1]:.2f} m, e {e[-1]:.2f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
