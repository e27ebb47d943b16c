"""One plant step (``VesselPlant.step``), the plant's only implementation of its equations, as one
kernel (fmus/common/jit.py: compiled by numba where it is available, else the same source as
plain Python): node planning, thrusters (T1)-(T3), harmonic wave sums (W1), (W3), drift (W5),
wind (V1)-(V4), bias (3), the linear wave model (4), the RK4 over the nodes of (P1)-(P5), the
sensor samples and the outputs (model.py module doc gives the equations).

What the kernel does not compute it asks for: the harmonic sum matrix of a new offset
pattern, a finite-hull window or a block of keyed noise is made by numpy in model.py and
waves.py (tables computed once and reused), put into the kernel's tables by the model, and the
step is repeated. A step writes the state (:data:`STATE`) only once it has succeeded, so a
step that fails or asks for something leaves the model as it was.

Data (records, fmus/common/jit.py): the constants :data:`PARAMS` (with the thrusters' and the
wind's records nested), the state :data:`STATE`, the work tables of one step (stage times
:data:`STAGE`, nodes :data:`NODE`, grid knots :data:`KNOT`), and the tables whose size depends
on the parameters in two pools, one float64 (``fp``) and one int64 (``ip``), laid out by
:data:`LAYOUT` (a section per table: offset and shape): so that a call unboxes a few arrays,
not twenty (numba's dispatch costs per array).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.geometry import wrap_angle
from ..common.jit import helper, njit
from ..common.vessel import MAX_THRUSTERS
from .thrusters import PLAN, THRUSTERS, thrusters_at
from .waves import PHASE_REANCHOR, hull_sum, lin_step
from .wind import WIND, wind_force, wind_speed

EPS_T = 1e-9  # s, nodes closer than this are one node (model.py)

# ---- status of plant_step (the step's result, or what the model must supply before repeating it)
OK = 0
BAD_INPUT = 1  # a non-finite input, a negative current speed or a bad h: the model's _check_inputs names it
NON_FINITE = 2  # the state became non-finite (FloatingPointError)
GROW = 3  # more nodes than the work tables hold
NEED_SUMS = 4  # the sum matrix of the offset pattern in stages[:st.request].key is not in the table
NEED_WINDOW = 5  # the finite-hull window st.request is not in the table
NEED_POS_NOISE = 6  # the position noise rows st.request .. st.request_last (sample numbers)
NEED_HEAD_NOISE = 7  # the heading noise rows st.request .. st.request_last
NEED_BIAS_NOISE = 8  # the bias increments of grid steps st.request .. st.request_last
NEED_WAVE_NOISE = 9  # the linear wave model's increments of grid steps st.request .. st.request_last

#: the plant's constants (model.py VesselPlant builds them from its parameters)
PARAMS = np.dtype([
    ("dt", "f8"),  # s: internal RK4 step
    ("pos_rate", "f8"), ("head_rate", "f8"),  # Hz: sensor rates
    ("pos_std", "f8"), ("head_std", "f8"),  # m, rad: sensor noise
    ("Minv", "f8", (3, 3)),  # 1/kg, ...: M^-1 of the truth model (k_M M)
    ("D", "f8", (3, 3)),  # kg/s, ...: D of the truth model (k_D D)
    ("nonlinear", "?"),  # (P1) with C_RB, C_A, D_nl; else (P1')
    ("m_rb", "f8"),  # kg: k_M m
    ("x_g", "f8"),  # m
    ("a11", "f8"), ("a22", "f8"),  # kg: added mass M_A[1,1], M_A[2,2]
    ("a23", "f8"),  # kg.m: symmetric part of M_A[2,3]
    ("X_uu", "f8"), ("Y_vv", "f8"),  # kg/m: cross-flow damping (k_D)
    ("N_rr", "f8"),  # kg.m2
    ("harmonics", "?"),  # a JONSWAP harmonic sum is drawn (wave mode 1, or the drift)
    ("wave_mode", "i8"),  # 0 off, 1 JONSWAP harmonic sum (W1)-(W3), 2 the linear model (4)
    ("point_body", "?"),  # (W3); else the finite hull (W3a)-(W3b)
    ("cos_beta", "f8"), ("sin_beta", "f8"),  # 1: the wave direction beta
    ("rao", "f8", (3,)),  # 1, 1, 1: RAO gains of (W3)
    ("drift", "?"),  # the drift force (W5)
    ("drift_slow", "?"),  # F0 with the slow envelope A(t)^2 / <A^2>; else constant
    ("drift_k", "f8", (3,)),  # N, N, N.m: c_x L F0, c_y L F0, c_n L^2 F0 of (W5)
    ("a2_mean", "f8"),  # m^2: <A^2> of (W5)
    ("ramp", "f8"),  # s: T_r of (P5), 0 none
    ("ramp_wf", "?"),  # (P5) ramps the first-order wave motion eta_WF too
    ("hull_spacing", "f8"), ("hull_inv_spacing", "f8"), ("hull_inv_half", "f8"),  # rad, 1/rad: hull windows
    ("block", "i8"),  # rows per noise block (rng.BLOCK)
    ("bias", "?"),  # the bias (3)
    ("bias_sd", "f8", (3,)),  # N, N, N.m: sqrt(q dt) of its random-walk increments
    ("lin_ad", "f8", (3, 4)),  # 1, s, 1/s, 1: the linear wave model's transition per DOF (a11 a12 a21 a22)
    ("lin_ld", "f8", (3, 3)),  # m, m/s (rad, rad/s): Cholesky factor of its step covariance (l11 l21 l22)
    ("thr", THRUSTERS),  # thrusters (T1)-(T3)
    ("wind", WIND),  # wind (V1)-(V4)
], align=True)

#: the plant's state; written only at the end of a step that succeeded
STATE = np.dtype([
    ("t", "f8"),  # s: time
    ("j", "i8"),  # grid index with j dt <= t < (j + 1) dt
    ("x", "f8", (6,)),  # m, m, rad, m/s, m/s, rad/s: eta_LF = (n, e, psi), nu = (u, v, r)
    ("pos_next", "i8"), ("pos_count", "i8"),  # position sensor: next sample k, samples delivered
    ("pos_value", "f8", (2,)),  # m: held fix (n, e)
    ("head_next", "i8"), ("head_count", "i8"),
    ("head_value", "f8"),  # rad: held heading
    ("thr_f", "f8", (MAX_THRUSTERS,)),  # N: delivered thrust
    ("thr_alpha", "f8", (MAX_THRUSTERS,)),  # rad: delivered angle, wrapped
    ("z_time", "f8"),  # s: time of the held phasors (NaN: none)
    ("z_rot", "i8"),  # rotations of the held phasors since they were exact
    ("b_knot", "f8", (3,)),  # N, N, N.m: the bias (3) at grid knot j, earth frame
    ("lin_x", "f8", (6,)),  # m, m/s (rad, rad/s): the linear wave model's state at knot j, (xi1, xi2) per DOF
    ("request", "i8"), ("request_last", "i8"),  # what a NEED_* status asks for
    ("pos_block", "i8"), ("head_block", "i8"), ("bias_block", "i8"), ("lin_block", "i8"),  # first noise block held, -1 none
    ("next_sum", "i8"),  # the sum-matrix slot replaced next
    ("plan", PLAN),  # work: the thrusters' plan of this step
], align=True)

#: one stage time of the RK4 (the nodes and their midpoints): work of a step
STAGE = np.dtype([
    ("t", "f8"),  # s
    ("s", "f8"),  # s: since the step's start
    ("key", "f8"),  # ps: s rounded to 1e-12 s (the sum matrix's offset pattern)
    ("ex", "f8"),  # 1: exp(-s / T_f)
    ("X", "f8"), ("Y", "f8"), ("N", "f8"),  # N, N, N.m: thrusters (T3)
    ("zeta", "f8"),  # m: sum a cos theta (W1)
    ("disp", "f8"),  # m: sum a sin theta (W3)
    ("slope", "f8"),  # rad: sum a k sin theta (W3)
    ("drift", "f8"),  # 1: F0 / (rho g m0): A(t)^2 / <A^2> (or 1), times the ramp (P5)
    ("wind", "f8"),  # m2/s2: U(t)^2, times the ramp (P5)
    ("bias", "f8", (3,)),  # N, N, N.m: the bias (3), piecewise linear between grid knots
], align=True)

#: one integration node: work of a step
NODE = np.dtype([
    ("t", "f8"),  # s
    ("grid", "i8"),  # grid index of a grid point, else -1
    ("kpos", "i8"), ("khead", "i8"),  # sample number of a position / heading sample here, else 0
    ("x", "f8", (6,)),  # the state at the node (STATE.x)
    ("wf", "f8", (3,)),  # m, m, rad: eta_WF at the node (where needed)
], align=True)

#: one grid knot j0, j0 + 1, ... of a step: work of a step
KNOT = np.dtype([
    ("b", "f8", (3,)),  # N, N, N.m: bias (3)
    ("lin", "f8", (6,)),  # the linear wave model's state (4)
], align=True)

#: where a table lies in its pool, and its shape (padded with 1s)
SECTION = np.dtype([("at", "i8"), ("dims", "i8", (3,))], align=True)
#: the float tables of the pool fp, then the int tables of the pool ip
FLOAT_TABLES = ("inp", "out", "waves", "zc", "zn", "sums", "hull", "noise_pos", "noise_head", "noise_bias",
                "noise_wave", "gusts")
INT_TABLES = ("sum_keys", "hull_keys")
#: the pools' layout: inp (the FMU's inputs in their order, then h: I_*), out (the outputs in OUTPUT_NAMES
#: order: O_*), waves (4 x n: omega rad/s, phi rad, a m, a k rad), zc and zn (2 n: the held and the new
#: phasors exp(i theta), cos and sin interleaved), sums (slots x 3 q + 1 x 2 n: the sum matrices and their
#: end rotations), hull (windows x 2 (p + 1) x n: finite-hull coefficients), noise_* (rows of keyed normals:
#: position 2, heading 1, bias 3, linear waves 6 wide), gusts (3 x n_wind: omega rad/s, phi rad, b m/s);
#: sum_keys (slots x q + 1: the offset patterns, length first), hull_keys (windows x 2: window, degree; -1 empty)
LAYOUT = np.dtype([(name, SECTION) for name in FLOAT_TABLES + INT_TABLES], align=True)

# ---- inp: the FMU's inputs (fmu.py order) and h: thrust (N), alpha (rad) and failed, MAX_THRUSTERS each,
# the dropouts, the position offset (m), the current speed (m/s) and direction (rad), the communication step
L_THR = MAX_THRUSTERS
I_THRUST, I_ALPHA, I_FAILED = 0, L_THR, 2 * L_THR
I_PDO, I_HDO, I_ON, I_OE, I_VC, I_BC, I_H = (3 * L_THR + k for k in range(7))
I_LEN = 3 * L_THR + 7
# ---- out: where each group of OUTPUT_NAMES (model.py) starts
O_ETA_M, O_POS_COUNT, O_HEAD_COUNT, O_ETA, O_ETA_LF, O_ETA_WF, O_NU = 0, 3, 4, 5, 8, 11, 14
O_THRUST, O_ALPHA = 17, 17 + MAX_THRUSTERS
O_TAU, O_TAU_ENV, O_B, O_ZETA = (17 + 2 * MAX_THRUSTERS + k for k in (0, 3, 6, 9))
O_LEN = O_ZETA + 1


# ---------------------------------------------------------------------------
# the pools' tables
# ---------------------------------------------------------------------------
@helper(error_model="numpy")
def table1(pool, sec):
    """The 1-d table of section sec of a pool (a view)."""
    return pool[sec.at:sec.at + sec.dims[0]]


@helper(error_model="numpy")
def table2(pool, sec):
    a, b = sec.dims[0], sec.dims[1]
    return pool[sec.at:sec.at + a * b].reshape((a, b))


@helper(error_model="numpy")
def table3(pool, sec):
    a, b, c = sec.dims[0], sec.dims[1], sec.dims[2]
    return pool[sec.at:sec.at + a * b * c].reshape((a, b, c))


# ---------------------------------------------------------------------------
# the parts of a step
# ---------------------------------------------------------------------------
@helper(error_model="numpy")
def plan_nodes(p, s, T, nodes, stages):
    """The nodes of [t, T] (model.py module doc): the grid points j dt, the sensor instants
    k / f_s and T, merged when closer than EPS_T (the grid, then the sensor value of the time is
    used), into nodes; the RK4 stage times [t, mid_1, node_1, mid_2, node_2, ...] into stages.
    Returns (m, j at T), m = -1 if the work tables are too short."""
    dt, rp, rh = p.dt, p.pos_rate, p.head_rate
    j, kp, kh = s.j, s.pos_next, s.head_next
    cap = min(len(nodes), (len(stages) - 1) // 2)
    m = 0
    while True:
        if m >= cap:
            return -1, j
        g = (j + 1) * dt
        tp = kp / rp
        th = kh / rh
        tn = min(g, tp, th, T)
        gh = g - tn <= EPS_T
        ph = tp - tn <= EPS_T
        hh = th - tn <= EPS_T
        end = T - tn <= EPS_T
        tn = g if gh else (tp if ph else (th if hh else T))
        nd = nodes[m]
        nd.t = tn
        nd.grid = j + 1 if gh else -1
        nd.kpos = kp if ph else 0
        nd.khead = kh if hh else 0
        m += 1
        if gh:
            j += 1
        if ph:
            kp += 1
        if hh:
            kh += 1
        if end:
            break
    prev = s.t
    stages[0].t = prev
    for q in range(m):
        tq = nodes[q].t
        stages[2 * q + 1].t = 0.5 * (prev + tq)
        stages[2 * q + 2].t = tq
        prev = tq
    return m, j


@helper(error_model="numpy")
def find_sum_matrix(keys, stages, nt):
    """The table slot whose offset pattern (ps) is that of the stage times, or -1."""
    for slot in range(keys.shape[0]):
        if keys[slot, 0] != nt:
            continue
        same = True
        for k in range(nt):
            if keys[slot, k + 1] != stages[k].key:
                same = False
                break
        if same:
            return slot
    return -1


@helper(error_model="numpy")
def wave_sums(s, waves, zc, zn, sums, slot, stages, nt):
    """The rows zeta, sum a sin theta, sum a k sin theta of (W1), (W3) at the stage times into
    stages (waves.py HarmonicWaves.sum_matrix: one product of the slot's matrix with the phasors
    exp(i theta(t)), the held ones when they are at t, else exact), and the phasors at the last
    stage time into zn: rotated by exp(i omega s_end), or exact every PHASE_REANCHOR rotations.
    Returns the rotation count of zn."""
    n = waves.shape[1]
    t0 = s.t
    if s.z_time == t0:
        nrot = s.z_rot
        x = zc
    else:  # exact phasors exp(i theta(t0)), theta = omega t0 + phi
        nrot = 0
        for i in range(n):
            th = waves[0, i] * t0 + waves[1, i]
            zn[2 * i] = math.cos(th)
            zn[2 * i + 1] = math.sin(th)
        x = zn.copy()
    r = np.dot(sums[slot, :3 * nt], x)
    for k in range(nt):
        stages[k].zeta, stages[k].disp, stages[k].slope = r[k], r[nt + k], r[2 * nt + k]
    t_end = stages[nt - 1].t
    if nrot + 1 >= PHASE_REANCHOR:
        for i in range(n):
            th = waves[0, i] * t_end + waves[1, i]
            zn[2 * i] = math.cos(th)
            zn[2 * i + 1] = math.sin(th)
        return 0
    rr = sums[slot, 3 * nt]  # z exp(i omega s_end): the end rotation is the table's last row
    a, b, c, d = x[0::2], x[1::2], rr[0::2], rr[1::2]  # Re z, Im z, Re rot, Im rot of each component
    zn[0::2] = a * c - b * d  # one complex product per component (exact operations: array or loop alike)
    zn[1::2] = a * d + b * c
    return nrot + 1


@helper(error_model="numpy")
def drift_force(p, f, c, s):
    """The drift force (W5) with F0 factor f at heading psi (c, s = cos psi, sin psi): (X, Y, and
    the moment's magnitude N_d = c_n L^2 F0 sin 2 beta_r, to subtract), N, N, N.m in {b}; beta_r =
    beta - psi the wave direction relative to the bow."""
    cbr = p.cos_beta * c + p.sin_beta * s
    sbr = p.sin_beta * c - p.cos_beta * s
    return p.drift_k[0] * f * cbr, p.drift_k[1] * f * sbr, p.drift_k[2] * f * 2.0 * sbr * cbr


@helper(error_model="numpy")
def deriv(p, mi, dd, stages, vc_, ccd, scd, psi, u, v, r, i):
    """(eta', nu') of (P1)-(P4) at stage time i, with tau = thrusters (T3) + wind (V3) + R(psi)^T b
    (3) + drift (W5); mi, dd: M^-1 and D row-major (9-tuples); the current of speed vc_ (m/s)
    towards the direction of cos, sin = ccd, scd."""
    c = math.cos(psi)
    s = math.sin(psi)
    st = stages[i]
    X, Y, N = st.X, st.Y, st.N
    if p.wind.on:  # (V3)
        wx, wy, wn = wind_force(p.wind, st.wind, c, s)
        X += wx
        Y += wy
        N += wn
    if p.bias:  # R(psi)^T b, paper (3)
        bn, be, bp = st.bias[0], st.bias[1], st.bias[2]
        X += c * bn + s * be
        Y += -s * bn + c * be
        N += bp
    if p.drift:  # (W5)
        dx, dy, dn = drift_force(p, st.drift, c, s)
        X += dx
        Y += dy
        N -= dn
    if vc_ != 0.0:  # nu_r = nu - nu_c, nu_c = R(psi)^T [V_c cos b_c, V_c sin b_c, 0] (P2)
        uc = vc_ * (ccd * c + scd * s)
        vc = vc_ * (scd * c - ccd * s)
        ur = u - uc
        vr = v - vc
    else:
        uc = vc = 0.0
        ur, vr = u, v
    fx = X - (dd[0] * ur + dd[1] * vr + dd[2] * r)
    fy = Y - (dd[3] * ur + dd[4] * vr + dd[5] * r)
    fz = N - (dd[6] * ur + dd[7] * vr + dd[8] * r)
    if p.nonlinear:  # C_RB(nu_r) nu_r + C_A(nu_r) nu_r + D_nl(nu_r) nu_r, (P1)
        mrb, xg, a11 = p.m_rb, p.x_g, p.a11
        cr = p.a22 * vr + p.a23 * r
        fx -= p.X_uu * abs(ur) * ur - mrb * r * (vr + xg * r) - cr * r
        fy -= p.Y_vv * abs(vr) * vr + (mrb + a11) * r * ur
        fz -= p.N_rr * abs(r) * r + mrb * xg * r * ur + cr * ur - a11 * ur * vr
    du = mi[0] * fx + mi[1] * fy + mi[2] * fz
    dv = mi[3] * fx + mi[4] * fy + mi[5] * fz
    dr = mi[6] * fx + mi[7] * fy + mi[8] * fz
    if p.nonlinear:  # nu_c' = [r v_c, -r u_c, 0] (P2)
        du += r * vc
        dv -= r * uc
    return c * u - s * v, s * u + c * v, r, du, dv, dr  # eta' = R(psi) nu (P3), paper (2)


@helper(error_model="numpy")
def rk4(p, s, stages, nodes, m, vc, ccd, scd):
    """Classical RK4 (Fossen 2011 App. B) of (P1)-(P4) over the nodes from the state s.x: the state
    at each node into nodes[q].x. Returns the end state (6 values)."""
    A, B = p.Minv, p.D  # as plain floats (float() costs nothing compiled; as Python, float arithmetic is faster)
    mi = (float(A[0, 0]), float(A[0, 1]), float(A[0, 2]), float(A[1, 0]), float(A[1, 1]), float(A[1, 2]),
          float(A[2, 0]), float(A[2, 1]), float(A[2, 2]))
    dd = (float(B[0, 0]), float(B[0, 1]), float(B[0, 2]), float(B[1, 0]), float(B[1, 1]), float(B[1, 2]),
          float(B[2, 0]), float(B[2, 1]), float(B[2, 2]))
    x = s.x
    n_, e_, p_, u_, v_, r_ = float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]), float(x[5])
    tcur = s.t
    for q in range(m):
        tn = nodes[q].t
        hs = tn - tcur
        i0 = 2 * q
        if hs > 0.0:
            dn1, de1, dp1, du1, dv1, dr1 = deriv(p, mi, dd, stages, vc, ccd, scd, p_, u_, v_, r_, i0)
            h2 = 0.5 * hs
            dn2, de2, dp2, du2, dv2, dr2 = deriv(p, mi, dd, stages, vc, ccd, scd, p_ + h2 * dp1, u_ + h2 * du1,
                                                 v_ + h2 * dv1, r_ + h2 * dr1, i0 + 1)
            dn3, de3, dp3, du3, dv3, dr3 = deriv(p, mi, dd, stages, vc, ccd, scd, p_ + h2 * dp2, u_ + h2 * du2,
                                                 v_ + h2 * dv2, r_ + h2 * dr2, i0 + 1)
            dn4, de4, dp4, du4, dv4, dr4 = deriv(p, mi, dd, stages, vc, ccd, scd, p_ + hs * dp3, u_ + hs * du3,
                                                 v_ + hs * dv3, r_ + hs * dr3, i0 + 2)
            h6 = hs / 6.0
            n_ += h6 * (dn1 + 2.0 * (dn2 + dn3) + dn4)
            e_ += h6 * (de1 + 2.0 * (de2 + de3) + de4)
            p_ += h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4)
            u_ += h6 * (du1 + 2.0 * (du2 + du3) + du4)
            v_ += h6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
            r_ += h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        tcur = tn
        x = nodes[q].x
        x[0], x[1], x[2], x[3], x[4], x[5] = n_, e_, p_, u_, v_, r_
    return n_, e_, p_, u_, v_, r_


@helper(error_model="numpy")
def lin_motion(p, knots, nk, j0, t):
    """eta_WF of the linear model (4) at time t (xi2 of each DOF) from the knots j0, j0 + 1, ...
    (nk of them), linear between two knots."""
    q = t / p.dt - j0
    jj = int(math.floor(q + 1e-9))
    w = q - jj
    if jj >= nk - 1 or w <= 1e-9:
        jj = min(max(jj, 0), nk - 1)
        k = knots[jj].lin
        return k[1], k[3], k[5]
    a, b = knots[jj].lin, knots[jj + 1].lin
    return (1 - w) * a[1] + w * b[1], (1 - w) * a[3] + w * b[3], (1 - w) * a[5] + w * b[5]


@helper(error_model="numpy")
def hull_at(p, hull, hull_keys, cbr, sbr, sth):
    """(sum a F sin theta, sum a k G sin theta, window, True) of (W3a)-(W3b) at cos, sin beta_r =
    cbr, sbr (waves.py HullInterpolant: the window's Chebyshev coefficients, hull_sum), or (0, 0,
    window, False) when the window is not in the table."""
    br = math.atan2(sbr, cbr)  # rad
    mw = int(np.rint(br * p.hull_inv_spacing))
    slot = -1
    for k in range(hull_keys.shape[0]):
        if hull_keys[k, 1] >= 0 and hull_keys[k, 0] == mw:
            slot = k
            break
    if slot < 0:
        return 0.0, 0.0, mw, False
    q = hull_keys[slot, 1]
    x = (br - mw * p.hull_spacing) * p.hull_inv_half
    d, sl = hull_sum(hull[slot, :2 * (q + 1)], q, x, sth)
    return d, sl, mw, True


@helper(error_model="numpy")
def wave_motion(p, fp, ip, L, psi, d, sl, sth):
    """eta_WF (n, e, psi) of the JONSWAP sum at heading psi (W3): from the sums d = sum a sin theta,
    sl = sum a k sin theta (point body), or the finite hull's (W3a)-(W3b) from sin theta_i = sth.
    Returns (n, e, psi, window, found): found False when the hull window is not in the table."""
    c, s = math.cos(psi), math.sin(psi)
    cbr, sbr = p.cos_beta * c + p.sin_beta * s, p.sin_beta * c - p.cos_beta * s  # cos, sin beta_r, beta_r = beta - psi
    mw = 0
    if not p.point_body:  # (W3a), (W3b)
        d, sl, mw, found = hull_at(p, table3(fp, L.hull), table2(ip, L.hull_keys), cbr, sbr, sth)
        if not found:
            return 0.0, 0.0, 0.0, mw, False
    xw, yw = p.rao[0] * cbr * d, p.rao[1] * sbr * d
    return c * xw - s * yw, s * xw + c * yw, p.rao[2] * 2.0 * sbr * cbr * sl, mw, True


@helper(error_model="numpy")
def need_noise(s, inp, nodes, m, block, which, rows):
    """Whether the noise rows of the samples of this step are not in the table (noise rows of the
    sensor ``which``: 0 position, 1 heading), and if so the request (first and last sample)."""
    if inp[I_PDO if which == 0 else I_HDO] != 0.0:
        return False
    k_last = 0
    for q in range(m):
        k_last = max(k_last, nodes[q].kpos if which == 0 else nodes[q].khead)
    if k_last == 0:
        return False
    k_first = s.pos_next if which == 0 else s.head_next
    held = s.pos_block if which == 0 else s.head_block
    base = held * block
    if held < 0 or k_first < base or k_last >= base + rows:
        s.request, s.request_last = k_first, k_last
        return True
    return False


@helper(error_model="numpy")
def need_grid_noise(s, held, block, rows, j0, jmax):
    """Whether the rows j0 .. jmax - 1 (grid steps) of a grid noise stream are not in the table
    (first block ``held``), and if so the request."""
    if jmax <= j0:
        return False
    base = held * block
    if held < 0 or j0 < base or jmax - 1 >= base + rows:
        s.request, s.request_last = j0, jmax - 1
        return True
    return False


@helper(error_model="numpy")
def outputs(p, x, wf, stg, pos_value, pos_count, head_value, head_count, thr_f, thr_alpha, b, out):
    """The outputs (model.py OUTPUT_NAMES) from the state x at a node: eta = eta_LF + eta_WF (wf),
    the sensors' held values and counts (as doubles), the thrusters (thr_f, thr_alpha), tau of the
    stage record stg (T3), tau_env = drift (W5) with F0 = A^2 / <A^2> at that time (or 1) +
    R(psi)^T b (3) + wind (V3) at the stage's U^2, the bias b and wave.zeta."""
    x0, x1, x2 = x[0], x[1], x[2]
    out[O_ETA_M], out[O_ETA_M + 1], out[O_ETA_M + 2] = pos_value[0], pos_value[1], head_value
    out[O_POS_COUNT], out[O_HEAD_COUNT] = pos_count, head_count
    out[O_ETA], out[O_ETA + 1], out[O_ETA + 2] = x0 + wf[0], x1 + wf[1], wrap_angle(x2 + wf[2])
    out[O_ETA_LF], out[O_ETA_LF + 1], out[O_ETA_LF + 2] = x0, x1, wrap_angle(x2)
    out[O_ETA_WF], out[O_ETA_WF + 1], out[O_ETA_WF + 2] = wf[0], wf[1], wf[2]
    out[O_NU], out[O_NU + 1], out[O_NU + 2] = x[3], x[4], x[5]
    n = p.thr.n
    for i in range(MAX_THRUSTERS):
        out[O_THRUST + i] = thr_f[i] if i < n else 0.0
        out[O_ALPHA + i] = thr_alpha[i] if i < n else 0.0
    out[O_TAU], out[O_TAU + 1], out[O_TAU + 2] = stg.X, stg.Y, stg.N
    c, sn = math.cos(x2), math.sin(x2)
    X = c * b[0] + sn * b[1]
    Y = -sn * b[0] + c * b[1]
    N = b[2]
    if p.drift:
        f0 = 1.0
        if p.drift_slow and p.harmonics:
            f0 = (stg.zeta ** 2 + stg.disp ** 2) / p.a2_mean
        dx, dy, dn = drift_force(p, f0, c, sn)
        X += dx
        Y += dy
        N -= dn
    if p.wind.on:  # the wind force joins the environmental load (V3)
        wx, wy, wn = wind_force(p.wind, stg.wind, c, sn)
        X, Y, N = X + wx, Y + wy, N + wn
    out[O_TAU_ENV], out[O_TAU_ENV + 1], out[O_TAU_ENV + 2] = X, Y, N
    out[O_B], out[O_B + 1], out[O_B + 2] = b[0], b[1], b[2]
    out[O_ZETA] = stg.zeta if p.harmonics else 0.0


@helper(error_model="numpy")
def ramp_factor(p, t):
    """min(1, t / T_r) of the ramp-in (P5), 1 without a ramp (T_r = 0)."""
    return min(1.0, t / p.ramp) if p.ramp > 0.0 else 1.0


@helper(error_model="numpy")
def ramp_motion(p, t, w0, w1, w2):
    """eta_WF = (w0, w1, w2) at time t times the ramp-in (P5) where it covers the wave motion
    (p.ramp_wf) and t < T_r; unchanged otherwise."""
    if p.ramp_wf and p.ramp > 0.0 and t < p.ramp:
        rf = t / p.ramp
        return w0 * rf, w1 * rf, w2 * rf
    return w0, w1, w2


@helper(error_model="numpy")
def environment(p, fp, L, stages, knots, nk, j0, t0, nt):
    """The state-independent forcing at the stage times: the drift's F0 factor (W5) and U(t)^2 of
    the wind (V2), both times the ramp (P5), and the bias (3) between the grid knots j0, ...
    (nk knots), into stages."""
    ramping = p.ramp > 0.0 and t0 < p.ramp
    for k in range(nt):
        st = stages[k]
        rf = ramp_factor(p, st.t) if ramping else 1.0  # (P5)
        if p.drift:
            f = (st.zeta * st.zeta + st.disp * st.disp) * (1.0 / p.a2_mean) if p.drift_slow else 1.0
            st.drift = f * rf if ramping else f
        if p.wind.on:
            u = wind_speed(p.wind, table2(fp, L.gusts), st.t)
            st.wind = u * u * rf if ramping else u * u
        if p.bias:  # piecewise linear between the knots
            q = st.t / p.dt - j0
            jj = min(max(int(math.floor(q + 1e-9)), 0), nk - 2)
            w = min(max(q - jj, 0.0), 1.0)
            a, b = knots[jj].b, knots[jj + 1].b
            st.bias[0], st.bias[1], st.bias[2] = a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (
                b[2] - a[2])


# ---------------------------------------------------------------------------
# the step
# ---------------------------------------------------------------------------
@njit(error_model="numpy")
def plant_step(par, state, lay, fp, ip, stages, nodes, knots):
    """One plant step [t, t + h] (model.py VesselPlant.step) with the inputs of the pool's section
    inp; the outputs into section out. Returns a status (OK, or what the model must supply first,
    or the error); the state changes only with OK."""
    p, s, L = par[0], state[0], lay[0]
    inp = table1(fp, L.inp)
    out = table1(fp, L.out)
    n_thr = p.thr.n
    h = inp[I_H]
    vc = inp[I_VC]
    s_tc = s_ac = 0.0  # one finiteness check of the sum, in the order of model.py _check_inputs
    for i in range(n_thr):
        s_tc += inp[I_THRUST + i]
        s_ac += inp[I_ALPHA + i]
    tot = s_tc + s_ac + vc + inp[I_BC] + inp[I_ON] + inp[I_OE]
    if not math.isfinite(tot) or vc < 0 or not (h > 0) or not math.isfinite(h):
        return BAD_INPUT
    t0 = s.t
    T = t0 + h
    dt = p.dt
    # ---- nodes: grid points, sensor instants, end of step
    m, j = plan_nodes(p, s, T, nodes, stages)
    j0 = s.j
    jmax = int(math.floor(T / dt + 1e-9)) + 1  # the grid knots j0 .. jmax of the step
    nk = jmax - j0 + 1
    if m < 0 or len(knots) < nk:
        return GROW
    nt = 2 * m + 1
    # ---- the keyed noise rows of this step must be in the tables
    blk = p.block
    if need_noise(s, inp, nodes, m, blk, 0, L.noise_pos.dims[0]):
        return NEED_POS_NOISE
    if need_noise(s, inp, nodes, m, blk, 1, L.noise_head.dims[0]):
        return NEED_HEAD_NOISE
    if p.bias and need_grid_noise(s, s.bias_block, blk, L.noise_bias.dims[0], j0, jmax):
        return NEED_BIAS_NOISE
    if p.wave_mode == 2 and need_grid_noise(s, s.lin_block, blk, L.noise_wave.dims[0], j0, jmax):
        return NEED_WAVE_NOISE
    # ---- thrusters (T1)-(T3) at the stage times
    for k in range(nt):
        stages[k].s = stages[k].t - t0
    thrusters_at(p.thr, s.plan, s.thr_f, s.thr_alpha, inp[I_THRUST:I_THRUST + L_THR], inp[I_ALPHA:I_ALPHA + L_THR],
                 inp[I_FAILED:I_FAILED + L_THR], stages, nt)
    harm = p.harmonics
    waves, zc, zn = table2(fp, L.waves), table1(fp, L.zc), table1(fp, L.zn)
    z_rot = s.z_rot
    if harm:  # sums of (W1), (W3) at the stage times
        for k in range(nt):
            stages[k].key = np.rint(stages[k].s * 1e12)  # ps
        slot = find_sum_matrix(table2(ip, L.sum_keys), stages, nt)
        if slot < 0:
            s.request = nt
            return NEED_SUMS
        z_rot = wave_sums(s, waves, zc, zn, table3(fp, L.sums), slot, stages, nt)
    # ---- the bias knots (3) and the linear wave model's knots (4) over the step
    if p.bias:
        nb, base = table2(fp, L.noise_bias), s.bias_block * blk
        knots[0].b[0], knots[0].b[1], knots[0].b[2] = s.b_knot[0], s.b_knot[1], s.b_knot[2]
        for q in range(nk - 1):  # random walk: increments sqrt(q dt) z of row j0 + q
            z = nb[j0 + q - base]
            for d in range(3):
                knots[q + 1].b[d] = knots[q].b[d] + p.bias_sd[d] * z[d]
    if p.wave_mode == 2:
        nw, base = table2(fp, L.noise_wave), s.lin_block * blk
        for d in range(6):
            knots[0].lin[d] = s.lin_x[d]
        for q in range(nk - 1):
            lin_step(p.lin_ad, p.lin_ld, knots[q].lin, nw[j0 + q - base], knots[q + 1].lin)
    environment(p, fp, L, stages, knots, nk, j0, t0, nt)
    if p.ramp > 0.0 and t0 < p.ramp:  # (P5): the current ramped in per communication step
        vc *= ramp_factor(p, stages[0].t)
    bc = inp[I_BC]
    # ---- RK4 over the nodes
    xe = rk4(p, s, stages, nodes, m, vc, math.cos(bc), math.sin(bc))
    for v in xe:
        if not math.isfinite(v):
            return NON_FINITE
    # ---- the wave motion at the nodes that need it: the sensor samples and the last node
    n = waves.shape[1]
    q0 = -1  # the first node that needs the motion
    need_count = 0
    for q in range(m):
        if nodes[q].kpos != 0 or nodes[q].khead != 0 or q == m - 1:
            need_count += 1
    for q in range(m):
        nd = nodes[q]
        if not (nd.kpos != 0 or nd.khead != 0 or q == m - 1):
            continue
        if q0 < 0:
            q0 = q
        w0 = w1 = w2 = 0.0
        if p.wave_mode == 1 and harm:
            sth = zn  # the point body reads no sin theta
            if not p.point_body:
                if need_count == 1:  # the phasors at the last node
                    sth = zn[1:2 * n:2].copy()
                elif q == q0:  # sin theta at the node, exact
                    sth = np.empty(n)
                    for i in range(n):
                        sth[i] = math.sin(waves[0, i] * nd.t + waves[1, i])
                else:  # by angle addition from the first node that needs it
                    tq0 = nodes[q0].t
                    sq = np.rint((nd.t - tq0) * 1e12) / 1e12
                    sth = np.empty(n)
                    for i in range(n):
                        th0 = waves[0, i] * tq0 + waves[1, i]
                        ws = sq * waves[0, i]
                        sth[i] = math.cos(ws) * math.sin(th0) + math.sin(ws) * math.cos(th0)
            stg = stages[2 * q + 2]
            w0, w1, w2, mw, found = wave_motion(p, fp, ip, L, nd.x[2], stg.disp, stg.slope, sth)
            if not found:
                s.request = mw
                return NEED_WINDOW
        elif p.wave_mode == 2:
            w0, w1, w2 = lin_motion(p, knots, nk, j0, nd.t)
        w0, w1, w2 = ramp_motion(p, nd.t, w0, w1, w2)  # (P5)
        nd.wf[0], nd.wf[1], nd.wf[2] = w0, w1, w2
    # ---- sensors at their nodes (eta = eta_LF + eta_WF, plus keyed noise; a dropout keeps the last)
    pos_next, pos_count, head_next, head_count = s.pos_next, s.pos_count, s.head_next, s.head_count
    pv0, pv1, hv = s.pos_value[0], s.pos_value[1], s.head_value
    pbase, hbase = s.pos_block * blk, s.head_block * blk
    for q in range(m):
        nd = nodes[q]
        kpos, khead = nd.kpos, nd.khead
        if kpos == 0 and khead == 0:
            continue
        e0 = nd.x[0] + nd.wf[0]
        e1 = nd.x[1] + nd.wf[1]
        e2 = wrap_angle(nd.x[2] + nd.wf[2])
        if kpos:
            pos_next = kpos + 1
            if inp[I_PDO] == 0.0:
                noise_p = table2(fp, L.noise_pos)
                row = kpos - pbase
                pv0 = e0 + p.pos_std * noise_p[row, 0] + inp[I_ON]
                pv1 = e1 + p.pos_std * noise_p[row, 1] + inp[I_OE]
                pos_count += 1
        if khead:
            head_next = khead + 1
            if inp[I_HDO] == 0.0:
                noise_h = table2(fp, L.noise_head)
                row = khead - hbase
                hv = wrap_angle(e2 + p.head_std * noise_h[row, 0])
                head_count += 1
    # ---- commit: the step succeeded
    pl = s.plan
    for i in range(n_thr):
        s.thr_f[i] = pl.f_end[i]
        s.thr_alpha[i] = pl.a_end[i]
    for d in range(6):
        s.x[d] = xe[d]
    s.t = nodes[m - 1].t
    s.j = j
    s.pos_next, s.pos_count, s.head_next, s.head_count = pos_next, pos_count, head_next, head_count
    s.pos_value[0], s.pos_value[1], s.head_value = pv0, pv1, hv
    if harm:
        zc[:] = zn
        s.z_time, s.z_rot = stages[nt - 1].t, z_rot
    kk = min(max(j - j0, 0), nk - 1)  # the knot at the new j
    if p.bias:
        for d in range(3):
            s.b_knot[d] = knots[kk].b[d]
    if p.wave_mode == 2:
        for d in range(6):
            s.lin_x[d] = knots[kk].lin[d]
    last = nodes[m - 1]
    stg = stages[nt - 1]
    outputs(p, s.x, last.wf, stg, s.pos_value, s.pos_count, s.head_value, s.head_count, s.thr_f, s.thr_alpha,
            stg.bias, out)  # the stages' bias stays 0 without the bias (3)
    return OK


@helper(error_model="numpy")
def plant_outputs_at_start(par, state, lay, fp, ip, stages, nodes, knots):
    """The outputs at the state's time before any step (the model's initial outputs): the wave motion
    at t (exact phases), the sensors' held values set to the truth there, tau = 0 (no thrust yet),
    tau_env from the sums at t, the bias knot and U(t)^2. Returns OK or NEED_WINDOW."""
    p, s, L = par[0], state[0], lay[0]
    out = table1(fp, L.out)
    waves = table2(fp, L.waves)
    n = waves.shape[1]
    t = s.t
    stg = stages[0]
    stg.t = t
    stg.X = stg.Y = stg.N = 0.0
    stg.zeta = stg.disp = stg.slope = 0.0
    sth = np.zeros(n)
    if p.harmonics:
        th = waves[0] * t + waves[1]
        sth = np.sin(th)
        stg.zeta = np.dot(waves[2], np.cos(th))
        stg.disp = np.dot(waves[2], sth)
        stg.slope = np.dot(waves[3], sth)
    knots[0].lin[:] = s.lin_x
    if p.wind.on:  # U(t)^2, not ramped (the outputs before the first step)
        u = wind_speed(p.wind, table2(fp, L.gusts), t)
        stg.wind = u * u
    w0 = w1 = w2 = 0.0
    if p.wave_mode == 1 and p.harmonics:
        w0, w1, w2, mw, found = wave_motion(p, fp, ip, L, s.x[2], stg.disp, stg.slope, sth)
        if not found:
            s.request = mw
            return NEED_WINDOW
    elif p.wave_mode == 2:
        w0, w1, w2 = lin_motion(p, knots, 1, s.j, t)
    w0, w1, w2 = ramp_motion(p, t, w0, w1, w2)  # (P5)
    wf = nodes[0].wf
    wf[0], wf[1], wf[2] = w0, w1, w2
    s.pos_value[0], s.pos_value[1] = s.x[0] + w0, s.x[1] + w1
    s.head_value = wrap_angle(s.x[2] + w2)
    outputs(p, s.x, wf, stg, s.pos_value, s.pos_count, s.head_value, s.head_count, s.thr_f, s.thr_alpha,
            s.b_knot, out)
    return OK
