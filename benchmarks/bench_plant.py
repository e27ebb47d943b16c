"""Wall time of 2000 s simulated at a 0.05 s communication step (40 000 steps) of the
vessel plant, in-process and through FMI (fmpy). Prints figures; asserts nothing.

    .venv/bin/python -m benchmarks.bench_plant [--t-end 2000] [--h 0.05]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmus.vessel_plant.model import VesselPlant  # noqa: E402
from master.system.build import build_fmu  # noqa: E402
from tests.helpers import Fmu  # noqa: E402


def in_process(t_end: float, h: float, params: dict) -> float:
    p = VesselPlant(params)
    n = int(round(t_end / h))
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        p.step(h, [5.0, 5.0, 2.0], [0.1 * (i % 7), -0.1, 1.0])
    return time.perf_counter() - t0, time.process_time() - c0


def through_fmi(path, t_end: float, h: float, params: dict) -> float:
    f = Fmu(path, params=params)
    fmu = f.fmu
    vr_in = [f.vr(f"thrust_cmd[{j}]") for j in (1, 2, 3)] + [f.vr(f"alpha_cmd[{j}]") for j in (1, 2, 3)]
    vr_out = [f.vr(n) for n in ("eta_m.n", "eta_m.e", "eta_m.psi", "eta.n", "eta.e", "eta.psi")]
    vr_cnt = [f.vr("pos.count"), f.vr("head.count")]
    n = int(round(t_end / h))
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        fmu.setReal(vr_in, [5.0, 5.0, 2.0, 0.1 * (i % 7), -0.1, 1.0])
        fmu.doStep(currentCommunicationPoint=i * h, communicationStepSize=h)
        fmu.getReal(vr_out)
        fmu.getInteger(vr_cnt)
    dt = time.perf_counter() - t0, time.process_time() - c0
    f.close()
    return dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--t-end", type=float, default=2000.0)
    ap.add_argument("--h", type=float, default=0.05)
    a = ap.parse_args(argv)
    n = int(round(a.t_end / a.h))
    cases = {
        "default (nonlinear, JONSWAP 100 comp., finite hull W3a-W3b, slow drift)": {},
        "same, point body (rao.length = rao.beam = 0)": {"rao.length": 0.0, "rao.beam": 0.0},
        "linear wave mode (4) + bias": {"wave.mode": 2, "bias.enable": True},
        "linear, no environment": {"nonlinear": False, "wave.mode": 0, "drift.enable": False},
    }
    with tempfile.TemporaryDirectory() as d:
        path = build_fmu("vessel_plant", d)
        print(f"vessel_plant: {a.t_end:g} s simulated at h = {a.h:g} s ({n} steps), internal dt = "
              f"{VesselPlant().dt:g} s (default); load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
        for name, prm in cases.items():
            print(f"  {name}:")
            for what, fn in (("in-process ", lambda: in_process(a.t_end, a.h, prm)),
                             ("through FMI", lambda: through_fmi(path, a.t_end, a.h, prm))):
                wall, cpu = fn()
                print(f"    {what}: wall {wall:6.2f} s ({wall / n * 1e6:6.1f} us/step, {a.t_end / wall:5.0f}x "
                      f"real time), CPU {cpu:6.2f} s ({cpu / n * 1e6:6.1f} us/step)")


if __name__ == "__main__":
    main()
