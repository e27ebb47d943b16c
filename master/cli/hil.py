"""``dpcosim hil plant|dp``: the two hardware-in-the-loop roles.

* ``dpcosim hil plant``: the vessel plant FMU alone, in real time. It sends
  NMEA (GGA + RMC, HDT, ZDA) and thruster feedback to the DP side and applies
  the thruster commands it receives (safe state on command loss).
* ``dpcosim hil dp``: the MR-EKF and DTVSC FMUs in real time, running a
  scenario's setpoints. They take NMEA and send thruster commands.

Each role is one :class:`master.engine.execution.Execution` of a .ssd holding only
its components (written into ``--out``: ``hil_plant.ssd`` / ``hil_dp.ssd``,
with the paper system's connections among those components), plus the
bridges of :mod:`master.hil.bridges` as observer and manipulator, paced by
:class:`master.engine.realtime.RealTimePacer`.

Example on one machine (loopback)::

    dpcosim hil plant --scenario case1 --listen 127.0.0.1:47001 --peer 127.0.0.1:47002 &
    dpcosim hil dp    --scenario case1 --listen 127.0.0.1:47002 --peer 127.0.0.1:47001

Both wait for each other (a UDP start barrier) after loading their FMUs,
then start together. Outputs in ``--out``: ``hil_<role>.csv`` and
``hil_<role>.json`` (real-time statistics, bridge counters, safe-state
events, error).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import logging
import math
import sys
from pathlib import Path

from master.hil.bridges import (
    DpCommandBridge,
    DpSensorBridge,
    PlantCommandBridge,
    PlantSensorBridge,
)
from master.hil.impair import Impairment, parse_silence
from master.hil.nmea import EPOCH_DEFAULT, Datum
from master.hil.roles import (
    CONTROLLERS,
    DP_RECORD,
    PLANT_RECORD,
    ROLE_COMPONENTS,
    CsvRecorder,
    EventWriter,
    LockstepPacer,
    SyncPacer,
    TickMarker,
    ensure_fmus,
    role_execution,
    write_role_ssd,
)
from master.hil.udp import UdpEndpoint, parse_address


def _priority(text):
    if text is None or text == "fifo":
        return text
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"--priority {text!r}: 'fifo' or an integer nice value") from None


def _impairment(args, prefix: str) -> Impairment | None:
    g = lambda k: getattr(args, f"{prefix}_{k}")
    imp = Impairment(loss=g("loss"), delay=g("delay"), jitter=g("jitter"), reorder=g("reorder"),
                     silence=parse_silence(g("silence") or ""), seed=g("seed"))
    return imp if imp.active else None


def _scenario(args):
    from master.system.scenario import load_scenario

    sc = load_scenario(args.scenario)
    return sc.with_overrides(duration=args.stop_time, seed=args.seed, interpretation=args.interpretation)


# --------------------------------------------------------------------------- roles
def run_role(args) -> dict:
    """Run one role; returns the summary dict (also written to hil_<role>.json)."""
    role = args.role
    comps = ROLE_COMPONENTS[role]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = _scenario(args)
    fmus = ensure_fmus(Path(args.fmus), comps, args.controller, build=not args.no_build)
    ex, setup = role_execution(sc, write_role_ssd(out / f"hil_{role}.ssd", fmus, sc.rates))
    datum = Datum(*args.datum)
    epoch = _dt.datetime.fromisoformat(args.epoch) if args.epoch else EPOCH_DEFAULT
    if epoch.tzinfo is None:
        epoch = epoch.replace(tzinfo=_dt.timezone.utc)
    ep = UdpEndpoint(parse_address(args.listen), parse_address(args.peer))
    imp = _impairment(args, "impair")
    n = args.n_thrusters
    phase = args.phase
    if args.lockstep:  # a barrier per tick in sim time: exact, independent of the machine's load
        pacer = LockstepPacer(ep, args.barrier_timeout, tick_timeout=args.tick_timeout, base_step=ex.base_step)
        clock = None  # arrivals are timed by the sim time itself
    else:
        pacer = SyncPacer(None if args.no_barrier else ep, args.barrier_timeout, phase=phase, rtf=args.rtf,
                          base_step=ex.base_step, start_at=args.start_at, priority=_priority(args.priority))
        clock = pacer.sim_now  # arrival times for the staleness checks (see bridges)
    if role == "plant":
        sensor = PlantSensorBridge(ep, n_thrusters=n, datum=datum, epoch=epoch, rmc_too=not args.no_rmc,
                                   pos_talker=args.pos_talker, head_talker=args.head_talker,
                                   decimals=args.decimals, heading_decimals=args.heading_decimals, impairment=imp)
        command = PlantCommandBridge(ep, n_thrusters=n, timeout=args.timeout, max_age=args.max_age,
                                     max_skew=args.max_skew, clock=clock, pace=pacer.wait, apply=args.apply_commands)
        ex.add_manipulator(command)
        ex.add_observer(sensor)
        cols = [("plant", v) for v in PLANT_RECORD]
        rec = CsvRecorder(out / "hil_plant.csv", cols, extra=[("safe_state", lambda: int(command.safe)),
                                                              ("wall_s", lambda: f"{pacer.wall_now():.4f}")])
        bridges = {"sensor_out": sensor, "command_in": command}
    else:
        from master.hil.nmea import NmeaReceiver

        sensor = DpSensorBridge(ep, n_thrusters=n, use_feedback_failures=not args.no_feedback_failures, clock=clock,
                                pace=pacer.wait,
                                max_skew=args.max_skew,
                                receiver=NmeaReceiver(datum, epoch=epoch, max_age=args.max_age, max_skew=args.max_skew))
        command = DpCommandBridge(ep, n_thrusters=n, impairment=imp)
        ex.add_manipulator(sensor)
        ex.add_observer(command)
        cols = [(c, v) for c, vs in DP_RECORD.items() for v in vs]
        rec = CsvRecorder(out / "hil_dp.csv", cols, extra=[("wall_s", lambda: f"{pacer.wall_now():.4f}")])
        bridges = {"sensor_in": sensor, "command_out": command}
    ex.add_manipulator(EventWriter(setup.events, comps))  # checked against the FMUs by role_execution
    ex.add_observer(rec)
    if args.lockstep:
        ex.add_observer(TickMarker(ep))  # last: after the bridges have sent this tick's data
    summary = {"role": role, "mode": "lockstep" if args.lockstep else "real-time", "controller": args.controller, "scenario": sc.name, "seed": sc.seed, "interpretation": sc.interpretation,
               "stop_time": sc.duration, "rtf": args.rtf, "listen": args.listen, "peer": args.peer,
               "impairment": None if imp is None else {"loss": imp.loss, "delay": imp.delay, "jitter": imp.jitter,
                                                        "reorder": imp.reorder, "silence": imp.silence}}
    err = None
    try:
        res = ex.run(sc.duration, pacer=pacer)
        summary["realtime"] = res.realtime
        summary["wall_time"] = res.wall_time
    except BaseException as e:  # noqa: BLE001 - reported in the summary, then re-raised
        err = e
        summary["error"] = f"{type(e).__name__}: {e}"
        summary["realtime"] = pacer.stats() if getattr(pacer, "_t0", None) is not None else None
    finally:
        ep.close()
    summary["bridges"] = {k: b.stats() for k, b in bridges.items()}
    if role == "plant":
        summary["events"] = command.events
    (out / f"hil_{role}.json").write_text(json.dumps(summary, indent=2, default=str))
    if err is not None:
        raise err
    return summary


# --------------------------------------------------------------------------- CLI
def _datum(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--datum {text!r}: expected LAT,LON in degrees") from None
    Datum(lat, lon)
    return lat, lon


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("role", choices=sorted(ROLE_COMPONENTS), help="plant: the vessel FMU; dp: filter + controller")
    p.add_argument("--scenario", default="case1", help="case1|case2|case3|PATH.toml (default case1)")
    p.add_argument("--stop-time", type=float, default=None, help="s, default: the scenario's duration")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--interpretation", choices=("froude", "unscaled"), default=None)
    p.add_argument("--controller", default="dtvsc", choices=sorted(CONTROLLERS),
                   help="dp: controller FMU (default dtvsc; pid = dp_pid, same interface)")
    p.add_argument("--fmus", default="build/fmus", help="FMU folder (built there if missing)")
    p.add_argument("--no-build", action="store_true", help="use the FMUs in --fmus as they are (no rebuild)")
    p.add_argument("--out", default=None, help="output folder (default out/hil)")
    p.add_argument("--listen", required=True, help="HOST:PORT to receive on (commands | NMEA), e.g. 127.0.0.1:47001")
    p.add_argument("--peer", required=True, help="HOST:PORT of the other role")
    p.add_argument("--rtf", type=float, default=1.0, help="real-time factor (sim s per wall s), default 1")
    p.add_argument("--priority", default=None,
                   help="scheduling: 'fifo' (SCHED_FIFO, needs root/CAP_SYS_NICE) or a nice value like -10")
    p.add_argument("--start-at", type=float, default=None, help="UNIX time to start at (after the barrier)")
    p.add_argument("--phase", type=float, default=0.0,
                   help="s (sim) this role runs behind the agreed start (default 0)")
    p.add_argument("--no-barrier", action="store_true", help="do not wait for the peer before starting")
    p.add_argument("--lockstep", action="store_true",
                   help="a barrier per tick in simulated time instead of the wall clock: both roles must use it; "
                        "the run is then exactly the in-process one at a perfect real time, on any machine "
                        "(--rtf, --phase, --start-at, --priority, --no-barrier do not apply)")
    p.add_argument("--tick-timeout", type=float, default=60.0,
                   help="with --lockstep: s of wall time to wait for one tick of the peer (default 60)")
    p.add_argument("--barrier-timeout", type=float, default=120.0, help="s to wait for the peer (default 120)")
    p.add_argument("--timeout", type=float, default=1.0,
                   help="plant: s (sim) without a valid command before the safe state (default 1.0)")
    p.add_argument("--apply-commands", default="at-timestamp", choices=PlantCommandBridge.APPLY,
                   help="plant: apply a command at its timestamp (default; needs the start barrier) or on arrival")
    p.add_argument("--max-age", type=float, default=0.5, help="s (sim) of excess delay making a message stale")
    p.add_argument("--max-skew", type=float, default=0.5,
                   help="s (sim) a message's timestamp may be ahead of this role's clock (clock offset); "
                        "later ones are refused as 'future' (default 0.5)")
    p.add_argument("--n-thrusters", type=int, default=3)
    p.add_argument("--datum", type=_datum, default=(63.44, 10.40), help="LAT,LON of the local frame's origin (deg)")
    p.add_argument("--epoch", default=None, help="ISO UTC time of sim time 0 in NMEA sentences (default 2026-01-01)")
    p.add_argument("--pos-talker", default="GP", choices=("GP", "GN"), help="plant: position talker ID")
    p.add_argument("--no-feedback-failures", action="store_true",
                   help="dp: do not copy the plant's reported thruster failures into thruster_failed[i]")
    p.add_argument("--head-talker", default="HE", choices=("HE", "HC", "GP", "GN"),
                   help="plant: HDT talker ID (default HE = gyro; gpsd 3.22 decodes only GPHDT)")
    p.add_argument("--decimals", type=int, default=7, choices=range(4, 11), metavar="4..10",
                   help="plant: decimals of minutes in lat/lon (default 7: 1.9e-4 m)")
    p.add_argument("--heading-decimals", type=int, default=3, choices=range(1, 9), metavar="1..8",
                   help="plant: decimals of degrees in HDT (default 3)")
    p.add_argument("--no-rmc", action="store_true", help="plant: send GGA only")
    g = p.add_argument_group("impairment of what this role SENDS (plant: sensor link; dp: command link)")
    g.add_argument("--impair-loss", type=float, default=0.0, help="loss probability 0..1")
    g.add_argument("--impair-delay", type=float, default=0.0, help="s (sim time)")
    g.add_argument("--impair-jitter", type=float, default=0.0, help="s, uniform extra delay")
    g.add_argument("--impair-reorder", type=float, default=0.0, help="fraction held back 0.1 s")
    g.add_argument("--impair-silence", default="", help="windows START:END[,START:END] in s (sim time)")
    g.add_argument("--impair-seed", type=int, default=0)


def main(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        stream=sys.stderr)
    args.out = args.out or "out/hil"
    if not (math.isfinite(args.rtf) and args.rtf > 0):
        print(f"dpcosim hil: --rtf {args.rtf}: must be > 0", file=sys.stderr)
        return 2
    if args.lockstep and args.no_barrier:
        print("dpcosim hil: --lockstep needs the start barrier; drop --no-barrier", file=sys.stderr)
        return 2
    try:
        s = run_role(args)
    except Exception as e:  # noqa: BLE001 - one clear line, the summary has the rest
        print(f"dpcosim hil {args.role}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    rt = s.get("realtime") or {}
    if args.lockstep:
        print(f"dpcosim hil {args.role}: {s['stop_time']:g} s sim in lockstep, wall {rt.get('wall_s', 0):.1f} s, "
              f"waited for the peer {rt.get('wait_s', 0):.1f} s; summary {Path(args.out) / f'hil_{args.role}.json'}")
        return 0
    print(f"dpcosim hil {args.role}: {s['stop_time']:g} s sim at RTF {args.rtf:g}; "
          f"overruns {rt.get('overruns')}, lateness p99 {rt.get('lateness_p99_ms')} ms; "
          f"summary {Path(args.out) / f'hil_{args.role}.json'}")
    return 0
