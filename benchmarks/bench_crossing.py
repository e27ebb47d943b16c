"""What one FMI call costs through pythonfmu, when the FMU's Python does nothing.

    python -m benchmarks.bench_crossing [--calls 20000] [--repeat 5] [--instructions]

Builds a *null* FMU with pythonfmu's own builder (its Python methods return at once:
``do_step`` returns True, ``get_real`` returns a list of zeros, ``set_real`` stores
nothing), loads it with fmpy and calls it the way our master does (``_Slave.bind_calls``
in master/engine/execution.py: C function pointers without argtypes, every argument
made once as a ctypes object), and, for comparison, through fmpy's prototypes (whose
argtypes make ctypes convert each argument at each call). So the figures are the floor
that any FMU built with pythonfmu 0.7.0 pays per call in a Python host: ctypes,
pythonfmu's C++ wrapper (the GIL, a Python list per call, a method looked up by name,
the log buffer) and one Python call. Nothing of dpcosim's adapters or models is in
them.

For each call kind of paper Case 1 (the sizes are those of our master's batches) it
prints the thread CPU time per call (median and minimum over ``--repeat``) and, with
``--instructions``, callgrind's instruction count per call: the difference of a run
with ``--calls`` calls and one with none, each in a fresh process. Then the floor
these give for Case 1: 14 calls per 0.1 s (the plant 2 doStep, 2 getReal of 9 values, 2
getInteger of 2, 1 setReal of 12; the filter setReal of 15, setInteger of 2, doStep,
getReal of 6; the controller setReal of 6, doStep, getReal of 15), per simulated second. Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

N_REAL = 15  # Real inputs and outputs of the null FMU (the largest batch below)
N_INT = 2  # Integer inputs and outputs

SLAVE = f'''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class NullSlave(Fmi2Slave):
    """Does nothing, as fast as pythonfmu lets it: the floor of an FMI call."""

    description = "dpcosim benchmark: an FMU whose Python does nothing"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range({N_REAL}):
            setattr(self, f"u{{i}}", 0.0)
            self.register_variable(Real(f"u{{i}}", causality=Fmi2Causality.input))
        for i in range({N_REAL}):
            setattr(self, f"y{{i}}", 0.0)
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output))
        for i in range({N_INT}):
            setattr(self, f"k{{i}}", 0)
            self.register_variable(Integer(f"k{{i}}", causality=Fmi2Causality.input,
                                           variability=Fmi2Variability.discrete))
        for i in range({N_INT}):
            setattr(self, f"m{{i}}", 0)
            self.register_variable(Integer(f"m{{i}}", causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        return True

    def get_real(self, vrs):
        return [0.0] * len(vrs)

    def get_integer(self, vrs):
        return [0] * len(vrs)

    def set_real(self, vrs, values):
        pass

    def set_integer(self, vrs, values):
        pass
'''

#: call kind -> (FMI function, type, first value reference, number of values): the batches
#: our master makes in paper Case 1 (counted by wrapping _Slave's calls over 100 s)
KINDS = {
    "doStep": ("fmi2DoStep", None, 0, 0),
    "getReal(15)": ("fmi2GetReal", "Real", N_REAL, 15),  # the controller's commands and observed outputs
    "getReal(9)": ("fmi2GetReal", "Real", N_REAL, 9),  # the plant's measurements and observed outputs
    "getReal(6)": ("fmi2GetReal", "Real", N_REAL, 6),  # the filter's eta_hat, nu_hat
    "setReal(15)": ("fmi2SetReal", "Real", 0, 15),  # the filter's measurements and commands
    "setReal(12)": ("fmi2SetReal", "Real", 0, 12),  # the plant's thrust and azimuth commands
    "setReal(6)": ("fmi2SetReal", "Real", 0, 6),  # the controller's eta_hat, nu_hat
    "getInteger(2)": ("fmi2GetInteger", "Integer", 2 * N_REAL + N_INT, 2),  # the plant's sample counters
    "setInteger(2)": ("fmi2SetInteger", "Integer", 2 * N_REAL, 2),  # the filter's sample counters
}
#: Case 1, calls per 0.1 s simulated (see the module docstring)
CASE1_CALLS = {"doStep": 4, "getReal(15)": 1, "getReal(9)": 2, "getReal(6)": 1, "setReal(15)": 1,
               "setReal(12)": 1, "setReal(6)": 1, "getInteger(2)": 2, "setInteger(2)": 1}


def build_null_fmu(out_dir: Path) -> Path:
    """The null FMU, built by pythonfmu's own builder (pythonfmu's binary, unchanged)."""
    from pythonfmu.builder import FmuBuilder

    script = out_dir / "nullslave.py"
    script.write_text(SLAVE)
    return Path(FmuBuilder.build_FMU(script, dest=out_dir))


class NullInstance:
    """The null FMU instantiated by fmpy, called through its raw ctypes functions."""

    def __init__(self, fmu: Path, work: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        unzip = extract(str(fmu), unzipdir=str(work / "unzipped"))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="null")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.f = self.fmu._functions

    def caller(self, kind: str, raw: bool = True):
        """A no-argument function making one call of ``kind``: as _Slave does (``raw``: a C
        function pointer without argtypes, its arguments made once as ctypes objects), or
        through fmpy's prototypes (argtypes: ctypes converts every argument per call)."""
        fname, typ, vr0, n = KINDS[kind]
        if raw:
            f = self.fmu.dll[fname]
            f.argtypes, f.restype = None, ctypes.c_int
            c = ctypes.c_void_p(self.fmu.component)
        else:
            f, c = self.f[fname], self.fmu.component
        if typ is None:
            if raw:
                t, h, one = ctypes.c_double(0.0), ctypes.c_double(0.1), ctypes.c_int(1)

                def step():
                    t.value = 0.0
                    return f(c, t, h, one)
                return step
            return lambda: f(c, 0.0, 0.1, 1)
        ct = ctypes.c_double if typ == "Real" else ctypes.c_int
        vr = (ctypes.c_uint * n)(*range(vr0, vr0 + n))
        val = (ct * n)()
        ptr = ctypes.cast(val, ctypes.POINTER(ct))
        nn = ctypes.c_size_t(n) if raw else n
        return lambda: f(c, vr, nn, ptr)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def time_calls(inst: NullInstance, calls: int, repeat: int, raw: bool = True) -> dict[str, tuple[float, float]]:
    """kind -> (median, min) thread CPU seconds per call over ``repeat`` batches."""
    out = {}
    for kind in KINDS:
        call = inst.caller(kind, raw)
        for _ in range(200):  # warm
            call()
        per = []
        for _ in range(repeat):
            c0 = time.thread_time()
            for _ in range(calls):
                st = call()
            per.append((time.thread_time() - c0) / calls)
            if st != 0:
                raise RuntimeError(f"{kind}: the null FMU returned status {st}")
        out[kind] = (statistics.median(per), min(per))
    return out


