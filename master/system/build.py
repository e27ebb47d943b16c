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
import sysconfig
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


def source_hash(name: str) -> str:
    """Content hash of what decides an FMU: the bundled sources, the versions and this
    builder itself (a change to how the FMU is assembled makes existing builds stale)."""
    h = hashlib.sha256()
    h.update(f"dpcosim {DPCOSIM_VERSION} pythonfmu {pythonfmu.__version__}".encode())
    h.update(Path(__file__).read_bytes())
    for f, arc in _sources(name):
        h.update(arc.encode())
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
    init_deps = initial_dependencies(name) if outs else {}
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


def _perturbations(v: Var):
    """Valid values of parameter ``v`` other than its start, nearest first."""
    if v.type == "Boolean":
        return [not v.start]
    if v.type == "Integer":
        cands = [v.start + 1, v.start - 1]
    else:
        d = 1e-3 * abs(v.start) + 1e-6  # small, but far above round-off
        cands = [v.start + d, v.start - d]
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


def initial_dependencies(name: str) -> dict[str, list[str]]:
    """For every output of FMU ``name``: the parameters its value after
    initialization depends on (FMI 2.0 ``<InitialUnknowns>``, section 2.2.8).

    Inputs never appear: no adapter reads an input before its first
    ``doStep`` (tests/test_dropin_build.py perturbs every input in
    initialization mode and checks that no initial output moves).

    Parameters: found by perturbing each parameter alone, in-process (plain
    model code, no FMI), at the defaults and at the maximum of each structural
    parameter (:data:`_STRUCTURAL`). A parameter whose perturbations are all
    refused is listed for every output (conservative)."""
    A = adapter_class(name)
    decl = A.declare()
    pars = [v for v in decl if v.causality == "parameter"]
    out_names = [v.name for v in decl if v.causality == "output"]
    bases = [{}]
    for v in pars:
        if v.name in _STRUCTURAL and v.max is not None and v.max != v.start:
            bases.append({v.name: v.max})
    deps: dict[str, set[str]] = {n: set() for n in out_names}
    for base in bases:
        ref = _initial_outputs(A, base)
        if ref is None:
            raise ValueError(f"{name}: the parameter set {base or 'of the defaults'} is refused at initialization")
        for v in pars:
            start = base.get(v.name, v.start)
            tried = False
            for x in _perturbations(Var(v.name, v.type, v.causality, start, v.unit, v.description, v.min, v.max)):
                got = _initial_outputs(A, {**base, v.name: x})
                if got is None:
                    continue
                tried = True
                for o, a, b in zip(out_names, ref, got):
                    if not _same(a, b):
                        deps[o].add(v.name)
            if not tried:
                for o in out_names:
                    deps[o].add(v.name)
    order = {v.name: i for i, v in enumerate(decl)}
    return {o: sorted(d, key=order.__getitem__) for o, d in deps.items()}


# ---------------------------------------------------------------------------
# libpython as a declared dependency of the Linux binary
# ---------------------------------------------------------------------------
def _patchelf() -> str | None:
    """The patchelf executable (PyPI package ``patchelf``) of this environment."""
    exe = Path(sysconfig.get_path("scripts")) / "patchelf"
    return str(exe) if exe.is_file() else shutil.which("patchelf")


