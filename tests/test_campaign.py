"""Campaigns: spec validation, the scenario product, local processes
and a dask.distributed LocalCluster with 2 workers.

Independent expectations: the product of the spec's tables (count, order,
labels); the merged scenario carries what the spec says (FMI parameters of
the plant); a row computed on a dask worker (which builds its own FMUs)
equals the same scenario run in this process (the co-simulation is
deterministic for a given seed); different seeds give different results.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from master.studies.campaign import COLUMNS, CampaignError, parse_campaign, run_campaign, run_task
from master.system.scenario import parse_scenario

SPEC = {
    "scenario": "case1",
    "duration": 4.0,
    "seeds": [3, 4],
    "faults": {"none": [], "thr3": [[2.0, "plant", "thruster_failed[3]", True]]},
}


def test_product_order_and_labels():
    spec = dict(SPEC, sea_states={"calm": {"Hs": 0.05}, "moderate": {"Hs": 0.895, "omega0": 0.925}},
                variations={"nominal": {}, "heavy": {"plant": {"mismatch.M_scale": 1.2}}})
    c = parse_campaign(spec, Path("spec.toml"))
    assert len(c.tasks) == 2 * 2 * 2 * 2
    assert [t["id"] for t in c.tasks] == [f"s{i:03d}" for i in range(16)]
    labels = [(t["seed"], t["sea_state"], t["fault"], t["variation"]) for t in c.tasks]
    assert len(set(labels)) == 16
    assert labels[0] == (3, "calm", "none", "nominal") and labels[-1] == (4, "moderate", "thr3", "heavy")
    # what the spec says reaches the FMU parameters of the merged scenario
    t = next(t for t in c.tasks if t["sea_state"] == "moderate" and t["variation"] == "heavy" and t["fault"] == "thr3")
    sc = parse_scenario(t["raw"], t["base_path"])
    p = sc.fmu_parameters()["plant"]
    assert p["sea.Hs"] == 0.895 and p["sea.omega0"] == 0.925 and p["mismatch.M_scale"] == 1.2 and p["seed"] == t["seed"]
    assert sc.duration == 4.0 and (2.0, "plant", "thruster_failed[3]", True) in sc.faults
    # the base's setpoint change at 1000 s is beyond the shortened duration: dropped
    assert all(s[0] <= 4.0 for s in sc.setpoints)


@pytest.mark.parametrize("bad, key", [
    ({"sceanrio": "case1"}, "sceanrio"),
    ({"seeds": [1, "two"]}, "seeds"),
    ({"seeds": []}, "seeds"),
    ({"duration": -1.0}, "duration"),
    ({"algorithm": "newton"}, "algorithm"),
    ({"sea_states": {"x": {"Hs": "high"}}}, "sea_states.x"),
    ({"sea_states": {"x": {"height": 1.0}}}, "sea_states.x"),
    ({"faults": {"late": [[99.0, "plant", "thruster_failed[3]", True]]}, "duration": None}, None),
    ({"faults": {"f": "thruster"}}, "faults.f"),
    ({"variations": {"v": {"plant": 3}}}, "variations.v"),
])
def test_bad_specs_refused_with_key(bad, key):
    spec = {k: v for k, v in dict(SPEC, **bad).items() if v is not None}
    if key is None:  # a fault beyond the duration: only a valid spec if duration allows it
        spec["duration"] = 50.0
        key = "faults.late"
    with pytest.raises(CampaignError) as ei:
        parse_campaign(spec, Path("c.toml"))
    msg = str(ei.value)
    assert "c.toml" in msg
    assert key.split(".")[0] in msg or key in msg


def test_unknown_fault_variable_refused_before_running(system_dir, tmp_path):
    fmu_dir = system_dir
    spec = dict(SPEC, seeds=[1], faults={"bad": [[1.0, "plant", "no_such_input", True]]})
    c = parse_campaign(spec, Path("c.toml"))
    with pytest.raises(CampaignError, match="no_such_input"):
        run_campaign(c, tmp_path, workers=1, fmu_dir=fmu_dir)
    assert not (tmp_path / "results.csv").exists()


def test_a_sea_state_outside_the_plants_declared_range_is_refused_before_running(system_dir, tmp_path):
    c = parse_campaign(dict(SPEC, seeds=[1], sea_states={"storm": {"Hs": 25.0}}), Path("c.toml"))  # well-formed
    with pytest.raises(CampaignError, match=r"sea_states\.storm.*sea\.Hs.*outside its range"):
        run_campaign(c, tmp_path, workers=1, fmu_dir=system_dir)
    assert not (tmp_path / "results.csv").exists()


def _rows_by_id(rows):
    return {r["id"]: r for r in rows}


def test_dask_local_cluster_two_workers(system_dir, tmp_path):
    distributed = pytest.importorskip("distributed")
    fmu_dir = system_dir
    c = parse_campaign(SPEC, Path("spec.toml"))
    assert len(c.tasks) == 4
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  local_directory=str(tmp_path / "dask")) as cluster:
        with distributed.Client(cluster) as client:
            rows = run_campaign(c, tmp_path / "out", scheduler=client)
            workers = list(client.scheduler_info()["workers"])
            # where each worker keeps its own FMUs (built there by run_task), and whether they exist
            from master.studies.campaign import worker_fmu_dir

            local = client.run(lambda dask_worker: (str(worker_fmu_dir(dask_worker)),
                                                    (worker_fmu_dir(dask_worker) / "vessel_plant.fmu").is_file()))
    assert len(workers) == 2
    assert [r["id"] for r in rows] == [t["id"] for t in c.tasks]
    for r in rows:
        assert r["error"] is None, r["error"]
        for k in ("ise_n", "ise_e", "ise_psi", "max_excursion_m", "wall_s"):
            assert math.isfinite(r[k]) and r[k] >= 0.0
    # the workers that ran tasks built their own FMUs, each in its own worker-local folder
    ran = {r["worker"].rsplit(":", 1)[1] for r in rows}
    assert len({d for d, _ in local.values()}) == 2
    assert all(str(Path(d)).startswith(str(tmp_path / "dask")) for d, _ in local.values())
    assert sum(ok for _, ok in local.values()) == len(ran) >= 1
    # the gathered table
    with open(tmp_path / "out" / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == COLUMNS and len(table) == 4
    md = (tmp_path / "out" / "results.md").read_text()
    assert md.count("\n| s0") == 4
    # a dask row equals the same scenario run here, on the session's FMUs (deterministic given the
    # seed; to round-off only: the workers run single-threaded BLAS, this process may not, and a
    # threaded dgemm sums in another order)
    here = run_task(c.tasks[1], str(fmu_dir))
    there = _rows_by_id(rows)[c.tasks[1]["id"]]
    for k in ("ise_n", "ise_e", "ise_psi", "max_excursion_m", "max_heading_error_deg"):
        assert here[k] == pytest.approx(there[k], rel=1e-6, abs=1e-12), k
    # seeds matter (waves, bias and noise differ), faults are labelled where they belong
    by = {(r["seed"], r["fault"]): r for r in rows}
    assert by[(3, "none")]["ise_psi"] != by[(4, "none")]["ise_psi"]


def test_local_processes(system_dir, tmp_path):
    fmu_dir = system_dir
    c = parse_campaign(dict(SPEC, seeds=[3]), Path("spec.toml"))
    rows = run_campaign(c, tmp_path, workers=2, fmu_dir=fmu_dir, keep_runs=True)
    assert [r["error"] for r in rows] == [None, None]
    assert len({r["worker"] for r in rows}) >= 1
    for r in rows:
        assert (tmp_path / "runs" / r["id"] / "summary.json").is_file()
    # a row from a worker process equals the same scenario run directly in this process
    direct = run_task(c.tasks[0], str(fmu_dir))
    assert direct["ise_n"] == pytest.approx(rows[0]["ise_n"], rel=1e-6)
