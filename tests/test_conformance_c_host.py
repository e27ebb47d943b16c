"""A non-Python FMI host (tests/c_host/host.c, compiled with gcc) runs our FMUs,
and the pythonfmu 0.7.0 defects seen in the FMI Compliance Checker are reproduced
and shown to be worked around (docs/FMI-NOTES.md):

1. exit-time use-after-free in the pythonfmu binary (static ``pyState``
   shared_ptr destroyed before the ELF destructor assigns to it): an FMU built by
   *stock* ``pythonfmu build`` from a slave that imports numpy simulates correctly,
   then the host aborts at exit (SIGABRT) -- results complete, exit status wrong;
   our build (fmus/common/pythonfmu_fix.py) exits 0;
2. over-decref of the slave module's dict in findClass(): without the build's
   compensation line, a second instantiation in the same process fails.

The host is told nothing about the FMU but its binary, GUID and value references,
and prints every result before exiting, so "results complete" is checked apart
from "exit status". Skips cleanly if gcc or libpython is missing.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest

import fmpy
from fmpy import extract, read_model_description

from master.system import build

HERE = Path(__file__).resolve().parent
SRC = HERE / "c_host" / "host.c"
HEADERS = Path(fmpy.__file__).parent / "c-code"
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("LDLIBRARY") or "")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if sys.platform != "linux":
        pytest.skip("the C host test is Linux only (dlopen, LD_PRELOAD)")
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: cannot compile the C host")
    if not LIBPYTHON.is_file() or not LIBPYTHON.name.endswith(".so"):
        pytest.skip(f"no shared libpython ({LIBPYTHON}): a C host cannot load pythonfmu FMUs")
    if not (HEADERS / "fmi2Functions.h").is_file():
        pytest.skip("fmpy's FMI 2.0 headers not found")
    exe = tmp_path_factory.mktemp("c_host") / "host"
    subprocess.run([gcc, "-O1", "-Wall", "-Wextra", "-Werror", f"-I{HEADERS}", "-o", str(exe), str(SRC), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def _env(quick_exit: bool = False, preload: bool = True) -> dict:
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    if preload:  # stock pythonfmu binaries do not link libpython; ours declare it (master/system/build.py)
        env["LD_PRELOAD"] = str(LIBPYTHON)
    # the embedded interpreter must find numpy/scipy of this environment
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p.endswith("site-packages"))
    env.pop("HOST_QUICK_EXIT", None)
    if quick_exit:
        env["HOST_QUICK_EXIT"] = "1"
    return env


def run_host(exe, fmu: Path, tmp: Path, ninst: int, nsteps: int, h: float, var_names=(), quick_exit=False,
             timeout=120, preload=True):
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=str(tmp / f"unz_{fmu.stem}_{ninst}_{int(quick_exit)}"))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    cmd = [str(exe), d, md.coSimulation.modelIdentifier, md.guid, str(ninst), str(nsteps), repr(h),
           *[str(vrs[n]) for n in var_names]]
    try:
        r = subprocess.run(cmd, env=_env(quick_exit, preload), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        return None, (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
    return r.returncode, r.stdout + r.stderr


def results(out: str) -> dict[tuple[str, int], float]:
    return {(m.group(1), int(m.group(2))): float(m.group(3))
            for m in re.finditer(r"RESULT (\S+) t=\S+ vr=(\d+) value=(\S+)", out)}


STOCK_SLAVE = '''
        import numpy as np
        from pythonfmu import Fmi2Causality, Fmi2Slave, Real
        {fix}

        class {name}(Fmi2Slave):
            """x' = 1 - x, explicit Euler"""

            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.x = 0.0
                self.register_variable(Real("x", causality=Fmi2Causality.output))

            def do_step(self, current_time, step_size):
                self.x = float(self.x + step_size * (1.0 - np.float64(self.x)))
                return True
    '''
# the one line our build adds (fmus/common/pythonfmu_fix.py), for an A/B comparison on the stock FMU
FIX_LINE = ("import sys; sys.path.insert(0, {repo!r}); from fmus.common import pythonfmu_fix; "
            "pythonfmu_fix.apply()")


def _stock(d: Path, name: str, fix: bool) -> Path:
    """An FMU built by stock `pythonfmu build` from a slave that imports numpy:
    x' = 1 - x by explicit Euler, so x(t_k) = 1 - (1 - h)^k exactly."""
    fix_src = FIX_LINE.format(repo=str(HERE.parent)) if fix else ""
    (d / f"{name}.py").write_text(textwrap.dedent(STOCK_SLAVE.format(name=name, fix=fix_src)))
    exe = Path(sys.executable).with_name("pythonfmu")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "pythonfmu"]
    subprocess.run(cmd + ["build", "-f", str(d / f"{name}.py"), "-d", str(d)], check=True, capture_output=True)
    return d / f"{name}.fmu"


@pytest.fixture(scope="module")
def stock_fmu(tmp_path_factory):
    return _stock(tmp_path_factory.mktemp("stock"), "npslave", fix=False)


@pytest.fixture(scope="module")
def stock_fixed_fmu(tmp_path_factory):
    return _stock(tmp_path_factory.mktemp("stockfix"), "npfixed", fix=True)


def _valgrind(exe, fmu: Path, tmp: Path) -> str:
    vg = shutil.which("valgrind")
    if vg is None:
        pytest.skip("valgrind not found")
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=str(tmp / f"vg_{fmu.stem}"))
    r = subprocess.run([vg, "--num-callers=12", str(exe), d, md.coSimulation.modelIdentifier, md.guid, "1", "10",
                        "0.1", "0"], env=_env(), capture_output=True, text=True, timeout=600)
    return r.stdout + r.stderr


@pytest.mark.slow
def test_valgrind_pins_the_exit_defect_and_shows_the_fix(host, stock_fmu, stock_fixed_fmu, tmp_path):
    """Deterministic evidence (the abort itself depends on heap reuse): valgrind
    reports the use-after-free in pythonfmu's finalizePythonInterpreter for the
    stock FMU, and none with our one-line workaround added to the same slave."""
    out = _valgrind(host, stock_fmu, tmp_path)
    assert "HOST DONE" in out
    bad = re.findall(r"Invalid read[^\n]*\n==\d+==    at [^\n]*finalizePythonInterpreter", out)
    assert bad, out[-4000:]
    out2 = _valgrind(host, stock_fixed_fmu, tmp_path)
    assert "HOST DONE" in out2
    # (ld.so's rpath string reads at dlopen are valgrind's usual false positives, not counted here)
    assert "finalizePythonInterpreter" not in out2, out2[-4000:]


def test_stock_pythonfmu_fmu_simulates_then_aborts_at_exit(host, stock_fmu, tmp_path):
    """The upstream defect, reproduced: results complete, exit status wrong. The
    documented host-side workaround (leave with _exit() after flushing) is checked
    first, whatever the heap does: it must give the same results and exit 0."""
    rc2, out2 = run_host(host, stock_fmu, tmp_path, 1, 10, 0.1, ["x"], quick_exit=True)
    assert rc2 == 0 and "HOST DONE" in out2, out2
    assert results(out2)[("inst0", 0)] == pytest.approx(1.0 - 0.9 ** 10, rel=1e-12)
    rc, out = run_host(host, stock_fmu, tmp_path, 1, 10, 0.1, ["x"])
    assert "HOST DONE" in out, out
    x = results(out)[("inst0", 0)]
    assert x == pytest.approx(1.0 - 0.9 ** 10, rel=1e-12)
    if rc == 0:  # seen under pytest: whether the freed chunk is reused depends on the environment
        pytest.xfail("the use-after-free did not abort this time (heap dependent); valgrind test pins it")
    assert rc == -signal.SIGABRT, out


def test_our_fmus_run_in_a_c_host_and_exit_cleanly(host, fmu_dir, tmp_path):
    """Our build carries both workarounds: three instances one after the other,
    correct results (compared with the same run through fmpy), exit status 0.
    Without LD_PRELOAD: the binary declares libpython itself."""
    from .helpers import Fmu

    ran = 0
    for name in ("dp_pid", "dtvsc", "mr_ekf", "vessel_plant"):
        fmu = Path(fmu_dir) / f"{name}.fmu"
        if not fmu.is_file():
            continue
        md = read_model_description(str(fmu))
        h = md.defaultExperiment.stepSize
        reals = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"][:8]
        rc, out = run_host(host, fmu, tmp_path, 3, 20, float(h), reals, preload=False)
        assert "HOST DONE" in out, out[-3000:]
        assert rc == 0, f"{name}: exit status {rc}\n{out[-3000:]}"
        with Fmu(fmu) as f:
            for _ in range(20):
                f.step(float(h))
            ref = [f.get(n) for n in reals]
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        got = results(out)
        for inst in ("inst0", "inst1", "inst2"):
            assert [got[(inst, vrs[n])] for n in reals] == pytest.approx(ref, rel=1e-12, abs=1e-300)
        ran += 1
    assert ran > 0


def _strip_dict_compensation(src: Path, dst: Path) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for it in zin.infolist():
            data = zin.read(it)
            if it.filename.endswith("_slave.py"):
                s = data.decode()
                s2 = re.sub(r"if locals\(\) is not globals\(\):\n(    #.*\n)*    _ctypes.*\n", "", s)
                assert s2 != s, "the compensation line was not found in the slave script"
                data = s2.encode()
            zout.writestr(it, data)


def test_without_dict_compensation_a_second_instance_fails(host, fmu_dir, tmp_path):
    fmu = Path(fmu_dir) / "dp_pid.fmu"
    assert fmu.is_file(), "dp_pid.fmu was not built"
    bad = tmp_path / "dp_pid.fmu"
    _strip_dict_compensation(fmu, bad)
    rc1, out1 = run_host(host, bad, tmp_path, 1, 5, 0.1, quick_exit=True)
    assert rc1 == 0 and "HOST DONE" in out1  # one instance is fine
    rc2, out2 = run_host(host, bad, tmp_path, 2, 5, 0.1, quick_exit=True, timeout=20)
    assert "HOST: inst0 done" in out2
    assert "HOST DONE" not in out2, "the second instantiation should fail without the compensation"


def test_pinned_binary_offset_matches_its_symbol_table():
    """fmus/common/pythonfmu_fix.py patches a fixed offset of a fixed binary;
    re-derive that offset from the binary's own symbol table."""
    import hashlib

    import pythonfmu

    from fmus.common.pythonfmu_fix import PINNED_BINARIES

    so = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    digest = hashlib.sha256(so.read_bytes()).hexdigest()
    assert digest in PINNED_BINARIES, "pythonfmu binary changed: re-derive the offset (docs/FMI-NOTES.md)"
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) not found")
    out = subprocess.run([nm, "-C", str(so)], capture_output=True, text=True, check=True).stdout
    m = re.search(r"^([0-9a-f]+) b \(anonymous namespace\)::pyState$", out, re.M)
    assert m and int(m.group(1), 16) == PINNED_BINARIES[digest]


NAMES = ("vessel_plant", "mr_ekf", "dtvsc", "dp_pid")


def _linux_binary(fmu_dir, name: str, tmp: Path) -> Path:
    fmu = Path(fmu_dir) / f"{name}.fmu"
    if not fmu.is_file():
        pytest.skip(f"{name} not built")
    with zipfile.ZipFile(fmu) as z:
        p = tmp / f"{name}.so"
        p.write_bytes(z.read(f"binaries/linux64/{name}.so"))
    return p


@pytest.mark.parametrize("name", NAMES)
def test_our_binaries_declare_libpython(fmu_dir, tmp_path, name):
    """readelf -d: a NEEDED entry for the build interpreter's libpython and a
    RUNPATH to its folder; ldd resolves it to that file. The pyState symbol of the
    exit-time workaround stays where fmus/common/pythonfmu_fix.py pins it."""
    lib = build.build_libpython()
    if lib is None:
        pytest.skip("static interpreter: the build declares no libpython (documented)")
    readelf, ldd, nm = shutil.which("readelf"), shutil.which("ldd"), shutil.which("nm")
    if readelf is None or ldd is None:
        pytest.skip("readelf/ldd not found")
    so = _linux_binary(fmu_dir, name, tmp_path)
    dyn = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True, check=True).stdout
    assert f"Shared library: [{lib.name}]" in dyn
    assert re.search(r"\((RUNPATH|RPATH)\)\s+Library r\w*path: \[" + re.escape(str(lib.parent)) + r"\]", dyn), dyn
    resolved = subprocess.run([ldd, str(so)], capture_output=True, text=True, check=True).stdout
    assert re.search(re.escape(lib.name) + r" => " + re.escape(str(lib)), resolved), resolved
    assert "not found" not in resolved
    if nm is not None:
        from fmus.common.pythonfmu_fix import PINNED_BINARIES

        out = subprocess.run([nm, "-C", str(so)], capture_output=True, text=True, check=True).stdout
        m = re.search(r"^([0-9a-f]+) [bd] \(anonymous namespace\)::pyState$", out, re.M)
        assert m and int(m.group(1), 16) in PINNED_BINARIES.values()


PY_HOST = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
keep = []
for path in sys.argv[1:]:
    md = read_model_description(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="py")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, float(md.defaultExperiment.stepSize))
    keep.append(s)
libs = {p[5] for p in (line.split() for line in open("/proc/self/maps")) if len(p) >= 6 and "libpython" in p[5]}
print("LIBPYTHON", len(libs), sorted(libs))
print("PATCHED", sum(st == "patched" for m in list(sys.modules) if m.endswith(".common.pythonfmu_fix")
                     for st in sys.modules[m]._seen.values()))
"""


def test_a_python_host_runs_all_four_with_one_libpython(fmu_dir, tmp_path):
    """All four FMUs in one Python process (fmpy): each instantiates and steps,
    exactly one libpython is mapped (the interpreter's own; the FMUs' NEEDED entry
    resolves to it), and the exit-time workaround recognised every changed binary."""
    fmus = [str(Path(fmu_dir) / f"{n}.fmu") for n in NAMES if (Path(fmu_dir) / f"{n}.fmu").is_file()]
    if not fmus:
        pytest.skip("no FMU built")
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    r = subprocess.run([sys.executable, "-c", PY_HOST, *fmus], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"^LIBPYTHON (\d+)", r.stdout, re.M)
    assert m and int(m.group(1)) == (1 if build.build_libpython() is not None else 0), r.stdout
    assert re.search(r"^PATCHED (\d+)", r.stdout, re.M).group(1) == str(len(fmus)), r.stdout
