"""``dpcosim build [--out DIR]``: write the FMUs and the system files."""
from __future__ import annotations

from pathlib import Path

from master.system.build import DEFAULT_OUT, FMU_SPECS, build_all
from master.system.spec import SpecError


def add_arguments(p):
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--only", nargs="*", choices=sorted(FMU_SPECS), help="build only these FMUs")


def main(args) -> int:
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # a file in the way, no permission, a read-only file system
        raise SpecError("--out", args.out, f"cannot be made a folder: {e.strerror or e}") from None
    for path in build_all(args.out, args.only):
        print(f"built {path}")
    return 0
