"""Optional compilation of the models' hot kernels with numba, and its cache.

A kernel is a plain function written in the subset of Python and numpy that numba
compiles (scalars, ``math``, numpy arrays and loops). :func:`njit` compiles it with
numba when numba can be imported and ``DPCOSIM_JIT`` is not ``0``; otherwise it returns
the function itself, so the same source runs interpreted on any host that has only
numpy and scipy (the FMUs promise no more). A model chooses its path once, at
construction, with :func:`enabled`; its interpreted path stays the reference that the
tests compare the compiled one with.

Why a cache of our own: numba's ``cache=True`` files the compiled code under a folder
named after the *path* of the source file. An FMU is unpacked into a new temporary
folder by most hosts (fmpy, libcosim), so numba would recompile every kernel on every
load (seconds). :class:`ContentCacheLocator` files it instead under a folder named by
the SHA-256 of the source file's bytes and the module's name: the same FMU unpacked
anywhere finds the code compiled by an earlier load, and an edited kernel file never
meets a stale entry (numba's own index also checks that stamp). One limit follows, as
with numba's cache: a kernel's entry does not see edits to *other* files, so a kernel
calls only kernels of its own file (or of this module, whose hash is mixed in too).

Hosts: kernels are compiled only where the program is a Python interpreter (our master,
fmpy, libcosimpy, a notebook). A C or C++ host (libcosim's ``cosim``, the FMI Compliance
Checker, tests/c_host) has pythonfmu start the interpreter, and pythonfmu finalizes it
when its library is unloaded at process exit: after the C++ static destructors of
llvmlite's LLVM have run, so numba's objects would be freed into a destroyed LLVM. The
C-host test saw exactly that, a segmentation fault after the host's last line, now and
then. There the kernels stay interpreted: the same results, the speed of before.

Environment:

* ``DPCOSIM_JIT=0``: never compile (the interpreted path everywhere, e.g. to compare);
  unset: compile when numba is importable and the host is a Python interpreter;
  ``1``: compile wherever numba is importable, C hosts included (at the risk above).
* ``DPCOSIM_JIT_CACHE``: the cache folder (default ``$XDG_CACHE_HOME/dpcosim/jit``,
  i.e. ``~/.cache/dpcosim/jit``). If no folder is writable, kernels are compiled in
  memory at each load (correct, only slower to start).
"""
from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

_ENV = "DPCOSIM_JIT"
_ENV_CACHE = "DPCOSIM_JIT_CACHE"
#: set in a kernel module's globals by :func:`njit` to :data:`_RULES`: only such modules use the
#: content cache, and each with the digest of the copy of this module that it imported
_MARK = "__dpcosim_jit__"


def _rules_digest() -> str:
    """SHA-256 of this module's source, read once at import: this module's rules are part of
    every kernel's cache key. Read now, not when a kernel is decorated: the first copy of this
    module imported in a process serves the kernels of every later copy (numba keeps one locator
    per process), and an FMU's copy may be deleted with its unpacked folder while the process
    goes on."""
    try:
        return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


_RULES = _rules_digest()

_state: dict = {}  # "numba": the module or None, "error": why it is not used, "cache": folder or None


def _numba():
    """numba, or None (not installed, disabled, or failing to import)."""
    if "numba" not in _state:
        _state["numba"], _state["error"] = None, ""
        mode = os.environ.get(_ENV, "").strip()
        if mode == "0":
            _state["error"] = f"disabled by {_ENV}=0"
        elif mode != "1" and not python_host():
            _state["error"] = (f"the host program is not a Python interpreter ({_program()}); "
                               f"{_ENV}=1 compiles anyway")
        else:
            try:
                import numba  # noqa: F401  (optional)

                _install_locator(numba)
                _state["numba"] = numba
            except Exception as e:  # ImportError, or a broken llvmlite: stay interpreted
                _state["error"] = f"numba not usable: {type(e).__name__}: {e}"
    return _state["numba"]


def _program() -> str:
    """The path of this process's program: /proc/self/exe on Linux, else sys.executable."""
    try:
        exe = os.readlink("/proc/self/exe")
    except OSError:
        import sys

        exe = sys.executable or ""
    return exe


def python_host(program: str | None = None) -> bool:
    """Whether the program of this process (or ``program``) is a Python interpreter, not a
    C/C++ host embedding one (see the module doc)."""
    name = os.path.basename(program if program is not None else _program()).lower()
    return name.startswith(("python", "pypy"))


