"""The run plots after the paper's Figs. 3-4 (master/studies/plots.py): a zoom on each setpoint
change, and setpoint lines from the scenario (not the recorded input's first row)."""
from __future__ import annotations

import json
import math

import numpy as np

from master.studies.plots import plot_run, scenario_setpoints, setpoint_series


def _run_folder(tmp_path, setpoints_deg, duration):
    """A run folder with a summary.json holding the scenario's setpoints and a timeseries.csv whose
    recorded ctrl.eta_ref is 0 in the first row (as the recorder sees it before the t = 0 event)."""
    t = np.arange(0.0, duration + 1e-9, 0.5)
    cols = {"time": t}
    sp = [(ts, n, e, math.radians(p)) for ts, n, e, p in setpoints_deg]
    ref = setpoint_series(t, sp)
    for i, dof in enumerate(("n", "e", "psi")):
        cols[f"ctrl.eta_ref.{dof}"] = ref[:, i].copy()
        cols[f"ctrl.eta_ref.{dof}"][0] = 0.0
        cols[f"plant.eta.{dof}"] = ref[:, i]
        cols[f"ctrl.eta_d.{dof}"] = ref[:, i]
    names = list(cols)
    rows = np.column_stack([cols[k] for k in names])
    (tmp_path / "timeseries.csv").write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(x)) for x in r)
                                                                                 for r in rows) + "\n")
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": {"setpoints": [list(s) for s in setpoints_deg]}}))
    return tmp_path


def test_setpoint_series_starts_at_the_first_setpoint_and_steps_at_each_change():
    sp = [(0.0, 2.5, 1.5, 1.0), (800.0, 3.0, 1.5, 1.1), (1400.0, 3.0, 3.5, 0.7)]
    t = np.array([0.0, 799.9, 800.0, 1399.0, 1400.0, 2000.0])
    got = setpoint_series(t, sp)
    want = np.array([sp[0][1:], sp[0][1:], sp[1][1:], sp[1][1:], sp[2][1:], sp[2][1:]])
    assert np.array_equal(got, want)


def test_plots_zoom_on_each_change_and_heading_line_starts_at_the_initial_setpoint(tmp_path, monkeypatch):
    """Case 3's setpoints: a zoom for each of the two changes (none for the first setpoint, none past
    the run's end), and the heading plot's setpoint line starts at 59.04 deg at t = 0, not 0 deg."""
    import matplotlib.axes

    psi0 = math.degrees(math.atan2(2.5, 1.5))
    sp = [[0.0, 2.5, 1.5, psi0], [800.0, 3.0, 1.5, math.degrees(math.atan2(3.0, 1.5))],
          [1400.0, 3.0, 3.5, math.degrees(math.atan2(3.0, 3.5))], [5000.0, 0.0, 0.0, 0.0]]
    run = _run_folder(tmp_path, sp, 2000.0)
    assert scenario_setpoints(run)[0][3] == math.radians(psi0)
    steps = []
    real_step = matplotlib.axes.Axes.step

    def spy(self, x, y, *a, **k):
        steps.append((np.asarray(x), np.asarray(y), k.get("label")))
        return real_step(self, x, y, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "step", spy)
    files = {p.name for p in plot_run(run, "case3")}
    assert {"path_ne.png", "heading.png", "zoom_1.png", "zoom_2.png"} <= files and "zoom_3.png" not in files
    assert all((run / f).stat().st_size > 0 for f in files)
    heading = [(x, y) for x, y, lab in steps if lab == "setpoint" and x[0] == 0.0]
    assert heading, steps
    x, y = heading[0]
    assert abs(y[0] - psi0) < 1e-9  # not the recorded 0 deg
    zoom2 = [(x, y) for x, y, lab in steps if lab == "setpoint" and x[0] == 1390.0]
    assert len(zoom2) == 3  # n, e and psi panels of the second change
