"""Every command meets bad input with exit status 2 and one line on stderr naming the place
(file, key, element, option or address), never a traceback.

Each case runs ``dpcosim`` in a subprocess, as a user would, with one kind of bad input:
a missing file, bad TOML, an unknown key, a wrong type, ``"yes"`` for a Boolean, a value
outside the range an FMU declares, a bad option, a truncated or garbage FMU, a bad,
unresolvable or busy address, a parameter set an FMU refuses.
"""
from __future__ import annotations

import shutil
import socket
from pathlib import Path

import pytest

from tests.helpers import cli

GOOD = 'duration = 10.0\nsetpoints = [[0.0, 0.0, 0.0, 0.0]]\n'

FILES = {
    "bad.toml": "duration = 10.0\nsetpoints = [[0.0, 0, 0, 0]\n",
    "unknown.toml": GOOD + "wind = 3\n",
    "type.toml": 'duration = "ten"\nsetpoints = [[0.0, 0, 0, 0]]\n',
    "yes.toml": GOOD + '[sea]\nenable = "yes"\n',
    "range.toml": GOOD + "[sea]\nHs = 25.0\n",
    "c_unknown.toml": 'scenario = "case1"\nduration = 4.0\nbogus = 1\n',
    "c_yes.toml": 'scenario = "case1"\nduration = 4.0\n[variations]\nv = { plant = { "drift.enable" = "yes" } }\n',
    "c_range.toml": 'scenario = "case1"\nduration = 4.0\n[sea_states]\nstorm = { Hs = 25.0 }\n',
    "c_seeds.toml": 'scenario = "case1"\nduration = 4.0\nseeds = [1, "two"]\n',
    "v_type.toml": 'length = "long"\n',
    "v_missing.toml": "length = 100.0\nmain_dimensions = {B = 20.0, T = 6.0}\n[[thruster]]\nx = 1.0\ny = 0.0\nf_max = 1.0\n",
    "ts.csv": "time,a\n0.0,1\n0.1,x\n0.2,3\n",
}

