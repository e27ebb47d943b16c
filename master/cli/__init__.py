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


class Parser(argparse.ArgumentParser):
    """argparse with the commands' rule for bad input: one line on stderr naming the option and
    what is wrong, exit status 2 (argparse's own prints the usage too)."""

    def error(self, message: str):
        print(f"{self.prog}: {' '.join(message.split())}", file=sys.stderr)
        self.exit(2)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = Parser(prog="dpcosim", description="Dynamic positioning co-simulation (DTVSC + MR-EKF, CyberShip III)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_, add_help=False)
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0
    if argv[0] not in COMMANDS:
        print(f"dpcosim: no command {argv[0]!r}; commands: {', '.join(COMMANDS)} (dpcosim --help)", file=sys.stderr)
        return 2
    name = argv[0]
    mod = importlib.import_module(COMMANDS[name][0])
    p = Parser(prog=f"dpcosim {name}", description=COMMANDS[name][1])
    mod.add_arguments(p)
    try:
        args = p.parse_args(argv[1:])
    except SystemExit as e:  # --help (0) or a bad option (2, its one line printed)
        return int(e.code or 0)
    return _run_stoppable(name, mod.main, args)


def _run_stoppable(name: str, main, args) -> int:
    """Run a command; SIGINT/SIGTERM end it with one line on stderr and exit
    status 128 + signum (130, 143), never a traceback. During a simulation the
    master defers the signal to the next tick boundary (recorders flushed,
    ``master.engine.execution.Stopped``); outside one (loading, plotting) it
    stops at once. SIGTERM is raised as the same exception, so both signals end
    the same way. A :class:`master.system.spec.SpecError` (bad input, found by any
    reader), or an FMU refusing the parameters it was given before the first step, ends it
    with one line on stderr and exit status 2."""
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
    from master.engine.fmi_slave import SimulationError
    from master.system.spec import EXIT_BAD_INPUT, SpecError

    try:
        return int(main(args) or 0)
    except SpecError as e:  # bad input, wherever a command found it: one line, never a traceback
        print(f"dpcosim {name}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as e:
        if e.phase != "initialization":
            raise
        # an FMU refused the parameters it was given (its log names them): bad input too
        print(f"dpcosim {name}: {e.one_line()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as e:
        signum = int(getattr(e, "signum", signal.SIGINT))
        what = f"stopped by {signal.Signals(signum).name}"
        if getattr(e, "time", None) is not None:  # between two ticks of a simulation
            what += f" at t = {e.time:g} s; what was recorded up to then is complete"
        if getattr(e, "detail", None):  # what the command kept (e.g. a campaign's finished scenarios)
            what += f"; {e.detail}"
        print(f"dpcosim {name}: {what}", file=sys.stderr)
        return 128 + signum
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)

