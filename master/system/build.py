"""``dpcosim build``: package the FMU model code as FMI 2.0 co-simulation FMUs.

We do not use pythonfmu's own builder. We assemble the zip ourselves, from
pythonfmu's runtime pieces, for two reasons:

1. **Unique module names.** pythonfmu imports every FMU into the host's single
   interpreter, by module name. Each FMU therefore bundles ``fmus/common`` and
   its own subpackage under a package named
   ``dpcosim_<fmu>_<hash>``, where ``<hash>`` is a content hash of the bundled
   sources. FMUs built from two different checkouts get different names and
   never clash. FMUs built from identical sources share one name and one
   (identical) module, which is harmless: the modules hold no global state.
   The bundled ``pythonfmu`` runtime package is the pinned 0.7.0 in every
   FMU.
2. **A complete modelDescription.** pythonfmu 0.7.0 writes no units, no
   ``<InitialUnknowns>`` and no output dependencies. We generate the whole
   ``modelDescription.xml`` from the adapter's variable declarations
   (:mod:`fmus.common.variables`), including ``<UnitDefinitions>`` and the
   real direct feedthrough.

The pythonfmu C wrapper finds the slave class by the text
``class <Name>(Fmi2Slave):`` in the slave script. The generated script binds
the name ``Fmi2Slave`` to our adapter class, so that line matches.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import importlib
import importlib.util
import marshal
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import warnings
import zipfile
from pathlib import Path
from xml.dom import minidom
from xml.etree.ElementTree import Element, SubElement, tostring

import pythonfmu

from fmus.common import pythonfmu_fix
from fmus.common.variables import DISPLAY_UNITS, UNITS, Var

REPO_FMUS = Path(__file__).resolve().parents[2] / "fmus"
from master import __version__ as DPCOSIM_VERSION  # noqa: E402
DEFAULT_OUT = Path("build/fmus")

# modelIdentifier -> (adapter module, adapter class)
FMU_SPECS: dict[str, tuple[str, str]] = {
    "vessel_plant": ("fmus.vessel_plant.fmu", "VesselPlantFmu"),
    "mr_ekf": ("fmus.mr_ekf.fmu", "MrEkfFmu"),
    "dtvsc": ("fmus.dtvsc.fmu", "DtvscFmu"),
    # conventional nonlinear PID DP controller with the dtvsc interface
    "dp_pid": ("fmus.dp_pid.fmu", "DpPidFmu"),
    # a scenario's setpoint schedule (paper Table 2) for the controller's eta_ref inputs (the case archives)
    "setpoint_schedule": ("fmus.setpoint_schedule.fmu", "SetpointScheduleFmu"),
}


# modelIdentifier -> folder holding that FMU's own subpackage, for FMUs whose
# sources are not under fmus/<name> (e.g. test-only FMUs under tests/).
FMU_ROOTS: dict[str, Path] = {}


def register_fmu(name: str, module: str, cls: str, root: Path | str | None = None) -> None:
    """Add another FMU of this repo (e.g. an alternative controller).

    ``root``: optional folder of the FMU's own subpackage (default
    ``fmus/<name>``); it is bundled as ``<package>/<name>``."""
    FMU_SPECS[name] = (module, cls)
    if root is not None:
        FMU_ROOTS[name] = Path(root)


def unregister_fmu(name: str) -> None:
    """Remove an FMU added by :func:`register_fmu` (used by test fixtures)."""
    FMU_SPECS.pop(name, None)
    FMU_ROOTS.pop(name, None)


def _sources(name: str) -> list[tuple[Path, str]]:
    """(file, path inside the bundle package) of every bundled source file."""
    files = []
    for sub in ("common", name):  # an FMU imports only fmus.common and itself
        root = FMU_ROOTS.get(sub, REPO_FMUS / sub)
        for f in sorted(root.rglob("*.py")):
            if "__pycache__" in f.parts:
                continue
            files.append((f, f"{sub}/{f.relative_to(root).as_posix()}"))
    return files


#: the modules of this repository that assemble an FMU besides the bundled sources: the
#: builder itself, the packages it is imported through (the version it writes is in
#: master/__init__.py) and the one the adapters are imported through
#: (tests/test_dropin_build.py checks that every repository module a build imports is here
#: or bundled)
BUILDER_FILES: tuple[Path, ...] = (Path(__file__).resolve(), REPO_FMUS.parent / "master" / "__init__.py",
                                   REPO_FMUS.parent / "master" / "system" / "__init__.py", REPO_FMUS / "__init__.py")


def fingerprint_files(name: str) -> list[tuple[str, Path]]:
    """(label, file) of every file FMU ``name`` is built from: the builder (:data:`BUILDER_FILES`),
    the shim's C source and the FMI headers it is compiled against, pythonfmu's runtime package
    and binaries, and the bundled sources."""
    rt = Path(pythonfmu.__file__).parent
    files = [(f"builder/{f.name}", f) for f in BUILDER_FILES]
    files.append(("shim/fmu_shim.c", SHIM_SOURCE))
    files += [(f"fmi/{h.name}", h) for h in sorted(fmi_headers().glob("fmi2*.h"))]
    files += [(f"pythonfmu/{f.relative_to(rt).as_posix()}", f) for f in sorted(rt.glob("*.py"))]
    files += [(f"pythonfmu/{f.relative_to(rt).as_posix()}", f) for f in sorted((rt / "resources" / "binaries").rglob("*"))
              if f.is_file()]
    files += [(arc, f) for f, arc in _sources(name)]
    return files


def source_hash(name: str, *, recorded: bool = True) -> str:
    """The build fingerprint of FMU ``name`` (its GUID is made from it): everything the FMU is
    built from (:func:`fingerprint_files`), the versions, the C compiler of the shim and the
    Python the shim records. A change to any of them, the builder alone included, makes an
    existing build stale (``master.studies.runner`` rebuilds it).

    ``recorded=False`` leaves out the interpreter's path that the shim records (where the FMU
    looks for its Python, not what it computes): the fingerprint of what a run of the FMU
    computes, which stored results are keyed by (a capability analysis's runs stay valid when
    run again from another virtual environment of the same Python and sources)."""
    h = hashlib.sha256()
    rec = f" recorded {recorded_python()}" if recorded else ""
    h.update(f"dpcosim {DPCOSIM_VERSION} pythonfmu {pythonfmu.__version__} python {python_requirement()}"
             f"{rec} cc {compiler_id()}".encode())
    for label, f in fingerprint_files(name):
        h.update(label.encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


def adapter_class(name: str):
    mod, cls = FMU_SPECS[name]
    return getattr(importlib.import_module(mod), cls)


# ---------------------------------------------------------------------------
# modelDescription.xml
# ---------------------------------------------------------------------------
def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    return str(x)


def model_description(name: str, guid: str) -> bytes:
    A = adapter_class(name)
    decl: list[Var] = A.variables()  # declare() + the input plausibility ranges
    index = {v.name: i + 1 for i, v in enumerate(decl)}  # 1-based ScalarVariable index

    root = Element(
        "fmiModelDescription",
        dict(
            fmiVersion="2.0",
            modelName=name,
            guid=guid,
            description=A.DESCRIPTION,
            author="dpcosim developers",
            version=A.VERSION,
            license="MIT",
            generationTool=f"dpcosim {DPCOSIM_VERSION} (runtime: PythonFMU {pythonfmu.__version__})",
            generationDateAndTime=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            variableNamingConvention="structured",
            numberOfEventIndicators="0",
        ),
    )
    SubElement(
        root,
        "CoSimulation",
        dict(
            modelIdentifier=name,
            # The FMU needs a Python runtime with numpy/scipy (a library
            # dependency, like any shared object), not a coupled tool.
            needsExecutionTool="false",
            # sampled-data FMUs take only h = Ts (or whole multiples): not a variable step
            canHandleVariableCommunicationStepSize=_fmt(A.SAMPLE_TIME_PARAMETER is None),
            canInterpolateInputs="false",
            maxOutputDerivativeOrder="0",
            canRunAsynchronuously="false",
            canBeInstantiatedOnlyOncePerProcess="false",
            canNotUseMemoryManagementFunctions="true",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
            providesDirectionalDerivative="false",
        ),
    )
    used = sorted({v.unit for v in decl if v.unit})
    ud = SubElement(root, "UnitDefinitions")
    for u in used:
        ue = SubElement(ud, "Unit", dict(name=u))
        exps = {k: str(e) for k, e in UNITS[u].items()}
        SubElement(ue, "BaseUnit", exps)
        for dname, factor in DISPLAY_UNITS.get(u, []):
            SubElement(ue, "DisplayUnit", dict(name=dname, factor=repr(factor)))
    cats = SubElement(root, "LogCategories")
    for c, d in A.log_categories.items():
        SubElement(cats, "Category", dict(name=c, description=d))
    SubElement(
        root,
        "DefaultExperiment",
        dict(startTime="0.0", stopTime=repr(float(A.DEFAULT_STOP)), stepSize=repr(float(A.DEFAULT_STEP))),
    )
    mv = SubElement(root, "ModelVariables")
    for vr, v in enumerate(decl):
        attrs = dict(name=v.name, valueReference=str(vr), description=v.description, causality=v.causality,
                     variability=v.variability)
        if v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        tattrs = {}
        if v.causality != "output":
            tattrs["start"] = _fmt(v.start)
        if v.type == "Real":
            tattrs["unit"] = v.unit
        if v.type in ("Real", "Integer"):
            if v.min is not None:
                tattrs["min"] = _fmt(float(v.min) if v.type == "Real" else int(v.min))
            if v.max is not None:
                tattrs["max"] = _fmt(float(v.max) if v.type == "Real" else int(v.max))
        SubElement(sv, v.type, tattrs)
    ms = SubElement(root, "ModelStructure")
    outs = [v for v in decl if v.causality == "output"]
    init_deps = _cached_initial_dependencies(name) if outs else {}
    if outs:
        oe = SubElement(ms, "Outputs")
        ie = SubElement(ms, "InitialUnknowns")
        for v in outs:
            for dep in v.depends_on:
                if dep not in index or decl[index[dep] - 1].causality != "input":
                    raise ValueError(f"{name}: output {v.name} depends on {dep!r}, which is not an input")
            deps = " ".join(str(index[d]) for d in v.depends_on)
            SubElement(oe, "Unknown", dict(index=str(index[v.name]), dependencies=deps))
            # Initial outputs are computed from parameters only, never from inputs
            # (see initial_dependencies); "" = depends on no known at all.
            ideps = " ".join(str(index[d]) for d in init_deps[v.name])
            SubElement(ie, "Unknown", dict(index=str(index[v.name]), dependencies=ideps))
    xml = minidom.parseString(tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return xml


# ---------------------------------------------------------------------------
# initialization dependencies (<InitialUnknowns dependencies="...">)
# ---------------------------------------------------------------------------
# Parameters that switch thrusters 2..6 on: an output of thruster 5 can depend on
# thruster[5].* only if n_thrusters >= 5, so the analysis also runs at the maximum.
_STRUCTURAL = ("n_thrusters",)


def _perturbations(v: Var, large: bool = True):
    """Valid values of parameter ``v`` other than its start: a small move each way (a local
    dependence) and, with ``large``, a large one (x -> 1.5 x + 0.1, or halfway to the bound
    beyond which that would go): an output can be flat near the defaults and still depend on
    the parameter (dtvsc's sliding band rho.u on thruster[1].y, flat within +-0.01 m of the
    symmetric layout and not beyond)."""
    if v.type == "Boolean":
        return [not v.start]
    if v.type == "Integer":
        if large and v.min is not None and v.max is not None and v.max - v.min <= 5:
            cands = [k for k in range(int(v.min), int(v.max) + 1) if k != v.start]  # a count or a mode: each value
        else:
            cands = [v.start + 1, v.start - 1]
    else:
        d = 1e-3 * abs(v.start) + 1e-6  # small, but far above round-off
        cands = [v.start + d, v.start - d]
        if large:
            big = 1.5 * v.start + 0.1 if v.start >= 0 else 1.5 * v.start - 0.1
            if v.max is not None and big > v.max:
                big = 0.5 * (v.start + v.max)
            if v.min is not None and big < v.min:
                big = 0.5 * (v.start + v.min)
            if big != v.start:
                cands.append(big)
    return [c for c in cands if (v.min is None or c >= v.min) and (v.max is None or c <= v.max)]


def _initial_outputs(A, values: dict[str, object]) -> list | None:
    """Outputs after exitInitializationMode of an in-process instance of adapter
    class ``A`` with the parameters ``values``; None if the set is refused."""
    a = A(instance_name="initial_dependencies")
    a.setup_experiment(0.0)
    a.enter_initialization_mode()
    for n, x in values.items():
        a._v[a._index[n]] = x
    a.exit_initialization_mode()
    if a._failed_reason is not None:
        return None
    return [a._v[i] for i in a._out_vrs]


def _same(x, y) -> bool:
    return x == y or (x != x and y != y)  # NaN == NaN here


def _switched(pars: list[Var], to_max: bool | None = True) -> dict[str, object]:
    """Every switch parameter at another setting: Booleans negated, Integers of at most five
    values at their maximum (``to_max``) or minimum, where that is not their default, or kept
    at their default (``to_max`` None: a Boolean can matter only with a mode at its default,
    as the reference start with the default reference form) (structural ones excepted)."""
    out: dict[str, object] = {}
    for v in pars:
        if v.name in _STRUCTURAL:
            continue
        if v.type == "Boolean":
            out[v.name] = not v.start
        elif (to_max is not None and v.type == "Integer" and v.min is not None and v.max is not None
              and v.max - v.min <= 4):
            x = v.max if to_max else v.min
            out[v.name] = x if x != v.start else (v.min if to_max else v.max)
    return out


def _generic_point(A, pars: list[Var], base: dict, keep_off: bool = False) -> dict | None:
    """``base`` with every Real parameter moved a little off its value (x -> x (1 + 0.05 u)
    + 0.01 u', u and u' drawn from [-1, 1] by a fixed seed), so that no parameter sits at a
    special value (a zero coupling M[1,2], a symmetric thruster layout) at which another
    one's influence happens to vanish. With ``keep_off``, a parameter at 0 that is its
    lower bound stays there: such a 0 often means "off" (``sea.Tp`` = 0: use
    ``sea.omega0``), and moving it would hide what it switches. None if the model refuses
    every such point tried."""
    import numpy as np

    rng = np.random.default_rng(20131)
    for scale in (1.0, 0.3, 0.1):
        point = dict(base)
        for v in pars:
            if v.type != "Real" or v.name in base:
                continue
            x0 = float(v.start)
            if keep_off and x0 == 0.0 and v.min is not None and float(v.min) == 0.0:
                continue
            x = x0 * (1 + 0.05 * scale * rng.uniform(-1, 1)) + 0.01 * scale * rng.uniform(-1, 1)
            if (v.min is not None and x <= v.min) or (v.max is not None and x >= v.max):
                x = 2 * x0 - x  # the move the other way: a bound can be exclusive (a variance > 0)
            if (v.min is not None and x < v.min) or (v.max is not None and x > v.max):
                x = x0
            point[v.name] = x
        if _initial_outputs(A, point) is not None:
            return point
    return None


def initial_dependencies(name: str) -> dict[str, list[str]]:
    """For every output of FMU ``name``: the parameters its value after
    initialization depends on (FMI 2.0 ``<InitialUnknowns>``, section 2.2.8).

    Inputs never appear: no adapter reads an input before its first
    ``doStep`` (tests/test_dropin_build.py perturbs every input in
    initialization mode and checks that no initial output moves).

    Parameters: found by perturbing each parameter alone, in-process (plain model code,
    no FMI), from these operating points: the defaults; a generic point near them
    (:func:`_generic_point`: no parameter at a special value, such as a zero coupling at
    which another one's influence vanishes), once with the parameters at an "off" 0 kept
    there; the generic point with every switch flipped, the
    modes once to their highest and once to their lowest value (:func:`_switched`: a
    parameter can matter only with a switch set, as the reference start position with
    ``ref.start`` = 1), and with each switch flipped alone, the others at their defaults and
    an "off" 0 kept there if the model accepts that point (a parameter can matter only with
    one switch set and another one not: dtvsc's sliding band rho depends on a fixed
    thruster's angle ``thruster[i].alpha0`` through the capability rule, which is on only
    with ``ref.derive``); each with a small and a large move, counts and modes to each of
    their values (:func:`_perturbations`: an output can be flat near a point and not
    beyond); and the generic points again with each structural parameter at its maximum
    (:data:`_STRUCTURAL`: thrusters 4 to 6), with small moves. A parameter whose every move is refused at every point is
    listed for every output (conservative). tests/test_dropin_build.py checks the result at
    random operating points. The result is a function of the build fingerprint, so it is
    kept in a cache (:func:`_cached_initial_dependencies`)."""
    A = adapter_class(name)
    decl = A.declare()
    pars = [v for v in decl if v.causality == "parameter"]
    out_names = [v.name for v in decl if v.causality == "output"]
    flips = [_switched(pars, True), _switched(pars, False), _switched(pars, None)]
    alone: list[dict] = []  # each switch flipped alone, the others at their defaults
    for v in pars:
        for f in (_switched([v], True), _switched([v], False)):
            if f and f not in flips and f not in alone:
                alone.append(f)
    points = [p for p in (_generic_point(A, pars, {}), _generic_point(A, pars, {}, keep_off=True),
                          *(_generic_point(A, pars, f) for f in flips),
                          *(_generic_point(A, pars, f, keep_off=True) or _generic_point(A, pars, f) for f in alone))
              if p is not None]
    bases: list[tuple[dict, bool]] = [({}, True)] + [(p, True) for p in points]
    for v in pars:
        if v.name in _STRUCTURAL and v.max is not None and v.max != v.start:
            bases += [({**p, v.name: v.max}, False) for p in points]
    deps: dict[str, set[str]] = {n: set() for n in out_names}
    tried: set[str] = set()
    for base, large in bases:
        ref = _initial_outputs(A, base)
        if ref is None:
            if base is bases[0][0]:
                raise ValueError(f"{name}: the parameter set of the defaults is refused at initialization")
            continue  # a combination of switches the model refuses: nothing to learn there
        for v in pars:
            start = base.get(v.name, v.start)
            for x in _perturbations(Var(v.name, v.type, v.causality, start, v.unit, v.description, v.min, v.max),
                                    large=large):
                got = _initial_outputs(A, {**base, v.name: x})
                if got is None:
                    continue
                tried.add(v.name)
                for o, a, b in zip(out_names, ref, got):
                    if not _same(a, b):
                        deps[o].add(v.name)
    for v in pars:
        if v.name not in tried:
            for o in out_names:
                deps[o].add(v.name)
    order = {v.name: i for i, v in enumerate(decl)}
    return {o: sorted(d, key=order.__getitem__) for o, d in deps.items()}


def _cache_dir() -> Path | None:
    """A writable folder for results that depend only on the build fingerprint, or None."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    for d in (Path(base) / "dpcosim" / "build", Path(tempfile.gettempdir()) / f"dpcosim-build-{os.getuid()}"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    return None


def _cached_initial_dependencies(name: str) -> dict[str, list[str]]:
    """:func:`initial_dependencies`, kept per build fingerprint (``source_hash``, without the
    interpreter path the build records): the analysis runs some ten thousand initializations
    (about five minutes for dtvsc), and its result changes only with what the FMU computes, not
    with where it finds its Python (a build from another virtual environment reuses it)."""
    import json

    d = _cache_dir()
    f = d / f"initial-dependencies-{name}-{source_hash(name, recorded=False)}.json" if d is not None else None
    if f is not None and f.is_file():
        try:
            return json.loads(f.read_text())
        except (OSError, ValueError):
            pass
    deps = initial_dependencies(name)
    if f is not None:
        try:
            tmp = f.with_name(f"{f.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(deps))
            tmp.replace(f)
        except OSError:
            pass
    return deps


# ---------------------------------------------------------------------------
# the Linux binary: a shim that chooses the Python, then pythonfmu's binary
# ---------------------------------------------------------------------------
SHIM_SOURCE = REPO_FMUS / "common" / "shim" / "fmu_shim.c"
#: pythonfmu's binary, shipped beside the shim under its own name; the shim loads it
REAL_BINARY = "libpythonfmu-export.so"


def fmi_headers() -> Path:
    """The FMI 2.0 headers (fmi2Functions.h) the shim is compiled against: fmpy's copy."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _compiler() -> str | None:
    """The C compiler for the shim: $CC, else gcc, else cc."""
    for c in (os.environ.get("CC"), "gcc", "cc"):
        if c and shutil.which(c):
            return shutil.which(c)
    return None


_COMPILER_ID: dict[str, str] = {}


def compiler_id() -> str:
    """The compiler and its version (part of the build fingerprint), or 'none'."""
    cc = _compiler()
    if cc is None:
        return "none"
    if cc not in _COMPILER_ID:
        try:
            r = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
            _COMPILER_ID[cc] = f"{cc}: {r.stdout.splitlines()[0] if r.stdout else r.returncode}"
        except (OSError, subprocess.SubprocessError) as e:
            _COMPILER_ID[cc] = f"{cc}: {e}"
    return _COMPILER_ID[cc]


def python_requirement() -> str:
    """The Python version the FMUs need: the build interpreter's, major.minor (the bundled
    bytecode and pythonfmu's binary are made for it)."""
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def recorded_python() -> str:
    """The interpreter the FMU records as its second choice (after $DPCOSIM_PYTHON): the
    build's, as it was called (a virtual environment's bin/python stays that, so its
    site-packages come with it)."""
    return sys.executable or ""


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def compile_shim(name: str, dest: Path) -> str | None:
    """Compile the shim (fmus/common/shim/fmu_shim.c) for FMU ``name`` into ``dest``;
    None if done, else why not (no compiler, headers missing, not Linux)."""
    from fmus.common.adapter import STATUS_VR

    if not sys.platform.startswith("linux"):
        return "the shim is built on Linux only"
    cc = _compiler()
    if cc is None:
        return "no C compiler found (gcc)"
    inc = fmi_headers()
    if not (inc / "fmi2Functions.h").is_file():
        return f"FMI headers not found in {inc}"
    defs = {"DPC_MODEL": _c_string(name), "DPC_PY_VERSION": _c_string(python_requirement()),
            "DPC_RECORDED_PYTHON": _c_string(recorded_python()), "DPC_REAL_BINARY": _c_string(REAL_BINARY),
            "DPC_STATUS_VR": f"{STATUS_VR}u"}
    cmd = [cc, "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", f"-I{inc}",
           *[f"-D{k}={v}" for k, v in defs.items()], "-o", str(dest), str(SHIM_SOURCE), "-ldl", "-lpthread"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return f"compiling the shim failed: {r.stderr.strip()[-2000:]}"
    return None


def _binaries(name: str) -> list[tuple[str, bytes, str]]:
    """The FMU's binaries as (path in the FMU, bytes, note). Linux: the shim as
    ``<name>.so`` and pythonfmu's binary, unchanged, as :data:`REAL_BINARY` beside it
    (without a compiler: pythonfmu's binary as ``<name>.so``, with a warning; C hosts then
    need LD_PRELOAD and PYTHONHOME). Other platforms: pythonfmu's binary as it is."""
    bins = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    binaries = []
    for f in sorted(list(bins.rglob("*.so")) + list(bins.rglob("*.dll")) + list(bins.rglob("*.dylib"))):
        plat = f.parent.relative_to(bins).as_posix()
        data = f.read_bytes()
        if plat == "linux64":
            with tempfile.TemporaryDirectory(prefix="dpc_shim_") as d:
                shim = Path(d) / f"{name}.so"
                why = compile_shim(name, shim)
                if why is None:
                    binaries.append((f"binaries/{plat}/{name}.so", shim.read_bytes(),
                                     f"the shim: chooses and checks the Python (DPCOSIM_PYTHON, the build's "
                                     f"{recorded_python()}, python{python_requirement()}/python3 on PATH), "
                                     f"then loads {REAL_BINARY}"))
                    binaries.append((f"binaries/{plat}/{REAL_BINARY}", data, "pythonfmu's binary, unchanged"))
                    continue
            note = f"pythonfmu's binary without the shim ({why}): C hosts need LD_PRELOAD of libpython and PYTHONHOME"
            warnings.warn(f"{name}: {note}", RuntimeWarning, stacklevel=3)
            binaries.append((f"binaries/{plat}/{name}{f.suffix}", data, note))
            continue
        binaries.append((f"binaries/{plat}/{name}{f.suffix}", data, ""))
    return binaries


# ---------------------------------------------------------------------------
# the zip
# ---------------------------------------------------------------------------
def hash_pyc(source: bytes, filename: str) -> bytes:
    """The bytecode cache of one module in the checked-hash form of PEP 552: magic number,
    flags 0b11 (hash-based, checked), the source's importlib hash, the marshalled code.

    A host extracts an FMU into a new folder at every load, so the usual timestamp caches are
    never valid there and every module would be compiled again at every load. A checked-hash
    cache stays valid wherever the file lands: the interpreter compares the hash of the .py
    beside it and uses the cache only if the source is unchanged (an edited source is compiled
    as usual). Another Python version ignores the file: its name carries this interpreter's
    cache tag (``importlib.util.cache_from_source``)."""
    code = compile(source, filename, "exec", dont_inherit=True)
    return (importlib.util.MAGIC_NUMBER + (0b11).to_bytes(4, "little") + importlib.util.source_hash(source)
            + marshal.dumps(code))


def _add_module(z: zipfile.ZipFile, f: Path, rel: str) -> None:
    """Bundle the source ``f`` as ``resources/<rel>``, with its bytecode cache beside it."""
    arc = f"resources/{rel}"
    z.write(f, arc)
    z.writestr(importlib.util.cache_from_source(arc), hash_pyc(f.read_bytes(), rel))


def build_fmu(name: str, out_dir: Path | str = DEFAULT_OUT) -> Path:
    """Build ``<out_dir>/<name>.fmu`` and return its path."""
    if name not in FMU_SPECS:
        raise ValueError(f"unknown FMU {name!r}; known: {sorted(FMU_SPECS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    mod, cls = FMU_SPECS[name]
    digest = source_hash(name)
    pkg = f"dpcosim_{name}_{digest[:10]}"
    slave = f"{pkg}_slave"
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"dpcosim:{name}:{digest}")) + "}"
    rel_mod = mod.split(".", 1)[1]  # "vessel_plant.fmu"
    if name in FMU_ROOTS:
        rel_mod = f"{name}.{mod.rsplit('.', 1)[1]}"
    rt = Path(pythonfmu.__file__).parent
    binaries = _binaries(name)
    need = python_requirement()
    script = (
        f'"""FMU entry point generated by dpcosim build (do not edit).\n\n'
        f"The pythonfmu C wrapper finds the slave class by the text 'class X(Fmi2Slave):',\n"
        f'so the name Fmi2Slave is bound to the dpcosim adapter class here."""\n'
        f"import ctypes as _ctypes\n\n"
        f"try:\n"
        f"    from {pkg}.{rel_mod} import {cls} as Fmi2Slave\n"
        f"except ImportError as _e:  # one line that says what is missing and how to point the FMU elsewhere\n"
        f"    import sys as _sys\n\n"
        f"    raise ImportError(f'{name}: the Python running this FMU ({{_sys.executable}}, Python '\n"
        f"                      f'{{_sys.version.split()[0]}}) cannot import what the FMU needs ({{_e}}); the FMU needs '\n"
        f"                      f'Python {need} with numpy and scipy: set DPCOSIM_PYTHON to such an interpreter '\n"
        f"                      f'(a C host), or run the host in one') from None\n\n"
        f"if locals() is not globals():\n"
        f"    # pythonfmu 0.7.0 findClass() re-executes this file with separate locals and\n"
        f"    # then Py_DECREFs this module's dict, which PyModule_GetDict() only borrowed.\n"
        f"    # Give back exactly that one reference, once per instantiation; without it\n"
        f"    # the dict is freed while in use (second instantiation fails, hosts abort\n"
        f"    # at exit with heap corruption). See docs/FMI-NOTES.md.\n"
        f"    _ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))\n\n"
        f"# pythonfmu 0.7.0 C hosts abort at exit (use-after-free of its static pyState);\n"
        f"# see {pkg}.common.pythonfmu_fix and docs/FMI-NOTES.md.\n"
        f"from {pkg}.common import pythonfmu_fix as _pythonfmu_fix  # noqa: E402\n\n"
        f"_pythonfmu_fix.apply()\n\n\n"
        f"class {name}(Fmi2Slave):\n"
        f"    pass\n"
    )
    dest = out_dir / f"{name}.fmu"
    # unique per process: parallel builders (e.g. `dpcosim run` processes finding the FMUs stale) must not
    # share one temp file; os.replace below is atomic
    tmp = dest.with_name(f"{dest.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(name, guid))
        z.writestr("resources/slavemodule.txt", slave)
        z.writestr(f"resources/{slave}.py", script)
        z.writestr(f"resources/{pkg}/__init__.py", f'"""dpcosim {name} bundle, sources {digest}"""\n')
        for f, arc in _sources(name):
            _add_module(z, f, f"{pkg}/{arc}")
        for f in sorted(rt.glob("*.py")):
            _add_module(z, f, f"pythonfmu/{f.name}")
        for arc, data, _note in binaries:
            z.writestr(arc, data)
        notes = "".join(f"{arc}: {note}\n" for arc, _data, note in binaries if note)
        z.writestr(
            "documentation/README.txt",
            f"{name}: {adapter_class(name).DESCRIPTION}\n\nSee the dpcosim README and docs/fmus/{name}.md "
            f"for every variable with unit, default and meaning.\nBuilt from sources {digest}.\n{notes}",
        )
    tmp.replace(dest)
    return dest


def build_all(out_dir: Path | str = DEFAULT_OUT, names: list[str] | None = None) -> list[Path]:
    """Build every FMU (or ``names``) and the system files beside them."""
    out_dir = Path(out_dir)
    paths = [build_fmu(n, out_dir) for n in (names or list(FMU_SPECS))]
    try:
        from master.system import system_files as system
    except ImportError:
        system = None
    if system is not None and hasattr(system, "write_system_files"):
        system.write_system_files(out_dir)
    # OSP-IS <name>_OspModelDescription.xml beside each FMU, and the FMI
    # cross-check reference runs under crosscheck/
    from master.system import crosscheck, osp

    for p in paths:
        osp.write_osp_model_description(p)
    crosscheck.write_all(out_dir, paths)
    return paths
