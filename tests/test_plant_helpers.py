"""Helpers for the vessel-plant tests (in-process plant runs)."""
from __future__ import annotations

from fmus.vessel_plant.model import VesselPlant

QUIET = {"wave.mode": 0, "drift.enable": False, "bias.enable": False}


def plant(**kw) -> VesselPlant:
    """A plant with FMI-named parameters; keyword names use '__' for '.'."""
    return VesselPlant({k.replace("__", "."): v for k, v in kw.items()})


def run(p: VesselPlant, t_end: float, h: float, **inputs):
    """Step p to t_end with communication step h; returns the list of output dicts."""
    n = int(round(t_end / h))
    out = []
    for _ in range(n):
        p.step(h, **inputs)
        out.append(p.output_dict())
    return out
