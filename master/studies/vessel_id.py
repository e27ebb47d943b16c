"""Re-parametrize the filter and the controllers for a new vessel: M and D from a
vessel FMU by simulated manoeuvres, or from main dimensions, and every other
dimensional default Froude-scaled from CyberShip III.

The filter (mr_ekf) and the controllers (dtvsc, dp_pid) need about 40 values for
a vessel: M and D (18), the thrusters (5 each) and the force-, speed- and
time-like tuning values. :func:`vessel_parameters` returns them all as FMI start
values for the ``ekf`` and ``ctrl`` components (docs/TOOLS.md, "A new vessel").

M and D, two ways:

* :func:`identify` (a vessel FMU): from rest, one manoeuvre per DOF with a
  constant generalized force ``level`` x the thrusters' capacity in that DOF
  alone (allocated by fmus.common.allocation, so surge, sway and yaw are excited
  one at a time), recording position and heading (and the delivered thrust and
  angle when the FMU has them). Per DOF k, the body velocity is the rotated
  central difference of the recorded position, nu = R(psi)^T d eta/dt (paper
  (2)), and (M_kk, D_kk) is the least-squares fit of the equation error
  M_kk nu_k_dot + D_kk nu_k = tau_k(t) (Ljung 1999, sec. 7.3, linear regression
  of an ARX-type model): the linear model (1) that best matches the vessel over
  the speeds of the manoeuvre, quadratic damping included in its secant. This
  needs the vessel's environment switched off (its start values).
  With ``environment=True``, for a vessel whose environment cannot be switched
  off: no thrust for the first third of each run, then the force; the fit is
  M_kk nu_k_dot + D_l nu_k + D_q |nu_k| nu_k - [R(psi)^T b]_k = tau_k(t) with b a
  constant environmental force in {n} (wind, current, wave drift: the bias of
  paper (3)) identified with them, and D_kk = D_l + D_q v, the secant at the speed
  v the force alone holds. The thrust-free third is what tells the environment
  from the vessel (with a constant tau throughout, tau and b would be one and the
  same regressor). M and D come out diagonal: couplings (sway-yaw) are not
  identified. Where the data cannot give M_kk > 0 and D_kk > 0, :func:`identify`
  refuses (RuntimeError, one line naming the DOF and what it found).
* :func:`from_main_dimensions` (L, and the mass, or B, T and C_B): the displacement
  m (kg) as given, or, as a fallback only, rho C_B L B T; then Fossen's supply
  vessel in Bis form scaled to m and L (Fossen 2011 App. D;
  fmus.common.vessel.bis_scaled), the same stand-in as CyberShip III's. A block
  coefficient is a guess at the mass (a light vessel's can be several times below
  a plausible 0.7), and the loop is sensitive to the mass: too large a one can make
  it unstable.

The rest: every parameter of the FMU with a dimensional unit is its CS3 default
Froude-scaled (Froude similarity, e.g. Fossen 2011 sec. 6.1 on model scale): with
length ratio k_L = L / 2.27 m, time scales as sqrt(k_L) and a unit kg^a m^b s^c as
k_m^a k_L^b sqrt(k_L)^c (radians do not scale), where k_m, the "mass" ratio, is
taken from the installed thrust (see :func:`vessel_parameters`), as for a
geometrically similar vessel it would be m / 75 kg. Dimensionless values
(lambda1, theta, gates) stay. The sample time ``Ts`` is left out: it is the
communication step the user chooses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmus.common.allocation import AllocatorConfig, ThrustAllocator
from fmus.common.variables import UNITS
from fmus.common.vessel import CS3_LENGTH, CS3_THRUSTERS, MAX_THRUSTERS, bis_scaled

RHO_SEA = 1025.0  # kg/m3
DOFS = ("surge", "sway", "yaw")


@dataclass
class VesselInterface:
    """How to drive and read a vessel FMU for :func:`identify`.

    position: output names of north (m), east (m), heading (rad).
    thrust, angle: per thruster the input names of thrust (N) and angle (rad)
      (angle None for a fixed thruster).
    thrusters: per thruster (x m, y m, f_max N, azimuth bool, alpha0 rad).
    delivered: optional per thruster (thrust output, angle output) names.
    start_values: FMU parameters for the manoeuvres (e.g. sensor noise and
      environmental forces off: the identification wants the hull alone)."""

    position: tuple[str, str, str]
    thrust: list[str]
    angle: list[str | None]
    thrusters: list[tuple[float, float, float, bool, float]]
    delivered: list[tuple[str, str]] | None = None
    start_values: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.thrusters)
        if not 1 <= n <= MAX_THRUSTERS:
            raise ValueError(f"thrusters: {n} given, allowed 1..{MAX_THRUSTERS}")
        if len(self.thrust) != n or len(self.angle) != n or (self.delivered and len(self.delivered) != n):
            raise ValueError("thrust, angle (and delivered) need one entry per thruster")


@dataclass
class IdResult:
    M: np.ndarray  # 3x3, kg, kg, kg.m2 (diagonal)
    D: np.ndarray  # 3x3, kg/s, kg/s, kg.m2/s (diagonal)
    tau: np.ndarray  # (3,) generalized force of each manoeuvre, N, N, N.m
    speed: np.ndarray  # (3,) where D is the secant: the final speed, or the speed the force alone holds: m/s, m/s, rad/s
    fit_rms: np.ndarray  # (3,) rms equation error / |tau|, 1
    env: np.ndarray  # (3,) environment=True: the environment's force each DOF's fit found, [R(psi)^T b]_k at
    #                  the start, N, N, N.m (else 0)
    D_quad: np.ndarray  # (3,) environment=True: quadratic damping found, kg/m, kg/m, kg.m2 (else 0)


def from_main_dimensions(L: float, B: float | None = None, T: float | None = None, Cb: float | None = None,
                         mass: float | None = None, rho: float = RHO_SEA) -> tuple[float, np.ndarray, np.ndarray]:
    """(m kg, M, D) from the length L (m) and the mass (displacement, kg), or, without the
    mass, from beam B, draught T (m) and block coefficient Cb (1): m = rho Cb L B T (a
    fallback: a guess at the mass). Given both, the mass is used."""
    if not (L is not None and math.isfinite(L) and L > 0):
        raise ValueError(f"'length' = {L!r} m: must be finite and > 0")
    if mass is not None:
        if not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"'mass' = {mass!r} kg: must be finite and > 0")
        m = float(mass)
    else:
        for name, v in (("B", B), ("T", T), ("Cb", Cb)):
            if v is None:
                raise ValueError(f"no 'mass' (kg, the displacement) and no '{name}' for the fallback rho Cb L B T")
        for name, v in (("B", B), ("T", T)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"'{name}' = {v!r} m: must be finite and > 0")
        if not (0 < Cb <= 1):
            raise ValueError(f"'Cb' = {Cb!r}: allowed range (0, 1]")
        m = rho * Cb * L * B * T
    M, D = bis_scaled(m, L)
    return m, M, D


def _capacity_tau(iface: VesselInterface, k: int, level: float):
    """Thrust, angle commands giving level x the largest pure force in DOF k."""
    th = iface.thrusters
    cfg = AllocatorConfig(np.array([t[0] for t in th]), np.array([t[1] for t in th]), np.array([t[2] for t in th]),
                          np.array([t[3] for t in th], bool), np.array([t[4] for t in th]), reversible=True)
    al = ThrustAllocator(cfg)
    e = np.eye(3)[k]
    lo, hi = 0.0, 1.0
    while al.allocate(e * hi).feasible and hi < 1e12:  # largest pure force the thrusters meet
        lo, hi = hi, hi * 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if al.allocate(e * mid).feasible else (lo, mid)
    tau = e * lo * level
    a = al.allocate(tau)
    return tau, a.thrust, a.alpha


def _run(fmu: Path, iface: VesselInterface, thrust, alpha, duration: float, step: float, t_on: float):
    """The manoeuvre: the angles from t = 0, no thrust before t_on (s), the thrust from t_on
    (from t = 0 where t_on is 0)."""
    from fmpy import simulate_fmu

    names, vals, off = [], [], []
    for i, n in enumerate(iface.thrust):
        names.append(n)
        vals.append(float(thrust[i]))
        off.append(0.0)
        if iface.angle[i]:
            names.append(iface.angle[i])
            vals.append(float(alpha[i]))
            off.append(float(alpha[i]))
    dtype = [("time", np.float64)] + [(n, np.float64) for n in names]
    rows = [(0.0, *off), (t_on, *off), (t_on, *vals)] if t_on > 0 else [(0.0, *vals)]
    sig = np.array(rows + [(duration, *vals)], dtype=dtype)
    outs = list(iface.position) + [v for pair in (iface.delivered or []) for v in pair]
    r = simulate_fmu(str(fmu), start_time=0.0, stop_time=duration, step_size=step, output_interval=step,
                     start_values=dict(iface.start_values), input=sig, output=outs)
    return r


def identify(fmu: Path | str, iface: VesselInterface, level: float = 0.02, duration: float = 300.0,
             step: float = 0.5, environment: bool = False) -> IdResult:
    """M and D (diagonal) of a vessel FMU from three simulated manoeuvres (module doc).

    level: fraction of the pure-DOF thrust capacity used (0.02: DP speeds, a few
    tenths of m/s on a 100 m vessel); duration (s) and step (s) of each run.
    environment: False, the vessel's environment is off (``iface.start_values``): the
    thrust from t = 0 and the fit M_kk nu_dot + D_kk nu = tau; True, it may be on: the thrust
    on from a third of the duration and the fit with quadratic damping and a constant
    environmental force (module doc), D_kk the secant where the force alone holds the vessel."""
    if not (0 < level <= 1):
        raise ValueError(f"'level' = {level!r}: allowed range (0, 1]")
    if not (math.isfinite(duration) and duration >= 30.0 * step and step > 0):
        raise ValueError(f"'duration' = {duration!r} s: must be at least 30 steps of {step!r} s")
    fmu = Path(fmu)
    th = iface.thrusters
    x, y = np.array([t[0] for t in th]), np.array([t[1] for t in th])
    M, D = np.zeros((3, 3)), np.zeros((3, 3))
    taus, speeds, rms, env, quad = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    t_on = step * round(duration / 3.0 / step) if environment else 0.0  # on a communication point
    for k in range(3):
        tau, thrust, alpha = _capacity_tau(iface, k, level)
        r = _run(fmu, iface, thrust, alpha, duration, step, t_on)
        t = r["time"]
        n, e, psi = (np.asarray(r[c], float) for c in iface.position)
        dn, de, dpsi = (np.gradient(v, t) for v in (n, e, psi))
        c, s = np.cos(psi), np.sin(psi)
        nu = np.vstack([c * dn + s * de, -s * dn + c * de, dpsi])  # R(psi)^T eta_dot, paper (2)
        v = nu[k]
        vdot = np.gradient(v, t)
        if iface.delivered:  # the generalized force actually delivered, paper (5)-(6)
            f = np.vstack([np.asarray(r[a], float) for a, _ in iface.delivered])
            a = np.vstack([np.asarray(r[b], float) for _, b in iface.delivered])
            tk = [np.sum(f * np.cos(a), 0), np.sum(f * np.sin(a), 0),
                  np.sum(x[:, None] * f * np.sin(a) - y[:, None] * f * np.cos(a), 0)][k]
        else:
            tk = np.where(t >= t_on - 1e-9, tau[k], 0.0)
        # the environment's share of DOF k: [R(psi)^T b]_k, b = (b_n, b_e, b_psi) constant in {n}
        bias = [np.column_stack([c, s]), np.column_stack([-s, c]), np.ones((len(t), 1))][k]
        sel = slice(2, len(t) - 2)  # central differences only
        if environment:
            A = np.column_stack([vdot[sel], v[sel], np.abs(v[sel]) * v[sel], -bias[sel]])
        else:
            A = np.column_stack([vdot[sel], v[sel]])
        sol, *_ = np.linalg.lstsq(A, tk[sel], rcond=None)
        if environment:
            m_kk, d_l, d_q = float(sol[0]), float(sol[1]), float(sol[2])
            v_tau = _holding_speed(tau[k], d_l, d_q)
            d_kk = d_l + d_q * v_tau  # the secant of D_l v + D_q |v| v where the force alone holds the vessel
        else:
            m_kk, d_kk, d_q, v_tau = float(sol[0]), float(sol[1]), 0.0, float(v[-3])  # the run's final speed
        if not (m_kk > 0 and d_kk > 0):
            hint = "" if environment else "; if its environment cannot be switched off, identify it too ('environment')"
            raise RuntimeError(f"{DOFS[k]}: the manoeuvres give M = {m_kk:.4g}, D = {d_kk:.4g}, not both > 0: these "
                               f"data cannot identify the vessel (a longer 'duration', another 'level', or the "
                               f"vessel's own M and D{hint})")
        M[k, k], D[k, k], quad[k] = m_kk, d_kk, d_q
        taus[k], speeds[k] = tau[k], v_tau
        rms[k] = float(np.sqrt(np.mean((A @ sol - tk[sel]) ** 2)) / abs(tau[k]))
        env[k] = float(bias[0] @ sol[3:]) if environment else 0.0  # at the start heading
    return IdResult(M, D, taus, speeds, rms, env, quad)


def _holding_speed(tau: float, d_l: float, d_q: float) -> float:
    """The speed v >= 0 at which D_l v + D_q v^2 = tau > 0 (the force alone holds the vessel there);
    for D_q <= 0, or no such root, tau / D_l (0 if D_l <= 0: then the fit is refused anyway)."""
    disc = d_l * d_l + 4.0 * d_q * tau
    if d_q > 0 and disc >= 0:
        den = d_l + math.sqrt(disc)
        if den > 0:
            return 2.0 * tau / den  # the positive root, without cancellation
    return tau / d_l if d_l > 0 else 0.0


def _scale(unit: str | None, k_m: float, k_L: float) -> float:
    if not unit:
        return 1.0
    ex = UNITS.get(unit, {})
    return k_m ** ex.get("kg", 0) * k_L ** ex.get("m", 0) * math.sqrt(k_L) ** ex.get("s", 0)


# parameters that describe the vessel itself or a choice, never scaled from CS3 (thr.timing: the
# host's schedule, like Ts)
_NOT_SCALED = ("M[", "D[", "n_thrusters", "thruster[", "Ts", "wave_id.", "nu_source", "thr.timing")


def vessel_parameters(adapter_cls, M, D, thrusters, L: float) -> dict[str, Any]:
    """FMI start values of one of our FMUs (an FmuAdapter class: mr_ekf, dtvsc, dp_pid)
    for a vessel of length L (m): M, D, the thrusters, and every other dimensional
    default Froude-scaled from CS3 (module doc), with k_m = the ratio of installed
    thrust (sum of f_max) to CS3's 53.8 N: the forces a DP system handles (bias,
    integral clamp, thruster disturbance) scale with what its thrusters can push."""
    M, D = np.asarray(M, float), np.asarray(D, float)
    k_L = L / CS3_LENGTH
    k_m = sum(float(t[2]) for t in thrusters) / sum(t[2] for t in CS3_THRUSTERS)
    out: dict[str, Any] = {}
    for sym, A in (("M", M), ("D", D)):
        for i in range(3):
            for j in range(3):
                out[f"{sym}[{i + 1},{j + 1}]"] = float(A[i, j])
    out["n_thrusters"] = len(thrusters)
    for i, (tx, ty, fm, az, a0) in enumerate(thrusters, 1):
        out.update({f"thruster[{i}].x": float(tx), f"thruster[{i}].y": float(ty), f"thruster[{i}].f_max": float(fm),
                    f"thruster[{i}].azimuth": bool(az), f"thruster[{i}].alpha0": float(a0)})
    for v in adapter_cls.declare():
        if v.causality != "parameter" or v.type != "Real" or v.name.startswith(_NOT_SCALED):
            continue
        f = _scale(v.unit, k_m, k_L)
        if f != 1.0:
            out[v.name] = float(v.start) * f
    if any(v.name == "ref.derive" for v in adapter_cls.declare()):
        # The reference's V, rho* and K scaled above take effect only with ref.derive = false.
        # The capability rule (ref.derive = true) sets K = D_ii/M_ii, the hull's own damping
        # rate: right for CS3, but for a large, lightly damped hull (the 100 m test hull) so
        # soft a position loop that it drifts out of a 1 m footprint in station keeping.
        out["ref.derive"] = False
    return out


def to_toml(params: dict[str, dict[str, Any]]) -> str:
    """``[parameters.<component>]`` tables for a scenario file."""
    lines = []
    for comp, pars in params.items():
        lines.append(f"[parameters.{comp}]")
        for k, v in pars.items():
            val = ("true" if v else "false") if isinstance(v, bool) else repr(v)
            lines.append(f'"{k}" = {val}')
        lines.append("")
    return "\n".join(lines)


__all__ = ["IdResult", "VesselInterface", "from_main_dimensions", "identify", "to_toml", "vessel_parameters"]
