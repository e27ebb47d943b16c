"""CyberShip III truth model (plain numpy/Python floats, no FMI).

Symbols: eta = [n, e, psi] (m, m, rad) position/heading in the earth-fixed NED
frame {n}; nu = [u, v, r] (m/s, m/s, rad/s) body velocity in {b}; tau = [X, Y, N]
(N, N, N.m) body-frame generalized force. All model scale.

Low-frequency (LF) dynamics, with nu_r = nu - nu_c the velocity relative to an
irrotational current constant in {n} (Fossen 2011, sec. 10.3, Property 10.1):

    nonlinear = true:
      M nu_r' + C_RB(nu_r) nu_r + C_A(nu_r) nu_r + D nu_r + D_nl(nu_r) nu_r = tau      (P1)
      nu' = nu_r' + nu_c',   nu_c = R(psi)^T [V_c cos b_c, V_c sin b_c, 0]^T,
      nu_c' = [r v_c, -r u_c, 0]                                                        (P2)
    nonlinear = false (the paper's control model (1)):
      M nu' + D nu_r = tau                                                              (P1')
    eta_LF' = R(psi) nu,   paper (2)                                                    (P3)
    tau = tau_thr (6) + tau_drift (W5) + tau_wind (V3) + R(psi)^T b,  b' = w_b  paper (3)  (P4)
    ramp-in (env.ramp = T_r > 0): drift and wind force and the current speed x min(1, t/T_r),
    the current per communication step, the forces per RK4 stage: a simulation that starts at
    rest in a storm starts without an impulse (time-domain capability practice)             (P5)

with zero current, no drift and no bias, (P1')+(P3) is exactly the paper's (1)-(2).

(P1) uses Fossen's property that M_RB nu' + C_RB(nu) nu = M_RB nu_r' + C_RB(nu_r) nu_r
when C_RB is the linear-velocity-independent form (Fossen 2011, Ch. 6 "rigid-body kinetics" and Sec. 10.3 "ocean currents"):
    C_RB(nu) = [[0, -m r, -m x_g r], [m r, 0, 0], [m x_g r, 0, 0]]
    C_A(nu_r) = [[0, 0, -a22 v_r - a23 r], [0, 0, a11 u_r], [a22 v_r + a23 r, -a11 u_r, 0]]
(Fossen 2011 Ch. 6, 3-DOF added-mass Coriolis matrix; M_A = M - M_RB = [[a11,0,0],[0,a22,a23],[0,a32,a33]],
a23 taken as the symmetric part), M_RB = [[m,0,0],[0,m,m x_g],[0,m x_g,I_z]], and
    D_nl(nu_r) nu_r = [X_uu |u_r| u_r, Y_vv |v_r| v_r, N_rr |r| r]   (cross-flow, Fossen 2011 sec. 6.4)
Mismatch: the truth model uses k_M M, k_M M_RB, k_D D and k_D D_nl.

The wave-frequency motion eta_WF (waves.py) is superposed on eta_LF (motion
superposition, paper Sec. 2): eta = eta_LF + eta_WF; it does not feed back into the
LF dynamics. nu output is the LF body velocity.

Integration: classical RK4 (Fossen 2011 App. B) with fixed internal step dt on the grid
t_j = j dt. A communication step [t, t+h] is integrated node by node, the nodes being
the grid points, the sensor sample instants t_k = k/f_s and t+h (nodes closer than
1e-9 s are merged and the grid value is used), so the grid steps are exactly the same
whatever the communication step, and time is never accumulated (grid times are j*dt).
Thrusters are evaluated in closed form at the RK4 stage times (thrusters.py); the drift
force, bias (piecewise linear between grid knots) likewise.

A step is atomic: everything is computed in locals and committed at the end, after a
finiteness check; an exception leaves the model unchanged.

Compiled path (kernels.py, when fmus.common.jit compiles kernels): the same step in one
compiled call on preallocated arrays, chosen once at construction (``jit``) for the
configurations it covers (wave modes 0 and 1, no bias, no wind); the others, and every
host without numba, run the interpreted step below, which stays the reference. In the
compiled path every array of the kernel is a section of one float64 and one int64 array (the
pool, kernels.py plant_step), the state included: t, j, x, the thrusters' f and alpha and the
sensors' value, count and next_k are read from it when asked for (CompiledVesselPlant), not
published after each step. The FMU hands its input list to ``step_inputs`` as it is.
"""
from __future__ import annotations

import math
import struct

import numpy as np

from ..common.errors import InputError, ParameterError
from ..common.geometry import wrap_angle
from ..common.jit import enabled as _jit_enabled
from ..common.vessel import MAX_THRUSTERS, VesselParams
from . import kernels as _k
from . import rng as _rng
from .params import check_ranges, default_params
from .sensors import Sensor
from .thrusters import ThrusterBank
from .waves import G, HULL_WINDOWS, HarmonicWaves, LinearWaveModel, check_hull, drift_transfer
from .wind import Wind

EPS_T = 1e-9  # s, nodes closer than this are one node

OUTPUT_NAMES: list[str] = (
    ["eta_m.n", "eta_m.e", "eta_m.psi", "pos.count", "head.count"]
    + [f"eta.{k}" for k in ("n", "e", "psi")]
    + [f"eta_lf.{k}" for k in ("n", "e", "psi")]
    + [f"eta_wf.{k}" for k in ("n", "e", "psi")]
    + [f"nu.{k}" for k in ("u", "v", "r")]
    + [f"thrust[{i}]" for i in range(1, MAX_THRUSTERS + 1)]
    + [f"alpha[{i}]" for i in range(1, MAX_THRUSTERS + 1)]
    + [f"tau.{k}" for k in ("X", "Y", "N")]
    + [f"tau_env.{k}" for k in ("X", "Y", "N")]
    + [f"b.{k}" for k in ("n", "e", "psi")]
    + ["wave.zeta"]
)


#: nodes per step the compiled path's work arrays hold at first (grown on demand)
JIT_NODES = 4
#: offset patterns of the harmonic sums the compiled path keeps (HarmonicWaves.sum_matrix)
JIT_SUM_SLOTS = 4
#: the pool's sections (kernels.py F_* and G_* order) and their dimensions
_J_FLOAT = ("par", "thr", "waves", "st", "st2", "inp", "out", "zc", "zn", "mc", "wk", "hullK", "noise_p", "noise_h")
_J_INT = ("iw", "mk", "hullm")
_J_NDIM = {"par": 1, "thr": 2, "waves": 2, "st": 1, "st2": 1, "inp": 1, "out": 1, "zc": 1, "zn": 1, "mc": 3,
           "wk": 2, "hullK": 3, "noise_p": 2, "noise_h": 2, "iw": 1, "mk": 2, "hullm": 2}
