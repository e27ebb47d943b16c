"""Read back a run folder's ``timeseries.csv``: the one CSV reader of dpcosim.

The master's recorder (:mod:`master.engine.observers`) writes a header line and
one row per recorded sample, every value with ``%.9g``, each row ending in a
newline and flushed every few hundred rows. A run killed while writing (SIGKILL,
power loss) therefore leaves at most one torn line, the last one, without its
final newline. :func:`read_timeseries` drops exactly that line and refuses any
other malformed row, naming the file and the line; the plots, the fault metrics,
the studies, the tests, the benchmarks and ``dpcosim identify`` all read through it (a
recording from elsewhere in the same CSV layout reads the same way; CRLF line
ends and spaces around fields are accepted).
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from master.system.spec import SpecError


class TimeseriesError(SpecError):
    """A timeseries.csv that cannot be read: file, line or column, and why."""


_TS_CACHE: dict[tuple, dict[str, np.ndarray]] = {}


def read_timeseries(path: Path | str, columns: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """Columns of a ``timeseries.csv`` as float arrays (``time`` always).

    A partial last line (a run killed while writing) is dropped, every other
    malformed row raises ``ValueError`` naming the file and line; a file with a
    header and no rows gives empty arrays. ``columns``: the columns wanted
    (``time`` is always included), ``ValueError`` naming a missing one; None:
    every column, in file order. The parsed file is cached by (path, size,
    mtime); the arrays returned are shared with the cache, do not modify them."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as e:
        raise TimeseriesError(path, "file", "no such file" if isinstance(e, FileNotFoundError) else
                              f"cannot be read: {e.strerror or e}") from None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    full = _TS_CACHE.get(key)
    if full is None:
        full = _parse_csv(path)
        if len(_TS_CACHE) > 8:
            _TS_CACHE.clear()
        _TS_CACHE[key] = full
    header = list(full)
    want = header if columns is None else ["time"] + [c for c in columns if c != "time"]
    for c in want:
        if c not in full:
            raise TimeseriesError(path, c, f"no such column; columns: {', '.join(header)}")
    return {c: full[c] for c in want}


def _parse_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, newline="") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as e:
        raise TimeseriesError(path, "file", f"cannot be read: {e}") from None
    lines = text.split("\n")
    if not lines or not lines[0]:
        raise TimeseriesError(path, "file", "empty (no header)")
    header = [h.strip() for h in lines[0].split(",")]  # names as written, without spaces or a CR
    body = lines[1:]
    if body and body[-1] == "":
        body = body[:-1]
    elif body:
        body = body[:-1]  # partial last line of an interrupted write (no final newline)
    nc = len(header)
    for k, line in enumerate(body, start=2):
        if line.count(",") != nc - 1:
            raise TimeseriesError(path, f"line {k}", f"{line.count(',') + 1} fields, the header has {nc}")
    try:
        arr = np.array(" ".join(body).replace(",", " ").split(), dtype=float).reshape(len(body), nc)
    except ValueError:
        for k, line in enumerate(body, start=2):
            try:
                [float(x) for x in line.split(",")]
            except ValueError as e:
                raise TimeseriesError(path, f"line {k}", str(e)) from None
        raise
    return {c: arr[:, j] for j, c in enumerate(header)}


__all__ = ["read_timeseries", "TimeseriesError"]
