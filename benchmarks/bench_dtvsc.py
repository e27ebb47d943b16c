"""Cost of one DTVSC controller step (law + reference + allocation), in-process
and through FMI (fmpy setReal + doStep + getReal of all inputs/outputs).
Prints figures; asserts nothing.

    .venv/bin/python -m benchmarks.bench_dtvsc [--n 3000]

Cases: station keeping (allocation stage 1, unconstrained pseudo-inverse), a
saturating demand (stage 2/3, SLSQP), and with one thruster failed.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmus.common.vessel import VesselParams  # noqa: E402
from fmus.common.allocation import AllocatorConfig, ThrustAllocator  # noqa: E402
from fmus.dtvsc.controller import DtvscController  # noqa: E402
from master.system.build import build_fmu  # noqa: E402
from tests.helpers import Fmu  # noqa: E402


def per_step(fn, n):
    t0 = time.perf_counter()
    for k in range(n):
        fn(k)
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=3000)
    a = ap.parse_args(argv)
    n = a.n
    ref = np.array([0.5, 0.2, 0.1])
    for label, fl in (("closed loop, move + station keeping", None),
                      ("closed loop, bow thruster failed   ", np.array([False, False, True]))):
        c = DtvscController()
        F, G = c.F, c.G
        st = {"eta": np.zeros(3), "nu": np.zeros(3)}
        b_body = np.array([1.0, -0.5, 0.2])  # N, N, N.m constant bias

        def loop(k, c=c, st=st, fl=fl):
            o = c.step(st["eta"], st["nu"], ref, fl)
            # simple ZOH plant on the nominal (15), kinematics by Euler: cost excluded below
            st["nu"] = F @ st["nu"] + G @ (o.tau_ach + b_body)
            R = np.array([[math.cos(st["eta"][2]), -math.sin(st["eta"][2]), 0],
                          [math.sin(st["eta"][2]), math.cos(st["eta"][2]), 0], [0, 0, 1]])
            st["eta"] = st["eta"] + 0.1 * R @ st["nu"]

        us = per_step(loop, n)
        print(f"in-process controller step, {label}: {us:8.1f} us/step (incl. ~10 us plant)")
    c = DtvscController()
    us = per_step(lambda k: c.step(np.zeros(3), np.array([-0.5, 0.3, 0.2]), ref), max(n // 10, 50))
    print(f"in-process controller step, demand unattainable (worst case): {us:8.1f} us/step")
    vp = VesselParams()
    A = ThrustAllocator(AllocatorConfig(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0))
    us = per_step(lambda k: A.allocate(np.array([5.0, 2.0, 1.0])), n)
    print(f"allocation alone, unconstrained (stage 1):         {us:8.1f} us/call")
    us = per_step(lambda k: A.allocate(np.array([45.0, 12.0, 3.0])), max(n // 10, 50))
    print(f"allocation alone, near the limits:                 {us:8.1f} us/call  (stage {A.allocate([45.0, 12.0, 3.0]).stage})")
    us = per_step(lambda k: A.allocate(np.array([200.0, 0.0, 0.0])), max(n // 10, 50))
    print(f"allocation alone, unattainable (stage 4):          {us:8.1f} us/call")

    with tempfile.TemporaryDirectory() as d:
        path = build_fmu("dtvsc", d)
        with Fmu(path) as f:
            ins = [v.valueReference for v in f.md.modelVariables if v.causality == "input" and v.type == "Real"]
            outs = [v.valueReference for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
            f.set("eta_ref.n", 0.5)
            vals = [0.0] * len(ins)

            def one(k):
                vals[0] = 0.001 * math.sin(k)
                f.fmu.setReal(ins, vals)
                f.fmu.doStep(currentCommunicationPoint=f.t, communicationStepSize=0.1)
                f.t += 0.1
                f.fmu.getReal(outs)

            us = per_step(one, n)
        print(f"through fmpy (setReal {len(ins)} + doStep + getReal {len(outs)}): {us:8.1f} us/step")
    print("controller period Ts = 0.1 s = 100000 us")


if __name__ == "__main__":
    main()