# (id, arguments ({d}: the case folder, {fmus}: built FMUs, {trunc}/{garbage}: damaged FMUs, {trunc_system}: a build folder with one,
#  {busy}: a UDP port in use), what the one line must name)
CASES = [
    ("run-missing-file", "run {d}/nosuch.toml --fmus {fmus}", ["nosuch.toml", "no such file"]),
    ("run-bad-toml", "run {d}/bad.toml --fmus {fmus}", ["bad.toml", "not valid TOML"]),
    ("run-unknown-key", "run {d}/unknown.toml --fmus {fmus}", ["unknown.toml", "wind", "unknown key"]),
    ("run-wrong-type", "run {d}/type.toml --fmus {fmus}", ["type.toml", "duration", "must be a number"]),
    ("run-yes-boolean", "run {d}/yes.toml --fmus {fmus}", ["yes.toml", "sea.enable", "true or false"]),
    ("run-out-of-range", "run {d}/range.toml --fmus {fmus}", ["range.toml", "sea.Hs", "outside its range"]),
    ("run-bad-option", "run case1 --fmus {fmus} --stop-time -3", ["--stop-time", "> 0 s"]),
    ("run-unknown-option", "run case1 --fmus {fmus} --bogus", ["--bogus"]),
    ("run-option-needs-another", "run case1 --fmus {fmus} --rtf 3", ["--rtf", "--realtime"]),
    ("run-bad-param", "run case1 --fmus {fmus} --param plant.seed=yes", ["--param", "plant.seed=yes"]),
    ("run-duration-off-the-grid", "run case1 --fmus {fmus} --stop-time 0.07", ["case1.toml", "duration", "base step"]),
    ("run-truncated-fmu", "run case1 --fmus {trunc} --stop-time 1", ["mr_ekf.fmu", "archive"]),
    ("run-garbage-fmu", "run case1 --fmus {garbage} --stop-time 1", ["dtvsc.fmu", "archive"]),
    ("run-no-fmu-folder", "run case1 --fmus {d}/nowhere", ["--fmus", "nowhere"]),
    ("run-fmu-refuses-parameter", "run case1 --fmus {fmus} --stop-time 1 --param ctrl.lambda2.u=-1.5",
     ["ctrl", "lambda2.u"]),
    ("no-such-command", "sideways", ["sideways"]),
    ("paper-bad-option", "paper --fmus {fmus} --jobs 0", ["--jobs"]),
    ("paper-no-such-system", "paper --fmus {fmus} --stop-time 1 --controller {d}/nosuch.ssd", ["nosuch.ssd"]),
    ("robustness-unknown-fault", "robustness --fmus {fmus} --out {d}/r --faults nosuch", ["nosuch", "fault"]),
    ("robustness-truncated-fmu", "robustness --fmus {trunc_system} --faults none --stop-time 1 --no-plots",
     ["mr_ekf.fmu", "archive"]),
    ("robustness-bad-option", "robustness --fmus {fmus} --radius -1", ["--radius", "> 0 m"]),
    ("campaign-missing-file", "campaign {d}/nosuch.toml --fmus {fmus} --out {d}/c", ["nosuch.toml", "no such file"]),
    ("campaign-unknown-key", "campaign {d}/c_unknown.toml --fmus {fmus} --out {d}/c", ["c_unknown.toml", "bogus"]),
    ("campaign-wrong-type", "campaign {d}/c_seeds.toml --fmus {fmus} --out {d}/c", ["c_seeds.toml", "seeds"]),
    ("campaign-yes-boolean", "campaign {d}/c_yes.toml --fmus {fmus} --out {d}/c",
     ["c_yes.toml", "variations.v", "drift.enable"]),
    ("campaign-out-of-range", "campaign {d}/c_range.toml --fmus {fmus} --out {d}/c",
     ["c_range.toml", "sea_states.storm", "sea.Hs"]),
    ("campaign-bad-option", "campaign {d}/c_range.toml --fmus {fmus} --workers 0", ["--workers"]),
    ("hil-bad-address", "hil plant --listen 127.0.0.1:99999 --peer 127.0.0.1:2 --fmus {fmus} --no-build",
     ["--listen", "127.0.0.1:99999", "port"]),
    ("hil-peer-does-not-resolve",
     "hil plant --listen 127.0.0.1:0 --peer no.such.host.invalid:47002 --fmus {fmus} --no-build",
     ["--peer", "no.such.host.invalid"]),
    ("hil-port-in-use", "hil plant --listen 127.0.0.1:{busy} --peer 127.0.0.1:2 --fmus {fmus} --no-build --out {d}/h",
     ["--listen", "127.0.0.1:{busy}", "in use"]),
    ("hil-bad-impairment", "hil plant --listen 127.0.0.1:0 --peer 127.0.0.1:2 --impair-silence 5:3", ["--impair-silence"]),
    ("hil-out-of-range", "hil plant --listen 127.0.0.1:0 --peer 127.0.0.1:2 --fmus {fmus} --no-build --out {d}/h "
     "--scenario {d}/range.toml", ["range.toml", "sea.Hs"]),
    ("hil-missing-fmu", "hil dp --listen 127.0.0.1:0 --peer 127.0.0.1:2 --fmus {d}/nowhere --no-build",
     ["--fmus", "nowhere"]),
    ("vessel-id-missing-file", "vessel-id {d}/nosuch.toml", ["nosuch.toml", "no such file"]),
    ("vessel-id-wrong-type", "vessel-id {d}/v_type.toml", ["v_type.toml", "length", "must be a number"]),
    ("vessel-id-missing-key", "vessel-id {d}/v_missing.toml", ["v_missing.toml", "main_dimensions.Cb", "missing"]),
    ("build-out-not-a-folder", "build --out {d}/bad.toml/x", ["--out", "bad.toml"]),
    ("identify-malformed-csv", "identify {d}/ts.csv", ["ts.csv", "line 3"]),
]


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory, system_dir):
    d = tmp_path_factory.mktemp("bad_input")
    for name, text in FILES.items():
        (d / name).write_text(text)
    for kind in ("trunc", "garbage"):
        (d / kind).mkdir()
        for f in system_dir.glob("*.fmu"):
            shutil.copy2(f, d / kind / f.name)
    whole = (system_dir / "mr_ekf.fmu").read_bytes()
    (d / "trunc" / "mr_ekf.fmu").write_bytes(whole[: len(whole) // 2])  # a copy that stopped half-way
    (d / "garbage" / "dtvsc.fmu").write_bytes(bytes(range(256)) * 16)
    shutil.copytree(system_dir, d / "trunc_system")  # a whole `dpcosim build` folder, one FMU cut short
    (d / "trunc_system" / "mr_ekf.fmu").write_bytes(whole[: len(whole) // 2])
    return d


@pytest.fixture(scope="module")
def busy_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


@pytest.mark.parametrize("args,needles", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_exit_2_and_one_line_naming_the_place(case_dir, system_dir, busy_port, args, needles):
    fill = {"d": case_dir, "fmus": system_dir, "trunc": case_dir / "trunc", "garbage": case_dir / "garbage",
            "trunc_system": case_dir / "trunc_system", "busy": busy_port}
    argv = [a.format(**fill) for a in args.split()]
    if argv[0] in ("run", "paper", "robustness") and "--out" not in argv:
        argv += ["--out", str(case_dir / "out")]
    given = [case_dir / k for k in ("trunc", "trunc_system")]
    before = {p: p.read_bytes() for g in given for p in g.rglob("*") if p.is_file()}
    r = cli(*argv)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    for n in needles:
        assert n.format(**fill) in lines[0], (n, lines[0])
    assert lines[0].startswith(f"dpcosim {argv[0]}: ") or argv[0] not in ("run", "paper", "campaign"), lines[0]
    assert {p: p.read_bytes() for g in given for p in g.rglob("*") if p.is_file()} == before  # a given folder is input only
    assert not (Path(case_dir / "out") / "timeseries.csv").exists()  # refused before anything ran
