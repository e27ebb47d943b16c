"""What several test modules share, in one module.

* one FMU by variable name through fmpy (:class:`Fmu`), an adapter in-process
  (:func:`inprocess_adapter`), a refused parameter set (:func:`assert_config_refused`),
  and the product's FMUs (:data:`PRODUCT_FMUS`);
* the CLI in a subprocess (:func:`cli`), a run's CSV checked (:func:`check_csv_valid`) and
  waited for (:func:`wait_rows`), named variables after each tick of the master (:class:`Recorder`);
* the HIL bridges' stand-in of the master and loopback endpoints (:class:`StandInSim`,
  :func:`udp_pair`, :func:`settle`), the lockstep command path (:func:`assert_command_path`);
* vessel-plant runs in-process (:data:`QUIET`, :func:`run_plant`);
* the MR-EKF's independent truth simulator (:class:`EkfTruth`, :func:`run_ekf_truth`);
* wave-identification truth, written independently of :mod:`fmus.mr_ekf.wave_id`: an exact
  (Van Loan) discretisation of the 2nd-order wave model (Fossen 2011 eq. 8.121, the paper's
  (4)) driven by white noise of known intensity (:func:`sim_second_order`), the JONSWAP
  spectrum and a sum-of-harmonics JONSWAP sea (:func:`jonswap`, :func:`gen_jonswap`), and
  the "true" 2nd-order parameters of a spectrum: Fossen's approximation (Fossen 2011
  Sec. 8.2.4: omega0 = peak, sigma = sqrt(max S), lambda by least squares) by grid search
  (:func:`fossen_reference`, :func:`fossen_grid`) and the least squares of all three
  (:func:`fossen_ls`).
"""
from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import scipy.linalg as sla
from scipy import optimize
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from fmus.common.geometry import thruster_matrix, wrap_angle
from master.engine.api import Observer
from master.hil.udp import UdpEndpoint
from master.system import build

if TYPE_CHECKING:
    from fmus.mr_ekf.ekf import EkfParams
    from fmus.vessel_plant.model import VesselPlant

ROOT = Path(__file__).resolve().parents[1]

#: every FMU of this checkout (master/system/build.py FMU_SPECS), taken at import, before a
#: test registers a test-only FMU (tests/fmus_testing)
PRODUCT_FMUS: tuple[str, ...] = tuple(build.FMU_SPECS)