def _child(fmu: Path, kind: str, calls: int) -> None:
    with tempfile.TemporaryDirectory(prefix="dpcosim_null_") as tmp:
        inst = NullInstance(fmu, Path(tmp))
        call = inst.caller(kind)
        for _ in range(calls):
            call()
        inst.close()


def count_per_call(fmu: Path, calls: int, valgrind: str) -> dict[str, float]:
    """kind -> callgrind instructions per call: (I(calls) - I(0)) / calls, each in a fresh
    process (the run without calls, the same for every kind, once)."""
    from benchmarks.support.measure import callgrind_total

    py = os.path.realpath(sys.executable)

    def total(kind: str, n: int, tmp: str) -> int:
        cg = Path(tmp) / f"cg_{n}.out"
        cmd = [valgrind, "--tool=callgrind", f"--callgrind-out-file={cg}", py, "-m",
               "benchmarks.bench_crossing", "--child", str(fmu), kind, str(n)]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=str(ROOT),
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
        if p.returncode != 0:
            raise RuntimeError(f"callgrind run of {kind} x {n} failed:\n{p.stderr[-2000:]}")
        return callgrind_total(cg)

    with tempfile.TemporaryDirectory(prefix="dpcosim_cgnull_") as tmp:
        zero = total("doStep", 0, tmp)
        return {kind: (total(kind, calls, tmp) - zero) / calls for kind in KINDS}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        _child(Path(argv[1]), argv[2], int(argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=20000, help="calls per timed batch (default 20000)")
    ap.add_argument("--repeat", type=int, default=5, help="timed batches per kind (default 5)")
    ap.add_argument("--instructions", action="store_true",
                    help="also count instructions per call under callgrind (10 runs, a few minutes)")
    ap.add_argument("--instruction-calls", type=int, default=50000,
                    help="calls per callgrind run (default 50000: a process's start-up varies by about 1 M "
                         "instructions between runs, so many calls make that negligible per call)")
    a = ap.parse_args(argv)
    import pythonfmu

    with tempfile.TemporaryDirectory(prefix="dpcosim_null_") as tmp:
        fmu = build_null_fmu(Path(tmp))
        inst = NullInstance(fmu, Path(tmp))
        t = time_calls(inst, a.calls, a.repeat)
        t_fmpy = time_calls(inst, a.calls, a.repeat, raw=False)
        inst.close()
        ins = None
        if a.instructions:
            vg = shutil.which("valgrind")
            if vg is None:
                print("valgrind is not on PATH: no instruction counts", file=sys.stderr)
            else:
                ins = count_per_call(fmu, a.instruction_calls, vg)
    print(f"one FMI call to a pythonfmu {pythonfmu.__version__} FMU whose Python does nothing, as our master "
          f"makes it (thread CPU; 'via fmpy': through fmpy's prototypes); load {os.getloadavg()[0]:.2f}")
    print(f"  {'call':14s} {'per 0.1 s':>9s} {'CPU us, median':>15s} {'min':>7s} {'via fmpy':>9s}"
          + ("  instructions" if ins else ""))
    tot_us = tot_ins = tot_fmpy = 0.0
    for kind, (med, mn) in t.items():
        k = CASE1_CALLS[kind]
        tot_us += k * med * 1e6
        tot_fmpy += k * t_fmpy[kind][0] * 1e6
        line = f"  {kind:14s} {k:9d} {med * 1e6:15.2f} {mn * 1e6:7.2f} {t_fmpy[kind][0] * 1e6:9.2f}"
        if ins:
            tot_ins += k * ins[kind]
            line += f"  {ins[kind]:12.0f}"
        print(line)
    print(f"  Case 1 floor, 14 calls per 0.1 s: {10 * tot_us:.0f} us CPU per simulated s"
          + (f", {10 * tot_ins / 1e6:.2f} M instructions per simulated s" if ins else "")
          + f"; over 2000 s: {2000 * 10 * tot_us / 1e6:.2f} s (through fmpy's prototypes: "
            f"{2000 * 10 * tot_fmpy / 1e6:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