def enabled() -> bool:
    """Whether kernels are compiled in this process."""
    return _numba() is not None


def status() -> str:
    """One line for logs: which path the kernels take, and why."""
    nb = _numba()
    if nb is None:
        return f"kernels interpreted ({_state['error']})"
    return f"kernels compiled by numba {nb.__version__} (cache: {cache_root() or 'none, in memory'})"


def cache_counts() -> tuple[int, int]:
    """(loaded from the cache, compiled) kernel signatures so far in this process, over every
    kernel module imported (every FMU's copy included): a measured run that compiled shows up
    here. (0, 0) where kernels are interpreted."""
    import sys

    hits = misses = 0
    for mod in list(sys.modules.values()):
        g = getattr(mod, "__dict__", None)
        if not isinstance(g, dict) or not g.get(_MARK):
            continue
        for obj in list(g.values()):
            st = getattr(obj, "stats", None) if hasattr(obj, "py_func") else None
            if st is not None and hasattr(st, "cache_hits"):
                hits += sum(st.cache_hits.values())
                misses += sum(st.cache_misses.values())
    return hits, misses


def cache_root() -> Path | None:
    """The writable cache folder, or None."""
    if "cache" not in _state:
        cands = []
        if os.environ.get(_ENV_CACHE):
            cands.append(Path(os.environ[_ENV_CACHE]))
        else:
            xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
            cands.append(Path(xdg) / "dpcosim" / "jit")
            import tempfile

            cands.append(Path(tempfile.gettempdir()) / f"dpcosim-jit-{os.getuid() if hasattr(os, 'getuid') else 0}")
        _state["cache"] = None
        for c in cands:
            try:
                c.mkdir(parents=True, exist_ok=True)
                probe = c / f".probe-{os.getpid()}"
                probe.write_bytes(b"")
                probe.unlink()
                _state["cache"] = c
                break
            except OSError:
                continue
    return _state["cache"]


def _file_digest(path: str, rules: str) -> str:
    """SHA-256 of a kernel file and of the rules digest of the copy of this module it imported
    (:data:`_RULES`), once per file version (every kernel of a file asks for it when it is
    decorated)."""
    st = os.stat(path)
    return _digest(path, st.st_mtime_ns, st.st_size, rules)


@functools.cache
def _digest(path: str, mtime_ns: int, size: int, rules: str) -> str:
    h = hashlib.sha256()
    h.update(Path(path).read_bytes())
    h.update(rules.encode())
    return h.hexdigest()


def _install_locator(numba) -> None:
    from numba.core import caching

    if any(getattr(c, "_dpcosim", False) for c in caching.CacheImpl._locator_classes):
        return

    class ContentCacheLocator(caching._CacheLocator):
        """Cache files of a kernel module under ``<cache root>/<module>-<sha256 of its source>``."""

        _dpcosim = True

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._digest = _file_digest(py_file, str(py_func.__globals__[_MARK]))
            mod = py_func.__module__ or Path(py_file).stem
            self._path = str(cache_root() / f"{mod}-{self._digest[:20]}")

        def get_cache_path(self):
            return self._path

        def get_source_stamp(self):
            return self._digest

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if not py_func.__globals__.get(_MARK) or cache_root() is None or not os.path.isfile(py_file):
                return None
            try:
                self = cls(py_func, py_file)
                self.ensure_cache_path()
            except OSError:  # the file went away, or the folder is not writable: no cache for it
                return None
            return self

    caching.CacheImpl._locator_classes.insert(0, ContentCacheLocator)
    globals()["ContentCacheLocator"] = ContentCacheLocator


def njit(*args, **opts):
    """``@njit`` / ``@njit(**numba options)``: the function compiled by numba (``cache=True``
    in the content cache, unless given), or the function itself when kernels are interpreted.
    Either way the result has ``py_func``, the interpreted original."""

    def wrap(f):
        nb = _numba()
        if nb is None:
            f.py_func = f
            return f
        f.__globals__[_MARK] = _RULES
        o = {"cache": cache_root() is not None, **opts}
        return nb.njit(**o)(f)

    if args and callable(args[0]) and not opts:
        return wrap(args[0])
    return wrap


def compiled_signatures(kernel) -> int:
    """How many type signatures a compiled kernel holds (0 when interpreted); for tests."""
    return len(getattr(kernel, "signatures", ()) or ())


__all__ = ["njit", "enabled", "status", "cache_root", "compiled_signatures", "python_host"]
