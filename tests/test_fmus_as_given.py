"""A folder of FMUs the user names (``--fmus DIR`` of paper, robustness) is used as given, but a
stale FMU in it (built from other sources than this checkout's: its GUID is made from the build
fingerprint) is named on stderr, so that results of other sources never
pass unnoticed; a default folder is rebuilt instead."""
from __future__ import annotations

import shutil

from master.studies.runner import ensure_built
from master.system import build


def test_a_stale_fmu_given_on_purpose_is_used_as_given_with_a_warning(system_dir, tmp_path, monkeypatch, capsys):
    d = tmp_path / "given"
    shutil.copytree(system_dir, d)
    before = {p.name: p.stat().st_mtime_ns for p in d.glob("*.fmu")}
    ensure_built(d, names=["vessel_plant", "mr_ekf", "dtvsc"], quiet=True, rebuild_stale=False)
    assert "warning" not in capsys.readouterr().err  # this checkout's own build: nothing to say
    monkeypatch.setattr(build, "recorded_python", lambda: "/another/venv/bin/python3")
    ensure_built(d, names=["vessel_plant", "mr_ekf", "dtvsc"], quiet=True, rebuild_stale=False)
    assert "warning" not in capsys.readouterr().err  # where the FMU finds Python is not its sources
    monkeypatch.setattr(build, "DPCOSIM_VERSION", build.DPCOSIM_VERSION + "+changed")  # other sources
    ensure_built(d, names=["vessel_plant", "mr_ekf", "dtvsc"], quiet=True, rebuild_stale=False)
    err = capsys.readouterr().err
    for n in ("vessel_plant", "mr_ekf", "dtvsc"):
        assert f"warning: {d / (n + '.fmu')} was built from other sources" in err, err
    assert {p.name: p.stat().st_mtime_ns for p in d.glob("*.fmu")} == before  # not rebuilt
