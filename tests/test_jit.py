"""fmus.common.jit: optional numba compilation and its content-keyed cache.

Each case runs in a fresh interpreter, since the choice of path (compiled or
interpreted) and the cache folder are made once per process."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

KERNEL = textwrap.dedent('''
    from fmus.common.jit import njit


    @njit
    def sum_sq(x):
        """Sum of squares (a stand-in kernel)."""
        s = 0.0
        for i in range(x.shape[0]):
            s += x[i] * x[i]
        return s
''')

PROBE = textwrap.dedent('''
    import json, sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    import demo_kernel as k
    from fmus.common import jit
    out = {"enabled": jit.enabled(), "status": jit.status(), "value": k.sum_sq(np.arange(4.0)),
           "same": k.sum_sq.py_func is k.sum_sq, "root": str(jit.cache_root())}
    st = getattr(k.sum_sq, "stats", None)
    if st is not None:
        out["hits"], out["misses"] = sum(st.cache_hits.values()), sum(st.cache_misses.values())
    out["counts"] = list(jit.cache_counts())  # over every kernel module of the process
    print(json.dumps(out))
''')


def _numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except Exception:
        return False
    return True


needs_numba = pytest.mark.skipif(not _numba_available(), reason="numba is not installed")


def _run(folder: Path, env: dict) -> dict:
    e = {**os.environ, "PYTHONPATH": str(REPO), **env}
    r = subprocess.run([sys.executable, "-c", PROBE, str(folder)], env=e, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def _kernel_in(folder: Path, text: str = KERNEL) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "demo_kernel.py").write_text(text)
    return folder


def test_disabled_gives_the_plain_function(tmp_path):
    out = _run(_kernel_in(tmp_path / "a"), {"DPCOSIM_JIT": "0", "DPCOSIM_JIT_CACHE": str(tmp_path / "c")})
    assert out["enabled"] is False
    assert out["same"] is True  # py_func is the function itself
    assert out["counts"] == [0, 0]
    assert out["value"] == 14.0
    assert "DPCOSIM_JIT=0" in out["status"]


@needs_numba
def test_cache_is_found_from_a_new_folder_and_misses_after_an_edit(tmp_path):
    """The same source in another folder (an FMU unpacked anew) loads the compiled code;
    an edited source compiles afresh instead of meeting the old entry."""
    env = {"DPCOSIM_JIT": "1", "DPCOSIM_JIT_CACHE": str(tmp_path / "cache")}
    first = _run(_kernel_in(tmp_path / "unpack1"), env)
    assert first["enabled"] is True and first["same"] is False
    assert (first["hits"], first["misses"]) == (0, 1)
    assert first["counts"] == [0, 1]  # what the benchmark reports as compiled in a run
    assert first["value"] == 14.0
    assert first["root"] == str(tmp_path / "cache")
    second = _run(_kernel_in(tmp_path / "unpack2"), env)
    assert (second["hits"], second["misses"]) == (1, 0)
    assert second["counts"] == [1, 0]
    edited = _run(_kernel_in(tmp_path / "unpack3", KERNEL + "\n# edited\n"), env)
    assert (edited["hits"], edited["misses"]) == (0, 1)
    assert edited["value"] == 14.0


@needs_numba
def test_unwritable_cache_still_compiles(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = _run(_kernel_in(tmp_path / "a"), {"DPCOSIM_JIT": "1", "DPCOSIM_JIT_CACHE": str(blocker / "cache")})
    assert out["enabled"] is True and out["same"] is False
    assert out["root"] == "None"
    assert out["value"] == 14.0
    assert "in memory" in out["status"]


def test_status_names_the_path():
    from fmus.common import jit

    s = jit.status()
    assert s.startswith("kernels compiled by numba") == jit.enabled()
    json.dumps(s)  # a plain string, for logs


def test_python_host_by_program_name():
    from fmus.common import jit

    assert jit.python_host()  # this test process
    assert jit.python_host("/usr/bin/python3.11") and jit.python_host("/opt/pypy3/bin/pypy3")
    assert not jit.python_host("/usr/local/bin/cosim") and not jit.python_host("/opt/fmuChecker.linux64")


@needs_numba
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the program is read from /proc/self/exe")
def test_a_host_that_is_not_python_keeps_the_kernels_interpreted(tmp_path):
    """The interpreter's own binary under another name stands in for a C host: kernels are
    interpreted there, unless DPCOSIM_JIT=1 asks for them."""
    import shutil
    import site

    exe = tmp_path / "host"
    real = os.path.realpath(sys.executable)
    try:
        os.link(real, exe)
    except OSError:
        shutil.copy2(real, exe)
    env = {**os.environ, "PYTHONHOME": sys.base_prefix,
           "PYTHONPATH": os.pathsep.join([str(REPO), *site.getsitepackages()]),
           "DPCOSIM_JIT_CACHE": str(tmp_path / "cache")}
    env.pop("DPCOSIM_JIT", None)
    code = "from fmus.common import jit; print(jit.enabled()); print(jit.status())"
    r = subprocess.run([str(exe), "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    enabled, status = r.stdout.splitlines()[:2]
    assert enabled == "False" and "not a Python interpreter" in status
    r = subprocess.run([str(exe), "-c", code], env={**env, "DPCOSIM_JIT": "1"}, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "True"


COPY_THEN_REPO = textwrap.dedent('''
    import importlib, json, shutil, sys
    import numpy as np
    copy, repo = sys.argv[1], sys.argv[2]
    # an FMU's copy of the package, as a host unpacks it, imported first: its jit module
    # installs the process's cache locator
    sys.path.insert(0, copy)
    import fmu_copy.demo_kernel as k1
    v1 = k1.sum_sq(np.arange(3.0))
    shutil.rmtree(copy)  # the host frees the FMU and deletes the unpacked folder
    # later in the same process: another copy of the kernels (here the checkout's own)
    sys.path.insert(0, repo)
    sys.path.insert(0, sys.argv[3])
    import demo_kernel as k2
    print(json.dumps({"v1": v1, "v2": k2.sum_sq(np.arange(4.0)),
                      "misses": sum(k2.sum_sq.stats.cache_misses.values()),
                      "hits": sum(k2.sum_sq.stats.cache_hits.values())}))
''')


@needs_numba
def test_a_deleted_copy_of_the_package_does_not_break_later_kernels(tmp_path):
    """A host runs an FMU (its copy of fmus.common.jit installs numba's cache locator), frees
    it and deletes the unpacked folder, then loads kernels again in the same process (another
    FMU, or the in-process engine). Those kernels compile or load as usual: the locator never
    reads the deleted files again. And the cache key holds: a second process hits."""
    import shutil

    env = {**os.environ, "PYTHONPATH": "", "DPCOSIM_JIT": "1", "DPCOSIM_JIT_CACHE": str(tmp_path / "cache")}
    outs = []
    for run in range(2):
        copy = tmp_path / f"unpacked{run}"
        pkg = copy / "fmu_copy"
        (pkg / "common").mkdir(parents=True)
        shutil.copy2(REPO / "fmus" / "common" / "jit.py", pkg / "common" / "jit.py")
        (pkg / "__init__.py").write_text("")
        (pkg / "common" / "__init__.py").write_text("")
        (pkg / "demo_kernel.py").write_text(KERNEL.replace("from fmus.common.jit import njit",
                                                           "from .common.jit import njit"))
        r = subprocess.run([sys.executable, "-c", COPY_THEN_REPO, str(copy), str(REPO),
                            str(_kernel_in(tmp_path / "repo_kernel"))], env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        assert not copy.exists()
        outs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert outs[0]["v1"] == 5.0 and outs[0]["v2"] == 14.0
    assert (outs[0]["hits"], outs[0]["misses"]) == (0, 1)
    assert (outs[1]["hits"], outs[1]["misses"]) == (1, 0)
