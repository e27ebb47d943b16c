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

Generalized force, paper eq. (6) (column i, N = x F_y - y F_x, READING-NOTES):
    tau = sum_i f_i [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i]                             (T3)
"""
from __future__ import annotations

import math

import numpy as np

from ..common.geometry import wrap_angle


class ThrusterBank:
    def __init__(self, x, y, f_max, azimuth, alpha0, T_f: float, slew: float, fail_mode: int):
        self.n = len(x)
        self.x = [float(v) for v in x]  # m
        self.y = [float(v) for v in y]  # m
        self.f_max = np.asarray(f_max, float)  # N
        self._fm = self.f_max.tolist()  # N, as plain floats for plan()
        self.azimuth = [bool(a) for a in azimuth]
        self.alpha0 = [float(a) for a in alpha0]  # rad
        self.T_f = float(T_f)  # s
        self.slew = float(slew)  # rad/s
        self.fail_mode = int(fail_mode)
        self.f = [0.0] * self.n  # N, delivered thrust
        # rad, wrapped; azimuths start at 0 (forward), fixed thrusters point at alpha0
        self.alpha = [0.0 if az else wrap_angle(a) for a, az in zip(self.alpha0, self.azimuth)]

    def plan(self, thrust_cmd, alpha_cmd, failed):
        """Per thruster (f0, f_c, alpha0, direction, |D|) for the held commands."""
        pl = []
        for i, fm in enumerate(self._fm):
            f0, a0 = self.f[i], self.alpha[i]
            if failed[i]:
                if self.fail_mode == 0:
                    pl.append((0.0, 0.0, a0, 0.0, 0.0))
                else:
                    pl.append((f0, f0, a0, 0.0, 0.0))
                continue
            fc = min(max(float(thrust_cmd[i]), -fm), fm)
            if self.azimuth[i]:
                d = wrap_angle(float(alpha_cmd[i]) - a0)
                pl.append((f0, fc, a0, 1.0 if d > 0 else -1.0, abs(d)))
            else:
                pl.append((f0, fc, self.alpha0[i], 0.0, 0.0))
        return pl

    def evaluate(self, plan, s):
        """Tau rows X, Y, N (lists over the offsets s, in s since the step start) and the
        thruster state (thrust list, angle list) at the last offset. Plain floats: a
        settled azimuth (or a fixed thruster) costs no trigonometry and one moment arm."""
        s = [float(v) for v in s]
        m = len(s)
        X = [0.0] * m
        Y = [0.0] * m
        N = [0.0] * m
        if self.T_f > 0:
            ex = [math.exp(-v / self.T_f) for v in s]
        else:
            ex = [0.0] * m
        w = self.slew
        s_end, s_min = s[-1], min(s)
        f_end, a_end = [], []
        for (f0, fc, a0, sg, mag), xi, yi in zip(plan, self.x, self.y):
            df = f0 - fc
            at = a0 + sg * mag  # target angle
            ct, st = math.cos(at), math.sin(at)
            t_reach = mag / w
            if s_min >= t_reach:  # at the target angle at every offset
                arm = xi * st - yi * ct
                for k in range(m):
                    f = fc + df * ex[k]
                    X[k] += f * ct
                    Y[k] += f * st
                    N[k] += f * arm
            else:
                for k in range(m):
                    f = fc + df * ex[k]
                    if s[k] >= t_reach:
                        c, sn = ct, st
                    else:
                        a = a0 + sg * w * s[k]
                        c, sn = math.cos(a), math.sin(a)
                    X[k] += f * c
                    Y[k] += f * sn
                    N[k] += f * (xi * sn - yi * c)
            f_end.append(fc + df * ex[-1])
            a_end.append(at if s_end >= t_reach else a0 + sg * w * s_end)
        return X, Y, N, f_end, a_end
