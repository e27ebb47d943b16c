"""The capability command: every bad spec refused before any run (exit 2, one line), the stored runs
checked before reuse (a broken or tampered record is run again, and the output says so), and a
small analysis end to end with its physics checks and its resume (tests/capability_quick.toml)."""
from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import pytest

from master.cli import main as cli
from master.studies import dnv
from master.studies.capability import CapabilityError, markdown, parse_spec
from master.studies.capability.run import checksum, record_problem

QUICK_SPEC = Path(__file__).with_name("capability_quick.toml")
BASE = tomllib.loads(QUICK_SPEC.read_text())


def _spec(tmp_path: Path, **changes) -> Path:
    raw = {**BASE, **changes}
    lines = []
    tables = {k: v for k, v in raw.items() if isinstance(v, dict)}
    for k, v in raw.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {json.dumps(v)}")
    for k, v in tables.items():
        _table(lines, k, v)
    p = tmp_path / "spec.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _table(lines, name, d):
    lines.append(f"[{name}]")
    sub = {}
    for k, v in d.items():
        if isinstance(v, dict):
            sub[k] = v
        else:
            lines.append(f"{json.dumps(k)} = {json.dumps(v)}")
    for k, v in sub.items():
        _table(lines, f"{name}.{k}", v)


# ----------------------------------------------------------------------------- refused before any run
@pytest.mark.parametrize("changes, key, why", [
    # a failure of a thruster the vessel does not have, not the last case
    ({"failures": {"ghost": [["plant", "thruster_failed[7]", True]], "one": "thruster1"}}, "failures.ghost",
     "the vessel has 3 thrusters"),
    # thruster 4 of the 3-thruster CS3, as a case, a group and a Level-1 thruster
    ({"failures": {"t4": [["plant", "thruster_failed[4]", True], ["ctrl", "thruster_failed[4]", True]]}},
     "failures.t4", "the vessel has 3 thrusters"),
    ({"failure_groups": {"aft": [1, 4]}}, "failure_groups.aft[1]", "outside [1, 3]"),
    ({"level1": {**BASE["level1"], "thrusters": {"4": {"kind": "azimuth"}}}}, "level1.thrusters.4",
     "the vessel has 3 thrusters"),
    ({"directions_deg": [0.0, 90.0, 0.0]}, "directions_deg[2]", "given twice"),
    ({"directions_deg": [0.0, 360.0]}, "directions_deg[1]", "outside [0, 360)"),
    ({"failures": {"y": [["plant", "thruster_failed[1]", "yes"]]}}, "failures.y[0][2]", "true/false or a number"),
    ({"spreading": "yes"}, "spreading", "must be true or false"),
    ({"seeds": 0}, "seeds", "outside [1, 100]"),
    ({"search": "bisection"}, "search", "is not one of"),
    ({"failures": {"thruster1": "thruster2"}}, "failures.thruster1", "taken"),
    ({"level1": {"lpp": 68.1}}, "level1.breadth", "missing"),
    ({"criteria": {"transient_radius_m": 1.0}}, "criteria.transient_radius_m", "outside"),
    ({"time_domain_failures": ["thruster9"]}, "time_domain_failures[0]", "not a failure case"),
])
def test_bad_spec_refused_by_name(tmp_path, changes, key, why):
    raw = tomllib.loads(_spec(tmp_path, **changes).read_text())
    with pytest.raises(CapabilityError) as ei:
        parse_spec(raw, tmp_path / "spec.toml")
    assert ei.value.key == key and why in ei.value.reason, str(ei.value)


