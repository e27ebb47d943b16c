"""Compiled form of one plant step (``VesselPlant.step``): node planning, thrusters,
harmonic wave sums, the RK4 over the nodes, the sensor samples and the outputs, in one
call on preallocated arrays (fmus/common/jit.py: numba when available, else these same
functions interpreted, which nobody uses: the model then takes its own interpreted path).

Every equation is the one of model.py, thrusters.py and waves.py, written out in the same
order of operations; the model's interpreted code stays the reference
(tests/test_plant_jit.py compares both step by step). What the kernel does not compute it
asks for: the harmonic sum matrix of a new offset pattern, a finite-hull window or a
block of sensor noise is made by the interpreted code (the same doubles), put into the
kernel's tables by the model, and the step is repeated (step_arrays writes only its
output arrays, never the state it reads; plant_step makes the new state the current one
once a step has succeeded).

Covered: wave modes 0 and 1 (point body and finite hull), wave drift (slow or constant),
current, the nonlinear and the linear model, the ramp (P5), thruster failures (modes 0
and 1), sensor dropouts and offsets, any number of nodes per step. Not covered (the
model stays interpreted): the bias (3), the wind (V1)-(V4) and the linear wave model (4).
"""
from __future__ import annotations

import math

import numpy as np

from ..common.geometry import wrap_angle
from ..common.jit import njit

# error_model="numpy": a division by zero gives inf or nan (caught by the finiteness check) instead of
# a test before every division; no division here has a zero divisor for valid parameters (ranges in params.py)

TWO_PI = 2.0 * math.pi
EPS_T = 1e-9  # s, nodes closer than this are one node (model.py)
PHASE_REANCHOR = 16  # waves.py: rotations of the held phasors between two exact evaluations

# ---- status of plant_step (the step's result, or what the model must supply before repeating it)
OK = 0
BAD_INPUT = 1  # a non-finite input, a negative current speed or a bad h: the model's _check_inputs names it
NON_FINITE = 2  # the state became non-finite (FloatingPointError)
GROW = 3  # more nodes than the work arrays hold
NEED_SUMS = 4  # the sum matrix of the offset pattern in work row W_KEY (iw[I_REQ] entries) is not in the table
NEED_WINDOW = 5  # the finite-hull window iw[I_REQ] is not in the table
NEED_POS_NOISE = 6  # the position noise rows iw[I_REQ] .. iw[I_REQ_LAST] (sample numbers)
NEED_HEAD_NOISE = 7  # the heading noise rows iw[I_REQ] .. iw[I_REQ_LAST]

# ---- par: constant parameters (float64)
P_DT, P_RP, P_RH, P_SDP, P_SDH = 0, 1, 2, 3, 4  # s, Hz, Hz, m, rad
P_MI = 5  # 9 entries: M^-1 row major
P_D = 14  # 9 entries: D row major
P_NL = 23  # 8 entries: m_rb, x_g, a11, a22, a23, X_uu, Y_vv, N_rr (model.py _nl)
P_NONLIN, P_DRIFT, P_SLOW, P_HARM, P_MODE, P_POINT = 31, 32, 33, 34, 35, 36  # flags
P_CB, P_SB = 37, 38  # cos, sin of the wave direction beta
P_KX, P_KY, P_KN = 39, 40, 41  # drift constants (W5)
P_A2 = 42  # m^2, <A^2> of (W5)
P_RX, P_RY, P_RPSI = 43, 44, 45  # RAO gains (W3)
P_RAMP = 46  # s, (P5)
P_TF, P_SLEW, P_FMODE = 47, 48, 49  # thrusters: s, rad/s, failure mode
P_SPACING, P_INVSP, P_INVHALF = 50, 51, 52  # finite-hull windows (HullInterpolant)
P_BLOCK = 53  # rows per noise block (rng.BLOCK)
P_LEN = 54

# ---- st: the state (float64), read from st, written to st_new
S_T, S_J, S_X = 0, 1, 2  # t (s), grid index j, x = (n, e, psi, u, v, r) at 2..7
S_PNEXT, S_PCNT, S_PVAL = 8, 9, 10  # position sensor: next k, count, value (n, e) at 10..11
S_HNEXT, S_HCNT, S_HVAL = 12, 13, 14  # heading sensor
S_ZT, S_ZROT = 15, 16  # time of the held phasors (NaN: none), rotations since exact
S_F = 17  # thrust (n_thr), then the angles (n_thr)

