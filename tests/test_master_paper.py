"""``dpcosim paper`` end to end on shortened cases (the full 2000 s cases are
run by the command itself, not by the suite)."""
from __future__ import annotations

import json
import re

import pytest

from master.cli import main as cli_main
from master.studies.paper import FACTOR, PAPER_TABLE3

# Table 3 of the paper (ISE; n, e in m^2, psi in deg^2), typed in from
# the paper itself, not copied from the code under test.
PAPER = {  # case: (n Sim, n Exp, e Sim, e Exp, psi Sim, psi Exp)
    "case1": (0.023, 0.037, 0.021, 0.043, 0.151, 0.232),
    "case2": (0.073, 0.113, 0.047, 0.079, 0.364, 0.418),
    "case3": (0.057, 0.078, 0.052, 0.072, 0.153, 0.214),
}
DOFS = ("n", "e", "psi")


def test_paper_table3_holds_the_papers_values():
    assert set(PAPER_TABLE3) == set(PAPER)
    for c, row in PAPER.items():
        for j, d in enumerate(DOFS):
            assert PAPER_TABLE3[c]["sim"][d] == row[2 * j], (c, d)
            assert PAPER_TABLE3[c]["exp"][d] == row[2 * j + 1], (c, d)


def test_paper_command_writes_table3_beside_the_paper(system_dir, tmp_path, capsys):
    out = tmp_path / "paper"
    rc = cli_main(["paper", "--out", str(out), "--fmus", str(system_dir), "--stop-time", "4",
                   "--cases", "case1", "case2", "--jobs", "1", "--beside", "froude", "--readings"])
    assert rc == 0
    t3 = json.loads((out / "table3.json").read_text())
    assert set(t3) == {"case1", "case2"}
    for c in t3:
        assert set(t3[c]) == {"n", "e", "psi"}
        # table3.json is the froude run's ISE against the step setpoint, as in its summary.json
        summ = json.loads((out / "froude" / c / "summary.json").read_text())
        assert summ["interpretation"] == "froude" and t3[c] == summ["ise"]
        assert json.loads((out / "unscaled" / c / "summary.json").read_text())["interpretation"] == "unscaled"
    allt = json.loads((out / "table3_all.json").read_text())
    assert allt["beside_paper"] == {"interpretation": "froude", "variant": "setpoint"}
    assert set(allt["ours"]) == {"froude", "unscaled"}
    assert {c: [v for d in DOFS for v in (allt["paper"][c]["sim"][d], allt["paper"][c]["exp"][d])]
            for c in allt["paper"]} == {c: list(r) for c, r in PAPER.items()}
    md = (out / "table3.md").read_text()
    assert "| case1 |" in md and "unscaled" in md and "bounded reference trajectory" in md
    printed = capsys.readouterr().out
    assert "paper Sim" in printed and "paper Exp" in printed
    # each printed row: case, DOF, ours (froude, unscaled), paper Sim, paper Exp, ours/Sim [(outside x3)]
    rows = {}
    first = printed.split("With the filter handed the true sea peak")[0]  # the identified reading's table
    for line in first.splitlines():
        f = line.split()
        if len(f) >= 7 and f[0] in t3 and f[1] in DOFS:
            rows[(f[0], f[1])] = f
    assert set(rows) == {(c, d) for c in t3 for d in DOFS}
    for (c, d), f in rows.items():
        j = DOFS.index(d)
        assert float(f[2]) == pytest.approx(t3[c][d], rel=5e-4)  # printed with 4 significant digits
        assert (float(f[4]), float(f[5])) == (PAPER[c][2 * j], PAPER[c][2 * j + 1])
        ratio = t3[c][d] / PAPER[c][2 * j]
        assert float(f[6]) == pytest.approx(ratio, abs=0.006)
        # the reproduction aim: within a factor 2 of Sim
        assert FACTOR == 2.0
        assert ("(outside x2)" in line_of(first, f)) == (not 1 / 2 <= ratio <= 2), (c, d, ratio)
    # the verdict line, parsed: yes exactly where our Case 2 ISE exceeds Case 1's
    m = re.search(r"^Case 2 > Case 1 \(froude\): n: (yes|NO), e: (yes|NO), psi: (yes|NO)$", first, re.M)
    assert m, printed
    for d, said in zip(DOFS, m.groups()):
        assert said == ("yes" if t3["case2"][d] > t3["case1"][d] else "NO"), (d, said, t3)
    assert (out / "fig3_case1_path_ne.png").is_file()


def test_paper_command_prints_every_reading(system_dir, tmp_path, capsys):
    """Every reading of READINGS is run (Case 3, which all of them change), lands in
    table3_all.json with its own run's ISE, has its row in table3.md and in the printed table; the
    argued reading sits beside the Sim column under the unscaled sea and beside Exp under the
    tank's."""
    from master.studies.paper import READINGS, readings_rows

    out = tmp_path / "paper"
    rc = cli_main(["paper", "--out", str(out), "--fmus", str(system_dir), "--stop-time", "3", "--cases", "case3",
                   "--jobs", "2", "--wave-model", "identified"])
    assert rc == 0
    allt = json.loads((out / "table3_all.json").read_text())
    assert allt["beside_paper"]["interpretation"] == "unscaled"
    assert set(allt["readings"]) == set(READINGS)
    for r in READINGS:
        summ = json.loads((out / "readings" / r / "case3" / "summary.json").read_text())
        assert allt["readings"][r]["case3"]["setpoint"] == summ["ise"] and summ["interpretation"] == "unscaled"
    rows = readings_rows(allt)
    assert [(r["name"], r["column"]) for r in rows[:2]] == [("unscaled", "sim"), ("froude", "exp")]
    assert [r["name"] for r in rows[2:]] == list(READINGS)
    md = (out / "table3.md").read_text()
    printed = capsys.readouterr().out
    for r in READINGS:
        assert f"| {r}: {READINGS[r][0]} |" in md
        assert any(ln.split()[:2] == [r[:14], "sim"] for ln in printed.splitlines() if ln.split()), r
    # a reading changes its run: Case 3 from the origin has the 2.9 m move in its first seconds
    assert allt["readings"]["case3-origin"]["case3"]["setpoint"]["n"] > 10 * allt["ours"]["unscaled"]["case3"]["setpoint"]["n"]


def line_of(text: str, fields: list[str]) -> str:
    """The printed line that splits into ``fields``."""
    return next(ln for ln in text.splitlines() if ln.split() == fields)
