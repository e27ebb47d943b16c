"""Thruster dynamics of the plant: first-order thrust lag, azimuth slew-rate
limit, thrust saturation and failures; the force follows paper eq. (6).

Over one communication step the commands are held (zero-order hold), so the
thruster states have closed-form solutions and are evaluated exactly at any
time s in [0, h] after the step start (no integration error, no kinks inside
the RK4 stages other than the instant an azimuth reaches its command):

    f(s)     = f_c + (f(0) - f_c) exp(-s / T_f),   f_c = clip(thrust_cmd, -f_max, f_max)   (T1)
    alpha(s) = alpha(0) + sign(D) min(|D|, w_max s),  D = wrap(alpha_cmd - alpha(0))      (T2)

(T1): first-order thrust dynamics (Sorensen 2011, ch. 12; T_f = 0 gives f = f_c at once);
reverse thrust down to -f_max is allowed (an azimuth can also reverse by turning).
(T2): slew-rate limit w_max (rad/s); D in (-pi, pi] is the shortest way round.
A fixed (non-azimuth) thruster always points at alpha0.

Failure (input thruster_failed[i]), from the start of the step in which it is true:
  mode 0: thrust is zero at once and stays zero; mode 1: thrust and angle stay frozen.
After a failure clears, the thruster restarts from its current state.

Generalized force, paper eq. (6) (column i, N = x F_y - y F_x, docs/PAPER.md#eq-6):
    tau = sum_i f_i [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i]                             (T3)
"""
from __future__ import annotations

import math

import numpy as np

from ..common.geometry import wrap_angle
from ..common.jit import helper
from ..common.vessel import MAX_THRUSTERS

#: the thrusters' constants, a kernel record (fmus/common/jit.py), nested in the plant's
THRUSTERS = np.dtype([
    ("n", "i8"),  # thrusters in use
    ("x", "f8", (MAX_THRUSTERS,)),  # m: position in {b}
    ("y", "f8", (MAX_THRUSTERS,)),  # m
    ("f_max", "f8", (MAX_THRUSTERS,)),  # N
    ("azimuth", "u1", (MAX_THRUSTERS,)),  # 1: azimuth, 0: fixed at alpha0 (numba has no bool sub-arrays)
    ("alpha0", "f8", (MAX_THRUSTERS,)),  # rad: direction of a fixed thruster
    ("T_f", "f8"),  # s: thrust time constant of (T1)
    ("slew", "f8"),  # rad/s: w_max of (T2)
    ("fail_mode", "i8"),  # 0: a failed thruster's thrust is zero; 1: frozen
], align=True)

#: a step's plan per thruster (commands held over the step), a kernel record: work of thrusters_at
PLAN = np.dtype([
    ("fc", "f8", (MAX_THRUSTERS,)),  # N: f_c of (T1)
    ("df", "f8", (MAX_THRUSTERS,)),  # N: f(0) - f_c
    ("ct", "f8", (MAX_THRUSTERS,)),  # 1: cos, sin of the target angle
    ("st", "f8", (MAX_THRUSTERS,)),
    ("arm", "f8", (MAX_THRUSTERS,)),  # m: x sin a - y cos a at the target angle, (T3)
    ("reach", "f8", (MAX_THRUSTERS,)),  # s: when the target angle is reached, (T2)
    ("a0", "f8", (MAX_THRUSTERS,)),  # rad: angle at the step's start
    ("sgw", "f8", (MAX_THRUSTERS,)),  # rad/s: sign(D) w_max
    ("f_end", "f8", (MAX_THRUSTERS,)),  # N: thrust at the step's end
    ("a_end", "f8", (MAX_THRUSTERS,)),  # rad: angle at the step's end, wrapped
], align=True)