# ---- inp: the FMU's inputs in its order (fmu.py), then h: thrust (N), alpha (rad) and failed, L entries
# each (the thrusters beyond n_thr are ignored), the dropouts, the position offset (m), the current
# speed (m/s) and direction (rad), the communication step h (s)
L_THR = 6  # entries per thruster input: fmus.common.vessel.MAX_THRUSTERS (model.py checks it)
I_CMD = 0  # thrust, then alpha at I_CMD + L_THR, failed at I_CMD + 2 L_THR
I_PDO, I_HDO, I_ON, I_OE, I_VC, I_BC, I_H = (3 * L_THR + k for k in range(7))
I_LEN = 3 * L_THR + 7

# ---- wk: work rows of length cap (cap = 2 nodes + 1 stage times)
W_TIME, W_S, W_EX, W_TX, W_TY, W_TN, W_S0, W_S1, W_S2, W_KXF, W_KYF, W_KNF = range(12)
W_NT, W_NG, W_NPK, W_NHK = 12, 13, 14, 15  # nodes: time, grid index or -1, position k or 0, heading k or 0
W_NX = 16  # node states, 6 rows (n, e, psi, u, v, r)
W_KEY = 22  # the offset pattern in ps (integers as doubles)
W_NEED = 23  # the nodes whose wave motion is needed (indices), then their eta_WF, 3 rows
W_WF = 24
W_ROWS = 27

# ---- iw: the tables' bookkeeping (int64): the request, the first noise block held by noise_p and
# noise_h (-1: none; they hold whole blocks of rng.BLOCK rows from there), the next sum-matrix slot
I_REQ, I_PBLK, I_HBLK, I_NEXT_SUM, I_REQ_LAST, I_IW = 0, 1, 2, 3, 4, 5

# ---- the pool: plant_step's two arguments, one float64 and one int64 array holding every array
# of step_arrays, so that a call unboxes two arrays, not 17 (numba's dispatch costs per array).
# ip starts with a header of 4 entries per section, float sections F_* then int sections G_*:
# (offset, shape padded with 1s); the offsets are into fp for F_*, into ip for G_*
F_PAR, F_THR, F_WAVES, F_ST, F_ST2, F_INP, F_OUT, F_ZC, F_ZN, F_MC, F_WK, F_HK, F_NP, F_NH = range(14)
N_F = 14
G_IW, G_MK, G_HM = range(3)
N_G = 3
HEADER = 4 * (N_F + N_G)

# ---- thr: thruster parameters, rows x, y, f_max, azimuth, alpha0; then the per-step plan rows
T_X, T_Y, T_FM, T_AZ, T_A0 = 0, 1, 2, 3, 4
T_FC, T_DF, T_CT, T_ST, T_ARM, T_REACH, T_AZ0, T_SGW = 5, 6, 7, 8, 9, 10, 11, 12
T_ROWS = 13


@njit(error_model="numpy")
def plan_nodes(par, st, T, wk):
    """model.py _plan_nodes: the nodes of [t0, T] into wk rows W_NT..W_NHK, the stage
    times into W_TIME. Returns (m, j at T), m = -1 if the work rows are too short."""
    dt, rp, rh = par[P_DT], par[P_RP], par[P_RH]
    j, kp, kh = int(st[S_J]), int(st[S_PNEXT]), int(st[S_HNEXT])
    cap = (wk.shape[1] - 1) // 2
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
        wk[W_NT, m] = tn
        wk[W_NG, m] = j + 1 if gh else -1
        wk[W_NPK, m] = kp if ph else 0
        wk[W_NHK, m] = kh if hh else 0
        m += 1
        if gh:
            j += 1
        if ph:
            kp += 1
        if hh:
            kh += 1
        if end:
            break
    prev = st[S_T]
    wk[W_TIME, 0] = prev
    for q in range(m):
        tq = wk[W_NT, q]
        wk[W_TIME, 2 * q + 1] = 0.5 * (prev + tq)
        wk[W_TIME, 2 * q + 2] = tq
        prev = tq
    return m, j


