"""The plant role's real output (the vessel_plant FMU in real time) parsed by
an independent NMEA library, and the role CLI's argument checks."""
from __future__ import annotations

import argparse
import csv
import json
import socket

import pynmea2
import pytest

from master.cli import hil as cmd
from master.hil import datagram as dg
from master.hil.nmea import TRONDHEIM, EPOCH_DEFAULT


def _args(argv):
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return p.parse_args(argv)


def test_plant_role_nmea_parses_with_pynmea2_and_round_trips(fmu_dir, tmp_path):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    rx.bind(("127.0.0.1", 0))
    port = rx.getsockname()[1]
    args = _args(["plant", "--scenario", "case1", "--stop-time", "10", "--rtf", "20", "--no-barrier",
                  "--fmus", str(fmu_dir), "--no-build", "--out", str(tmp_path), "--listen", "127.0.0.1:0",
                  "--peer", f"127.0.0.1:{port}"])
    summary = cmd.run_role(args)
    rx.setblocking(False)
    dgrams = []
    while True:
        try:
            dgrams.append(rx.recv(65536))
        except BlockingIOError:
            break
    rx.close()
    # the plant's measured position by sim time, from its own CSV
    rows = {round(float(r["time"]), 2): r for r in csv.DictReader(open(tmp_path / "hil_plant.csv"))}
    n_gga = n_rmc = n_hdt = n_fb = 0
    for d in dgrams:
        if d[:4] == dg.MAGIC:
            dg.decode(d)
            n_fb += 1
            continue
        msgs = [pynmea2.parse(line, check=True) for line in d.decode("ascii").split("\r\n") if line]
        for m in msgs:
            if m.sentence_type in ("GGA", "RMC"):
                assert m.talker == "GP"
                t = round((pynmea2_time(m) - EPOCH_DEFAULT).total_seconds(), 2)
                r = rows[t]
                n, e = TRONDHEIM.to_ne(m.latitude, m.longitude)
                assert abs(n - float(r["plant.eta_m.n"])) < 0.01
                assert abs(e - float(r["plant.eta_m.e"])) < 0.01
                n_gga += m.sentence_type == "GGA"
                n_rmc += m.sentence_type == "RMC"
            elif m.sentence_type == "HDT":
                assert m.talker == "HE"
                n_hdt += 1
    # sensor rates: position 5 Hz, heading 10 Hz (plant defaults) over 10 s, and one feedback per step
    assert 48 <= n_gga <= 51 and n_rmc == n_gga
    assert 98 <= n_hdt <= 101
    assert n_fb == 200
    # no DP side: the plant entered the safe state after the 1 s command timeout, and said so
    assert [e["event"] for e in summary["events"]] == ["enter_safe_state"]
    assert summary["events"][0]["t"] == pytest.approx(1.05, abs=0.06)
    saved = json.loads((tmp_path / "hil_plant.json").read_text())
    assert saved["realtime"]["ticks"] == 200 and saved["realtime"]["rtf"] == 20.0


def pynmea2_time(m):
    import datetime as dt

    d = getattr(m, "datestamp", None) or EPOCH_DEFAULT.date()
    return dt.datetime.combine(d, m.timestamp)


def test_cli_rejects_bad_values_by_name(capsys):
    from master.cli import main

    assert main(["hil", "plant", "--listen", "127.0.0.1:1", "--peer", "127.0.0.1:2", "--rtf", "0"]) == 2
    err = capsys.readouterr().err
    assert "--rtf" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        _args(["plant", "--listen", "x", "--peer", "y", "--datum", "95,10"])
    with pytest.raises(SystemExit):
        _args(["sideways", "--listen", "1", "--peer", "2"])