# --------------------------------------------------------------------------- one FMU
# Drive one FMU through fmpy by variable *name*:
#
#     with Fmu(path, params={"seed": 3}) as f:
#         f.set("thrust_cmd[1]", 5.0)
#         f.step(0.05)
#         f.get("nu.u")
class Fmu:
    def __init__(self, path, params: dict | None = None, instance: str = "inst", start_time: float = 0.0,
                 init: bool = True, logger=None):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="dpc_fmu_"))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []

        def _log(env, instanceName, status, category, message):
            self.messages.append(message.decode(errors="replace") if isinstance(message, bytes) else str(message))

        # keep a reference to the callback: ctypes must not collect it
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(_log)
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(loggingOn=True, callbacks=self._cb)
        self.t = start_time
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        if init:
            self.fmu.exitInitializationMode()

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def set(self, name: str, value):
        v = self.vars[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        else:
            self.fmu.setBoolean([v.valueReference], [bool(value)])

    def get(self, name: str):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        return self.fmu.getBoolean([v.valueReference])[0]

    def get_many(self, names):
        return [self.get(n) for n in names]

    def step(self, h: float):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def assert_config_refused(f: "Fmu", needle: str, h: float = 0.1) -> None:
    """The adapter's policy for an unusable parameter set (fmus/common/adapter.py):
    exitInitializationMode logs "configuration refused" naming the parameter and returns
    fmi2Error (through the FMU's binary, fmus/common/shim/fmu_shim.c), and every doStep is
    then refused with fmi2Error (the instance cannot go on). The instance stays safe to free."""
    from fmpy.fmi1 import FMICallException

    try:
        f.fmu.exitInitializationMode()
    except FMICallException as e:
        assert "status 3" in str(e), e  # fmi2Error
    else:
        raise AssertionError("exitInitializationMode with a refused configuration returned OK")
    assert any("configuration refused" in m and needle in m for m in f.messages), f.messages
    try:
        f.fmu.doStep(currentCommunicationPoint=f.t, communicationStepSize=h)
    except FMICallException as e:
        assert "status 3" in str(e), e  # fmi2Error: not a Discard, the instance cannot go on
    else:
        raise AssertionError("doStep after a refused configuration was not refused")
    assert any("doStep" in m and needle in m for m in f.messages), f.messages


def inprocess_adapter(cls, name: str, **params):
    """An FMU adapter class instantiated in-process (no FMI), initialised with ``params``
    (variable name -> value, set through its typed setter): (adapter, name -> value reference)."""
    f = cls(instance_name=name, resources=None, visible=False)
    f.setup_experiment(0.0)
    f.enter_initialization_mode()
    idx = f._index
    for k, v in params.items():
        {"Real": f.set_real, "Integer": f.set_integer, "Boolean": f.set_boolean}[f._vars[idx[k]].type]([idx[k]], [v])
    f.exit_initialization_mode()
    assert f._failed_reason is None, f._failed_reason
    return f, idx

# --------------------------------------------------------------------------- the CLI, a run's files
def cli(*args, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """``dpcosim ARGS`` in a subprocess of this checkout, its output captured as text
    (``timeout``: s of wall time, only a bound for a hung command)."""
    e = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-m", "master.cli", *map(str, args)], cwd=ROOT, env=e,
                          capture_output=True, text=True, timeout=timeout)


def check_csv_valid(path: Path, t_max: float | None = None):
    """A run's timeseries.csv read back: more than 10 rows, times increasing, every value finite
    (times at most ``t_max``); returns the columns."""
    from master.studies.timeseries import read_timeseries

    ts = read_timeseries(path)  # raises on any malformed row
    t = ts["time"]
    assert len(t) > 10
    assert np.all(np.diff(t) > 0)
    # every row complete and finite (a NaN from the fault must not have been recorded)
    for k, v in ts.items():
        assert np.all(np.isfinite(v)), k
    if t_max is not None:
        assert t[-1] <= t_max + 1e-9
    return ts


def wait_rows(path: Path, proc, min_bytes: int, timeout: float = 120.0):
    """Wait until the running ``proc`` has written ``min_bytes`` of ``path``; fail the test if it
    ends first, or writes too little in ``timeout`` s (wall time: only a bound for a hung run)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            err = proc.stderr.read() if proc.stderr else ""
            err = err.decode(errors="replace") if isinstance(err, bytes) else err
            pytest.fail(f"run ended before it could be killed: {err[-2000:]}")
        if path.is_file() and path.stat().st_size >= min_bytes:
            return
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the run wrote no rows in time")


class Recorder(Observer):
    """An observer of the master that keeps the time and the values of named (component,
    variable) pairs after every tick but the first: ``t``, ``rows``."""

    def __init__(self, names):
        self.names, self.t, self.rows = names, [], []

    def observe(self, sim, tick, t):
        if tick > 0:
            self.t.append(t)
            self.rows.append([float(sim.get(c, v)) for c, v in self.names])


# --------------------------------------------------------------------------- HIL bridges without FMUs
class StandInSim:
    """SimAccess stand-in: a dict of values and per-component decimation."""

    def __init__(self, ticks_per_step: dict[str, int], base_step: float = 0.05):
        self.base_step = base_step
        self.v: dict[tuple[str, str], object] = {}
        self.n = ticks_per_step
        self.writes: list[tuple[float, str, str, object]] = []
        self.t = 0.0

    def get(self, c, var):
        return self.v.get((c, var), 0)

    def set(self, c, var, value):
        self.v[(c, var)] = value
        self.writes.append((self.t, c, var, value))

    def is_due(self, c, tick):
        return tick % self.n[c] == 0


def udp_pair():
    """Two UDP endpoints on loopback, each the other's remote."""
    a, b = UdpEndpoint(("127.0.0.1", 0)), UdpEndpoint(("127.0.0.1", 0))
    a.remote, b.remote = b.local_address, a.local_address
    return a, b


def settle():
    """Let the kernel hand over what was just sent on loopback."""
    time.sleep(0.002)  # loopback delivery is immediate, but let the kernel hand it over


def assert_command_path(plant_rows: list[dict], dp_rows: list[dict], h_p: float, h_c: float) -> int:
    """The lockstep HIL command path, bit for bit: at every plant row t (the state after the
    plant's step [t - h_p, t]) the applied thrust is the command the controller computed at the
    newest t_cmd <= t - 2 h_p (its step [t_cmd, t_cmd + h_c], recorded at t_cmd + h_c in the dp
    CSV), zero before the first. Returns how many applied commands were not zero."""
    dp = {round(float(r["time"]), 6): r for r in dp_rows}
    nonzero = 0
    for r in plant_rows:
        t = float(r["time"])
        t_cmd = math.floor((t - 2 * h_p) / h_c + 1e-9) * h_c
        row = dp.get(round(t_cmd + h_c, 6)) if t_cmd >= 0 else None
        for i in (1, 2, 3):
            want = float(row[f"ctrl.thrust_cmd[{i}]"]) if row is not None else 0.0
            assert float(r[f"plant.thrust_cmd[{i}]"]) == want, (t, i, r[f"plant.thrust_cmd[{i}]"], want)
            nonzero += want != 0.0
    return nonzero

# --------------------------------------------------------------------------- the vessel plant in-process
QUIET = {"wave.mode": 0, "drift.enable": False, "bias.enable": False}


def run_plant(p: VesselPlant, t_end: float, h: float, **inputs):
    """Step p to t_end with communication step h; returns the list of output dicts."""
    n = int(round(t_end / h))
    out = []
    for _ in range(n):
        p.step(h, **inputs)
        out.append(p.output_dict())
    return out

# --------------------------------------------------------------------------- the MR-EKF's truth
# An independent in-process truth simulator of model (9), used by the MR-EKF tests.
#
# It shares only the *parameters* with the filter (EkfParams, and the thruster geometry
# function of fmus.common.geometry), not the filter's code:
#
# * wave states xi: exact discretisation at the filter period, Phi_w = expm(A_w Ts) and
#   Q_w,d = P_inf - Phi_w P_inf Phi_w^T (exact for a stationary LTI process; P_inf from the
#   Lyapunov equation), written here from (4) independently of ekf.wave_matrices;
# * eta_LF, nu_LF, b, d: stochastic Heun scheme (strong order 1 for additive noise,
#   Kloeden & Platen 1992) with substeps Ts/ns on the nonlinear model
#   nu_dot = M^-1(-D nu + T(alpha)(u+d) + R(psi)^T b + w_nu), eta_dot = R(psi) nu,
#   b_dot = w_b, d_dot = w_d; noise intensities as the filter's Q;
# * measurements eta_m = eta_LF + C_w xi + N(0, R) at integer-tick sensor rates;
# * a simple PD "DP controller" on the true LF state keeps the vessel near the origin
#   (its output u is the filter's thrust input, held over each Ts: ZOH as in the paper).
#
# Vectorised over `runs` independent Monte Carlo realisations.
ALPHA_FIXED = np.array([0.6, -0.6, math.pi / 2])  # rad: a fixed, full-rank thruster layout


class EkfTruth:
    """The truth simulator of model (9) described above, vectorised over ``runs``."""

    def __init__(self, p: EkfParams, runs: int, seed: int, ns: int = 2, x0_mean=None):
        p = p.validate()
        self.p, self.runs, self.ns = p, runs, ns
        self.rng = np.random.default_rng(seed)
        v = p.vessel
        self.nt = v.n_thrusters
        self.M, self.D = np.asarray(v.M, float), np.asarray(v.D, float)
        self.Minv = np.linalg.inv(self.M)
        self.T = thruster_matrix(ALPHA_FIXED[: self.nt], v.x, v.y)
        self.f_max = v.f_max
        self.T_pinv = np.linalg.pinv(self.T)
        Ts = p.Ts
        # --- wave model (4), independently written
        Aw = np.zeros((6, 6))
        Gw = np.zeros((6, 6))
        for i in range(3):
            w0, lm, sg = p.omega0[i], p.lam[i], p.sigma[i]
            Aw[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[0.0, 1.0], [-w0 * w0, -2 * lm * w0]]
            Gw[2 * i + 1, 2 * i + 1] = (2 * lm * w0 * sg) ** 2
        self.Pinf = sla.solve_continuous_lyapunov(Aw, -Gw)
        self.Phi_w = sla.expm(Aw * Ts)
        Qw = self.Pinf - self.Phi_w @ self.Pinf @ self.Phi_w.T
        self.Lw = np.linalg.cholesky(0.5 * (Qw + Qw.T) + 1e-30 * np.eye(6))
        # --- initial state ~ N(mean, P0): the filter's prior
        nt = self.nt
        mean = np.zeros(15 + nt) if x0_mean is None else np.asarray(x0_mean, float)
        sd = np.r_[np.sqrt(p.p0_eta), np.sqrt(p.p0_b), np.sqrt(p.p0_d), np.sqrt(p.p0_nu)]
        r = self.rng
        self.xi = r.standard_normal((runs, 6)) @ np.linalg.cholesky(self.Pinf + 1e-30 * np.eye(6)).T + mean[:6]
        lf = mean[6:] + sd * r.standard_normal((runs, 9 + nt))
        self.eta, self.b = lf[:, 0:3], lf[:, 3:6]
        self.d, self.nu = lf[:, 6:6 + nt], lf[:, 6 + nt:]
        self.sq_b = np.sqrt(p.q_b)
        self.sq_d = np.sqrt(p.q_d)
        self.sq_nu = np.sqrt(p.q_nu)
        self.eta_ref = np.zeros(3)

    # the nonlinear LF drift, vectorised over runs
    def _drift(self, eta, nu, b, d, u):
        psi = eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        deta = np.empty_like(eta)
        deta[:, 0] = c * nu[:, 0] - s * nu[:, 1]  # (2): eta_dot = R(psi) nu
        deta[:, 1] = s * nu[:, 0] + c * nu[:, 1]
        deta[:, 2] = nu[:, 2]
        tau = (u + d) @ self.T.T - nu @ self.D.T  # T (u + d) - D nu
        tau[:, 0] += c * b[:, 0] + s * b[:, 1]  # + R(psi)^T b (tau_env, earth-fixed b)
        tau[:, 1] += -s * b[:, 0] + c * b[:, 1]
        tau[:, 2] += b[:, 2]
        return deta, tau @ self.Minv.T

    def control(self) -> np.ndarray:
        """PD on the true LF state, pseudo-inverse allocation, clipped: u (runs, nt)."""
        e = self.eta - self.eta_ref
        e[:, 2] = (e[:, 2] + math.pi) % (2 * math.pi) - math.pi
        psi = self.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        eb = np.stack([c * e[:, 0] + s * e[:, 1], -s * e[:, 0] + c * e[:, 1], e[:, 2]], axis=1)
        tau = -eb * np.array([3.0, 5.0, 5.0]) - self.nu * np.array([25.0, 40.0, 20.0])
        u = tau @ self.T_pinv.T
        return np.clip(u, -self.f_max, self.f_max)

    def measure(self):
        """eta_m = eta_LF + C_w xi + w_eta, (9)."""
        p = self.p
        sd = np.sqrt([p.r_pos[0], p.r_pos[1], p.r_psi])
        m = self.eta + self.xi[:, [1, 3, 5]] + sd * self.rng.standard_normal((self.runs, 3))
        m[:, 2] = (m[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return m

    def advance(self, u):
        """Propagate every run over one filter period Ts with u held (ZOH)."""
        r = self.rng
        runs, nt = self.runs, self.nt
        self.xi = self.xi @ self.Phi_w.T + r.standard_normal((runs, 6)) @ self.Lw.T
        dt = self.p.Ts / self.ns
        sq = math.sqrt(dt)
        for _ in range(self.ns):
            wb = self.sq_b * sq * r.standard_normal((runs, 3))
            wd = self.sq_d * sq * r.standard_normal((runs, nt))
            wn = (self.sq_nu * sq * r.standard_normal((runs, 3))) @ self.Minv.T
            e0, n0, b0, d0 = self.eta, self.nu, self.b, self.d
            de1, dn1 = self._drift(e0, n0, b0, d0, u)
            e1, n1, b1, d1 = e0 + de1 * dt, n0 + dn1 * dt + wn, b0 + wb, d0 + wd
            de2, dn2 = self._drift(e1, n1, b1, d1, u)
            self.eta = e0 + 0.5 * (de1 + de2) * dt
            self.nu = n0 + 0.5 * (dn1 + dn2) * dt + wn
            self.b, self.d = b1, d1

    def state(self, k: int) -> np.ndarray:
        """Full state of run k in the filter's layout [xi, eta, b, d, nu]."""
        return np.concatenate((self.xi[k], self.eta[k], self.b[k], self.d[k], self.nu[k]))


def run_ekf_truth(p: EkfParams, duration: float, runs: int = 1, seed: int = 0, pos_every: int = 2, head_every: int = 1,
        pos_dropout=None, outlier=None, record_every: int = 1, offset=None):
    """Closed-loop run of truth + one MrEkf per realisation. Sensor rates are integer ticks of
    Ts (pos_every=2 -> 5 Hz at Ts=0.1). pos_dropout=(t0, t1): no position samples in [t0, t1).
    outlier=(t, dn): add dn (m) to the north of the position fix at t.
    offset=(t, dn): add dn (m) to the north of every position fix from t on (a lasting datum shift).
    Returns a dict of arrays (time axis first). The truth is model (9) as printed, the thrust
    acting as commanded: the filter's model is made the same (nonlinear, thr_model off)."""
    from fmus.mr_ekf.ekf import MrEkf

    p = dataclasses.replace(p, nonlinear=False, thr_model=False)
    truth = EkfTruth(p, runs, seed)
    filters = [MrEkf(p) for _ in range(runs)]
    for f in filters:  # the filter starts at the prior mean (zeros)
        assert np.all(f.x == 0.0)
    n_steps = int(round(duration / p.Ts))
    nt = truth.nt
    pc = np.zeros(runs, int)
    hc = np.zeros(runs, int)
    eta_m = np.zeros((runs, 3))
    out = {k: [] for k in ("t", "err", "nees", "P_diag", "eta_hat", "eta_m", "eta_lf", "eta_wf", "nis", "nis_dof",
                            "pos_new", "eta_lf_m")}
    for kk in range(n_steps):
        t = kk * p.Ts
        m = truth.measure()
        pos_new = kk % pos_every == 0 and not (pos_dropout and pos_dropout[0] <= t < pos_dropout[1])
        head_new = kk % head_every == 0
        if pos_new:
            eta_m[:, :2] = m[:, :2]
            if outlier and abs(t - outlier[0]) < 1e-9:
                eta_m[:, 0] += outlier[1]
            if offset and t >= offset[0] - 1e-9:
                eta_m[:, 0] += offset[1]
            pc += 1
        if head_new:
            eta_m[:, 2] = m[:, 2]
            hc += 1
        u = truth.control()
        rec_m = kk % record_every == 0
        if rec_m:
            out["eta_m"].append(eta_m.copy())
            out["eta_lf_m"].append(truth.eta.copy())
            out["pos_new"].append(pos_new)
        nis = np.zeros(runs)
        dof = np.zeros(runs, int)
        for k, f in enumerate(filters):
            f.step(eta_m[k], pc[k], hc[k], u[k], ALPHA_FIXED[:nt], None, p.Ts)
            nis[k], dof[k] = f.nis, f.nis_dof
        out["nis"].append(nis)
        out["nis_dof"].append(dof)
        truth.advance(u)
        if rec_m:
            errs, nees, pd = [], [], []
            for k, f in enumerate(filters):
                e = truth.state(k) - f.x
                e[8] = wrap_angle(float(e[8]))
                errs.append(e)
                nees.append(float(e @ np.linalg.solve(f.P, e)))
                pd.append(np.diag(f.P).copy())
            out["t"].append(t + p.Ts)
            out["err"].append(np.array(errs))
            out["nees"].append(np.array(nees))
            out["P_diag"].append(np.array(pd))
            out["eta_hat"].append(np.array([f.x[6:9] for f in filters]))
            out["eta_lf"].append(truth.eta.copy())
            out["eta_wf"].append(truth.xi[:, [1, 3, 5]].copy())
    res = {k: np.array(v) for k, v in out.items()}
    res["filters"] = filters
    return res


# --------------------------------------------------------------------------- wave-identification truth
SQ30 = math.sqrt(30.0)  # Froude time scale factor at 1:30
WINDOW = 1200.0 / SQ30  # s, 20 min full scale: one identification window


def sim_second_order(w0, lam, sig, fs, T, q, r, seed):
    """Exact discretisation of h(s) = K s/(s^2 + 2 lam w0 s + w0^2), K = 2 lam w0 sig,
    driven by white noise of intensity q; stationary start; plus white noise var r."""
    rng = np.random.default_rng(seed)
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * lam * w0]])
    E = np.array([[0.0], [2 * lam * w0 * sig]])
    h = 1.0 / fs
    # Van Loan: expm([[-A, q E E'], [0, A']] h)
    Z = np.block([[-A, q * E @ E.T], [np.zeros((2, 2)), A.T]])
    F = sla.expm(Z * h)
    Ad = F[2:, 2:].T
    Qd = Ad @ F[:2, 2:]
    Qd = 0.5 * (Qd + Qd.T)
    Pinf = sla.solve_continuous_lyapunov(A, -q * E @ E.T)
    L = np.linalg.cholesky(Qd + 1e-30 * np.eye(2))
    x = np.linalg.cholesky(Pinf + 1e-30 * np.eye(2)) @ rng.standard_normal(2)
    n = int(round(T * fs))
    y = np.empty(n)
    noise = rng.standard_normal((n, 2))
    for k in range(n):
        y[k] = x[1]
        x = Ad @ x + L @ noise[k]
    return y + math.sqrt(r) * rng.standard_normal(n), Pinf[1, 1]