@njit(error_model="numpy")
def thrusters(par, thr, st, st_new, inp, wk, nt):
    """thrusters.py ThrusterBank.plan and evaluate, (T1)-(T3): tau rows W_TX, W_TY, W_TN at the
    nt stage times, thrust and angle (wrapped at commit) at the last one into st_new."""
    n = thr.shape[1]
    L = L_THR
    t0 = st[S_T]
    tf = par[P_TF]
    for k in range(nt):
        s = wk[W_TIME, k] - t0
        wk[W_S, k] = s
        wk[W_EX, k] = math.exp(-s / tf) if tf > 0 else 0.0  # (T1)
    w = par[P_SLEW]
    s_end = wk[W_S, nt - 1]
    ex_end = wk[W_EX, nt - 1]
    fail_zero = par[P_FMODE] == 0.0
    for i in range(n):
        fm = thr[T_FM, i]
        f0 = st[S_F + i]
        a0 = st[S_F + n + i]
        if inp[I_CMD + 2 * L + i] != 0.0:  # failed
            if fail_zero:
                f0 = fc = 0.0
            else:
                fc = f0
            sg = mag = 0.0
        else:
            fc = min(max(inp[I_CMD + i], -fm), fm)
            if thr[T_AZ, i] != 0.0:
                d = wrap_angle(inp[I_CMD + L + i] - a0)  # (T2): the shortest way round
                sg = 1.0 if d > 0 else -1.0
                mag = abs(d)
            else:
                a0 = thr[T_A0, i]
                sg = mag = 0.0
        df = f0 - fc
        at = a0 + sg * mag  # target angle
        ct, stt = math.cos(at), math.sin(at)
        t_reach = mag / w
        xi, yi = thr[T_X, i], thr[T_Y, i]
        thr[T_FC, i] = fc
        thr[T_DF, i] = df
        thr[T_CT, i] = ct
        thr[T_ST, i] = stt
        thr[T_ARM, i] = xi * stt - yi * ct
        thr[T_REACH, i] = t_reach
        thr[T_AZ0, i] = a0
        thr[T_SGW, i] = sg * w
        st_new[S_F + i] = fc + df * ex_end
        st_new[S_F + n + i] = wrap_angle(at if s_end >= t_reach else a0 + sg * w * s_end)
    for k in range(nt):
        sk, ek = wk[W_S, k], wk[W_EX, k]
        x = y = nn = 0.0
        for i in range(n):
            f = thr[T_FC, i] + thr[T_DF, i] * ek  # (T1)
            if sk >= thr[T_REACH, i]:  # at the target angle (T2)
                x += f * thr[T_CT, i]
                y += f * thr[T_ST, i]
                nn += f * thr[T_ARM, i]
            else:
                a = thr[T_AZ0, i] + thr[T_SGW, i] * sk
                c, sn = math.cos(a), math.sin(a)
                x += f * c
                y += f * sn
                nn += f * (thr[T_X, i] * sn - thr[T_Y, i] * c)  # (T3), paper (6)
        wk[W_TX, k] = x
        wk[W_TY, k] = y
        wk[W_TN, k] = nn


@njit(error_model="numpy")
def find_sum_matrix(mkeys, wk, nt):
    """The table slot whose offset pattern (ps) is the one in row W_KEY, or -1."""
    for s in range(mkeys.shape[0]):
        if mkeys[s, 0] != nt:
            continue
        same = True
        for k in range(nt):
            if mkeys[s, k + 1] != wk[W_KEY, k]:
                same = False
                break
        if same:
            return s
    return -1


