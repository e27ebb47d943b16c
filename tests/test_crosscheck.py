"""The FMI cross-check material written by the build (master/system/crosscheck.py):
the layout of the fmi-cross-check repository, and a replay of <Model>_in.csv
through the FMU with a *different* master (fmpy.simulate_fmu) that matches
<Model>_ref.csv (fmpy.util.validate_result and an equal-tolerance check)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv, validate_result

from master.system import crosscheck
from tests.helpers import PRODUCT_FMUS

NAMES = list(PRODUCT_FMUS)


@pytest.fixture(scope="module")
def cc_dir(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("cc")
    for n in NAMES:
        crosscheck.write_crosscheck(Path(fmu_dir) / f"{n}.fmu", out)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_crosscheck_layout(cc_dir, name):
    d = crosscheck.crosscheck_dir(cc_dir, name)
    assert d.is_dir(), f"no cross-check folder for {name}"
    assert d.parts[-8:-1] == ("crosscheck", "fmus", "2.0", "cs", crosscheck.PLATFORM, "dpcosim", d.parts[-2])
    for f in (f"{name}.fmu", f"{name}_in.csv", f"{name}_ref.csv", f"{name}_ref.opt", "ReadMe.md"):
        assert (d / f).is_file(), f
    opt = dict(line.split(",") for line in (d / f"{name}_ref.opt").read_text().split())
    assert set(opt) == {"StepSize", "StartTime", "StopTime", "RelTol"}
    md = read_model_description(str(d / f"{name}.fmu"))
    assert float(opt["StepSize"]) == float(md.defaultExperiment.stepSize)
    ref = read_csv(str(d / f"{name}_ref.csv"))
    assert ref.dtype.names[0] == "time" and np.all(np.diff(ref["time"]) > 0)
    assert ref["time"][-1] == pytest.approx(float(opt["StopTime"]))
    outs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert set(ref.dtype.names[1:]) == outs
    ins = read_csv(str(d / f"{name}_in.csv"))
    assert set(ins.dtype.names[1:]) == {v.name for v in md.modelVariables if v.causality == "input"}


@pytest.mark.parametrize("name", NAMES)
def test_replay_of_in_csv_matches_ref_csv(cc_dir, name):
    d = crosscheck.crosscheck_dir(cc_dir, name)
    assert d.is_dir(), f"no cross-check folder for {name}"
    opt = {k: float(v) for k, v in (line.split(",") for line in (d / f"{name}_ref.opt").read_text().split())}
    ref = read_csv(str(d / f"{name}_ref.csv"))
    inp = read_csv(str(d / f"{name}_in.csv"))
    # the reference is a fixed-step run (_ref.opt StepSize): run fmpy so, also for the plant, which
    # could take variable steps (fmpy would then step to the mid-step stamps of input changes)
    md = read_model_description(str(d / f"{name}.fmu"))
    md.coSimulation.canHandleVariableCommunicationStepSize = False
    res = simulate_fmu(str(d / f"{name}.fmu"), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                       step_size=opt["StepSize"], output_interval=opt["StepSize"], input=inp,
                       output=list(ref.dtype.names[1:]), model_description=md)
    assert validate_result(res, ref) == 0
    assert len(res) == len(ref)
    assert np.allclose(res["time"], ref["time"], rtol=0, atol=1e-9)
    moved = 0
    for n in ref.dtype.names[1:]:
        a, b = np.asarray(res[n], float), np.asarray(ref[n], float)
        assert np.allclose(a, b, rtol=opt["RelTol"], atol=1e-12), n
        moved += np.ptp(b) > 0
    assert moved > 0, "the reference run must excite the FMU"


def _summed_grid(h: float, stop: float) -> list[float]:
    """Communication points as hosts that add up their steps compute them."""
    ts, t = [], 0.0
    for _ in range(int(round(stop / h))):
        ts.append(t)
        t += h
    return ts


@pytest.mark.parametrize("name", NAMES)
def test_replay_on_a_summed_time_grid_reproduces_ref_csv(cc_dir, name):
    """A plain master of its own (fmpy FMU2Slave via tests/helpers.py): reads
    _in.csv, samples and holds it at t = t + h (round-off and all), and gets
    _ref.csv to RelTol."""
    from .helpers import Fmu

    d = crosscheck.crosscheck_dir(cc_dir, name)
    if not d.is_dir():
        pytest.skip(f"{name} not built")
    opt = {k: float(v) for k, v in (line.split(",") for line in (d / f"{name}_ref.opt").read_text().split())}
    h = opt["StepSize"]
    inp = read_csv(str(d / f"{name}_in.csv"))
    ref = read_csv(str(d / f"{name}_ref.csv"))
    outs = list(ref.dtype.names[1:])
    got = []
    with Fmu(d / f"{name}.fmu") as f:
        got.append([f.get(n) for n in outs])
        for t in _summed_grid(h, opt["StopTime"]):
            i = np.searchsorted(inp["time"], t, side="right") - 1  # last row at or before t
            for n in inp.dtype.names[1:]:
                f.set(n, inp[n][i].item())
            f.t = t
            f.step(h)
            got.append([f.get(n) for n in outs])
    got = np.array(got, float)
    assert got.shape == (len(ref), len(outs))
    for j, n in enumerate(outs):
        assert np.allclose(got[:, j], np.asarray(ref[n], float), rtol=opt["RelTol"], atol=1e-12), n


def test_a_summed_grid_falls_below_the_step_boundary_where_inputs_change(fmu_dir):
    """Why changes are stamped mid-step: on the summed grid some t_k falls just
    below k h exactly where mr_ekf's Integer sample counters change, so a change
    stamped at k h would be missed there; the mid-step stamp is read correctly at
    every point of both grids."""
    fmu = Path(fmu_dir) / "mr_ekf.fmu"
    if not fmu.is_file():
        pytest.skip("mr_ekf not built")
    names, _types, rows, h = crosscheck.input_table(fmu, crosscheck.STOP_TIME)
    table = crosscheck.stamped_rows(rows, h, crosscheck.STOP_TIME)
    old_style = rows  # one row per k h, the change stamped on the boundary
    missed = 0
    for k, t in enumerate(_summed_grid(h, crosscheck.STOP_TIME)):
        assert crosscheck.sample(table, t) == rows[k][1:]
        assert crosscheck.sample(table, k * h) == rows[k][1:]
        missed += crosscheck.sample(old_style, t) != rows[k][1:]
    assert missed > 0


def test_crosscheck_reference_replays_identically_on_both_grids(fmu_dir):
    """master/system/crosscheck.replay itself: integer ticks and a summed grid give
    the same reference (the FMUs accept round-off in currentCommunicationPoint)."""
    fmu = Path(fmu_dir) / "mr_ekf.fmu"
    if not fmu.is_file():
        pytest.skip("mr_ekf not built")
    names, _types, rows, h = crosscheck.input_table(fmu, 3.0)
    table = crosscheck.stamped_rows(rows, h, 3.0)
    a = crosscheck.replay(fmu, table, names, 3.0, h)
    b = crosscheck.replay(fmu, table, names, 3.0, h, summed=True)
    assert a == b
