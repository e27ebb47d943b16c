"""The one reader of a run's ``timeseries.csv`` (master/studies/timeseries.py).

Independent expectations: the file is written here by the master's own
recorder (``CsvRecorder``) from values chosen by the test, so every complete
row must read back as ``float(f"{x:.9g}")`` of what was written; a run killed
while writing leaves a file cut at an arbitrary byte, and for every cut the
reader must return exactly the rows complete before it (a row is complete
when its newline is on disk), never a torn one; any other damage is refused
with the file and line named. And there is only one reader: no module of
``master``, ``benchmarks`` or ``tests`` parses the time series with
``np.loadtxt``/``np.genfromtxt``.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from master.engine.observers import CsvRecorder
from master.studies.timeseries import read_timeseries

ROOT = Path(__file__).resolve().parents[1]


class _Sim:
    """The little of an execution the recorder needs: a base step and get()."""

    base_step = 0.1

    def __init__(self, rows):
        self.rows, self.k = rows, 0

    def get(self, comp, var):
        return self.rows[self.k][("a", "b").index(var)]


def _record(path: Path, rows: list[tuple[float, float]]) -> bytes:
    sim = _Sim(rows)
    rec = CsvRecorder(path, columns=[("c", "a"), ("c", "b")], flush_every=1)
    rec.start(sim, 0.0)
    for k in range(len(rows)):
        sim.k = k
        rec.observe(sim, k, 0.1 * k)
    rec.stop(sim, 0.1 * len(rows), None)
    return path.read_bytes()


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(rows=st.lists(st.tuples(finite, finite), min_size=1, max_size=6), cut=st.floats(0.0, 1.0))
def test_a_file_cut_at_any_byte_reads_back_its_complete_rows(tmp_path_factory, rows, cut):
    d = tmp_path_factory.mktemp("ts")
    full = _record(d / "full.csv", rows)
    header_end = full.index(b"\n") + 1
    n = header_end + int(round(cut * (len(full) - header_end)))
    p = d / "cut.csv"
    p.write_bytes(full[:n])
    complete = full[header_end:n].count(b"\n")  # rows whose newline made it to disk
    ts = read_timeseries(p)
    assert list(ts) == ["time", "c.a", "c.b"]
    assert len(ts["time"]) == complete
    for k in range(complete):
        assert ts["time"][k] == float(f"{0.1 * k:.6f}")
        assert ts["c.a"][k] == float(f"{rows[k][0]:.9g}") and ts["c.b"][k] == float(f"{rows[k][1]:.9g}")


def test_torn_last_line_dropped_other_damage_refused(tmp_path):
    p = tmp_path / "ts.csv"
    p.write_text("time,a,b\n0.0,1,2\n0.1,3,4\n0.2,5")  # killed while writing the 3rd row
    ts = read_timeseries(p)
    assert ts["time"].tolist() == [0.0, 0.1] and ts["b"].tolist() == [2.0, 4.0]
    # a last row that looks complete but has no newline may be cut inside a number (6 of 6.25): dropped
    p.write_text("time,a,b\n0.0,1,2\n0.2,5,6")
    assert read_timeseries(p)["time"].tolist() == [0.0]
    p.write_text("time,a,b\n")
    assert {k: v.size for k, v in read_timeseries(p).items()} == {"time": 0, "a": 0, "b": 0}
    p.write_text("time,a,b\n0.0,1,2\n0.1,3\n0.2,5,6\n")
    with pytest.raises(ValueError, match=r"ts.csv: line 3: 2 fields, the header has 3"):
        read_timeseries(p)
    p.write_text("time,a,b\n0.0,1,2\n0.1,x,4\n")
    with pytest.raises(ValueError, match="ts.csv: line 3"):
        read_timeseries(p)
    p.write_text("time,a,b\n0.0,1,2\n")
    with pytest.raises(ValueError, match=r"ts.csv: c: no such column"):
        read_timeseries(p, ["c"])
    p.write_text("")
    with pytest.raises(ValueError, match=r"file: empty \(no header\)"):
        read_timeseries(p)


def test_columns_selects_and_a_rewritten_file_is_read_again(tmp_path):
    p = tmp_path / "ts.csv"
    p.write_text("time,a,b\n0.0,1,2\n")
    assert list(read_timeseries(p, ["b"])) == ["time", "b"]
    p.write_text("time,a,b\n0.0,1,2\n0.1,7,8\n")  # another size: the cache must not answer
    assert read_timeseries(p)["a"].tolist() == [1.0, 7.0]


def test_no_second_csv_reader():
    """np.loadtxt / np.genfromtxt fail on a torn last line; the time series is read in one place only."""
    hits = []
    for top in ("master", "benchmarks", "tests"):
        for f in (ROOT / top).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.Attribute) and node.attr in ("loadtxt", "genfromtxt"):
                    hits.append(f"{f.relative_to(ROOT)}:{node.lineno}")
    assert not hits, hits
    from master.studies import metrics, plots

    assert plots.read_timeseries is read_timeseries and metrics.read_timeseries is read_timeseries


def test_crlf_and_spaces_around_fields_read_as_the_plain_layout(tmp_path):
    # a recording from another tool in the same layout (dpcosim identify reads through this reader)
    p = tmp_path / "lab.csv"
    p.write_bytes(b"time, n ,e\r\n0.0, 1.5 ,2\r\n0.2,3,4\r\n")
    ts = read_timeseries(p)
    assert list(ts) == ["time", "n", "e"]
    assert ts["n"].tolist() == [1.5, 3.0] and ts["e"].tolist() == [2.0, 4.0]
