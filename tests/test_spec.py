"""The one error class and checks for everything the master reads (master/system/spec.py)."""
from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from master.cli import _run_stoppable
from master.studies.campaign import CampaignError
from master.studies.capability import CapabilityError
from master.system import spec
from master.system.scenario import ScenarioError
from master.system.ssd import SsdError


@pytest.mark.parametrize("cls", [ScenarioError, CampaignError, CapabilityError, SsdError])
def test_every_reader_error_is_a_spec_error_of_one_line(cls):
    e = cls("dir/x.toml", "sea.Hs", "-1 is outside [0, 20] m")
    assert isinstance(e, spec.SpecError) and isinstance(e, ValueError)
    assert str(e) == "dir/x.toml: sea.Hs: -1 is outside [0, 20] m"
    assert "\n" not in str(e) and e.path == "dir/x.toml" and e.key == "sea.Hs"


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 10), st.floats(0, 10))
def test_number_accepts_exactly_the_finite_values_in_range(x, lo, width):
    hi = lo + width
    ok = math.isfinite(x) and lo <= x <= hi
    if ok:
        assert spec.number("f", "k", x, lo, hi) == x
    else:
        with pytest.raises(spec.SpecError) as ei:
            spec.number("f", "k", x, lo, hi, unit="m")
        assert ei.value.key == "k" and ("m" in ei.value.reason or "finite" in ei.value.reason)


@pytest.mark.parametrize("v", [True, "1", None, [1]])
def test_number_refuses_what_is_not_a_number(v):
    with pytest.raises(spec.SpecError, match="must be a number"):
        spec.number("f", "k", v)


def test_open_bounds_and_the_range_text():
    with pytest.raises(spec.SpecError, match=r"outside \(0, \+inf\) s"):
        spec.number("f", "duration", 0.0, lo=0.0, lo_open=True, unit="s")
    assert spec.number("f", "duration", 1e-9, lo=0.0, lo_open=True) == 1e-9


@pytest.mark.parametrize("v", ["yes", 1, 0, "true", None])
def test_boolean_is_a_toml_boolean_only(v):
    with pytest.raises(spec.SpecError, match="true or false"):
        spec.boolean("f", "sea.enable", v)
    assert spec.boolean("f", "k", False) is False


def test_integer_string_array_table_unknown_required():
    assert spec.integer("f", "seed", 3, 0, 10) == 3
    for bad in (3.0, True, "3"):
        with pytest.raises(spec.SpecError):
            spec.integer("f", "seed", bad)
    with pytest.raises(spec.SpecError, match=r"\['a', 'b'\]"):
        spec.string("f", "mode", "c", choices=["a", "b"])
    with pytest.raises(spec.SpecError, match="at least 2"):
        spec.array("f", "dirs", [1], min_len=2)
    with pytest.raises(spec.SpecError, match="must be a table"):
        spec.table("f", "sea", 3)
    with pytest.raises(CampaignError) as ei:
        spec.unknown_keys("f", "sea.", {"Hs": 1, "Hz": 2}, {"Hs"}, error=CampaignError)
    assert ei.value.key == "sea.Hz"
    with pytest.raises(spec.SpecError, match="missing"):
        spec.required("f", {}, "duration", "simulated time, s")


def test_read_toml_names_the_file(tmp_path):
    with pytest.raises(spec.SpecError, match="no such file"):
        spec.read_toml(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = [\n")
    with pytest.raises(spec.SpecError) as ei:
        spec.read_toml(bad)
    assert ei.value.key == "file" and "not valid TOML" in ei.value.reason
    with pytest.raises(spec.SpecError, match="folder"):
        spec.read_toml(tmp_path)


def test_a_command_meets_any_spec_error_with_exit_2_and_one_line(capsys):
    def main(args):
        raise CapabilityError("spec.toml", "failures[1].thrusters", "thruster 4 does not exist (1..3)")

    assert _run_stoppable("capability", main, None) == spec.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err == "dpcosim capability: spec.toml: failures[1].thrusters: thruster 4 does not exist (1..3)\n"