@pytest.mark.parametrize("changes, key, why", [
    ({"parameters": {"plant": {"no_such_parameter": 1.0}}}, "scenario", "no variable 'no_such_parameter'"),
    ({"failures": {"out": [["plant", "eta_lf.n", 1.0]]}}, "failures.out", "events can only write inputs"),
    ({"failures": {"who": [["nobody", "thruster_failed[1]", True]]}}, "failures.who", "no component 'nobody'"),
])
def test_what_only_the_fmus_know_is_refused_before_any_run_with_exit_2(tmp_path, capsys, system_dir, changes, key,
                                                                     why):
    out = tmp_path / "out"
    rc = cli(["capability", str(_spec(tmp_path, **changes)), "--out", str(out), "--fmus", str(system_dir)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f": {key}: " in err and why in err, err
    assert not list((out / "runs").glob("*.json"))


def test_a_bad_spec_ends_the_command_with_exit_2_and_one_line(tmp_path, capsys):
    rc = cli(["capability", str(_spec(tmp_path, directions_deg=[0.0, 0.0])), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"dpcosim capability: {tmp_path / 'spec.toml'}: directions_deg[1]: 0.0 deg is given twice\n"


def test_record_problems_are_named():
    rec = {"key": "k", "case": "intact", "direction_deg": 0.0, "wind_mps": 1.5, "k": 0, "seed": 1, "task_hash": "h",
           "held": True, "phase": None, "breach": None, "error": None, "max_radius_m": 0.0, "max_heading_deg": 0.0,
           "utilisation": [0.1], "end_time_s": 10.0, "trace": []}
    rec["checksum"] = checksum(rec)
    assert record_problem(rec, "k") is None
    assert "JSON list" in record_problem([rec], "k")
    assert record_problem({**rec, "held": "yes"}, "k").startswith("'held'")
    assert record_problem({k: v for k, v in rec.items() if k != "held"}, "k") == "no 'held'"
    assert "checksum" in record_problem({**rec, "held": False}, "k")
    assert "record of" in record_problem(rec, "other")


# ----------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, system_dir):
    out = tmp_path_factory.mktemp("capability")
    rc = cli(["capability", str(QUICK_SPEC), "--out", str(out), "--workers", "2", "--fmus", str(system_dir)])
    assert rc == 0
    return out


def test_outputs_and_their_contents(quick_run):
    res = json.loads((quick_run / "capability.json").read_text())
    assert res["directions_deg"] == [0.0, 90.0]
    td = res["time_domain"]
    assert td["seeds"] == 2 and "every one of its runs" in td["verdict"]
    it = td["cases"]["intact"]
    for i in range(2):
        n, v = it["dp_number"][i], it["limit_wind_mps"][i]
        assert dnv.wind_of(n) <= v + 1e-9
        # every held trial has both seeds held; the trial above the limit has a run that failed
        for t in it["trials"][i]:
            assert t["held"] == all(r["held"] for r in t["runs"])
            assert t["held"] or not t["runs"][-1]["held"]
        assert any(t["held"] and dnv.number_of(t["wind_mps"]) == n for t in it["trials"][i]) or n == 0
    # the worst single failure is Level 1's lowest case at each direction, and not above the intact number
    assert td["worst"]["case"] == res["level1"]["worst"]["case"]
    for i in range(2):
        assert td["worst"]["dp_number"][i] <= it["dp_number"][i]
    assert res["notation"]["level1"].startswith("DP capability-L1(") and res["notation"]["level3"].startswith(
        "DP capability-L3(")
    assert res["runs"] == len(list((quick_run / "runs").glob("*.json")))
    for f in ("capability.png", "capability.md", "footprints/dir_000.png", "footprints/dir_090.png"):
        assert (quick_run / f).stat().st_size > 0
    assert (quick_run / "capability.md").read_text() == markdown(res)


def test_time_domain_within_the_static_balance_of_the_same_loads(quick_run):
    """The physics check: the time-domain limit never exceeds the static balance of the plant's own
    mean loads (S1) by more than the resolution (gusts, slow drift, filter and controller only cost)."""
    res = json.loads((quick_run / "capability.json").read_text())
    assert all(not dirs for dirs in res["checks"]["time_domain_above_static"].values())


def test_failure_happens_after_settling_with_its_own_seeds(quick_run):
    res = json.loads((quick_run / "capability.json").read_text())
    recs = [json.loads(p.read_text()) for p in (quick_run / "runs").glob("*.json")]
    seeds = {(r["case"], r["direction_deg"]): set() for r in recs}
    for r in recs:
        seeds[(r["case"], r["direction_deg"])].add(r["seed"])
    for (case, d), s in seeds.items():
        if case != "intact":
            assert not s & seeds.get(("intact", d), set())
    times = res["time_domain"]["times_s_model"]
    assert times["failure_at"] > times["settle"] and res["time_domain"]["failure_delay_s_full"] == 60.0


def test_resume_runs_nothing_and_redoes_broken_or_tampered_records(quick_run, tmp_path, capsys, system_dir):
    out = tmp_path / "again"
    shutil.copytree(quick_run, out)
    before = json.loads((out / "capability.json").read_text())
    held = sorted(p for p in (out / "runs").glob("*.json") if json.loads(p.read_text())["held"])
    lost = sorted(p for p in (out / "runs").glob("*.json") if not json.loads(p.read_text())["held"])
    no_held, as_list, flipped, other = held[0], held[1], lost[0], held[2]
    r = json.loads(no_held.read_text())
    del r["held"]
    no_held.write_text(json.dumps(r))
    as_list.write_text(json.dumps([json.loads(as_list.read_text())]))
    r = json.loads(flipped.read_text())
    r["held"] = True  # a lost run made to look held: its checksum no longer matches
    flipped.write_text(json.dumps(r))
    r = json.loads(other.read_text())
    r["task_hash"] = "0" * 24  # a sound record of other inputs (e.g. older FMU sources)
    r["checksum"] = checksum(r)
    other.write_text(json.dumps(r))
    capsys.readouterr()
    assert cli(["capability", str(QUICK_SPEC), "--out", str(out), "--workers", "1", "--fmus", str(system_dir)]) == 0
    text = capsys.readouterr().out
    assert f"{no_held}: no 'held': it is run again" in text
    assert f"{as_list}: not a run record (a JSON list): it is run again" in text
    assert f"{flipped}: its content does not match its checksum: it is run again" in text
    assert f"{other} is of other inputs (spec, criteria or FMU sources): it and any other such run" in text
    after = json.loads((out / "capability.json").read_text())
    assert after["runs_new"] == 4 and after["runs_redone"] == 3 and after["runs_other_inputs"] == 1
    assert after["time_domain"]["cases"] == before["time_domain"]["cases"]
    assert not json.loads(flipped.read_text())["held"]
    assert json.loads(other.read_text())["task_hash"] != "0" * 24


def test_stored_runs_are_keyed_by_what_the_fmus_compute_not_by_the_interpreter_they_record(monkeypatch, system_dir):
    """The build fingerprint changes with the interpreter a build records (the FMU looks for that
    Python), the stored runs' key does not: another virtual environment of the same Python and
    sources resumes an analysis instead of running it all again. A change of the sources still
    changes both."""
    from master.studies.capability import load_spec
    from master.studies.capability.execute import fmu_sources
    from master.system import build

    spec = load_spec(QUICK_SPEC, quick=True)
    before_runs, before_build = fmu_sources(spec, system_dir), build.source_hash("dtvsc")
    monkeypatch.setattr(build, "recorded_python", lambda: "/another/venv/bin/python3")
    assert build.source_hash("dtvsc") != before_build
    assert fmu_sources(spec, system_dir) == before_runs
    monkeypatch.setattr(build, "DPCOSIM_VERSION", build.DPCOSIM_VERSION + "+changed")
    assert fmu_sources(spec, system_dir)["dtvsc"] != before_runs["dtvsc"]


# ----------------------------------------------------------------------------- published results
def test_published_results_are_what_their_json_says_and_level1_is_current():
    """docs/capability/*.md are capability.md of the JSON beside them (both written by --publish), the
    spec has not changed since they were made, and their Level 1 is what the code gives today."""
    from master.studies.capability import load_spec
    from master.studies.capability.execute import level1_results
    from master.studies.capability.spec import SPEC_DIR

    docs = Path(__file__).resolve().parents[1] / "docs" / "capability"
    pubs = sorted(docs.glob("*.json"))
    assert pubs, "no published results in docs/capability"
    for p in pubs:
        res = json.loads(p.read_text())
        assert p.with_suffix(".md").read_text() == markdown(res), f"{p.with_suffix('.md')} is not its JSON's table"
        assert p.with_suffix(".png").stat().st_size > 0
        spec = load_spec(SPEC_DIR / res["spec"], quick=res["quick"])
        assert res["spec_fingerprint"] == spec.fingerprint(), f"{p}: the spec changed since: publish it again"
        l1 = level1_results(spec)
        for case, rows in l1.items():
            assert [r["number"] for r in rows] == res["level1"]["cases"][case]["dp_number"], (p, case)
