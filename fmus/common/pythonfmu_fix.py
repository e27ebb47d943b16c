"""Workaround for pythonfmu 0.7.0's abort at process exit in C hosts (docs/FMI-NOTES.md).

The defect (pythonfmu 0.7.0, ``pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp``,
Linux binary): the interpreter guard is a namespace-scope
``std::shared_ptr<PyState> pyState``. At process exit the C++ runtime destroys it
first (``__cxa_atexit``: the last reference, so ``~PyState`` finalizes Python and
the shared_ptr's control block is freed); afterwards the ELF destructor
``onLibraryUnload()`` runs ``finalizePythonInterpreter()``, i.e.
``pyState = nullptr`` on the destroyed shared_ptr, which still points at the freed
control block: a use-after-free (valgrind: "Invalid read of size 4 ... in
finalizePythonInterpreter ... block of size 128 free'd ... alloc'd by
pythonfmu::createInstance"). Whether it aborts ("free(): corrupted unsorted
chunks", SIGABRT, exit status 134) depends on what reused the freed chunk: with
numpy imported it does, reliably. Python hosts (fmpy, libcosimpy) are not hit: they
exit through their own interpreter first.

The workaround: once per loaded copy of the binary, add one reference to that
control block (``_M_use_count`` += 1). At exit the static destructor then only drops
the count to 1 (nothing is freed, Python is not finalized there), and
``finalizePythonInterpreter()`` releases the last reference on memory that is still
valid, finalizing Python once, as the library's authors intended. The interpreter
is finalized exactly once either way; no memory is leaked beyond process end.

This pokes at the binary's memory, so it is guarded tightly:

* Linux only (``/proc/self/maps``); other platforms: no-op.
* Only for a mapped file whose SHA-256 equals the pinned pythonfmu 0.7.0 binary
  below, at the symbol offset of ``(anonymous namespace)::pyState`` in that binary
  (``nm -C libpythonfmu-export.so``; tests/test_conformance_c_host.py re-derives it).
* Only if the shared_ptr looks like a ``make_shared`` one (stored pointer =
  control block + 16) with a use count of 1.

Each FMU's binary is a separate copy (and each extracted FMU folder too), with its
own ``pyState``; every instantiation runs this (the slave script is re-executed by
pythonfmu's findClass), so every copy is patched exactly once.
"""
from __future__ import annotations

import ctypes
import hashlib
import sys

# sha256 of pythonfmu 0.7.0 resources/binaries/linux64/libpythonfmu-export.so -> offset of pyState
PINNED_BINARIES = {
    "4be156a552c16f30eb4395805c59855d8d4086056d0f165442565f6c5fbac0c9": 0x45C60,
}

_seen: dict[tuple[str, str, int], str] = {}  # (path, inode, load address) -> what was done


def _mapped_libraries() -> dict[str, tuple[int, str]]:
    libs: dict[str, tuple[int, str]] = {}
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split()
            if len(parts) < 6 or not parts[5].endswith(".so") or "/binaries/" not in parts[5]:
                continue
            if int(parts[2], 16) == 0 and parts[5] not in libs:
                libs[parts[5]] = (int(parts[0].split("-")[0], 16), parts[4])
    return libs


def apply(pins: dict[str, int] | None = None) -> dict[tuple[str, str, int], str]:
    """Patch every not yet patched copy of the pinned binary; return what was done.

    ``pins``: more (sha256 -> pyState offset) pairs, for other builds of the binary
    (the FMUs ship pythonfmu's binary unchanged beside their shim, so none is needed
    there; master/system/build.py)."""
    known = {**PINNED_BINARIES, **(pins or {})}
    if not sys.platform.startswith("linux"):
        return _seen
    try:
        libs = _mapped_libraries()
    except OSError:
        return _seen
    for path, (base, inode) in libs.items():
        key = (path, inode, base)  # a library unloaded and loaded again is a new copy
        if _seen.get(key, "").startswith(("patched", "other")):
            continue
        try:
            with open(path, "rb") as fh:
                digest = hashlib.sha256(fh.read()).hexdigest()
        except OSError:
            continue
        off = known.get(digest)
        if off is None:
            _seen[key] = "other binary: not patched"
            continue
        addr = base + off
        ptr = ctypes.c_void_p.from_address(addr).value
        ctrl = ctypes.c_void_p.from_address(addr + 8).value
        if not ctrl or ptr != ctrl + 16:
            _seen[key] = "pyState not (yet) a make_shared pointer: not patched"
            continue
        use = ctypes.c_int.from_address(ctrl + 8)
        if use.value != 1:
            _seen[key] = f"unexpected use count {use.value}: not patched"
            continue
        use.value += 1
        _seen[key] = "patched"
    return _seen
