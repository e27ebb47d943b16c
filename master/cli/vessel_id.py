"""``dpcosim vessel-id VESSEL.toml [--controller dtvsc|pid] [--out FILE]``: the filter's and a
controller's vessel parameters (about 40 values: M, D, thrusters, Froude-scaled tuning) for a
new vessel, from a vessel FMU by simulated manoeuvres or from its main dimensions
(master/studies/vessel_id.py; docs/TOOLS.md "A new vessel").

VESSEL.toml (paths relative to the file)::

    length = 100.0                      # m, length between perpendiculars
    fmu = "hull100.fmu"                 # identify M, D from this vessel FMU ...
    position = ["true.north", "true.east", "true.heading"]   # its outputs: m, m, rad
    # environment = true                # its environment stays on: identify it too
    # main_dimensions = {mass = 8.61e6}                      # ... or from L and the mass (kg,
    #                                                        # displacement); without it, from
    # main_dimensions = {B = 20.0, T = 6.0, Cb = 0.7}        # rho Cb L B T (a guess, stated)
    [start_values]                      # FMU parameters for the manoeuvres (optional)
    "noise.position" = 0.0
    [[thruster]]                        # one per thruster
    x = -45.0                           # m, forward positive
    y = 6.0                             # m, starboard positive
    f_max = 4.0e5                       # N
    azimuth = true                      # false: fixed direction alpha0 (rad)
    thrust = "azi1.thrust_demand"       # FMU input, N
    angle = "azi1.angle_demand"         # FMU input, rad (azimuths)
    delivered = ["azi1.thrust_actual", "azi1.angle_actual"]  # optional FMU outputs

Prints (or writes) ``[parameters.ekf]`` and ``[parameters.ctrl]`` tables for a scenario
file, or for a .ssd's ParameterSet. ``Ts`` is not among them: set it to the
communication step you choose. The identification from an FMU needs the vessel's
environment off (``[start_values]``), or ``environment = true``: then it identifies a
constant environmental force too. Where the data cannot give positive M and D it stops
with one line (exit 2).
"""
from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np

_CONTROLLERS = {"dtvsc": ("fmus.dtvsc.fmu", "DtvscFmu"), "pid": ("fmus.dp_pid.fmu", "DpPidFmu")}


def add_arguments(p) -> None:
    p.add_argument("vessel", type=Path, help="VESSEL.toml (see the module doc / docs/TOOLS.md)")
    p.add_argument("--controller", choices=sorted(_CONTROLLERS), default="dtvsc", help="controller FMU (default dtvsc)")
    p.add_argument("--level", type=float, default=0.02,
                   help="manoeuvre force as a fraction of the thrusters' capacity per DOF (default 0.02)")
    p.add_argument("--duration", type=float, default=300.0, help="length of each manoeuvre, s (default 300)")
    p.add_argument("--out", type=Path, default=None, help="write the TOML here (default: print it)")


def _thrusters(cfg):
    out = []
    for i, t in enumerate(cfg.get("thruster", []), 1):
        try:
            out.append((float(t["x"]), float(t["y"]), float(t["f_max"]), bool(t.get("azimuth", True)),
                        float(t.get("alpha0", 0.0))))
        except KeyError as e:
            raise ValueError(f"thruster {i}: missing key {e}") from None
    if not out:
        raise ValueError("no [[thruster]] tables")
    return out


def main(args) -> int:
    import importlib

    from master.studies import vessel_id as V

    try:
        cfg = tomllib.loads(args.vessel.read_text())
        L = float(cfg["length"])
        th = _thrusters(cfg)
        if "fmu" in cfg:
            tt = cfg["thruster"]
            iface = V.VesselInterface(
                position=tuple(cfg["position"]), thrust=[t["thrust"] for t in tt], angle=[t.get("angle") for t in tt],
                thrusters=th, delivered=[tuple(t["delivered"]) for t in tt] if all("delivered" in t for t in tt) else None,
                start_values=cfg.get("start_values", {}))
            env_on = cfg.get("environment", False)
            if not isinstance(env_on, bool):
                raise ValueError(f"'environment' = {env_on!r}: must be true or false")
            r = V.identify(args.vessel.parent / cfg["fmu"], iface, level=args.level, duration=args.duration,
                           environment=env_on)
            M, D = r.M, r.D
            found = (f"D the secant at the speeds the forces alone hold, {np.array2string(r.speed, precision=4)}; "
                     f"environment found {np.array2string(r.env, precision=4)} N, N, N.m" if env_on else
                     f"speeds reached {np.array2string(r.speed, precision=4)}")
            how = (f"identified from {cfg['fmu']} (level {args.level:g}, {args.duration:g} s per DOF); {found}; "
                   f"rms equation error / |tau| {np.array2string(r.fit_rms, precision=3)}")
        elif "main_dimensions" in cfg:
            md = cfg["main_dimensions"]
            unknown = set(md) - {"mass", "B", "T", "Cb"}
            if unknown:
                raise ValueError(f"main_dimensions: unknown keys {sorted(unknown)}; allowed mass (kg), B, T (m), Cb")
            num = {k: float(v) for k, v in md.items()}
            m, M, D = V.from_main_dimensions(L, num.get("B"), num.get("T"), num.get("Cb"), mass=num.get("mass"))
            if "mass" in num:
                how = f"from the length and the mass {m:.4g} kg (given), Fossen supply vessel Bis model"
            else:
                how = (f"from the length and the mass rho Cb L B T = {m:.4g} kg with Cb = {num['Cb']:g}, a FALLBACK: "
                       "the loop is sensitive to the mass, give 'mass' (kg, the displacement) if it is known; "
                       "Fossen supply vessel Bis model")
                print(f"dpcosim vessel-id: note: no 'mass' in main_dimensions: {m:.4g} kg from Cb = {num['Cb']:g}",
                      file=sys.stderr)
        else:
            raise ValueError("give either 'fmu' (with 'position') or 'main_dimensions'")
    except (OSError, KeyError, TypeError, ValueError, RuntimeError, tomllib.TOMLDecodeError) as e:
        print(f"dpcosim vessel-id: {args.vessel}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    from fmus.mr_ekf.fmu import MrEkfFmu

    mod, cls = _CONTROLLERS[args.controller]
    ctrl_cls = getattr(importlib.import_module(mod), cls)
    pars = {"ekf": V.vessel_parameters(MrEkfFmu, M, D, th, L), "ctrl": V.vessel_parameters(ctrl_cls, M, D, th, L)}
    text = f"# {args.vessel.name}: M, D {how}\n# other values: CS3 defaults Froude-scaled to L = {L:g} m\n" + V.to_toml(pars)
    if args.out:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0