@njit(error_model="numpy")
def wave_sums(par, waves, st, st_new, zc, zn, mcache, slot, wk, nt):
    """waves.py HarmonicWaves.step_sums, (W1), (W3): the rows zeta, sum a sin theta, sum a k sin theta
    at the stage times (W_S0..W_S2) from the held phasors (or the exact ones), and the phasors at
    the last stage time into zn (rotated, or exact every PHASE_REANCHOR rotations)."""
    n = waves.shape[1]
    t0 = st[S_T]
    if st[S_ZT] == t0:
        nrot = int(st[S_ZROT])
        x = zc
    else:  # exact phasors exp(i theta(t0)), theta = omega t0 + phi
        nrot = 0
        for i in range(n):
            th = waves[0, i] * t0 + waves[1, i]
            zn[2 * i] = math.cos(th)
            zn[2 * i + 1] = math.sin(th)
        x = zn.copy()
    r = np.dot(mcache[slot, :3 * nt], x)
    for k in range(nt):
        wk[W_S0, k] = r[k]
        wk[W_S1, k] = r[nt + k]
        wk[W_S2, k] = r[2 * nt + k]
    t_end = wk[W_TIME, nt - 1]
    if nrot + 1 >= PHASE_REANCHOR:
        for i in range(n):
            th = waves[0, i] * t_end + waves[1, i]
            zn[2 * i] = math.cos(th)
            zn[2 * i + 1] = math.sin(th)
        nrot = 0
    else:  # z exp(i omega s_end): the end rotation is the table's last row pair
        rr = mcache[slot, 3 * nt]
        for i in range(n):
            a, b = x[2 * i], x[2 * i + 1]
            c, d = rr[2 * i], rr[2 * i + 1]
            zn[2 * i] = a * c - b * d
            zn[2 * i + 1] = a * d + b * c
        nrot += 1
    st_new[S_ZT] = t_end
    st_new[S_ZROT] = nrot


@njit(error_model="numpy")
def rk4(par, st, st_new, inp, wk, m, vc, ccd, scd):
    """model.py step, the RK4 over the nodes (Fossen 2011 App. B) of (P1)-(P4): the states at
    the nodes into rows W_NX.., the end state into st_new. False if it is not finite."""
    mi = par[P_MI:P_MI + 9]
    dd = par[P_D:P_D + 9]
    nonlin = par[P_NONLIN] != 0.0
    drift_on = par[P_DRIFT] != 0.0
    n_, e_, p_, u_, v_, r_ = st[S_X], st[S_X + 1], st[S_X + 2], st[S_X + 3], st[S_X + 4], st[S_X + 5]
    tcur = st[S_T]
    for q in range(m):
        tn = wk[W_NT, q]
        hs = tn - tcur
        i0 = 2 * q
        if hs > 0.0:
            dn1, de1, dp1, du1, dv1, dr1 = deriv(par, mi, dd, nonlin, drift_on, wk, vc, ccd, scd,
                                                 p_, u_, v_, r_, i0)
            h2 = 0.5 * hs
            dn2, de2, dp2, du2, dv2, dr2 = deriv(par, mi, dd, nonlin, drift_on, wk, vc, ccd, scd, p_ + h2 * dp1,
                                                 u_ + h2 * du1, v_ + h2 * dv1, r_ + h2 * dr1, i0 + 1)
            dn3, de3, dp3, du3, dv3, dr3 = deriv(par, mi, dd, nonlin, drift_on, wk, vc, ccd, scd, p_ + h2 * dp2,
                                                 u_ + h2 * du2, v_ + h2 * dv2, r_ + h2 * dr2, i0 + 1)
            dn4, de4, dp4, du4, dv4, dr4 = deriv(par, mi, dd, nonlin, drift_on, wk, vc, ccd, scd, p_ + hs * dp3,
                                                 u_ + hs * du3, v_ + hs * dv3, r_ + hs * dr3, i0 + 2)
            h6 = hs / 6.0
            n_ += h6 * (dn1 + 2.0 * (dn2 + dn3) + dn4)
            e_ += h6 * (de1 + 2.0 * (de2 + de3) + de4)
            p_ += h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4)
            u_ += h6 * (du1 + 2.0 * (du2 + du3) + du4)
            v_ += h6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
            r_ += h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        tcur = tn
        wk[W_NX, q] = n_
        wk[W_NX + 1, q] = e_
        wk[W_NX + 2, q] = p_
        wk[W_NX + 3, q] = u_
        wk[W_NX + 4, q] = v_
        wk[W_NX + 5, q] = r_
    st_new[S_X] = n_
    st_new[S_X + 1] = e_
    st_new[S_X + 2] = p_
    st_new[S_X + 3] = u_
    st_new[S_X + 4] = v_
    st_new[S_X + 5] = r_
    return (math.isfinite(n_) and math.isfinite(e_) and math.isfinite(p_) and math.isfinite(u_)
            and math.isfinite(v_) and math.isfinite(r_))


