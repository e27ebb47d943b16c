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
    env.pop("PYTHONPATH", None)
    env.pop("DPCOSIM_PYTHON", None)
    if preload:  # stock pythonfmu binaries do not link libpython, nor say where numpy is
        env["LD_PRELOAD"] = str(LIBPYTHON)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p.endswith("site-packages"))
    # ours (preload=False): the shim chooses the Python itself (the build's, here)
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
    Without LD_PRELOAD or PYTHONPATH: the shim finds the build's Python itself."""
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


def _linux_binaries(fmu_dir, name: str, tmp: Path) -> tuple[Path, Path]:
    fmu = Path(fmu_dir) / f"{name}.fmu"
    if not fmu.is_file():
        pytest.skip(f"{name} not built")
    out = []
    with zipfile.ZipFile(fmu) as z:
        for arc in (f"binaries/linux64/{name}.so", f"binaries/linux64/{build.REAL_BINARY}"):
            p = tmp / Path(arc).name
            p.write_bytes(z.read(arc))
            out.append(p)
    return out[0], out[1]


@pytest.mark.parametrize("name", NAMES)
def test_our_binary_is_the_shim_and_pythonfmu_s_binary_ships_unchanged(fmu_dir, tmp_path, name):
    """binaries/linux64/<name>.so is the shim: it exports the 34 FMI 2.0 co-simulation
    functions pythonfmu's binary exports, declares no libpython and no RUNPATH (so nothing
    points into the build user's home); pythonfmu's binary beside it is the pinned 0.7.0
    file, byte for byte (the exit-time workaround recognises it by its SHA-256)."""
    import hashlib

    import pythonfmu

    from fmus.common.pythonfmu_fix import PINNED_BINARIES

    readelf, nm = shutil.which("readelf"), shutil.which("nm")
    if readelf is None or nm is None:
        pytest.skip("readelf/nm (binutils) not found")
    shim, real = _linux_binaries(fmu_dir, name, tmp_path)
    stock = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    assert real.read_bytes() == stock.read_bytes()
    assert hashlib.sha256(real.read_bytes()).hexdigest() in PINNED_BINARIES
    dyn = subprocess.run([readelf, "-d", str(shim)], capture_output=True, text=True, check=True).stdout
    assert "libpython" not in dyn and "RUNPATH" not in dyn and "RPATH" not in dyn, dyn

    def exported(so):
        out = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
        return {ln.split()[-1] for ln in out.splitlines() if ln.split()[-1].startswith("fmi2")}

    assert exported(shim) == exported(real) and len(exported(shim)) == 34