@helper(error_model="numpy")
def thrusters_at(tr, pl, f0s, a0s, cmd_f, cmd_a, failed, stages, nt):
    """(T1)-(T3) over a step with the commands held: thrust f0s and angle a0s at the start (N,
    rad, per thruster), commands cmd_f (N), cmd_a (rad), failed (1.0 or 0.0); the offsets
    stages[k].s (s since the step's start) of the nt stage times. Writes the plan and the end
    state (pl.f_end, pl.a_end) into pl, stages[k].ex = exp(-s / T_f) and the generalized force
    (stages[k].X, .Y, .N) (N, N, N.m), each offset's sum over the thrusters in thruster order.
    An azimuth at its target angle costs no trigonometry (one moment arm per step)."""
    n = tr.n
    tf = tr.T_f
    for k in range(nt):
        s = stages[k].s
        stages[k].ex = math.exp(-s / tf) if tf > 0 else 0.0  # (T1)
    w = tr.slew
    s_end = stages[nt - 1].s
    ex_end = stages[nt - 1].ex
    for i in range(n):
        fm = tr.f_max[i]
        f0 = f0s[i]
        a0 = a0s[i]
        if failed[i] != 0.0:
            if tr.fail_mode == 0:
                f0 = fc = 0.0
            else:
                fc = f0
            sg = mag = 0.0
        else:
            fc = min(max(cmd_f[i], -fm), fm)
            if tr.azimuth[i] != 0:
                d = wrap_angle(cmd_a[i] - a0)  # (T2): the shortest way round
                sg = 1.0 if d > 0 else -1.0
                mag = abs(d)
            else:
                a0 = tr.alpha0[i]
                sg = mag = 0.0
        df = f0 - fc
        at = a0 + sg * mag  # target angle
        ct, stt = math.cos(at), math.sin(at)
        t_reach = mag / w
        pl.fc[i], pl.df[i], pl.ct[i], pl.st[i] = fc, df, ct, stt
        pl.arm[i] = tr.x[i] * stt - tr.y[i] * ct
        pl.reach[i], pl.a0[i], pl.sgw[i] = t_reach, a0, sg * w
        pl.f_end[i] = fc + df * ex_end
        pl.a_end[i] = wrap_angle(at if s_end >= t_reach else a0 + sg * w * s_end)
    for k in range(nt):
        sk, ek = stages[k].s, stages[k].ex
        x = y = nn = 0.0
        for i in range(n):
            f = pl.fc[i] + pl.df[i] * ek  # (T1)
            if sk >= pl.reach[i]:  # at the target angle (T2)
                x += f * pl.ct[i]
                y += f * pl.st[i]
                nn += f * pl.arm[i]
            else:
                a = pl.a0[i] + pl.sgw[i] * sk
                c, sn = math.cos(a), math.sin(a)
                x += f * c
                y += f * sn
                nn += f * (tr.x[i] * sn - tr.y[i] * c)  # (T3), paper (6)
        stages[k].X, stages[k].Y, stages[k].N = x, y, nn


class ThrusterBank:
    """The thrusters' parameters (and their initial state: no thrust; azimuths forward, fixed
    thrusters at alpha0)."""

    def __init__(self, x, y, f_max, azimuth, alpha0, T_f: float, slew: float, fail_mode: int):
        self.n = len(x)
        self.x = [float(v) for v in x]  # m
        self.y = [float(v) for v in y]  # m
        self.f_max = np.asarray(f_max, float)  # N
        self.azimuth = [bool(a) for a in azimuth]
        self.alpha0 = [float(a) for a in alpha0]  # rad
        self.T_f = float(T_f)  # s
        self.slew = float(slew)  # rad/s
        self.fail_mode = int(fail_mode)
        self.f0 = [0.0] * self.n  # N, delivered thrust at t = 0
        self.alpha_start = [0.0 if az else wrap_angle(a) for a, az in zip(self.alpha0, self.azimuth)]  # rad

    def record_values(self) -> dict:
        """The fields of the :data:`THRUSTERS` record (the thrusters beyond n stay 0)."""
        pad = [0.0] * (MAX_THRUSTERS - self.n)
        return {"n": self.n, "x": self.x + pad, "y": self.y + pad, "f_max": self.f_max.tolist() + pad,
                "azimuth": self.azimuth + [False] * len(pad), "alpha0": self.alpha0 + pad, "T_f": self.T_f,
                "slew": self.slew, "fail_mode": self.fail_mode}
