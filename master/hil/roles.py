"""The two hardware-in-the-loop roles behind ``dpcosim hil plant|dp``
(:mod:`master.cli.hil` documents the command).

Each role is one :class:`master.engine.execution.Execution` of a .ssd holding only
its components (the plant, or the filter and controller), with the bridges of
:mod:`master.hil.bridges` as observer and manipulator, paced by
:class:`master.engine.realtime.RealTimePacer` (or a barrier per tick in lockstep).
:func:`run_inprocess` runs the same scenario with all FMUs in one execution, the
reference the two-process loop is compared with.
"""
from __future__ import annotations

import os

# Real time: one BLAS thread. numpy's OpenBLAS otherwise starts worker threads
# that busy-wait; at SCHED_FIFO (--priority fifo) they hold the CPUs and stall
# a tick by 100-200 ms, and at normal priority they add 10-20 ms spikes on a
# loaded machine (measured, docs/HIL.md). Must be set before numpy is imported:
# this module imports nothing that imports numpy, and `dpcosim hil` imports it
# first. The model matrices are 3x3 .. 18x18, too small for BLAS threads to help.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")




import csv
import logging
import math
import time
from pathlib import Path

from master.engine.api import Manipulator, Observer
from master.engine.realtime import RealTimePacer
from master.hil.udp import sync_barrier

log = logging.getLogger("dpcosim.hil")


ROLE_COMPONENTS = {"plant": ("plant",), "dp": ("ekf", "ctrl")}


FMU_OF = {"plant": "vessel_plant", "ekf": "mr_ekf", "ctrl": "dtvsc"}


CONTROLLERS = {"dtvsc": "dtvsc", "pid": "dp_pid"}  # --controller NAME -> FMU model identifier


PLANT_RECORD = (["eta_lf.n", "eta_lf.e", "eta_lf.psi", "eta.n", "eta.e", "eta.psi", "eta_m.n", "eta_m.e",
                 "eta_m.psi", "pos.count", "head.count"]
                + [f"thrust_cmd[{i}]" for i in (1, 2, 3)] + [f"alpha_cmd[{i}]" for i in (1, 2, 3)]
                + [f"thrust[{i}]" for i in (1, 2, 3)])


DP_RECORD = {"ekf": ["eta_hat.n", "eta_hat.e", "eta_hat.psi", "pos.count", "head.count", "pos.updates",
                     "head.updates"],
             "ctrl": ["eta_ref.n", "eta_ref.e", "eta_ref.psi"] + [f"thrust_cmd[{i}]" for i in (1, 2, 3)]}


# --------------------------------------------------------------------------- small plug-ins
class EventWriter(Manipulator):
    """Write a scenario's timed values (setpoints, faults: (t, component,
    variable, value)) at the first tick at or after their time, for the
    components present. Time comparisons use half a base step of tolerance."""

    def __init__(self, events, components):
        self.events = sorted([e for e in events if e[1] in components], key=lambda e: e[0])
        self._i = 0

    def manipulate(self, sim, tick, t):
        ev = self.events
        while self._i < len(ev) and ev[self._i][0] <= t + 0.5 * sim.base_step:
            _, c, var, val = ev[self._i]
            sim.set(c, var, val)
            self._i += 1


