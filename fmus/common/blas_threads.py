"""One BLAS thread for the FMUs' linear algebra, whatever the host set.

Measured (docs/FMI-NOTES.md "Results that do not depend on the host's BLAS"): with
``OPENBLAS_NUM_THREADS=2`` instead of 1, dtvsc's outputs over its cross-check run moved by
up to 2.7e-6 N (``tau_c.Y``, from t = 3.6 s, when the constrained allocation starts to
solve), so a reference made under one host setting failed under another. The threads are
those of scipy's own OpenBLAS (numpy and scipy each bundle one; numba-compiled kernels call
scipy's LAPACK, hence that one too); numpy's made no difference.

An FMU cannot choose the environment of the process it is loaded into, and the libraries
are loaded (by the host or by the FMU's imports) before it runs. So :func:`single_thread`
finds every OpenBLAS mapped into the process and sets it to one thread through its own
API (``openblas_set_num_threads`` under the names the numpy/scipy wheels export). The
setting is the library's, for the whole process: a host that runs other BLAS work in the
same process gets one thread there too. That is the price of outputs that do not depend
on the host; the dpcosim master runs with one BLAS thread anyway. Linux only (the mapped
libraries are read from /proc/self/maps); elsewhere a no-op. OpenBLAS's choice of kernel
(by CPU, ``OPENBLAS_CORETYPE``) is fixed when the library loads and is not changed here.
"""
from __future__ import annotations

import ctypes
import sys

# (getter, setter) under the names OpenBLAS builds export: plain, the scipy-openblas wheels
# (scipy's LP64 build and numpy's ILP64 build, whose names carry the 64_ suffix)
_API = (
    ("openblas_get_num_threads", "openblas_set_num_threads"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
)

_known: dict[str, tuple] = {}  # library path -> (getter, setter), or () if it has neither
_scanned = [-1]  # len(sys.modules) at the last scan of the mapped libraries


def _mapped_openblas() -> list[str]:
    libs = []
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 6 and "openblas" in parts[5].rsplit("/", 1)[-1].lower() and ".so" in parts[5]:
                if parts[5] not in libs:
                    libs.append(parts[5])
    return libs


def single_thread() -> dict[str, int]:
    """Set every OpenBLAS mapped into this process to one thread; return {library: the
    thread count it had} for those that were changed."""
    if not sys.platform.startswith("linux"):
        return {}
    if len(sys.modules) != _scanned[0]:  # new imports may have loaded a library: look again
        try:
            for path in _mapped_openblas():
                _known.setdefault(path, None)
        except OSError:
            return {}
        _scanned[0] = len(sys.modules)
    changed = {}
    for path in list(_known):
        api = _known.get(path)
        if api is None:
            api = ()
            try:
                lib = ctypes.CDLL(path)  # already loaded: the same handle, nothing loaded anew
                for get, put in _API:
                    if hasattr(lib, get) and hasattr(lib, put):
                        g, s = getattr(lib, get), getattr(lib, put)
                        g.restype, g.argtypes = ctypes.c_int, []
                        s.restype, s.argtypes = None, [ctypes.c_int]
                        api = (g, s)
                        break
            except OSError:
                pass
            _known[path] = api
        if api:
            n = api[0]()
            if n != 1:
                api[1](1)
                changed[path] = n
    return changed
