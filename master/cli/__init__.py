"""``dpcosim`` command line. Each subcommand lives in its own module, which
exposes ``add_arguments(parser)`` and ``main(args) -> int``; modules are
imported only when their command runs."""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# Single-threaded BLAS for every dpcosim command, set before numpy is imported:
# (1) reproducibility: OpenBLAS results differ in the last bits with the thread
#     count, so a run must not depend on how many threads a machine offers;
# (2) speed: the models' matrices are tiny, and threaded OpenBLAS made them
#     6-12x slower on a loaded 2-core machine (docs/PERFORMANCE.md).
# A value the user exported is respected.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "build": ("master.cli.build", "build the FMUs and the system files (SSP .ssd and .ssp archives, OspSystemStructure.xml)"),
    "run": ("master.cli.run", "run one scenario: case1|case2|case3|PATH.toml"),
    "paper": ("master.cli.paper", "run the paper's three cases and print our ISE beside Table 3"),
    "robustness": ("master.cli.robustness", "run the fault set and write the robustness table"),
    "campaign": ("master.cli.campaign", "run a campaign (seeds x sea states x faults x parameters)"),
    "hil": ("master.cli.hil", "hardware-in-the-loop roles: plant | dp"),
    "identify": ("master.cli.identify", "identify the wave-model parameters from a timeseries.csv"),
    "vessel-id": ("master.cli.vessel_id", "vessel parameters (M, D, thrusters, scaled tuning) for a new vessel"),
    "capability": ("master.cli.capability", "DP capability analysis in the time domain (DNV-ST-0111 Level 3 style)"),
    "docs": ("master.cli.docs", "regenerate the generated docs: docs/fmus/*.md, README/PARAMETERS tables, table3.md"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="dpcosim", description="Dynamic positioning co-simulation (DTVSC + MR-EKF, CyberShip III)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_, add_help=False)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        parser.print_help()
        return 0 if not argv or argv[0] in ("-h", "--help") else 2
    name = argv[0]
    mod = importlib.import_module(COMMANDS[name][0])
    p = argparse.ArgumentParser(prog=f"dpcosim {name}", description=COMMANDS[name][1])
    mod.add_arguments(p)
    args = p.parse_args(argv[1:])
    return _run_stoppable(name, mod.main, args)


def _run_stoppable(name: str, main, args) -> int:
    """Run a command; SIGINT/SIGTERM end it with one line on stderr and exit
    status 128 + signum (130, 143), never a traceback. During a simulation the
    master defers the signal to the next tick boundary (recorders flushed,
    ``master.engine.execution.Stopped``); outside one (loading, plotting) it
    stops at once. SIGTERM is raised as the same exception, so both signals end
    the same way. A :class:`master.system.spec.SpecError` (bad input, found by any
    reader) ends it with its one line on stderr and exit status 2."""
    import signal

    def _term(signum, frame):
        from master.engine.execution import Stopped

        raise Stopped(signum)

    old = None
    try:
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            old = signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread (embedded use): leave signals alone
        pass
    from master.system.spec import EXIT_BAD_INPUT, SpecError

    try:
        return int(main(args) or 0)
    except SpecError as e:  # bad input, wherever a command found it: one line, never a traceback
        print(f"dpcosim {name}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as e:
        signum = int(getattr(e, "signum", signal.SIGINT))
        what = f"stopped by {signal.Signals(signum).name}"
        if getattr(e, "time", None) is not None:  # between two ticks of a simulation
            what += f" at t = {e.time:g} s; what was recorded up to then is complete"
        print(f"dpcosim {name}: {what}", file=sys.stderr)
        return 128 + signum
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)

