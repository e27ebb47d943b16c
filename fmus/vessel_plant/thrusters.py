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
        thruster state (thrust list, angle list) at the last offset. Plain floats, offset by
        offset, each offset's sums over the thrusters in thruster order (the doubles of the
        per-offset formula (T1)-(T3)); an azimuth at its target angle costs no trigonometry
        and one moment arm, computed once per step."""
        s = [float(v) for v in s]
        if self.T_f > 0:
            ex = [math.exp(-v / self.T_f) for v in s]
        else:
            ex = [0.0] * len(s)
        w = self.slew
        s_end = s[-1]
        f_end, a_end, per = [], [], []
        cos, sin = math.cos, math.sin
        for (f0, fc, a0, sg, mag), xi, yi in zip(plan, self.x, self.y):
            df = f0 - fc
            at = a0 + sg * mag  # target angle
            ct, st = cos(at), sin(at)
            t_reach = mag / w
            per.append((fc, df, ct, st, xi * st - yi * ct, t_reach, a0, sg * w, xi, yi))
            f_end.append(fc + df * ex[-1])
            a_end.append(at if s_end >= t_reach else a0 + sg * w * s_end)
        X, Y, N = [], [], []
        for sk, ek in zip(s, ex):
            x = y = n = 0.0
            for fc, df, ct, st, arm, t_reach, a0, sgw, xi, yi in per:
                f = fc + df * ek  # (T1)
                if sk >= t_reach:  # at the target angle (T2)
                    x += f * ct
                    y += f * st
                    n += f * arm
                else:
                    a = a0 + sgw * sk
                    c, sn = cos(a), sin(a)
                    x += f * c
                    y += f * sn
                    n += f * (xi * sn - yi * c)
            X.append(x)
            Y.append(y)
            N.append(n)
        return X, Y, N, f_end, a_end