def build_libpython() -> Path | None:
    """The shared libpython of the build interpreter (by its soname), or None
    when the interpreter is statically linked (no libpython to declare)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if not libdir or not soname or not (Path(libdir) / soname).is_file():
        return None
    return Path(libdir) / soname


def link_libpython(so: Path) -> tuple[bytes, str]:
    """The pythonfmu Linux binary ``so`` with libpython declared: a DT_NEEDED
    entry for the build interpreter's libpython (by soname) and a RUNPATH to its
    LIBDIR, added by patchelf. pythonfmu 0.7.0's binary calls the Python C API
    but does not link libpython; Python hosts have it loaded already, C hosts
    stopped with "undefined symbol: _Py_NoneStruct" unless it was preloaded.
    In a Python host the soname matches the libpython already loaded, so no
    second copy is mapped.

    Returns (binary, note). Left unchanged (note says why) when the
    interpreter is static or patchelf is missing."""
    data = so.read_bytes()
    lib = build_libpython()
    if lib is None:
        return data, "libpython not declared: the build interpreter is statically linked (C hosts need LD_PRELOAD)"
    exe = _patchelf()
    if exe is None:
        return data, "libpython not declared: patchelf not found (pip install patchelf; C hosts need LD_PRELOAD)"
    with tempfile.TemporaryDirectory(prefix="dpc_patchelf_") as d:
        tmp = Path(d) / so.name
        tmp.write_bytes(data)
        subprocess.run([exe, "--add-needed", lib.name, "--set-rpath", str(lib.parent), str(tmp)], check=True,
                       capture_output=True)
        return tmp.read_bytes(), f"declares {lib.name} (RUNPATH {lib.parent}); no LD_PRELOAD needed"


def _binaries(name: str) -> tuple[list[tuple[str, bytes, str]], dict[str, int]]:
    """pythonfmu's binaries as (path in the FMU, bytes, note), the Linux one with
    libpython declared (:func:`link_libpython`); and the (sha256 -> pyState
    offset) pins of the changed binary for :mod:`fmus.common.pythonfmu_fix`."""
    bins = Path(pythonfmu.__file__).parent / "resources" / "binaries"
    binaries, pins = [], {}
    for f in sorted(list(bins.rglob("*.so")) + list(bins.rglob("*.dll")) + list(bins.rglob("*.dylib"))):
        plat = f.parent.relative_to(bins).as_posix()
        data, note = f.read_bytes(), ""
        if plat == "linux64":
            offset = pythonfmu_fix.PINNED_BINARIES.get(hashlib.sha256(data).hexdigest())
            data, note = link_libpython(f)
            if offset is not None:  # patchelf keeps every existing address: same pyState offset
                pins[hashlib.sha256(data).hexdigest()] = offset
            if "not declared" in note:
                warnings.warn(f"{name}: {note}", RuntimeWarning, stacklevel=3)
        binaries.append((f"binaries/{plat}/{name}{f.suffix}", data, note))
    return binaries, pins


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
    binaries, pins = _binaries(name)
    pin_text = "{" + ", ".join(f"{k!r}: {v:#x}" for k, v in pins.items()) + "}"
    script = (
        f'"""FMU entry point generated by dpcosim build (do not edit).\n\n'
        f"The pythonfmu C wrapper finds the slave class by the text 'class X(Fmi2Slave):',\n"
        f'so the name Fmi2Slave is bound to the dpcosim adapter class here."""\n'
        f"# C hosts: libpython's symbols must be global before any extension module loads\n"
        f"from {pkg}.common import libpython_scope as _libpython_scope\n\n"
        f"_libpython_scope.promote()\n\n"
        f"import ctypes as _ctypes  # noqa: E402\n\n"
        f"from {pkg}.{rel_mod} import {cls} as Fmi2Slave\n\n"
        f"if locals() is not globals():\n"
        f"    # pythonfmu 0.7.0 findClass() re-executes this file with separate locals and\n"
        f"    # then Py_DECREFs this module's dict, which PyModule_GetDict() only borrowed.\n"
        f"    # Give back exactly that one reference, once per instantiation; without it\n"
        f"    # the dict is freed while in use (second instantiation fails, hosts abort\n"
        f"    # at exit with heap corruption). See docs/FMI-NOTES.md.\n"
        f"    _ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))\n\n"
        f"# pythonfmu 0.7.0 C hosts abort at exit (use-after-free of its static pyState);\n"
        f"# see {pkg}.common.pythonfmu_fix and docs/FMI-NOTES.md.\n"
        f"from {pkg}.common import pythonfmu_fix as _pythonfmu_fix\n\n"
        f"_pythonfmu_fix.apply({pin_text})\n\n\n"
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