def test_the_shim_compiles_without_a_warning(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found")
    r = subprocess.run([gcc, "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-Werror",
                        f"-I{build.fmi_headers()}", "-o", str(tmp_path / "shim.so"), str(build.SHIM_SOURCE), "-ldl",
                        "-lpthread"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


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
libs = {p[5] for p in (line.split() for line in open("/proc/self/maps")) if len(p) >= 6 and "/libpython3" in p[5]}
print("LIBPYTHON", len(libs), sorted(libs))
print("PATCHED", sum(st == "patched" for m in list(sys.modules) if m.endswith(".common.pythonfmu_fix")
                     for st in sys.modules[m]._seen.values()))
"""


def test_a_python_host_runs_all_four_with_one_libpython(fmu_dir, tmp_path):
    """All four FMUs in one Python process (fmpy): each instantiates and steps, the
    only libpython mapped is the interpreter's own (each shim finds Python running and
    loads none), and the exit-time workaround recognised every pythonfmu binary."""
    fmus = [str(Path(fmu_dir) / f"{n}.fmu") for n in NAMES if (Path(fmu_dir) / f"{n}.fmu").is_file()]
    if not fmus:
        pytest.skip("no FMU built")
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    r = subprocess.run([sys.executable, "-c", PY_HOST, *fmus], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"^LIBPYTHON (\d+)", r.stdout, re.M)
    # the interpreter's own (none for a statically linked one): the shims load no other
    own = 1 if sysconfig.get_config_var("Py_ENABLE_SHARED") else 0
    assert m and int(m.group(1)) == own, r.stdout
    assert re.search(r"^PATCHED (\d+)", r.stdout, re.M).group(1) == str(len(fmus)), r.stdout


# ---------------------------------------------------------------------------
# which Python the FMU runs in a C host (fmus/common/shim/fmu_shim.c)
# ---------------------------------------------------------------------------
def _fake_python(path: Path, version: str, numpy: bool = False, marker: Path | None = None) -> Path:
    """An executable that answers the shim's probe like a Python ``version`` would, without
    numpy and scipy unless ``numpy``; it writes ``marker`` if it is ever run."""
    mark = f"touch {marker}\n" if marker is not None else ""
    mods = ("numpy=2.0\nscipy=1.0\n" if numpy else "numpy=!No module named 'numpy'\nscipy=!No module named 'scipy'\n")
    path.write_text(f"#!/bin/sh\n{mark}printf '%s' 'version={version}\nlibpython=\n{mods}'\n")
    path.chmod(0o755)
    return path


def _dp_pid(fmu_dir, tmp: Path):
    fmu = Path(fmu_dir) / "dp_pid.fmu"
    assert fmu.is_file(), "dp_pid.fmu was not built"
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=str(tmp / "dp_pid_x"))
    return fmu, md, d


def _reference(fmu: Path, names, n: int, h: float):
    from .helpers import Fmu

    with Fmu(fmu) as f:
        for _ in range(n):
            f.step(h)
        return [f.get(x) for x in names]


def _host_cmd(exe, d, md, ninst: int, nsteps: int, h: float, names):
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return [str(exe), d, md.coSimulation.modelIdentifier, md.guid, str(ninst), str(nsteps), repr(h),
            *[str(vrs[x]) for x in names]]


REALS = ["thrust_cmd[1]", "alpha_cmd[1]", "tau_c.X", "eta_d.n"]


def _run(cmd, env, **kw):
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180, **kw)
    return r.returncode, r.stdout + r.stderr


def _one_failure_line(out: str) -> str:
    lines = [ln for ln in out.splitlines() if ln.startswith("LOG ")]
    assert len(lines) == 1, out
    assert "HOST: fmi2Instantiate(inst0) returned NULL" in out, out
    return lines[0]


def test_a_python_without_numpy_is_refused_with_one_line_that_says_how_to_fix_it(host, fmu_dir, tmp_path):
    """DPCOSIM_PYTHON names an interpreter without numpy/scipy, then one of another version:
    fmi2Instantiate returns NULL after one log line (status fmi2Error) that names the
    interpreter, what it lacks, what the FMU needs and the variable to set."""
    fmu, md, d = _dp_pid(fmu_dir, tmp_path)
    need = build.python_requirement()
    env = _env(preload=False)
    env["DPCOSIM_PYTHON"] = str(_fake_python(tmp_path / "nonumpy", need))
    rc, out = _run(_host_cmd(host, d, md, 1, 5, 0.1, REALS), env)
    line = _one_failure_line(out)
    assert rc == 4
    for needle in ("status=3", "no suitable Python found", f"DPCOSIM_PYTHON={tmp_path / 'nonumpy'}", "no numpy",
                   "no scipy", f"needs Python {need} with numpy and scipy", "set DPCOSIM_PYTHON"):
        assert needle in line, (needle, line)
    env["DPCOSIM_PYTHON"] = str(_fake_python(tmp_path / "old", "3.8", numpy=True))
    rc, out = _run(_host_cmd(host, d, md, 1, 5, 0.1, REALS), env)
    assert f"Python 3.8, not {need}" in _one_failure_line(out) and rc == 4


def test_another_python3_first_on_path_changes_nothing(host, fmu_dir, tmp_path):
    """A `python3` (and python3.x) first on PATH that is not the build's: the shim takes the
    recorded interpreter, never runs the one on PATH, and the results equal fmpy's. (Before:
    "No module named '_struct'" unless PYTHONHOME was set.)"""
    fmu, md, d = _dp_pid(fmu_dir, tmp_path)
    fake = tmp_path / "bin"
    fake.mkdir()
    marker = tmp_path / "ran"
    for n in ("python3", f"python{build.python_requirement()}"):
        _fake_python(fake / n, build.python_requirement(), numpy=True, marker=marker)
    env = _env(preload=False)
    env["PATH"] = f"{fake}{os.pathsep}{env.get('PATH', '')}"
    rc, out = _run(_host_cmd(host, d, md, 2, 20, 0.1, REALS), env)
    assert rc == 0 and "HOST DONE" in out, out[-3000:]
    assert not marker.exists()
    ref = _reference(fmu, REALS, 20, 0.1)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    got = results(out)
    for inst in ("inst0", "inst1"):
        assert [got[(inst, vrs[n])] for n in REALS] == pytest.approx(ref, rel=1e-12, abs=1e-300)


def test_without_the_recorded_python_the_path_is_searched(host, fmu_dir, tmp_path, monkeypatch):
    """A shim that records an interpreter that is gone: the first python3.x on PATH that
    passes the checks is taken. PATH holds a fake python3.x without numpy first, then the
    folder of this test's interpreter: the fake is run and refused, the real one runs the
    FMU. With only the fake, the line lists all three refusals."""
    fmu, md, d = _dp_pid(fmu_dir, tmp_path)
    monkeypatch.setattr(build, "recorded_python", lambda: "/nonexistent/bin/python3")
    assert build.compile_shim("dp_pid", Path(d) / "binaries" / "linux64" / "dp_pid.so") is None
    need = build.python_requirement()
    fake = tmp_path / "bin"
    fake.mkdir()
    marker = tmp_path / "ran"
    _fake_python(fake / f"python{need}", need, marker=marker)
    exe_dir = Path(sys.executable).parent
    if not (exe_dir / f"python{need}").exists():
        pytest.skip(f"no python{need} beside {sys.executable}")
    env = _env(preload=False)
    env["PATH"] = f"{fake}{os.pathsep}{exe_dir}{os.pathsep}/usr/bin{os.pathsep}/bin"
    rc, out = _run(_host_cmd(host, d, md, 1, 20, 0.1, REALS), env)
    assert rc == 0 and "HOST DONE" in out, out[-3000:]
    assert marker.exists()
    ref = _reference(fmu, REALS, 20, 0.1)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    assert [results(out)[("inst0", vrs[n])] for n in REALS] == pytest.approx(ref, rel=1e-12, abs=1e-300)
    _fake_python(fake / "python3", need)
    env["PATH"] = str(fake)
    rc, out = _run(_host_cmd(host, d, md, 1, 20, 0.1, REALS), env)
    line = _one_failure_line(out)
    assert "the build's Python /nonexistent/bin/python3: not usable" in line, line
    assert f"python{need} on PATH = {fake}/python{need}: no numpy" in line and f"python3 on PATH = {fake}/python3" in line


@pytest.mark.parametrize("name", ["dtvsc", "dp_pid"])
def test_a_wrong_step_is_discarded_not_terminated_and_a_retry_steps(host, fmu_dir, tmp_path, name):
    """What the FMI Compliance Checker does at its default step (4 s for a 10 s run): doStep
    with h = 4 s on a controller sampled at Ts = 0.1 s. Status fmi2Discard; the checker then
    asks fmi2GetBooleanStatus(fmi2Terminated): false (pythonfmu alone says true after every
    Discard, and the checker called the run successful at t = 0); the retry with h = Ts steps."""
    fmu = Path(fmu_dir) / f"{name}.fmu"
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=str(tmp_path / name))
    env = _env(preload=False)
    env["HOST_PROBE_STEP"] = "4.0"
    rc, out = _run(_host_cmd(host, d, md, 1, 3, 0.1, []), env)
    assert rc == 0 and "HOST DONE" in out, out
    m = re.search(r"PROBE status=(\d) last_status=(\d) last=(\S+) terminated_status=(\d) terminated=(\d)", out)
    assert m, out
    assert (m.group(1), m.group(4), m.group(5)) == ("2", "0", "0"), out  # Discard; OK; not terminated
    assert float(m.group(3)) == pytest.approx(0.3)
    assert "RETRY status=0" in out, out


# ---------------------------------------------------------------------------
# another user
# ---------------------------------------------------------------------------
def _nobody():
    import pwd

    if os.geteuid() != 0:
        pytest.skip("running a host as another user needs root (to switch to 'nobody')")
    try:
        pw = pwd.getpwnam("nobody")
    except KeyError:
        pytest.skip("no user 'nobody' on this machine")
    return pw


def _as(pw, cmd, env, cwd):
    return _run(cmd, env, user=pw.pw_uid, group=pw.pw_gid, extra_groups=[], cwd=cwd)


def _can_run_as(pw, argv, cwd) -> bool:
    try:
        r = subprocess.run(argv, user=pw.pw_uid, group=pw.pw_gid, extra_groups=[], cwd=cwd, capture_output=True,
                           timeout=120)
    except OSError:
        return False
    return r.returncode == 0


@pytest.fixture
def shared_dir():
    """A folder every user can read (pytest's own tmp_path is private to root)."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="dpc_other_user_", dir="/tmp"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _open_to_all(root: Path) -> None:
    for p in [root, *root.rglob("*")]:
        p.chmod(p.stat().st_mode | 0o055 | (0o011 if p.is_dir() or p.stat().st_mode & 0o100 else 0))


def test_as_another_user_the_fmu_runs_or_says_in_one_line_what_it_needs(host, fmu_dir, shared_dir):
    """As 'nobody', who cannot read the build user's home: with a Python that user can run
    (a venv of a base Python 3.x that user can read, seeing this environment's numpy and
    scipy through a .pth file), named by DPCOSIM_PYTHON, the FMU runs and matches fmpy; with
    an unsuitable one, one line; with nothing set, it either runs or says so in one line,
    never the former silent start in the system's Python ("No module named numpy")."""
    pw = _nobody()
    fmu, md, d = _dp_pid(fmu_dir, shared_dir)
    exe = shared_dir / "host"
    shutil.copy2(host, exe)
    _open_to_all(shared_dir)
    env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": str(shared_dir), "LANG": "C.UTF-8"}
    cmd = _host_cmd(exe, d, md, 1, 20, 0.1, REALS)
    # nothing set: runs (if a Python on PATH has numpy and scipy) or one line naming what was tried
    rc, out = _as(pw, cmd, env, shared_dir)
    if rc != 0:
        line = _one_failure_line(out)
        assert "no suitable Python found" in line and "DPCOSIM_PYTHON" in line, line
        assert "No module named" not in out.replace(line, ""), out
    need = build.python_requirement()
    env_bad = {**env, "DPCOSIM_PYTHON": str(_fake_python(shared_dir / "nonumpy", need))}
    _open_to_all(shared_dir)
    rc, out = _as(pw, cmd, env_bad, shared_dir)
    assert rc == 4 and "no numpy" in _one_failure_line(out)
    # the working path: a venv that user can run, seeing this environment's packages
    import numpy
    import scipy

    site = sorted({str(Path(numpy.__file__).parents[1]), str(Path(scipy.__file__).parents[1])})
    bases = [b for b in (os.path.realpath(getattr(sys, "_base_executable", sys.executable)),
                         f"/usr/bin/python{need}", f"/usr/local/bin/python{need}") if os.path.exists(b)]
    probe = f"import sys; sys.path[:0] = {site!r}; import numpy, scipy; assert sys.version.startswith({need + '.'!r})"
    base = next((b for b in bases if _can_run_as(pw, [b, "-c", probe], shared_dir)), None)
    if base is None:
        pytest.skip(f"no Python {need} that 'nobody' can run with this environment's numpy/scipy "
                    f"(tried {bases}, site-packages {site}); the failure line is checked above")
    venv = shared_dir / "venv"
    subprocess.run([base, "-m", "venv", "--without-pip", str(venv)], check=True, capture_output=True, timeout=120)
    pth = next(venv.glob("lib/python*/site-packages"))
    (pth / "dpcosim_test.pth").write_text("\n".join(site) + "\n")
    _open_to_all(shared_dir)
    rc, out = _as(pw, cmd, {**env, "DPCOSIM_PYTHON": str(venv / "bin" / "python")}, shared_dir)
    assert rc == 0 and "HOST DONE" in out, out[-3000:]
    ref = _reference(fmu, REALS, 20, 0.1)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    assert [results(out)[("inst0", vrs[n])] for n in REALS] == pytest.approx(ref, rel=1e-12, abs=1e-300)
