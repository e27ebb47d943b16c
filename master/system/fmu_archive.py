"""An FMU archive as the master reads it: the modelDescription of a checked archive.

A file that is not a zip archive, a truncated one (a member whose data or checksum does not
read back), or one without a readable ``modelDescription.xml`` is a :class:`SpecError` naming
the file, before any FMU is loaded or run.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

from master.system.spec import SpecError

_MD_CACHE: dict[tuple[str, int, int], Any] = {}


def read_md(fmu: Path | str):
    """The modelDescription of the FMU file ``fmu`` (fmpy's), its archive checked first;
    cached by path, size and modification time."""
    fmu = Path(fmu)
    try:
        st = fmu.stat()
    except OSError as e:
        raise SpecError(fmu, "archive", f"cannot be read: {e.strerror or e}") from None
    key = (str(fmu.resolve()), st.st_size, st.st_mtime_ns)
    md = _MD_CACHE.get(key)
    if md is None:
        check_archive(fmu)
        from fmpy import read_model_description

        try:
            md = read_model_description(str(fmu), validate=False)
        except Exception as e:  # noqa: BLE001 - fmpy raises what the XML parser or zipfile raise
            raise SpecError(fmu, "modelDescription.xml", f"not readable: {type(e).__name__}: {e}") from None
        _MD_CACHE[key] = md
    return md


def check_archive(fmu: Path | str) -> None:
    """Refuse a file that is not a complete zip archive holding ``modelDescription.xml``."""
    fmu = Path(fmu)
    try:
        with zipfile.ZipFile(fmu) as z:
            bad = z.testzip()  # reads every member back against its CRC
            names = set(z.namelist())
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, NotImplementedError) as e:
        raise SpecError(fmu, "archive", f"not a complete FMU (zip) archive: {e}") from None
    if bad is not None:
        raise SpecError(fmu, "archive", f"member {bad!r} is damaged (its data does not match its checksum)")
    if "modelDescription.xml" not in names:
        raise SpecError(fmu, "archive", "has no modelDescription.xml (not an FMU)")


def variables(fmu: Path | str) -> dict[str, Any] | None:
    """The ScalarVariables of ``fmu`` by name, or None when there is no such file."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return None
    return {v.name: v for v in read_md(fmu).modelVariables}


__all__ = ["read_md", "check_archive", "variables"]
