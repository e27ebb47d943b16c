"""Reading what a user gives the master, and saying what is wrong with it.

Every file and option the master reads (a scenario, campaign or capability spec in TOML, a
system description, an FMU archive, a command-line value, a network address) is checked by the
helpers below, and every bad input is one :class:`SpecError`: *where* (the file, archive, option
or address), *key* (the key, element, variable or field in it) and *reason* (what is wrong,
with the allowed range or choices). ``str(error)`` is that one line::

    master/scenarios/case1.toml: sea.Hs: -1.0 must be >= 0 (m)

and every ``dpcosim`` command prints it on stderr and exits with status
:data:`EXIT_BAD_INPUT` (2), never with a traceback (``master.cli``). The readers of each kind of
file subclass :class:`SpecError` (``ScenarioError``, ``CampaignError``, ``CapabilityError``,
``SsdError``), so a caller can tell them apart, but one handler serves all.

The checks take an ``error`` class so that each reader raises its own subclass.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Iterable

#: exit status of a command given bad input (argparse uses the same for bad options)
EXIT_BAD_INPUT = 2


class SpecError(ValueError):
    """A bad input: where it is (file, archive, option, address), which key, and why."""

    def __init__(self, where, key: str, reason: str):
        self.where, self.key, self.reason = str(where), str(key), str(reason)
        super().__init__(f"{self.where}: {self.key}: {self.reason}" if self.key else f"{self.where}: {self.reason}")

    @property
    def path(self) -> str:
        """The file (or other place) the input came from; the name the readers have always used."""
        return self.where


def _range_text(lo, hi, lo_open=False, hi_open=False, unit: str = "") -> str:
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    a = "-inf" if lo is None else f"{lo:g}"
    b = "+inf" if hi is None else f"{hi:g}"
    return f"{left}{a}, {b}{right}" + (f" {unit}" if unit else "")


def read_toml(path: Path | str, error: type[SpecError] = SpecError) -> dict:
    """The top table of a TOML file; a missing file or bad TOML is ``error(path, "file", why)``."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise error(path, "file", "no such file") from None
    except IsADirectoryError:
        raise error(path, "file", "is a folder, not a file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(path, "file", f"cannot be read: {e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(path, "file", f"not valid TOML: {e}") from None


def table(where, key: str, v: Any, error: type[SpecError] = SpecError) -> dict:
    """``v`` if it is a table (dict), else an error."""
    if not isinstance(v, dict):
        raise error(where, key, f"must be a table, got {type(v).__name__} {v!r}")
    return v


def unknown_keys(where, prefix: str, d: dict, allowed: Iterable[str],
                 error: type[SpecError] = SpecError) -> None:
    """An error naming the first key of ``d`` (in file order) that is not in ``allowed``."""
    allowed = set(allowed)
    for k in d:
        if k not in allowed:
            raise error(where, f"{prefix}{k}", f"unknown key; allowed: {sorted(allowed)}")


def number(where, key: str, v: Any, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, unit: str = "",
           error: type[SpecError] = SpecError) -> float:
    """``v`` as a finite float within the range, else an error that states the range and unit.
    Booleans are refused (TOML ``true`` is not the number 1)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise error(where, key, f"must be a number{f' ({unit})' if unit else ''}, got {type(v).__name__} {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise error(where, key, f"must be finite, got {x!r}")
    if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and (x > hi or (hi_open and x == hi))):
        raise error(where, key, f"{v!r} is outside {_range_text(lo, hi, lo_open, hi_open, unit)}")
    return x


def integer(where, key: str, v: Any, lo: int | None = None, hi: int | None = None,
            error: type[SpecError] = SpecError) -> int:
    """``v`` as an int within [lo, hi], else an error (booleans and floats are refused)."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise error(where, key, f"must be an integer, got {type(v).__name__} {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise error(where, key, f"{v!r} is outside {_range_text(lo, hi)}")
    return v


def boolean(where, key: str, v: Any, error: type[SpecError] = SpecError) -> bool:
    """``v`` if it is a TOML boolean (``true``/``false``; the string ``"yes"`` is refused)."""
    if not isinstance(v, bool):
        raise error(where, key, f"must be true or false, got {type(v).__name__} {v!r}")
    return v


def string(where, key: str, v: Any, choices: Iterable[str] | None = None,
           error: type[SpecError] = SpecError) -> str:
    """``v`` if it is a string (one of ``choices`` when given), else an error listing them."""
    if not isinstance(v, str):
        raise error(where, key, f"must be a string, got {type(v).__name__} {v!r}")
    if choices is not None:
        choices = list(choices)
        if v not in choices:
            raise error(where, key, f"{v!r} is not one of {choices}")
    return v


def array(where, key: str, v: Any, min_len: int = 0, error: type[SpecError] = SpecError) -> list:
    """``v`` if it is an array (list) with at least ``min_len`` entries."""
    if not isinstance(v, list):
        raise error(where, key, f"must be an array, got {type(v).__name__} {v!r}")
    if len(v) < min_len:
        raise error(where, key, f"must have at least {min_len} entries, got {len(v)}")
    return v


def required(where, d: dict, key: str, what: str, prefix: str = "",
             error: type[SpecError] = SpecError) -> Any:
    """``d[key]``, or an error saying that it is missing and what it is."""
    if key not in d:
        raise error(where, f"{prefix}{key}", f"missing ({what})")
    return d[key]


def fmi_value(where, key: str, var, val: Any, what: str | None = None, error: type[SpecError] = SpecError) -> Any:
    """``val`` checked against the FMI variable ``var`` (a modelDescription ScalarVariable: its
    ``type``, ``min``, ``max``, ``unit``): a Boolean is true/false, an Integer an integer, a Real
    a finite number, and a number lies in the range the FMU declares. ``what`` names the
    variable in the message when ``key`` (the input's own name for it) differs."""
    name = what or var.name
    typ = var.type
    if typ == "Boolean" and not isinstance(val, bool):
        raise error(where, key, f"'{name}' is Boolean; got {val!r}")
    if typ == "Integer" and (isinstance(val, bool) or not isinstance(val, int)):
        raise error(where, key, f"'{name}' is Integer; got {val!r}")
    if typ == "Real" and (isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val)):
        raise error(where, key, f"'{name}' is Real; got {val!r}")
    if typ in ("Real", "Integer"):
        lo = float(var.min) if getattr(var, "min", None) not in (None, "") else None
        hi = float(var.max) if getattr(var, "max", None) not in (None, "") else None
        if (lo is not None and val < lo) or (hi is not None and val > hi):
            unit = getattr(var, "unit", None) or ""
            raise error(where, key, f"'{name}' = {val!r} is outside its range {_range_text(lo, hi, unit=unit)}")
    return val


__all__ = ["EXIT_BAD_INPUT", "SpecError", "read_toml", "table", "unknown_keys", "number", "integer", "boolean",
           "string", "array", "required", "fmi_value"]
