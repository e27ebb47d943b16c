"""The filter FMU's adapter and model together (MrEkfFmu.step_model) on a closed-loop run's inputs.

    python -m benchmarks.replay_ekf_fmu capture FILE SCENARIO STOP   # e.g. case1 300
    python -m benchmarks.replay_ekf_fmu replay FILE [STEPS] [--check]

--check compares every step's outputs (values and types) with the captured run's. Under
callgrind, the difference of STEPS 0 and 1000 gives the instructions of 1000 doSteps' own
work (docs/PERFORMANCE.md#measure). Prints figures; asserts nothing.
"""
import pickle
import sys
import time
from pathlib import Path


def capture(path, scenario, stop):
    from benchmarks.bench_models import run_inprocess
    from fmus.mr_ekf.fmu import MrEkfFmu
    from master.studies.runner import ensure_built
    from master.system.scenario import load_scenario
    fmu_dir = ensure_built(Path("build/fmus"), quiet=True)
    sc = load_scenario(scenario).with_overrides(duration=stop)
    rec = {"v0": None, "calls": [], "out": []}
    orig = MrEkfFmu.step_model

    def wrapped(self, t, h, inputs):
        if rec["v0"] is None:
            rec["v0"] = list(self._v)
        rec["calls"].append((t, h, list(inputs), list(self._v)))
        out = orig(self, t, h, inputs)
        rec["out"].append(list(out))
        return out
    MrEkfFmu.step_model = wrapped
    try:
        run_inprocess(sc, fmu_dir)
    finally:
        MrEkfFmu.step_model = orig
    Path(path).write_bytes(pickle.dumps(rec))
    print(len(rec["calls"]), "steps")


def make(rec):
    from fmus.mr_ekf.fmu import MrEkfFmu
    ad = MrEkfFmu(instance_name="ekf", resources=None, visible=False)
    ad._v = list(rec["v0"])
    ad.setup_experiment(0.0)
    ad.enter_initialization_mode()
    ad.exit_initialization_mode()
    assert ad._failed_reason is None, ad._failed_reason
    return ad


def replay(path, steps=None, check=False):
    rec = pickle.loads(Path(path).read_bytes())
    ad = make(rec)
    calls = rec["calls"] if steps is None else rec["calls"][:steps]
    # parameters between steps: the tunable wave.* may be written by the host; copy the
    # recorded _v's parameter entries only when they differ (none in these scenarios)
    step = ad.step_model
    bad = 0
    c0 = time.thread_time()
    if check:
        pv = ad._par_vrs
        for k, (t, h, inp, v) in enumerate(calls):
            for i in pv:
                if ad._v[i] != v[i] or type(ad._v[i]) is not type(v[i]):
                    bad += 1
                    print("param differs before step", k, ad._vars[i].name, ad._v[i], v[i])
                    ad._v[i] = v[i]
            out = list(step(t, h, inp))
            want = rec["out"][k]
            if out != want or [type(a) for a in out] != [type(a) for a in want]:
                bad += 1
                if bad < 5:
                    print("step", k, "differs", [(ad._vars[ad._out_vrs[j]].name, a, b) for j, (a, b) in enumerate(zip(out, want)) if a != b or type(a) is not type(b)][:5])
            ad._write_outputs(out)
        print("check:", "OK" if not bad else f"{bad} differences", len(calls), "steps")
    else:
        for t, h, inp, v in calls:
            ad._write_outputs(step(t, h, inp))
    dt = time.thread_time() - c0
    print(f"{len(calls)} steps, {dt / max(1, len(calls)) * 1e6:.1f} us/step thread CPU")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    if sys.argv[1] == "capture":
        capture(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    else:
        steps = int(sys.argv[3]) if len(sys.argv) > 3 and not sys.argv[3].startswith("-") else None
        replay(sys.argv[2], steps, "--check" in sys.argv)
