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
from pathlib import Path

import numpy as np

from master.cli.options import number as _number_option
from master.system.spec import SpecError, array, boolean, number, read_toml, required, string, table, unknown_keys

_CONTROLLERS = {"dtvsc": ("fmus.dtvsc.fmu", "DtvscFmu"), "pid": ("fmus.dp_pid.fmu", "DpPidFmu")}


def add_arguments(p) -> None:
    p.add_argument("vessel", type=Path, help="VESSEL.toml (see the module doc / docs/TOOLS.md)")
    p.add_argument("--controller", choices=sorted(_CONTROLLERS), default="dtvsc", help="controller FMU (default dtvsc)")
    p.add_argument("--level", type=_number_option(0.0, 1.0, lo_open=True), default=0.02,
                   help="manoeuvre force as a fraction of the thrusters' capacity per DOF (default 0.02)")
    p.add_argument("--duration", type=_number_option(0.0, lo_open=True, unit="s"), default=300.0,
                   help="length of each manoeuvre, s (default 300)")
    p.add_argument("--out", type=Path, default=None, help="write the TOML here (default: print it)")


class VesselError(SpecError):
    """A VESSEL.toml that cannot be used: file, key and reason."""


def _thrusters(path, cfg):
    out = []
    if not cfg.get("thruster"):
        raise VesselError(path, "thruster", "no [[thruster]] tables: one per thruster, with x, y (m) and f_max (N)")
    for i, t in enumerate(array(path, "thruster", cfg["thruster"], error=VesselError)):
        k = f"thruster[{i}]"
        t = table(path, k, t, error=VesselError)
        unknown_keys(path, f"{k}.", t, ("x", "y", "f_max", "azimuth", "alpha0", "thrust", "angle", "delivered"),
                     error=VesselError)
        out.append((number(path, f"{k}.x", required(path, t, "x", "m, forward positive", f"{k}.", VesselError),
                           unit="m", error=VesselError),
                    number(path, f"{k}.y", required(path, t, "y", "m, starboard positive", f"{k}.", VesselError),
                           unit="m", error=VesselError),
                    number(path, f"{k}.f_max", required(path, t, "f_max", "N", f"{k}.", VesselError), 0.0,
                           lo_open=True, unit="N", error=VesselError),
                    boolean(path, f"{k}.azimuth", t.get("azimuth", True), error=VesselError),
                    number(path, f"{k}.alpha0", t.get("alpha0", 0.0), unit="rad", error=VesselError)))
    return out


_TOP = ("length", "fmu", "position", "environment", "main_dimensions", "start_values", "thruster")


def _read(path: Path):
    """The vessel file checked: (length m, thrusters, cfg)."""
    cfg = read_toml(path, VesselError)
    unknown_keys(path, "", cfg, _TOP, error=VesselError)
    L = number(path, "length", required(path, cfg, "length", "m, length between perpendiculars", error=VesselError),
               0.0, lo_open=True, unit="m", error=VesselError)
    th = _thrusters(path, cfg)
    if "fmu" in cfg:
        string(path, "fmu", cfg["fmu"], error=VesselError)
        pos = array(path, "position", required(path, cfg, "position", "the FMU's n, e, psi outputs", error=VesselError),
                    min_len=3, error=VesselError)
        for i, v in enumerate(pos):
            string(path, f"position[{i}]", v, error=VesselError)
        for i, t in enumerate(cfg["thruster"]):
            string(path, f"thruster[{i}].thrust", required(path, t, "thrust", "the FMU's thrust input", f"thruster[{i}].",
                                                           VesselError), error=VesselError)
        table(path, "start_values", cfg.get("start_values", {}), error=VesselError)
        boolean(path, "environment", cfg.get("environment", False), error=VesselError)
        if not (path.parent / cfg["fmu"]).is_file():
            raise VesselError(path, "fmu", f"no such file {path.parent / cfg['fmu']}")
    elif "main_dimensions" in cfg:
        md = table(path, "main_dimensions", cfg["main_dimensions"], error=VesselError)
        unknown_keys(path, "main_dimensions.", md, ("mass", "B", "T", "Cb"), error=VesselError)
        if "mass" in md:
            number(path, "main_dimensions.mass", md["mass"], 0.0, lo_open=True, unit="kg", error=VesselError)
        for k, what in (("B", "m, beam"), ("T", "m, draught"), ("Cb", "block coefficient")):
            if "mass" not in md:  # the fallback rho Cb L B T needs all three
                required(path, md, k, f"{what} (or 'mass', kg, the displacement)", "main_dimensions.", VesselError)
            if k in md:
                number(path, f"main_dimensions.{k}", md[k], 0.0, 1.0 if k == "Cb" else None, lo_open=True,
                       error=VesselError)
    else:
        raise VesselError(path, "fmu", "give either 'fmu' (with 'position') or 'main_dimensions'")
    return L, th, cfg


def main(args) -> int:
    import importlib

    from master.studies import vessel_id as V

    L, th, cfg = _read(args.vessel)  # a bad file: one line naming the key, exit 2 (master.cli)
    try:
        if "fmu" in cfg:
            tt = cfg["thruster"]
            iface = V.VesselInterface(
                position=tuple(cfg["position"]), thrust=[t["thrust"] for t in tt], angle=[t.get("angle") for t in tt],
                thrusters=th, delivered=[tuple(t["delivered"]) for t in tt] if all("delivered" in t for t in tt) else None,
                start_values=cfg.get("start_values", {}))
            env_on = cfg.get("environment", False)  # a boolean (_read)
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
    except (KeyError, ValueError, RuntimeError) as e:  # what the FMU or the identification refused
        raise VesselError(args.vessel, "fmu" if "fmu" in cfg else "main_dimensions",
                          f"{type(e).__name__}: {e}") from None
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