@njit(error_model="numpy")
def deriv(par, mi, dd, nonlin, drift_on, wk, vc_, ccd, scd, psi, u, v, r, i):
    """model.py deriv: (eta', nu') of (P1)-(P4) at stage i, with tau = thrusters (6) + drift (W5)."""
    c = math.cos(psi)
    s = math.sin(psi)
    X, Y, N = wk[W_TX, i], wk[W_TY, i], wk[W_TN, i]
    if drift_on:
        cbr = par[P_CB] * c + par[P_SB] * s
        sbr = par[P_SB] * c - par[P_CB] * s
        X += wk[W_KXF, i] * cbr
        Y += wk[W_KYF, i] * sbr
        N -= wk[W_KNF, i] * sbr * cbr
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
    if nonlin:  # C_RB(nu_r) nu_r + C_A(nu_r) nu_r + D_nl(nu_r) nu_r, (P1)
        mrb, xg, a11, a22, a23 = par[P_NL], par[P_NL + 1], par[P_NL + 2], par[P_NL + 3], par[P_NL + 4]
        xuu, yvv, nrr = par[P_NL + 5], par[P_NL + 6], par[P_NL + 7]
        cr = a22 * vr + a23 * r
        fx -= xuu * abs(ur) * ur - mrb * r * (vr + xg * r) - cr * r
        fy -= yvv * abs(vr) * vr + (mrb + a11) * r * ur
        fz -= nrr * abs(r) * r + mrb * xg * r * ur + cr * ur - a11 * ur * vr
    du = mi[0] * fx + mi[1] * fy + mi[2] * fz
    dv = mi[3] * fx + mi[4] * fy + mi[5] * fz
    dr = mi[6] * fx + mi[7] * fy + mi[8] * fz
    if nonlin:  # nu_c' = [r v_c, -r u_c, 0] (P2)
        du += r * vc
        dv -= r * uc
    return c * u - s * v, s * u + c * v, r, du, dv, dr  # eta' = R(psi) nu (P3), paper (2)


@njit(error_model="numpy")
def hull_at(par, waves, hullK, hullm, cbr, sbr, sth):
    """waves.py HullInterpolant.at, (W3a)-(W3b): (sum a F sin theta, sum a k G sin theta, window m,
    True) at beta_r, or (0, 0, m, False) when the window m is not in the table."""
    br = math.atan2(sbr, cbr)  # rad
    mw = int(np.rint(br * par[P_INVSP]))
    slot = -1
    for s in range(hullm.shape[0]):
        if hullm[s, 1] >= 0 and hullm[s, 0] == mw:
            slot = s
            break
    if slot < 0:
        return 0.0, 0.0, mw, False
    q = hullm[slot, 1]
    x = (br - mw * par[P_SPACING]) * par[P_INVHALF]
    r = np.dot(hullK[slot, :2 * (q + 1)], sth)
    # Clenshaw: b_j = c_j + 2 x b_(j+1) - b_(j+2), sum_j c_j T_j(x) = c_0 + x b_1 - b_2
    x2 = x + x
    bd = bd2 = bs = bs2 = 0.0
    for j in range(q, 0, -1):
        bd, bd2 = r[j] + x2 * bd - bd2, bd
        bs, bs2 = r[q + 1 + j] + x2 * bs - bs2, bs
    return r[0] + x * bd - bd2, r[q + 1] + x * bs - bs2, mw, True


@njit(error_model="numpy")
def _f1(fp, ip, k):
    """Float section k of the pool (plant_step) as a 1-d view."""
    o = ip[4 * k]
    return fp[o:o + ip[4 * k + 1]]


@njit(error_model="numpy")
def _f2(fp, ip, k):
    o, a, b = ip[4 * k], ip[4 * k + 1], ip[4 * k + 2]
    return fp[o:o + a * b].reshape((a, b))