_J_VIEWS = frozenset(["_j" + k for k in _J_NDIM] + ["_jin_at"])
_PACK_INP = struct.Struct(f"{_k.I_LEN}d").pack_into  # the inputs into the pool's section inp
_plant_step = _k.plant_step
if _k.L_THR != MAX_THRUSTERS or _k.N_F != len(_J_FLOAT) or _k.N_G != len(_J_INT):
    raise ImportError("fmus/vessel_plant/kernels.py does not match model.py (L_THR, the pool's sections)")


def _split_inputs(inputs):
    """The FMU's input list (step_inputs) as step's arguments after h."""
    M = MAX_THRUSTERS
    pdo, hdo, on, oe, cs, cd = inputs[3 * M:3 * M + 6]
    return inputs[0:M], inputs[M:2 * M], inputs[2 * M:3 * M], pdo, hdo, (on, oe), cs, cd


class VesselPlant:
    """The plant. ``params``: FMI-named parameter values overriding the defaults
    (``params.default_params()``), e.g. ``VesselPlant({"nonlinear": False})``.
    ``jit``: False keeps the interpreted step even where the compiled one is available."""

    jit = False  # the compiled path (kernels.py) is used

    def __init__(self, params: dict | None = None, jit: bool = True):
        p = default_params()
        if params:
            check_ranges(params)
            p.update(params)
        self.params = p
        vp = VesselParams.from_fmi(p)
        kM, kD = float(p["mismatch.M_scale"]), float(p["mismatch.D_scale"])
        M = kM * np.asarray(vp.M, float)
        D = kD * np.asarray(vp.D, float)
        self.M, self.D = M, D  # D_scale >= 0 keeps D positive semi-definite (VesselParams.validate)
        self.nonlinear = bool(p["nonlinear"])
        m, xg, iz = float(p["m_rb"]), float(p["x_g"]), float(p["I_z"])
        if self.nonlinear:
            if m <= 0:
                raise ParameterError(f"'m_rb' = {m:g} kg: must be > 0")
            if iz <= 0:
                raise ParameterError(f"'I_z' = {iz:g} kg.m2: must be > 0")
        M_RB = kM * np.array([[m, 0, 0], [0, m, m * xg], [0, m * xg, iz]])
        M_A = M - M_RB
        if self.nonlinear and np.min(np.linalg.eigvalsh(0.5 * (M_A + M_A.T))) < -1e-9 * np.max(np.abs(M)):
            raise ParameterError("'m_rb', 'x_g', 'I_z': added mass M_A = M - M_RB is not positive semi-definite "
                                 "(rigid-body mass/inertia larger than the total M)")
        self.M_RB, self.M_A = M_RB, M_A
        Mi = np.linalg.inv(M)
        self._mi = [float(x) for x in Mi.ravel()]
        self._d = [float(x) for x in D.ravel()]
        self._nl = (kM * m, xg, float(M_A[0, 0]), float(M_A[1, 1]), 0.5 * float(M_A[1, 2] + M_A[2, 1]),
                    kD * float(p["dnl.X_uu"]), kD * float(p["dnl.Y_vv"]), kD * float(p["dnl.N_rr"]))
        self.dt = float(p["dt"])
        self.seed = int(p["seed"])

        # thrusters
        self.thr = ThrusterBank(vp.x, vp.y, vp.f_max, vp.azimuth, vp.alpha0, p["thr.T"], p["thr.slew"],
                                p["thr.fail_mode"])
        self.n_thr = vp.n_thrusters

        # sea state: full scale -> model scale
        lam = float(p["sea.scale"])
        w0_full = 2.0 * math.pi / p["sea.Tp"] if p["sea.Tp"] > 0 else float(p["sea.omega0"])
        if p["sea.froude"]:
            self.hs, self.w0 = float(p["sea.Hs"]) / lam, w0_full * math.sqrt(lam)
        else:
            self.hs, self.w0 = float(p["sea.Hs"]), w0_full
        self.beta = float(p["sea.dir"])
        self._cb, self._sb = math.cos(self.beta), math.sin(self.beta)
        self.wave_mode = int(p["wave.mode"])
        self.drift_on = bool(p["drift.enable"]) and self.hs > 0
        self.drift_slow = bool(p["drift.slow"])
        if p["wave.band_hi"] <= p["wave.band_lo"]:
            raise ParameterError("'wave.band_hi' must be > 'wave.band_lo'")
        self.harm = None
        if (self.wave_mode == 1 or self.drift_on) and self.hs > 0:
            self.harm = HarmonicWaves(self.hs, self.w0, p["sea.gamma"], p["wave.n_comp"], p["wave.band_lo"],
                                      p["wave.band_hi"], self.seed)
        self.rao = (float(p["rao.x"]), float(p["rao.y"]), float(p["rao.psi"]))
        self.hull = (float(p["rao.length"]), float(p["rao.beam"]))  # m, eqs. (W3a)-(W3b)
        check_hull(*self.hull)
        self._point_body = self.hull == (0.0, 0.0)
        L = float(p["L"])
        m0_drift = 0.0  # m^2, elevation variance weighted by the drift transfer (W6), or plain m0
        if self.harm is not None:
            m0_drift = (float(np.sum(self.harm.a**2 * drift_transfer(self.harm.k, float(p["drift.draft"])))) / 2.0
                        if p["drift.frequency_dependent"] else self.harm.m0)
        f0 = float(p["rho"]) * G * m0_drift  # N/m, eqs. (W5)-(W6)
        self._drift = (float(p["drift.cx"]) * L * f0, float(p["drift.cy"]) * L * f0, float(p["drift.cn"]) * L * L * f0)
        self.wind = Wind(p, self.seed)  # wind.py, (V1)-(V4); inactive at wind.speed = 0
        self.ramp = float(p["env.ramp"])  # s, (P5)
        self.lin = None
        if self.wave_mode == 2:
            ks = ("n", "e", "psi")
            self.lin = LinearWaveModel([p[f"wf_lin.omega0.{k}"] for k in ks], [p[f"wf_lin.lambda.{k}"] for k in ks],
                                       [p[f"wf_lin.sigma.{k}"] for k in ks], self.dt, self.seed)

        # bias (3), earth frame; knots on the grid, random-walk increments sqrt(q dt) z
        self.bias_on = bool(p["bias.enable"])
        self._bsd = [math.sqrt(float(p[f"bias.q.{k}"]) * self.dt) for k in ("n", "e", "psi")]
        self._bnoise = _rng.KeyedNormal(self.seed, _rng.STREAM_BIAS, 3)
        self.b_knot = [float(p[f"bias.b0.{k}"]) for k in ("n", "e", "psi")] if self.bias_on else [0.0, 0.0, 0.0]

        # state
        self.t = 0.0  # s, canonical time
        self.j = 0  # grid index with j dt <= t < (j+1) dt
        self.x = [float(p["eta0.n"]), float(p["eta0.e"]), float(p["eta0.psi"]),
                  float(p["nu0.u"]), float(p["nu0.v"]), float(p["nu0.r"])]
        wf0 = self._wf_at([0.0], [self.x[2]], self.lin.x if self.lin else None, None, 0)[0]
        eta0 = self._eta_total(self.x, wf0)
        self.pos = Sensor(p["pos.rate"], p["pos.std"], 2, self.seed, _rng.STREAM_POS, eta0[:2])
        self.head = Sensor(p["head.rate"], p["head.std"], 1, self.seed, _rng.STREAM_HEAD, [eta0[2]])
        self._out = self._outputs(0.0, self.x, wf0, self.harm_sums([0.0])[:, 0].tolist() if self.harm else None,
                                  self.b_knot, (0.0, 0.0, 0.0),
                                  self.wind.pressure([0.0])[0] if self.wind.active else None)
        self.jit = bool(jit) and self.jit_covers() and _jit_enabled()
        if self.jit:
            self._jit_setup()
            self._jit_state_views()

    # ------------------------------------------------------------ compiled path (kernels.py)
    def jit_covers(self) -> bool:
        """Whether the compiled step covers this configuration (kernels.py module doc)."""
        return self.wave_mode in (0, 1) and not self.bias_on and not self.wind.active

    def _jit_setup(self) -> None:
        """The kernel's arrays from the state just built (constants, state, tables, work)."""
        K = _k
        par = np.zeros(K.P_LEN)
        par[K.P_DT], par[K.P_RP], par[K.P_RH] = self.dt, self.pos.rate, self.head.rate
        par[K.P_SDP], par[K.P_SDH] = self.pos.std, self.head.std
        par[K.P_MI:K.P_MI + 9] = self._mi
        par[K.P_D:K.P_D + 9] = self._d
        par[K.P_NL:K.P_NL + 8] = self._nl
        par[K.P_NONLIN], par[K.P_DRIFT], par[K.P_SLOW] = self.nonlinear, self.drift_on, self.drift_slow
        par[K.P_HARM], par[K.P_MODE], par[K.P_POINT] = self.harm is not None, self.wave_mode, self._point_body
        par[K.P_CB], par[K.P_SB] = self._cb, self._sb
        par[K.P_KX:K.P_KN + 1] = self._drift
        par[K.P_A2] = self.harm.a2_mean if self.harm is not None else 1.0
        par[K.P_RX:K.P_RPSI + 1] = self.rao
        par[K.P_RAMP] = self.ramp
        thr = self.thr
        par[K.P_TF], par[K.P_SLEW], par[K.P_FMODE] = thr.T_f, thr.slew, thr.fail_mode
        par[K.P_BLOCK] = _rng.BLOCK
        n_thr = self.n_thr
        tp = np.zeros((K.T_ROWS, n_thr))
        tp[K.T_X], tp[K.T_Y], tp[K.T_FM], tp[K.T_AZ], tp[K.T_A0] = thr.x, thr.y, thr.f_max, thr.azimuth, thr.alpha0
        hw = self.harm
        rows = 2
        if hw is not None:
            waves = np.ascontiguousarray(np.vstack((hw.w, hw.phi, hw.a, hw.ak)))
            if not self._point_body:
                hi = hw.hull_interpolant(*self.hull)
                par[K.P_SPACING], par[K.P_INVSP], par[K.P_INVHALF] = hi.spacing, hi.inv_spacing, hi.inv_half
                rows = 2 * hi.n1
        else:
            waves = np.zeros((4, 1))
        n = waves.shape[1]
        st = np.zeros(K.S_F + 2 * n_thr)
        st[K.S_T], st[K.S_J] = self.t, self.j
        st[K.S_X:K.S_X + 6] = self.x
        st[K.S_PNEXT], st[K.S_PCNT], st[K.S_PVAL:K.S_PVAL + 2] = self.pos.next_k, self.pos.count, self.pos.value
        st[K.S_HNEXT], st[K.S_HCNT], st[K.S_HVAL] = self.head.next_k, self.head.count, self.head.value[0]
        st[K.S_ZT], st[K.S_ZROT] = math.nan, 0.0  # no phasors held yet
        st[K.S_F:K.S_F + n_thr] = thr.f
        st[K.S_F + n_thr:] = thr.alpha
        iw = np.zeros(K.I_IW, dtype=np.int64)
        iw[K.I_PBLK] = iw[K.I_HBLK] = -1
        q = 2 * JIT_NODES + 1
        self._jit_pack({
            "par": par, "thr": tp, "waves": waves, "st": st, "st2": st.copy(), "inp": np.zeros(K.I_LEN),
            "out": np.zeros(len(OUTPUT_NAMES)), "zc": np.zeros(2 * n), "zn": np.zeros(2 * n),
            "mc": np.zeros((JIT_SUM_SLOTS, 3 * q + 1, 2 * n)), "wk": np.zeros((K.W_ROWS, q)),
            "hullK": np.zeros((HULL_WINDOWS, rows, n)),  # windows of HullInterpolant.coefficients
            "noise_p": np.zeros((_rng.BLOCK, 2)), "noise_h": np.zeros((_rng.BLOCK, 1)),
            "iw": iw, "mk": np.zeros((JIT_SUM_SLOTS, q + 1), dtype=np.int64),
            "hullm": np.full((HULL_WINDOWS, 2), -1, dtype=np.int64),  # their (m, q); q = -1: empty slot
        })
        self._jhull_next = 0  # the hull window replaced next when the table is full

    def _jit_pack(self, arrays: dict) -> None:
        """Lay the kernel's arrays (``arrays``: section name -> array, _J_FLOAT and _J_INT) out in
        the pool, one float64 and one int64 array (kernels.py plant_step), and make the views."""
        K = _k
        fsize = sum(arrays[k].size for k in _J_FLOAT)
        fp = np.empty(fsize)
        ip = np.zeros(K.HEADER + sum(arrays[k].size for k in _J_INT), dtype=np.int64)
        fo, io = 0, K.HEADER
        for k, name in enumerate(_J_FLOAT + _J_INT):
            a = arrays[name]
            o = fo if k < K.N_F else io
            ip[4 * k:4 * k + 4] = (o, *a.shape, *(1,) * (3 - a.ndim))
            if k < K.N_F:
                fp[o:o + a.size] = a.ravel()
                fo += a.size
            else:
                ip[o:o + a.size] = a.ravel()
                io += a.size
        self._jfp, self._jip = fp, ip
        self._jit_views()

    def _jit_views(self) -> None:
        """The model's views of the pool's sections (attributes _j<section>); made again after
        a copy or an unpickling (__setstate__), since a copied view is no longer a view."""
        fp, ip = self._jfp, self._jip
        for k, name in enumerate(_J_FLOAT + _J_INT):
            o, a, b, c = ip[4 * k:4 * k + 4].tolist()
            src = fp if k < _k.N_F else ip
            shape = (a, b, c)[:_J_NDIM[name]]
            setattr(self, "_j" + name, src[o:o + a * b * c].reshape(shape))
        self._jin_at = 8 * int(ip[4 * _k.F_INP])  # byte offset of the inputs in fp (struct.pack_into)

    def _jit_state_views(self) -> None:
        """From here on t, j, x, the sensors' next_k, count and value and the thrusters' f and
        alpha are read from (and written to) the kernel's state array: the classes below, the
        same values and types as the interpreted path's attributes, made when they are read."""
        for name in ("t", "j", "x"):
            del self.__dict__[name]
        self.__class__ = CompiledVesselPlant
        for sensor, at, width in ((self.pos, _k.S_PNEXT, 2), (self.head, _k.S_HNEXT, 1)):
            for name in ("next_k", "count", "value"):
                del sensor.__dict__[name]
            sensor.__class__ = _SensorState
            sensor._plant, sensor._at, sensor._width = self, at, width
        for name in ("f", "alpha"):
            del self.thr.__dict__[name]
        self.thr.__class__ = _ThrusterState
        self.thr._plant = self

    def _jit_arrays(self) -> dict:
        return {name: getattr(self, "_j" + name) for name in _J_FLOAT + _J_INT}

    def __getstate__(self):
        """The state without the views of the pool (deepcopy and pickle: the FMU state)."""
        d = self.__dict__
        if "_jfp" not in d:
            return d
        return {k: v for k, v in d.items() if k not in _J_VIEWS}

    def __setstate__(self, d):
        self.__dict__.update(d)
        if "_jfp" in d:
            self._jit_views()

    def _jit_alloc(self, nodes: int) -> None:
        """Work arrays for up to ``nodes`` nodes per step; the sum-matrix table emptied."""
        q = 2 * nodes + 1
        n = self._jwaves.shape[1]
        self._jit_pack({**self._jit_arrays(), "wk": np.zeros((_k.W_ROWS, q)),
                        "mc": np.zeros((JIT_SUM_SLOTS, 3 * q + 1, 2 * n)),
                        "mk": np.zeros((JIT_SUM_SLOTS, q + 1), dtype=np.int64)})

    def _jit_supply(self, status: int, h, args, windows: int) -> None:
        """What the kernel asked for (kernels.py statuses), or the step's error. ``windows``: how
        many hull windows this step has been given before (the table grows rather than evict one
        that the same step needs)."""
        K, iw = _k, self._jiw
        req = int(iw[K.I_REQ])
        if status == K.NEED_SUMS:
            key = tuple(int(v) for v in self._jwk[K.W_KEY, :req])
            M, rot, q = self.harm.sum_matrix(key)
            slot = int(iw[K.I_NEXT_SUM])
            self._jmc[slot, :3 * q] = M
            self._jmc[slot, 3 * q] = rot.view(np.float64)
            self._jmk[slot, 0] = q
            self._jmk[slot, 1:q + 1] = key
            iw[K.I_NEXT_SUM] = (slot + 1) % JIT_SUM_SLOTS
        elif status == K.NEED_WINDOW:
            Kc, q = self.harm.hull_interpolant(*self.hull).coefficients(req)
            slots = self._jhullm.shape[0]
            free = np.flatnonzero(self._jhullm[:, 1] < 0)
            if free.size:
                slot = int(free[0])
            elif windows >= slots:  # every window held may be needed by this step
                self._jit_pack({**self._jit_arrays(),
                                "hullK": np.concatenate((self._jhullK, np.zeros_like(self._jhullK))),
                                "hullm": np.concatenate((self._jhullm, np.full_like(self._jhullm, -1)))})
                slot = slots
            else:  # first in, first out
                slot = self._jhull_next % slots
                self._jhull_next = slot + 1
            self._jhullK[slot, :2 * (q + 1)] = Kc
            self._jhullm[slot] = (req, q)
        elif status in (K.NEED_POS_NOISE, K.NEED_HEAD_NOISE):
            sensor, which = (self.pos, K.I_PBLK) if status == K.NEED_POS_NOISE else (self.head, K.I_HBLK)
            b0, b1 = req // _rng.BLOCK, int(iw[K.I_REQ_LAST]) // _rng.BLOCK
            rows = np.concatenate([sensor.noise.block(b) for b in range(b0, b1 + 1)])
            name = "noise_p" if status == K.NEED_POS_NOISE else "noise_h"
            held = getattr(self, "_j" + name)
            if held.shape == rows.shape:
                held[...] = rows
            else:
                self._jit_pack({**self._jit_arrays(), name: rows})
            self._jiw[which] = b0
        elif status == K.GROW:
            self._jit_alloc(2 * ((self._jwk.shape[1] - 1) // 2))
        elif status == K.BAD_INPUT:
            self._check_inputs(h, *args)
            raise InputError("non-finite input (sum overflows): inputs must be finite")
        elif status == K.NON_FINITE:
            raise FloatingPointError(f"state became non-finite at t = {self._jst[_k.S_T] + h:g} s: "
                                     f"{self._jst2[_k.S_X:_k.S_X + 6].tolist()}")
        else:
            raise RuntimeError(f"plant kernel: unknown status {status}")

    def _step_jit(self, h, thrust_cmd, alpha_cmd, failed, pos_dropout, head_dropout, pos_offset, current_speed,
                  current_dir) -> list:
        """VesselPlant.step by kernels.plant_step (same inputs, outputs and errors)."""
        L = _k.L_THR
        if len(thrust_cmd) != L or len(alpha_cmd) != L or len(failed) != L:  # to L entries (the extra ignored)
            pad = (0.0,) * L
            thrust_cmd, alpha_cmd, failed = (*thrust_cmd, *pad)[:L], (*alpha_cmd, *pad)[:L], (*failed, *pad)[:L]
        try:
            _PACK_INP(self._jfp, self._jin_at, *thrust_cmd, *alpha_cmd, *failed, pos_dropout, head_dropout,
                      pos_offset[0], pos_offset[1], current_speed, current_dir, h)
        except (TypeError, ValueError, struct.error):
            self._check_inputs(h, thrust_cmd, alpha_cmd, failed, pos_offset, current_speed, current_dir)
            raise
        status = _plant_step(self._jfp, self._jip)
        if status:
            self._run_jit(status, h, (thrust_cmd, alpha_cmd, failed, pos_offset, current_speed, current_dir))
        out = self._jout.tolist()  # the state stays in the pool (CompiledVesselPlant)
        out[3], out[4] = int(out[3]), int(out[4])
        self._out = out
        return out

    def _run_jit(self, status: int, h, args, flat: bool = False) -> None:
        """After the kernel returned ``status`` (not OK): supply what it asks for and call it
        again, until it succeeds. ``args``: the inputs as _check_inputs takes them, or (``flat``)
        the FMU's input list, split only if the kernel refuses it."""
        windows = 0
        while status:
            if status == _k.BAD_INPUT and flat:
                tc, ac, fl, _, _, off, cs, cd = _split_inputs(args)
                args = (tc, ac, fl, off, cs, cd)
            self._jit_supply(status, h, args, windows)
            windows += status == _k.NEED_WINDOW
            status = _plant_step(self._jfp, self._jip)  # a grown table is a new pool

    def step_inputs(self, h: float, inputs) -> list:
        """step() on the FMU's input list (fmu.py: thrust_cmd, alpha_cmd and thruster_failed with
        MAX_THRUSTERS entries each, pos.dropout, head.dropout, pos.offset.n, pos.offset.e,
        current.speed, current.dir): the compiled path packs it as it is."""
        if not self.jit:
            return self._step_interp(h, *_split_inputs(inputs))
        fp = self._jfp
        try:
            _PACK_INP(fp, self._jin_at, *inputs, h)
        except (TypeError, ValueError, struct.error):
            tc, ac, fl, _, _, off, cs, cd = _split_inputs(inputs)
            self._check_inputs(h, tc, ac, fl, off, cs, cd)
            raise
        status = _plant_step(fp, self._jip)
        if status:
            self._run_jit(status, h, inputs, True)
        out = self._jout.tolist()  # as in _step_jit
        out[3], out[4] = int(out[3]), int(out[4])
        self._out = out
        return out

    # ------------------------------------------------------------ helpers
    def harm_sums(self, times):
        return self.harm.sums(times)

    def _wf_at(self, times, psis, lin_x0, lin_knots, j0, S=None, sth=None):
        """eta_WF (n, e, psi) at node times, with psi_LF at each node for the RAO rotation
        (S: precomputed harmonic sums at those times, used by the point body only; sth:
        sin theta_i at those times, used by the finite hull only)."""
        out = []
        if self.wave_mode == 1 and self.harm is not None:
            rx, ry, rp = self.rao
            hw = self.harm
            cb, sb = self._cb, self._sb
            cos, sin = math.cos, math.sin
            if self._point_body:  # eq. (W3)
                if S is None:
                    S = hw.sums(times).tolist()
                motion = zip(S[1], S[2])
            else:  # eqs. (W3a), (W3b): every component weighted at each node's beta_r
                hull_at = hw.hull_interpolant(*self.hull).at
                motion = hw.node_sin_theta(times) if sth is None else sth
            for psi, mo in zip(psis, motion):
                c, s = cos(psi), sin(psi)
                cbr, sbr = cb * c + sb * s, sb * c - cb * s  # cos, sin beta_r, beta_r = beta - psi
                d, sl = mo if self._point_body else hull_at(cbr, sbr, mo)
                xw, yw = rx * cbr * d, ry * sbr * d
                out.append((c * xw - s * yw, s * xw + c * yw, rp * 2.0 * sbr * cbr * sl))
        elif self.wave_mode == 2:
            for t in times:
                out.append(self._lin_interp(t, lin_x0, lin_knots, j0))
        else:
            out = [(0.0, 0.0, 0.0)] * len(times)
        return out

    def _lin_interp(self, t, x0, knots, j0):
        """Linear wave output at t from knots j0, j0+1, ... (knots[0] = x0)."""
        dt = self.dt
        if knots is None:
            knots = [x0]
        q = t / dt - j0
        jj = int(math.floor(q + 1e-9))
        w = q - jj
        if jj >= len(knots) - 1 or w <= 1e-9:
            jj = min(max(jj, 0), len(knots) - 1)
            k = knots[jj]
            return (k[1], k[3], k[5])
        a, b = knots[jj], knots[jj + 1]
        return tuple((1 - w) * a[i] + w * b[i] for i in (1, 3, 5))

    @staticmethod
    def _eta_total(x, wf):
        return [x[0] + wf[0], x[1] + wf[1], wrap_angle(x[2] + wf[2])]

    def _tau_env(self, psi, F0fac, b):
        """Drift (W5) + R(psi)^T b (N, N, N.m) in {b} at heading psi (the wind (V3) is added by _outputs)."""
        c, s = math.cos(psi), math.sin(psi)
        X = c * b[0] + s * b[1]
        Y = -s * b[0] + c * b[1]
        N = b[2]
        if self.drift_on:
            cbr = self._cb * c + self._sb * s
            sbr = self._sb * c - self._cb * s
            kx, ky, kn = self._drift
            X += kx * F0fac * cbr
            Y += ky * F0fac * sbr
            N -= kn * F0fac * 2.0 * sbr * cbr
        return X, Y, N

    def _outputs(self, t, x, wf, sums, b, tau, wind_u2=None):
        eta = self._eta_total(x, wf)
        F0fac = 1.0
        if self.drift_on and self.drift_slow and sums is not None:
            F0fac = (sums[0] ** 2 + sums[1] ** 2) / self.harm.a2_mean
        te = self._tau_env(x[2], F0fac, b)
        if wind_u2 is not None:  # the wind force joins the environmental load (V3)
            w = self.wind.force(wind_u2, math.cos(x[2]), math.sin(x[2]))
            te = (float(te[0] + w[0]), float(te[1] + w[1]), float(te[2] + w[2]))
        thr = self.thr
        pad = [0.0] * (MAX_THRUSTERS - thr.n)
        pv, hv = self.pos.value, self.head.value
        # every entry is a Python float already (the inputs are made floats in step), the counts ints
        return [pv[0], pv[1], hv[0], int(self.pos.count), int(self.head.count), eta[0], eta[1], eta[2],
                x[0], x[1], wrap_angle(x[2]), wf[0], wf[1], wf[2], x[3], x[4], x[5], *thr.f, *pad,
                *thr.alpha, *pad, tau[0], tau[1], tau[2], te[0], te[1], te[2], b[0], b[1], b[2],
                float(sums[0]) if sums is not None else 0.0]  # alpha wrapped at commit

    def outputs(self) -> list:
        """Output values (OUTPUT_NAMES order) after the last step."""
        return list(self._out)

    def output_dict(self) -> dict:
        return dict(zip(OUTPUT_NAMES, self._out))

    # ------------------------------------------------------------ step
    def _plan_nodes(self, t0: float, T: float):
        """The integration nodes of the step [t0, T] (see the module doc): the grid points
        j dt, the sensor instants k / f_s and T, merged when closer than EPS_T (the grid, then
        the sensor value of the time is used). Returns (nodes, j, times): nodes as
        (t, grid index or -1, position sample k or 0, heading sample k or 0), j the grid
        index at T, and the RK4 stage times [t0, mid_1, node_1, mid_2, node_2, ...]."""
        dt = self.dt
        j, kp, kh = self.j, self.pos.next_k, self.head.next_k
        rp, rh = self.pos.rate, self.head.rate
        nodes = []
        while True:
            g = (j + 1) * dt
            tp = kp / rp
            th = kh / rh
            tn = min(g, tp, th, T)
            gh, ph, hh, end = g - tn <= EPS_T, tp - tn <= EPS_T, th - tn <= EPS_T, T - tn <= EPS_T
            tn = g if gh else (tp if ph else (th if hh else T))
            nodes.append((tn, j + 1 if gh else -1, kp if ph else 0, kh if hh else 0))
            if gh:
                j += 1
            if ph:
                kp += 1
            if hh:
                kh += 1
            if end:
                break
        times = [t0]
        prev = t0
        for nd in nodes:
            times.append(0.5 * (prev + nd[0]))
            times.append(nd[0])
            prev = nd[0]
        return nodes, j, times

    def _sample_sensors(self, nodes, node_states, sums, lin_knots, j0, pos_dropout, head_dropout, pos_offset,
                        z_end=None):
        """Position and heading samples at their nodes (eta = eta_LF + eta_WF at the node,
        plus keyed Gaussian noise; a dropout keeps the last value and count). Pure: returns
        (eta_WF at the last node, (pos value, count, next k), (head value, count, next k)).
        z_end: the phasors exp(i theta_i) at the last node (HarmonicWaves.step_sums)."""
        m = len(nodes)
        if m == 1:  # one node (h = dt): the same lists as below, without building them by comprehension
            nd = nodes[0]
            sample_idx = [0] if nd[2] or nd[3] else []
            need, n_times, n_psis = [0], [nd[0]], [node_states[0][2]]
        else:
            sample_idx = [q for q in range(m) if nodes[q][2] or nodes[q][3]]
            need = sample_idx if sample_idx and sample_idx[-1] == m - 1 else sample_idx + [m - 1]  # each node once
            n_times, n_psis = [nodes[q][0] for q in need], [node_states[q][2] for q in need]
        wfs = self._wf_at(n_times, n_psis, self.lin.x if self.lin else None, lin_knots, j0,
                          [[row[2 * q + 2] for q in need] for row in sums]
                          if sums is not None and self._point_body else None,  # the hull needs each component
                          [z_end.imag] if z_end is not None and need == [m - 1] else None)
        wf_nodes = dict(zip(need, wfs))
        pos, head = self.pos, self.head
        pos_val, pos_cnt, pos_next = list(pos.value), pos.count, pos.next_k
        head_val, head_cnt, head_next = list(head.value), head.count, head.next_k
        for q in sample_idx:
            _, _, kpos, khead = nodes[q]
            eta = self._eta_total(node_states[q], wf_nodes[q])
            if kpos:
                pos_next = kpos + 1
                if not pos_dropout:
                    z = pos.noise.row(kpos)
                    sd = pos.std
                    pos_val = [eta[0] + sd * z[0] + pos_offset[0], eta[1] + sd * z[1] + pos_offset[1]]
                    pos_cnt += 1
            if khead:
                head_next = khead + 1
                if not head_dropout:
                    z = head.noise.row(khead)
                    head_val = [wrap_angle(eta[2] + head.std * z[0])]
                    head_cnt += 1
        return wf_nodes[m - 1], (pos_val, pos_cnt, pos_next), (head_val, head_cnt, head_next)

    def _bias_knots(self, j0: int, jmax: int, times):
        """Bias (3) knots j0..jmax (random walk, increments sqrt(q dt) z of the keyed
        stream) and its piecewise-linear values at the stage times. Pure."""
        dt, bsd = self.dt, self._bsd
        bk = [list(self.b_knot)]
        for jj in range(j0, jmax):
            z = self._bnoise.row(jj)
            prevk = bk[-1]
            bk.append([prevk[0] + bsd[0] * z[0], prevk[1] + bsd[1] * z[1], prevk[2] + bsd[2] * z[2]])
        BB = []
        for t in times:
            q = t / dt - j0
            jj = min(max(int(math.floor(q + 1e-9)), 0), len(bk) - 2)
            w = min(max(q - jj, 0.0), 1.0)
            a, b_ = bk[jj], bk[jj + 1]
            BB.append((a[0] + w * (b_[0] - a[0]), a[1] + w * (b_[1] - a[1]), a[2] + w * (b_[2] - a[2])))
        return bk, BB

    def _check_inputs(self, h, thrust_cmd, alpha_cmd, failed, pos_offset, current_speed, current_dir):
        """The thruster inputs padded to n_thrusters; InputError naming any bad input."""
        n_thr = self.n_thr
        tc_ = list(thrust_cmd) + [0.0] * (n_thr - len(thrust_cmd))
        ac_ = list(alpha_cmd) + [0.0] * (n_thr - len(alpha_cmd))
        fl_ = list(failed) + [False] * (n_thr - len(failed))
        # one finiteness check for all real inputs; name the culprit only on failure
        if not math.isfinite(sum(tc_[:n_thr]) + sum(ac_[:n_thr]) + current_speed + current_dir
                             + pos_offset[0] + pos_offset[1]):
            named = [(f"thrust_cmd[{i+1}]", tc_[i]) for i in range(n_thr)] + \
                    [(f"alpha_cmd[{i+1}]", ac_[i]) for i in range(n_thr)] + \
                    [("current.speed", current_speed), ("current.dir", current_dir),
                     ("pos.offset.n", pos_offset[0]), ("pos.offset.e", pos_offset[1])]
            bad = [f"'{nm}' = {v!r}" for nm, v in named if not math.isfinite(v)]
            raise InputError(f"non-finite input {', '.join(bad) or '(sum overflows)'}: inputs must be finite")
        if current_speed < 0:
            raise InputError(f"'current.speed' = {current_speed!r} m/s: must be >= 0")
        if not (h > 0) or not math.isfinite(h):
            raise InputError(f"communication step h = {h!r} s must be finite and > 0")
        return tc_, ac_, fl_

    def step(self, h: float, thrust_cmd=(), alpha_cmd=(), failed=(), pos_dropout=False, head_dropout=False,
             pos_offset=(0.0, 0.0), current_speed=0.0, current_dir=0.0) -> list:
        """Advance from self.t to self.t + h (s) with inputs held; returns outputs."""
        if self.jit:
            return self._step_jit(h, thrust_cmd, alpha_cmd, failed, pos_dropout, head_dropout, pos_offset,
                                  current_speed, current_dir)
        return self._step_interp(h, thrust_cmd, alpha_cmd, failed, pos_dropout, head_dropout, pos_offset,
                                 current_speed, current_dir)

    def _step_interp(self, h, thrust_cmd, alpha_cmd, failed, pos_dropout, head_dropout, pos_offset, current_speed,
                     current_dir) -> list:
        """The interpreted step (the reference)."""
        tc_, ac_, fl_ = self._check_inputs(h, thrust_cmd, alpha_cmd, failed, pos_offset, current_speed, current_dir)
        pos_offset = (float(pos_offset[0]), float(pos_offset[1]))  # so that every output is a Python float
        dt = self.dt
        t0 = self.t
        T = t0 + h
        # ---- nodes: grid points, sensor instants, end of step
        nodes, j, times = self._plan_nodes(t0, T)
        m = len(nodes)
        # ---- time-dependent forcing at all stage times (vectorized)
        plan = self.thr.plan(tc_, ac_, fl_)
        TX, TY, TN, f_end, a_end = self.thr.evaluate(plan, [t - t0 for t in times])
        sums = None
        if self.harm is not None:  # 3 rows of plain floats; the phasors at the end, committed below
            sums, z_end, z_rot = self.harm.step_sums(times)
        QW = self.wind.pressure(times) if self.wind.active else None  # U(t)^2 at the stage times, (V2)
        if self.drift_on:
            if self.drift_slow:
                ia2 = 1.0 / self.harm.a2_mean
                F0 = [(z * z + d * d) * ia2 for z, d in zip(sums[0], sums[1])]
            else:
                F0 = [1.0] * len(times)
            kx, ky, kn = self._drift
        if self.ramp > 0.0 and t0 < self.ramp:  # (P5): environment ramped in over env.ramp s
            rf = [min(1.0, t / self.ramp) for t in times]
            if QW is not None:
                QW = [q * f for q, f in zip(QW, rf)]
            if self.drift_on:
                F0 = [q * f for q, f in zip(F0, rf)]
            current_speed *= rf[0]
        # bias knots over the step and values at the stage times (piecewise linear)
        j0 = self.j
        jmax = int(math.floor(T / dt + 1e-9)) + 1
        if self.bias_on:
            bk, BB = self._bias_knots(j0, jmax, times)
        # linear wave knots over the step
        lin_knots = None
        if self.lin is not None:
            lin_knots = [list(self.lin.x)]
            for jj in range(j0, jmax):
                lin_knots.append(self.lin.advance(jj, lin_knots[-1]))

        # ---- RK4 over the nodes (plain floats)
        mi11, mi12, mi13, mi21, mi22, mi23, mi31, mi32, mi33 = self._mi
        d11, d12, d13, d21, d22, d23, d31, d32, d33 = self._d
        mrb, xg, a11, a22, a23, xuu, yvv, nrr = self._nl
        nonlin = self.nonlinear
        Vc = float(current_speed)
        ccd, scd = math.cos(current_dir), math.sin(current_dir)
        cb, sb = self._cb, self._sb
        bias_on, drift_on = self.bias_on, self.drift_on
        fabs, cos, sin = abs, math.cos, math.sin
        if drift_on:  # the state-independent factors of the drift (W5) at each stage time
            KXF = [kx * f for f in F0]
            KYF = [ky * f for f in F0]
            KNF = [kn * f * 2.0 for f in F0]
        wind_force = self.wind.force

        def deriv(psi, u, v, r, i):
            c = cos(psi)
            s = sin(psi)
            X, Y, N = TX[i], TY[i], TN[i]
            if QW is not None:  # wind force (V3)
                wx, wy, wn = wind_force(QW[i], c, s)
                X += wx
                Y += wy
                N += wn
            if bias_on:
                bn, be, bp = BB[i]
                X += c * bn + s * be
                Y += -s * bn + c * be
                N += bp
            if drift_on:
                cbr = cb * c + sb * s
                sbr = sb * c - cb * s
                X += KXF[i] * cbr
                Y += KYF[i] * sbr
                N -= KNF[i] * sbr * cbr
            if Vc != 0.0:
                uc = Vc * (ccd * c + scd * s)
                vc = Vc * (scd * c - ccd * s)
                ur = u - uc
                vr = v - vc
            else:
                uc = vc = 0.0
                ur, vr = u, v
            fx = X - (d11 * ur + d12 * vr + d13 * r)
            fy = Y - (d21 * ur + d22 * vr + d23 * r)
            fz = N - (d31 * ur + d32 * vr + d33 * r)
            if nonlin:
                cr = a22 * vr + a23 * r
                fx -= xuu * fabs(ur) * ur - mrb * r * (vr + xg * r) - cr * r
                fy -= yvv * fabs(vr) * vr + (mrb + a11) * r * ur
                fz -= nrr * fabs(r) * r + mrb * xg * r * ur + cr * ur - a11 * ur * vr
            du = mi11 * fx + mi12 * fy + mi13 * fz
            dv = mi21 * fx + mi22 * fy + mi23 * fz
            dr = mi31 * fx + mi32 * fy + mi33 * fz
            if nonlin:
                du += r * vc
                dv -= r * uc
            return c * u - s * v, s * u + c * v, r, du, dv, dr

        n_, e_, p_, u_, v_, r_ = self.x
        tcur = t0
        node_states = []
        for q in range(m):
            tn = nodes[q][0]
            hs = tn - tcur
            i0 = 2 * q
            if hs > 0.0:
                dn1, de1, dp1, du1, dv1, dr1 = deriv(p_, u_, v_, r_, i0)
                h2 = 0.5 * hs
                dn2, de2, dp2, du2, dv2, dr2 = deriv(p_ + h2 * dp1, u_ + h2 * du1, v_ + h2 * dv1, r_ + h2 * dr1,
                                                     i0 + 1)
                dn3, de3, dp3, du3, dv3, dr3 = deriv(p_ + h2 * dp2, u_ + h2 * du2, v_ + h2 * dv2, r_ + h2 * dr2,
                                                     i0 + 1)
                dn4, de4, dp4, du4, dv4, dr4 = deriv(p_ + hs * dp3, u_ + hs * du3, v_ + hs * dv3, r_ + hs * dr3,
                                                     i0 + 2)
                h6 = hs / 6.0
                n_ += h6 * (dn1 + 2.0 * (dn2 + dn3) + dn4)
                e_ += h6 * (de1 + 2.0 * (de2 + de3) + de4)
                p_ += h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4)
                u_ += h6 * (du1 + 2.0 * (du2 + du3) + du4)
                v_ += h6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
                r_ += h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
            tcur = tn
            node_states.append((n_, e_, p_, u_, v_, r_))
        xe = [n_, e_, p_, u_, v_, r_]
        isfin = math.isfinite
        if not (isfin(n_) and isfin(e_) and isfin(p_) and isfin(u_) and isfin(v_) and isfin(r_)):
            raise FloatingPointError(f"state became non-finite at t = {T:g} s: {xe}")

        # ---- sensors at their nodes
        wf_end, (pos_val, pos_cnt, pos_next), (head_val, head_cnt, head_next) = self._sample_sensors(
            nodes, node_states, sums, lin_knots, j0, pos_dropout, head_dropout, pos_offset,
            z_end if sums is not None and not self._point_body else None)

        # ---- commit
        self.x = xe
        self.t = nodes[-1][0]
        self.j = j
        self.thr.f = f_end
        self.thr.alpha = list(map(wrap_angle, a_end))
        if self.bias_on:
            idx = min(max(j - j0, 0), len(bk) - 1)
            self.b_knot = bk[idx]
            b_end = BB[-1]
        else:
            b_end = (0.0, 0.0, 0.0)
        if self.lin is not None:
            self.lin.x = lin_knots[min(max(j - j0, 0), len(lin_knots) - 1)]
            self.lin.j = j
        if sums is not None:
            self.harm.hold_phase(self.t, z_end, z_rot)
        self.pos.value, self.pos.count, self.pos.next_k = pos_val, pos_cnt, pos_next
        self.head.value, self.head.count, self.head.next_k = head_val, head_cnt, head_next
        self._out = self._outputs(self.t, xe, wf_end, [row[-1] for row in sums] if sums is not None else None,
                                  b_end, (TX[-1], TY[-1], TN[-1]), QW[-1] if QW is not None else None)
        return self._out


class CompiledVesselPlant(VesselPlant):
    """A VesselPlant on the compiled path (``VesselPlant.jit``; the class is set at construction):
    t, j and x are the kernel's state array (kernels.py S_T, S_J, S_X), read and written there,
    so that a step does not publish them. The interpreted path keeps plain attributes."""

    @property
    def t(self) -> float:  # s
        return float(self._jst[_k.S_T])

    @t.setter
    def t(self, value):
        self._jst[_k.S_T] = value

    @property
    def j(self) -> int:
        return int(self._jst[_k.S_J])

    @j.setter
    def j(self, value):
        self._jst[_k.S_J] = value

    @property
    def x(self) -> list:  # m, m, rad, m/s, m/s, rad/s
        return self._jst[_k.S_X:_k.S_X + 6].tolist()

    @x.setter
    def x(self, value):
        self._jst[_k.S_X:_k.S_X + 6] = value


class _SensorState(Sensor):
    """A Sensor of a CompiledVesselPlant: next_k, count and value in the kernel's state array
    (from _at: next k, count, then _width values)."""

    @property
    def next_k(self) -> int:
        return int(self._plant._jst[self._at])

    @next_k.setter
    def next_k(self, value):
        self._plant._jst[self._at] = value

    @property
    def count(self) -> int:
        return int(self._plant._jst[self._at + 1])

    @count.setter
    def count(self, value):
        self._plant._jst[self._at + 1] = value

    @property
    def value(self) -> list:
        return self._plant._jst[self._at + 2:self._at + 2 + self._width].tolist()

    @value.setter
    def value(self, v):
        self._plant._jst[self._at + 2:self._at + 2 + self._width] = v


class _ThrusterState(ThrusterBank):
    """The ThrusterBank of a CompiledVesselPlant: f (N) and alpha (rad) in the kernel's state array."""

    @property
    def f(self) -> list:
        return self._plant._jst[_k.S_F:_k.S_F + self.n].tolist()

    @f.setter
    def f(self, value):
        self._plant._jst[_k.S_F:_k.S_F + self.n] = value

    @property
    def alpha(self) -> list:
        return self._plant._jst[_k.S_F + self.n:_k.S_F + 2 * self.n].tolist()

    @alpha.setter
    def alpha(self, value):
        self._plant._jst[_k.S_F + self.n:_k.S_F + 2 * self.n] = value