class CsvRecorder(Observer):
    """Stream (component, variable) values to CSV at every tick, flushed at stop."""

    def __init__(self, path: Path, columns: list[tuple[str, str]], extra=None):
        self.path = Path(path)
        self.columns = columns
        self.extra = extra or []  # (name, callable() -> value)
        self._f = None

    def start(self, sim, t0):
        self._f = open(self.path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(["time"] + [f"{c}.{v}" for c, v in self.columns] + [n for n, _ in self.extra])

    def observe(self, sim, tick, t):
        self._w.writerow([f"{t:.6f}"] + [sim.get(c, v) for c, v in self.columns] + [f() for _, f in self.extra])

    def stop(self, sim, t, error):
        if self._f is not None:
            self._f.close()


class SyncPacer(RealTimePacer):
    """A RealTimePacer whose start() first passes the UDP start barrier and
    then starts at the agreed time plus ``phase`` (sim s, converted to wall
    time by the RTF).

    With phase 0 (default) both roles start their ticks together. The dp role
    reads at its tick t the sample the plant sent at the end of its previous
    step (margin: one plant step minus the plant's compute time). The plant
    applies at its tick t + h_plant the command the dp role computed at t
    (margin: one plant step minus the dp's compute time). At RTF 10 a plant
    step is 5 ms of wall time, at RTF 1 it is 50 ms.
    """

    def __init__(self, endpoint, barrier_timeout: float, phase: float = 0.0, **kw):
        super().__init__(**kw)
        if not (math.isfinite(phase) and phase >= 0):
            raise ValueError(f"phase = {phase!r} s: must be >= 0")
        self._ep = endpoint
        self._barrier_timeout = barrier_timeout
        self.phase = phase
        self.barrier_wait_s = None

    def start(self):
        if self._ep is not None:
            w0 = time.monotonic()
            agreed = sync_barrier(self._ep, timeout=self._barrier_timeout)
            self.barrier_wait_s = time.monotonic() - w0
            if self.start_at is None:
                self.start_at = agreed + self.phase / self.rtf
        elif self.start_at is not None:
            self.start_at += self.phase / self.rtf
        super().start()

    def stats(self):
        s = super().stats()
        s["barrier_wait_s"] = self.barrier_wait_s
        s["phase_s"] = self.phase
        return s


class LockstepPacer:
    """A barrier per tick in simulated time, instead of the wall clock: the
    two-process loop then computes exactly what it would at a perfect real
    time, on any machine and at any load (a test's verdict must not depend on
    scheduling; real-time behaviour is measured by benchmarks/bench_hil.py).

    ``start``: the UDP start barrier (``sync_barrier``), then our tick marker
    for the start time. ``wait(t)`` (idempotent; the bridges call it before
    reading, as they call the real-time pacer's): block until the peer's tick
    marker reaches t, i.e. the peer has sent everything it computed up to t.
    :class:`TickMarker` (the role's last observer) sends our marker after each
    tick. The roles then see each other's data exactly as at a perfect real
    time with phase 0 (SyncPacer): the dp's tick t reads the fixes the plant
    sent at the end of its step ending at t; the plant's tick t applies the
    commands computed up to t - h_plant. No deadlock: each side only waits for
    times the other reaches without waiting for a later time of the first.
    ``tick_timeout``: s of wall time to wait for one tick of the peer."""

    def __init__(self, endpoint, barrier_timeout: float = 120.0, tick_timeout: float = 60.0, base_step=None):
        if not (math.isfinite(tick_timeout) and tick_timeout > 0):
            raise ValueError(f"tick_timeout = {tick_timeout!r} s: must be > 0")
        self.ep = endpoint
        self.barrier_timeout = barrier_timeout
        self.tick_timeout = tick_timeout
        self.base_step = base_step
        self._eps = 1e-6 * (base_step or 1.0)
        self._t0 = None
        self._last_wait = None
        self.ticks = 0
        self.waits = 0
        self.wait_s = 0.0
        self.max_wait_s = 0.0
        self.barrier_wait_s = None

    def start(self):
        w0 = time.monotonic()
        sync_barrier(self.ep, timeout=self.barrier_timeout)
        if self.ep._last_tick is not None:  # the start marker, sent before the peer was surely listening
            self.ep.send_tick(self.ep._last_tick)
        self.barrier_wait_s = time.monotonic() - w0
        self._t0 = time.monotonic()

    def wall_now(self) -> float:
        return 0.0 if self._t0 is None else time.monotonic() - self._t0

    def wait(self, t_sim: float) -> None:
        if self._last_wait is not None and abs(t_sim - self._last_wait) <= self._eps:
            return  # idempotent within a tick
        self._last_wait = t_sim
        self.ticks += 1
        w = self.ep.wait_peer(t_sim - self._eps, timeout=self.tick_timeout)
        if w > 0:
            self.waits += 1
            self.wait_s += w
            self.max_wait_s = max(self.max_wait_s, w)

    def stats(self) -> dict:
        wall = self.wall_now()
        return {"mode": "lockstep", "ticks": self.ticks, "wall_s": wall, "waits": self.waits,
                "wait_s": self.wait_s, "max_wait_ms": 1e3 * self.max_wait_s,
                "barrier_wait_s": self.barrier_wait_s, "markers_received": self.ep.markers}


class TickMarker(Observer):
    """Lockstep: after each tick (add it as the role's *last* observer, after the
    bridges have sent), tell the peer the sim time this role has reached."""

    def __init__(self, endpoint):
        self.ep = endpoint

    def observe(self, sim, tick, t):
        self.ep.send_tick(t)


# --------------------------------------------------------------------------- setup helpers
def ensure_fmus(fmu_dir: Path, components, controller: str = "dtvsc", build: bool = True) -> dict[str, Path]:
    """FMU files of ``components`` in ``fmu_dir``, (re)built there if missing
    or built from other sources (master.studies.runner.ensure_built). The ``ctrl``
    component is the FMU of ``controller`` (a key of CONTROLLERS)."""
    from master.studies.runner import ensure_built

    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r}: allowed {sorted(CONTROLLERS)}")
    names = {c: (CONTROLLERS[controller] if c == "ctrl" else FMU_OF[c]) for c in components}
    fmu_dir = Path(fmu_dir)
    if build:
        ensure_built(fmu_dir, names=list(names.values()), quiet=True)
    else:
        for n in names.values():
            if not (fmu_dir / f"{n}.fmu").is_file():
                raise FileNotFoundError(f"--no-build: {fmu_dir / (n + '.fmu')} does not exist")
    return {c: (fmu_dir / f"{n}.fmu").resolve() for c, n in names.items()}