@njit(error_model="numpy")
def _f3(fp, ip, k):
    o, a, b, c = ip[4 * k], ip[4 * k + 1], ip[4 * k + 2], ip[4 * k + 3]
    return fp[o:o + a * b * c].reshape((a, b, c))


@njit(error_model="numpy")
def _i1(ip, k):
    """Int section k (after the N_F float sections) of the pool as a 1-d view."""
    o = ip[4 * (N_F + k)]
    return ip[o:o + ip[4 * (N_F + k) + 1]]


@njit(error_model="numpy")
def _i2(ip, k):
    o, a, b = ip[4 * (N_F + k)], ip[4 * (N_F + k) + 1], ip[4 * (N_F + k) + 2]
    return ip[o:o + a * b].reshape((a, b))


@njit(error_model="numpy")
def plant_step(fp, ip):
    """One plant step on the pool: the float sections F_* of fp and the int sections G_* of ip,
    laid out by ip's header (module doc). The step is step_arrays; the new state (st2, and zn
    when the harmonic sums are on) becomes the current one (st, zc) only if it succeeded, so a
    step that fails or asks for something leaves the state as it was. Returns the status."""
    par, st, st_new, zc, zn = _f1(fp, ip, F_PAR), _f1(fp, ip, F_ST), _f1(fp, ip, F_ST2), _f1(fp, ip, F_ZC), \
        _f1(fp, ip, F_ZN)
    status = step_arrays(par, _f2(fp, ip, F_THR), _f2(fp, ip, F_WAVES), st, st_new, _f1(fp, ip, F_INP),
                         _f1(fp, ip, F_OUT), zc, zn, _f3(fp, ip, F_MC), _i2(ip, G_MK), _f3(fp, ip, F_HK),
                         _i2(ip, G_HM), _f2(fp, ip, F_NP), _f2(fp, ip, F_NH), _f2(fp, ip, F_WK), _i1(ip, G_IW))
    if status == OK:
        st[:] = st_new
        if par[P_HARM] != 0.0:
            zc[:] = zn
    return status


