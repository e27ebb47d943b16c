"""Vessel parameters shared, under the same FMI names, by all three FMUs.

Defaults are CyberShip III (CS3), the 1:30 model of the paper (Section 5):

* m = 75 kg, L = 2.27 m, B = 0.4 m (paper Section 5).
* Thruster arms l_y1 = l_y2 = 0.11 m, l_x1 = l_x2 = 0.789 m, l_x3 = 0.636 m;
  max thrust 21.9 N per aft azimuth, 10 N bow azimuth (paper Section 5).
* M and D are **not published** for CS3. Stand-in (docs/PAPER.md#cs3): Fossen's
  offshore supply vessel DP model in nondimensional "Bis" form (Fossen 2011,
  MSS ``supply.m``), scaled to m and L:
      M = m T' M'' T,   D = m sqrt(g/L) T' D'' T,   T = diag(1, 1, L)
  which gives M ~ [[84.6,0,0],[0,141.8,-12.7],[0,-12.7,49.4]] and
  D ~ [[5.58,0,0],[0,18.4,-4.39],[0,-1.45,24.7]].

The FMI names are ``M[i,j]``, ``D[i,j]`` (i, j = 1..3 for surge, sway, yaw),
``n_thrusters`` and per thruster ``thruster[i].x``, ``.y``, ``.f_max``,
``.azimuth``, ``.alpha0``. Units follow the DOF: kg, kg.m, kg.m2 for M and
kg/s, kg.m/s, kg.m2/s for D.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError
from .variables import Var

G = 9.81  # m/s^2, gravity used by the Bis scaling (Fossen 2011)
MAX_THRUSTERS = 6  # documented maximum thruster count of the FMI interface

CS3_MASS = 75.0  # kg, paper Section 5
CS3_LENGTH = 2.27  # m, paper Section 5
CS3_BEAM = 0.4  # m, paper Section 5

# Fossen's supply vessel, nondimensional (Bis) system (docs/PAPER.md#cs3)
BIS_M = np.array([[1.1274, 0.0, 0.0], [0.0, 1.8902, -0.0744], [0.0, -0.0744, 0.1278]])
BIS_D = np.array([[0.0358, 0.0, 0.0], [0.0, 0.1183, -0.0124], [0.0, -0.0041, 0.0308]])


def bis_scaled(m: float, L: float) -> tuple[np.ndarray, np.ndarray]:
    """M = m T' M'' T and D = m sqrt(g/L) T' D'' T with T = diag(1, 1, L)."""
    T = np.diag([1.0, 1.0, L])
    return m * T @ BIS_M @ T, m * math.sqrt(G / L) * T @ BIS_D @ T


CS3_M, CS3_D = bis_scaled(CS3_MASS, CS3_LENGTH)

# (x, y, f_max, azimuth, alpha0) per thruster; CS3 thrusters 1..3 (paper (6), Section 5)
CS3_THRUSTERS = [
    (-0.789, +0.11, 21.9, True, 0.0),  # 1: aft starboard azimuth
    (-0.789, -0.11, 21.9, True, 0.0),  # 2: aft port azimuth
    (+0.636, 0.0, 10.0, True, 0.0),  # 3: bow azimuth
]

_DOF_LEN = (0, 0, 1)  # power of length in each DOF's generalized coordinate


def _mat_unit(base: str, i: int, j: int) -> str:
    p = _DOF_LEN[i] + _DOF_LEN[j]
    mid = {0: "", 1: ".m", 2: ".m2"}[p]
    return {"kg": f"kg{mid}", "kg/s": f"kg{mid}/s"}[base]


@dataclass
class Thruster:
    x: float  # m, longitudinal position in {b} (positive forward)
    y: float  # m, lateral position in {b} (positive starboard)
    f_max: float  # N, maximum thrust magnitude
    azimuth: bool = True  # True: azimuth (angle commanded); False: fixed direction alpha0
    alpha0: float = 0.0  # rad, direction of a fixed thruster (pi/2 = tunnel pushing to starboard)


@dataclass
class VesselParams:
    """Nominal vessel model: M (kg, kg.m, kg.m2), D (kg/s, ...), thrusters."""

    M: np.ndarray = field(default_factory=lambda: CS3_M.copy())
    D: np.ndarray = field(default_factory=lambda: CS3_D.copy())
    thrusters: list[Thruster] = field(default_factory=lambda: [Thruster(*t) for t in CS3_THRUSTERS])

    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters)

    @property
    def x(self) -> np.ndarray:
        return np.array([t.x for t in self.thrusters])

    @property
    def y(self) -> np.ndarray:
        return np.array([t.y for t in self.thrusters])

    @property
    def f_max(self) -> np.ndarray:
        return np.array([t.f_max for t in self.thrusters])

    @property
    def azimuth(self) -> np.ndarray:
        return np.array([t.azimuth for t in self.thrusters], dtype=bool)

    @property
    def alpha0(self) -> np.ndarray:
        return np.array([t.alpha0 for t in self.thrusters])

    def validate(self) -> "VesselParams":
        """Refuse a model no plant, filter or controller can use, naming the
        parameter and the allowed range. The one validator of the shared vessel
        parameters (M, D, thruster layout): every FMU that takes them calls it
        (through :meth:`from_fmi`), so a value refused by one is refused by all.

        * M: finite, M[k,k] > 0, symmetric part positive definite, not singular
          (Fossen 2011 Sec. 6.1: M = M_RB + M_A > 0);
        * D: finite, D[k,k] >= 0, symmetric part positive semi-definite
          (Fossen 2011 Sec. 6.4: linear damping is dissipative, nu' D nu >= 0;
          otherwise the model creates energy);
        * thrusters: 1..MAX_THRUSTERS, finite positions and angles, f_max > 0.
        """
        M, D = np.asarray(self.M, float), np.asarray(self.D, float)
        for name, A in (("M", M), ("D", D)):
            if A.shape != (3, 3) or not np.all(np.isfinite(A)):
                raise ParameterError(f"'{name}' must be a finite 3x3 matrix")
        for k in range(3):
            if M[k, k] <= 0:
                raise ParameterError(f"'M[{k+1},{k+1}]' = {M[k, k]:g} {_mat_unit('kg', k, k)}: must be > 0 "
                                     f"(mass/inertia incl. added mass)")
            if D[k, k] < 0:
                raise ParameterError(f"'D[{k+1},{k+1}]' = {D[k, k]:g} {_mat_unit('kg/s', k, k)}: must be >= 0 "
                                     f"(linear damping dissipates energy)")
        Ms = 0.5 * (M + M.T)
        if np.min(np.linalg.eigvalsh(Ms)) <= 0:
            raise ParameterError("'M' (M[1,1]..M[3,3]) is not positive definite: its symmetric part has an eigenvalue <= 0")
        if np.linalg.cond(M) > 1e12:
            raise ParameterError("'M' is singular to working precision")
        if np.min(np.linalg.eigvalsh(0.5 * (D + D.T))) < -1e-12 * max(1.0, float(np.max(np.abs(D)))):
            raise ParameterError("'D' (D[1,1]..D[3,3]) is not positive semi-definite: its symmetric part has an "
                                 "eigenvalue < 0, the model would create energy")
        if not 1 <= self.n_thrusters <= MAX_THRUSTERS:
            raise ParameterError(f"'n_thrusters' = {self.n_thrusters}: allowed range [1, {MAX_THRUSTERS}]")
        for i, t in enumerate(self.thrusters, 1):
            for attr in ("x", "y", "f_max", "alpha0"):
                if not math.isfinite(getattr(t, attr)):
                    raise ParameterError(f"'thruster[{i}].{attr}' is not finite")
            if t.f_max <= 0:
                raise ParameterError(f"'thruster[{i}].f_max' = {t.f_max:g} N: must be > 0")
        return self

    # -- FMI mapping ---------------------------------------------------
    @classmethod
    def from_fmi(cls, p: dict) -> "VesselParams":
        M = np.array([[p[f"M[{i},{j}]"] for j in range(1, 4)] for i in range(1, 4)], float)
        D = np.array([[p[f"D[{i},{j}]"] for j in range(1, 4)] for i in range(1, 4)], float)
        n = int(p["n_thrusters"])
        if not 1 <= n <= MAX_THRUSTERS:
            raise ParameterError(f"'n_thrusters' = {n}: allowed range [1, {MAX_THRUSTERS}]")
        th = [
            Thruster(
                x=float(p[f"thruster[{i}].x"]),
                y=float(p[f"thruster[{i}].y"]),
                f_max=float(p[f"thruster[{i}].f_max"]),
                azimuth=bool(p[f"thruster[{i}].azimuth"]),
                alpha0=float(p[f"thruster[{i}].alpha0"]),
            )
            for i in range(1, n + 1)
        ]
        return cls(M=M, D=D, thrusters=th).validate()


def vessel_vars() -> list[Var]:
    """FMI parameters of the nominal vessel model, identical in all FMUs."""
    dof = ("surge", "sway", "yaw")
    out: list[Var] = []
    for sym, base, mat, what in (
        ("M", "kg", CS3_M, "mass matrix incl. added mass (rigid body + A)"),
        ("D", "kg/s", CS3_D, "linear damping matrix"),
    ):
        for i in range(3):
            for j in range(3):
                out.append(
                    Var(
                        f"{sym}[{i+1},{j+1}]",
                        causality="parameter",
                        start=float(mat[i, j]),
                        unit=_mat_unit(base, i, j),
                        description=(
                            f"{what}, {dof[i]}-{dof[j]} entry. Default: Fossen supply vessel (Bis) "
                            f"scaled to CS3 m=75 kg, L=2.27 m (docs/PAPER.md#cs3)"
                        ),
                    )
                )
    out.append(
        Var(
            "n_thrusters",
            type="Integer",
            causality="parameter",
            start=len(CS3_THRUSTERS),
            min=1,
            max=MAX_THRUSTERS,
            description=f"number of thrusters in use (1..{MAX_THRUSTERS}); CS3: 3 azimuths (paper Section 5)",
        )
    )
    for i in range(1, MAX_THRUSTERS + 1):
        x, y, fm, az, a0 = CS3_THRUSTERS[i - 1] if i <= len(CS3_THRUSTERS) else (0.0, 0.0, 1.0, True, 0.0)
        src = "paper (6) and Section 5" if i <= len(CS3_THRUSTERS) else "unused when i > n_thrusters"
        out += [
            Var(f"thruster[{i}].x", causality="parameter", start=x, unit="m",
                description=f"thruster {i} longitudinal position in body frame, forward positive ({src})"),
            Var(f"thruster[{i}].y", causality="parameter", start=y, unit="m",
                description=f"thruster {i} lateral position in body frame, starboard positive ({src})"),
            Var(f"thruster[{i}].f_max", causality="parameter", start=fm, unit="N", min=0.0,
                description=f"thruster {i} maximum thrust ({src})"),
            Var(f"thruster[{i}].azimuth", type="Boolean", causality="parameter", start=az,
                description=f"thruster {i} kind: true = azimuth (angle commanded), false = fixed direction alpha0 (tunnel/main propeller)"),
            Var(f"thruster[{i}].alpha0", causality="parameter", start=a0, unit="rad",
                description=f"thruster {i} fixed direction if not azimuth (0 = forward, pi/2 = starboard); ignored for azimuths"),
        ]
    return out