def jonswap(w, Hs, w0, gamma=3.3):
    """JONSWAP, one-sided per rad/s (MSS waveSpectrum form: alpha = 5/16 Hs^2 w0^4 / g^2,
    spectral width 0.07 / 0.09), normalised by (1 - 0.287 ln gamma) so that Hs holds
    (Goda). Peak exactly at w0."""
    w = np.asarray(w, float)
    s = np.where(w <= w0, 0.07, 0.09)
    Y = np.exp(-((w - w0) ** 2) / (2 * s ** 2 * w0 ** 2))
    return 5 / 16 * Hs ** 2 * w0 ** 4 * w ** -5.0 * np.exp(-1.25 * (w0 / w) ** 4) * gamma ** Y * (1 - 0.287 * math.log(gamma))


def gen_jonswap(Hs, w0, fs, T, seed, noise_sd, gain=1.0, N=1500):
    """Sum of N harmonics, amplitudes sqrt(2 S dw), random phases, frequencies drawn
    uniformly inside each bin (no periodicity). gain is an RAO-like constant."""
    rng = np.random.default_rng(seed)
    edges = np.linspace(0.3 * w0, 5.0 * w0, N + 1)
    dw = np.diff(edges)
    w = edges[:-1] + dw * rng.random(N)
    a = gain * np.sqrt(2 * jonswap(w, Hs, w0) * dw)
    ph = rng.uniform(0, 2 * np.pi, N)
    t = np.arange(int(round(T * fs))) / fs
    x = np.zeros_like(t)
    for i in range(0, N, 500):
        x += (a[i:i + 500, None] * np.cos(w[i:i + 500, None] * t[None, :] + ph[i:i + 500, None])).sum(0)
    return x + noise_sd * rng.standard_normal(t.size)