def write_role_ssd(path: Path, fmus: dict[str, Path], step_sizes: dict[str, float] | None = None) -> Path:
    """A .ssd with only the role's components and the paper connections among them."""
    from master.system.paper_system import paper_connections
    from master.system.ssd_writer import write_ssd

    comps = set(fmus)
    conns = [c for c in paper_connections(3) if c[0] in comps and c[2] in comps]
    return write_ssd(path, {c: str(f) for c, f in fmus.items()}, connections=conns,
                            step_sizes={c: h for c, h in (step_sizes or {}).items() if c in comps},
                            name=f"dpcosim_hil_{'_'.join(sorted(comps))}",
                            description="dpcosim HIL role: " + ", ".join(sorted(comps)))


def role_execution(scenario, ssd: Path, algorithm: str = "gauss-seidel"):
    """The execution of a role's .ssd (or of the whole system) for ``scenario``: the one
    mapping of a scenario onto the FMUs (:func:`master.system.mapping.run_setup`), for the
    components this system holds; returns the execution and that setup (its events)."""
    from master.engine.execution import Execution
    from master.system.mapping import run_setup
    from master.system.ssd import load_ssd

    sysd = load_ssd(ssd)
    setup = run_setup(scenario, sysd, algorithm, partial=True)
    return Execution(sysd, algorithm=algorithm, parameters=setup.parameters, step_sizes=setup.rates or None), setup


def run_inprocess(scenario, fmu_dir: Path, out: Path, stop_time: float | None = None, seed: int | None = None,
                  pacer=None, controller: str = "dtvsc", algorithm: str = "gauss-seidel",
                  build: bool = True) -> Path:
    """The same scenario with all three FMUs in one Execution (the reference
    for the two-process run). Writes and returns ``out/inprocess_plant_<algorithm>.csv``
    with the same plant columns as the plant role. ``algorithm``: the
    master's gauss-seidel (default) or jacobi."""
    from master.system.scenario import load_scenario

    sc = load_scenario(scenario).with_overrides(duration=stop_time, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    comps = ("plant", "ekf", "ctrl")
    fmus = ensure_fmus(Path(fmu_dir), comps, controller, build=build)
    ex, setup = role_execution(sc, write_role_ssd(out / "inprocess.ssd", fmus, sc.rates), algorithm)
    ex.add_manipulator(EventWriter(setup.events, comps))
    path = out / f"inprocess_plant_{algorithm}.csv"
    ex.add_observer(CsvRecorder(path, [("plant", v) for v in PLANT_RECORD]))
    ex.run(sc.duration, pacer=pacer)
    return path


def position_rms(csv_path: Path, scenario, t_from: float = 0.0) -> dict:
    """RMS (m) of the true low-frequency position error against the step
    setpoint of the scenario, over t >= t_from: sqrt(mean(dn^2 + de^2)),
    plus the per-axis values and the max error."""
    from master.system.scenario import load_scenario

    sc = load_scenario(scenario) if not hasattr(scenario, "setpoint_at") else scenario
    s_nn = s_ee = 0.0
    k = 0
    mx = 0.0
    with open(csv_path) as f:
        for row in csv.DictReader(f):
            t = float(row["time"])
            if t < t_from:
                continue
            n_ref, e_ref, _ = sc.setpoint_at(t)
            dn = float(row["plant.eta_lf.n"]) - n_ref
            de = float(row["plant.eta_lf.e"]) - e_ref
            s_nn += dn * dn
            s_ee += de * de
            mx = max(mx, math.hypot(dn, de))
            k += 1
    if k == 0:
        raise ValueError(f"{csv_path}: no rows at t >= {t_from}")
    return {"rms": math.sqrt((s_nn + s_ee) / k), "rms_n": math.sqrt(s_nn / k), "rms_e": math.sqrt(s_ee / k),
            "max": mx, "rows": k}