@njit(error_model="numpy")
def step_arrays(par, thr, waves, st, st_new, inp, out, zc, zn, mcache, mkeys, hullK, hullm, noise_p, noise_h,
                wk, iw):
    """One plant step [t, t + h] (model.py VesselPlant.step) from st into st_new and out (the
    outputs in OUTPUT_NAMES order, the counts as doubles). Returns a status (module doc)."""
    n_thr = thr.shape[1]
    h = inp[I_H]
    vc = inp[I_VC]
    L = L_THR
    s_tc = s_ac = 0.0  # one finiteness check of the sum, in the order of model.py _check_inputs
    for i in range(n_thr):
        s_tc += inp[I_CMD + i]
        s_ac += inp[I_CMD + L + i]
    tot = s_tc + s_ac + vc + inp[I_BC] + inp[I_ON] + inp[I_OE]
    if not math.isfinite(tot) or vc < 0 or not (h > 0) or not math.isfinite(h):
        return BAD_INPUT
    t0 = st[S_T]
    T = t0 + h
    # ---- nodes: grid points, sensor instants, end of step
    m, j = plan_nodes(par, st, T, wk)
    if m < 0:
        return GROW
    nt = 2 * m + 1
    # ---- the sensor noise rows of the samples in this step must be in the tables
    blk = int(par[P_BLOCK])
    for which in range(2):
        row_k, dropout, base_i = (W_NPK, I_PDO, I_PBLK) if which == 0 else (W_NHK, I_HDO, I_HBLK)
        if inp[dropout] != 0.0:
            continue
        k_last = 0
        for q in range(m):
            k_last = max(k_last, int(wk[row_k, q]))
        if k_last == 0:
            continue
        k_first = int(st[S_PNEXT if which == 0 else S_HNEXT])
        rows = noise_p.shape[0] if which == 0 else noise_h.shape[0]
        base = iw[base_i] * blk
        if iw[base_i] < 0 or k_first < base or k_last >= base + rows:
            iw[I_REQ] = k_first
            iw[I_REQ_LAST] = k_last
            return NEED_POS_NOISE if which == 0 else NEED_HEAD_NOISE
    # ---- thrusters (T1)-(T3) at the stage times
    thrusters(par, thr, st, st_new, inp, wk, nt)
    harm = par[P_HARM] != 0.0
    n = waves.shape[1]
    if harm:  # sums of (W1), (W3) at the stage times
        for k in range(nt):
            wk[W_KEY, k] = np.rint((wk[W_TIME, k] - t0) * 1e12)  # ps
        slot = find_sum_matrix(mkeys, wk, nt)
        if slot < 0:
            iw[I_REQ] = nt
            return NEED_SUMS
        wave_sums(par, waves, st, st_new, zc, zn, mcache, slot, wk, nt)
    else:
        st_new[S_ZT] = st[S_ZT]
        st_new[S_ZROT] = st[S_ZROT]
    drift_on = par[P_DRIFT] != 0.0
    ramp = par[P_RAMP]
    ramping = ramp > 0.0 and t0 < ramp
    if drift_on:  # the state-independent factors of the drift (W5) at each stage time
        slow = par[P_SLOW] != 0.0
        ia2 = 1.0 / par[P_A2]
        for k in range(nt):
            if slow:
                z, d = wk[W_S0, k], wk[W_S1, k]
                f = (z * z + d * d) * ia2
            else:
                f = 1.0
            if ramping:  # (P5)
                f = f * min(1.0, wk[W_TIME, k] / ramp)
            wk[W_KXF, k] = par[P_KX] * f
            wk[W_KYF, k] = par[P_KY] * f
            wk[W_KNF, k] = par[P_KN] * f * 2.0
    if ramping:
        vc *= min(1.0, wk[W_TIME, 0] / ramp)
    bc = inp[I_BC]
    # ---- RK4 over the nodes
    if not rk4(par, st, st_new, inp, wk, m, vc, math.cos(bc), math.sin(bc)):
        return NON_FINITE
    # ---- sensors at their nodes (model.py _sample_sensors): the nodes whose wave motion is needed
    nneed = 0
    for q in range(m):
        if wk[W_NPK, q] != 0.0 or wk[W_NHK, q] != 0.0 or q == m - 1:
            wk[W_NEED, nneed] = q
            nneed += 1
    mode1 = par[P_MODE] == 1.0 and harm
    point = par[P_POINT] != 0.0
    cb, sb = par[P_CB], par[P_SB]
    for jn in range(nneed):
        q = int(wk[W_NEED, jn])
        wf0 = wf1 = wf2 = 0.0
        if mode1:
            psi = wk[W_NX + 2, q]
            c, s = math.cos(psi), math.sin(psi)
            cbr, sbr = cb * c + sb * s, sb * c - cb * s  # cos, sin beta_r, beta_r = beta - psi
            if point:  # (W3)
                d, sl = wk[W_S1, 2 * q + 2], wk[W_S2, 2 * q + 2]
            else:  # (W3a), (W3b)
                if nneed == 1:  # the phasors at the last node
                    sth = zn[1:2 * n:2].copy()
                elif jn == 0:  # sin theta at the node, exact (HarmonicWaves.node_sin_theta)
                    sth = np.empty(n)
                    for i in range(n):
                        sth[i] = math.sin(waves[0, i] * wk[W_NT, q] + waves[1, i])
                else:  # by angle addition from the first needed node (HarmonicWaves.sin_theta)
                    tq0 = wk[W_NT, int(wk[W_NEED, 0])]
                    sq = np.rint((wk[W_NT, q] - tq0) * 1e12) / 1e12
                    sth = np.empty(n)
                    for i in range(n):
                        th0 = waves[0, i] * tq0 + waves[1, i]
                        ws = sq * waves[0, i]
                        sth[i] = math.cos(ws) * math.sin(th0) + math.sin(ws) * math.cos(th0)
                d, sl, mw, found = hull_at(par, waves, hullK, hullm, cbr, sbr, sth)
                if not found:
                    iw[I_REQ] = mw
                    return NEED_WINDOW
            xw, yw = par[P_RX] * cbr * d, par[P_RY] * sbr * d
            wf0, wf1, wf2 = c * xw - s * yw, s * xw + c * yw, par[P_RPSI] * 2.0 * sbr * cbr * sl
        wk[W_WF, jn] = wf0
        wk[W_WF + 1, jn] = wf1
        wk[W_WF + 2, jn] = wf2
    for i in range(6):
        st_new[S_PNEXT + i] = st[S_PNEXT + i]
    st_new[S_HVAL] = st[S_HVAL]
    pbase, hbase = iw[I_PBLK] * blk, iw[I_HBLK] * blk
    for jn in range(nneed):
        q = int(wk[W_NEED, jn])
        kpos, khead = int(wk[W_NPK, q]), int(wk[W_NHK, q])
        if kpos == 0 and khead == 0:
            continue
        e0 = wk[W_NX, q] + wk[W_WF, jn]
        e1 = wk[W_NX + 1, q] + wk[W_WF + 1, jn]
        e2 = wrap_angle(wk[W_NX + 2, q] + wk[W_WF + 2, jn])
        if kpos:
            st_new[S_PNEXT] = kpos + 1
            if inp[I_PDO] == 0.0:
                row = kpos - pbase
                sd = par[P_SDP]
                st_new[S_PVAL] = e0 + sd * noise_p[row, 0] + inp[I_ON]
                st_new[S_PVAL + 1] = e1 + sd * noise_p[row, 1] + inp[I_OE]
                st_new[S_PCNT] += 1
        if khead:
            st_new[S_HNEXT] = khead + 1
            if inp[I_HDO] == 0.0:
                row = khead - hbase
                st_new[S_HVAL] = wrap_angle(e2 + par[P_SDH] * noise_h[row, 0])
                st_new[S_HCNT] += 1
    # ---- commit into st_new, outputs (model.py _outputs)
    st_new[S_T] = wk[W_NT, m - 1]
    st_new[S_J] = j
    last = nneed - 1
    wf0, wf1, wf2 = wk[W_WF, last], wk[W_WF + 1, last], wk[W_WF + 2, last]
    x0, x1, x2 = st_new[S_X], st_new[S_X + 1], st_new[S_X + 2]
    out[0] = st_new[S_PVAL]
    out[1] = st_new[S_PVAL + 1]
    out[2] = st_new[S_HVAL]
    out[3] = st_new[S_PCNT]
    out[4] = st_new[S_HCNT]
    out[5] = x0 + wf0
    out[6] = x1 + wf1
    out[7] = wrap_angle(x2 + wf2)
    out[8] = x0
    out[9] = x1
    out[10] = wrap_angle(x2)
    out[11] = wf0
    out[12] = wf1
    out[13] = wf2
    for i in range(3):
        out[14 + i] = st_new[S_X + 3 + i]
    mx = (out.shape[0] - 27) // 2  # MAX_THRUSTERS: 17 + 2 mx + 10 outputs
    for i in range(mx):
        out[17 + i] = st_new[S_F + i] if i < n_thr else 0.0
        out[17 + mx + i] = st_new[S_F + n_thr + i] if i < n_thr else 0.0
    o = 17 + 2 * mx
    out[o] = wk[W_TX, nt - 1]
    out[o + 1] = wk[W_TY, nt - 1]
    out[o + 2] = wk[W_TN, nt - 1]
    # tau_env: drift (W5) + R(psi)^T b, b = 0 (model.py _tau_env)
    c, s = math.cos(x2), math.sin(x2)
    X = c * 0.0 + s * 0.0
    Y = -s * 0.0 + c * 0.0
    N = 0.0
    if drift_on:
        f0fac = 1.0
        if par[P_SLOW] != 0.0 and harm:
            f0fac = (wk[W_S0, nt - 1] ** 2 + wk[W_S1, nt - 1] ** 2) / par[P_A2]
        cbr = cb * c + sb * s
        sbr = sb * c - cb * s
        X += par[P_KX] * f0fac * cbr
        Y += par[P_KY] * f0fac * sbr
        N -= par[P_KN] * f0fac * 2.0 * sbr * cbr
    out[o + 3] = X
    out[o + 4] = Y
    out[o + 5] = N
    out[o + 6] = 0.0
    out[o + 7] = 0.0
    out[o + 8] = 0.0
    out[o + 9] = wk[W_S0, nt - 1] if harm else 0.0
    return OK