def fossen_reference(Hs, w0, gain=1.0):
    """Fossen 2011 Sec. 8.2.4 on the analytic curve, by brute force (independent of
    wave_id): omega0 = argmax S on a fine grid, sigma = sqrt(max S), lambda = grid
    minimiser of the squared error."""
    w = np.linspace(0.2 * w0, 5 * w0, 40001)
    S = gain ** 2 * jonswap(w, Hs, w0)
    i = int(np.argmax(S))
    wp, sig = w[i], math.sqrt(S[i])
    lams = np.linspace(0.03, 0.4, 3701)
    err = [np.sum((S - 4 * (l * wp * sig) ** 2 * w ** 2 / ((wp ** 2 - w ** 2) ** 2 + 4 * (l * wp * w) ** 2)) ** 2) for l in lams]
    return wp, float(lams[int(np.argmin(err))]), sig


def fossen_grid(w, S):
    """Fossen 2011 Sec. 8.2.4 on a sampled spectrum S(w) (one-sided, per rad/s): omega0 = the
    grid's argmax, sigma = sqrt(max S), lambda minimising the squared error, by a coarse grid
    search (steps of 0.01 on [0.02, 1]) refined by a fine one (steps of 1e-4 around the best). Returns
    (omega0 rad/s, lambda, sigma)."""
    w, S = np.asarray(w, float), np.asarray(S, float)
    i = int(np.argmax(S))
    wp, sig = float(w[i]), math.sqrt(float(S[i]))

    def best(lams):
        err = [np.sum((S - 4 * (l * wp * sig) ** 2 * w ** 2 / ((wp ** 2 - w ** 2) ** 2 + 4 * (l * wp * w) ** 2)) ** 2)
               for l in lams]
        return float(lams[int(np.argmin(err))])

    lam = best(np.linspace(0.02, 1.0, 99))
    lam = best(np.linspace(max(0.02, lam - 0.01), lam + 0.01, 201))
    return wp, lam, sig


def fossen_ls(w, S):
    """The 2nd-order spectrum P(omega) = 4 (l w0 s)^2 w^2 / ((w0^2 - w^2)^2 + 4 (l w0 w)^2)
    closest to S in least squares, all three parameters free (Fossen and Perez's fitting
    criterion; for a JONSWAP-shaped S within 1-3 % of :func:`fossen_grid`'s). Started from
    :func:`fossen_grid`. Returns (omega0 rad/s, lambda, sigma)."""
    w, S = np.asarray(w, float), np.asarray(S, float)
    w0, lam, sig = fossen_grid(w, S)
    smax = float(S.max())

    def r(p):
        return (4 * (p[1] * p[0] * p[2]) ** 2 * w ** 2
                / ((p[0] ** 2 - w ** 2) ** 2 + 4 * (p[1] * p[0] * w) ** 2) - S) / smax

    res = optimize.least_squares(r, [w0, lam, sig], bounds=([1e-6, 1e-4, 0.0], [np.inf, 5.0, np.inf]),
                                 x_scale="jac", xtol=1e-12, ftol=1e-12)
    return float(res.x[0]), float(res.x[1]), float(res.x[2])
