"""The ``umci`` command: parses arguments and dispatches to :mod:`umci.commands`.

User errors (a bad scenario file, bytes that do not decode, a value out of range)
end as one line on standard error and exit status 2, never as a stack trace; a
stack trace means a bug in UMCI.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from umci import __version__
from umci.commands import certs as certs_cmd
from umci.commands import config as config_cmd
from umci.commands import console as console_cmd
from umci.commands import debt as debt_cmd
from umci.commands import frame as frame_cmd
from umci.commands import link as link_cmd
from umci.commands import modem_emu as modem_emu_cmd
from umci.commands import node as node_cmd
from umci.commands import pack as pack_cmd
from umci.commands import record as record_cmd
from umci.commands import replay as replay_cmd
from umci.commands import report as report_cmd
from umci.commands import router as router_cmd
from umci.commands import sim as sim_cmd
from umci.commands import simnet as simnet_cmd
from umci.commands import swarm as swarm_cmd
from umci.commands import vehicle_sim as vehicle_sim_cmd
from umci.errors import UmciError

#: Exit status of a run stopped by a user error.
EXIT_USAGE = 2

#: The command modules, in the order ``umci --help`` lists them.
_COMMANDS = (
    frame_cmd,
    config_cmd,
    debt_cmd,
    sim_cmd,
    node_cmd,
    swarm_cmd,
    router_cmd,
    certs_cmd,
    simnet_cmd,
    link_cmd,
    modem_emu_cmd,
    vehicle_sim_cmd,
    pack_cmd,
    console_cmd,
    record_cmd,
    replay_cmd,
    report_cmd,
)


def build_parser() -> argparse.ArgumentParser:
    """The whole argument parser, with one subparser per command module."""
    parser = argparse.ArgumentParser(
        prog="umci",
        description=(
            "UMCI: remote control of underwater robot teams over slow acoustic, RF and "
            "optical links, on Eclipse Zenoh."
        ),
        epilog="Run 'umci COMMAND --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"umci {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _COMMANDS:
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``umci`` with ``argv`` (default: the process arguments); return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.func(args)
    except UmciError as exc:
        print(f"umci {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # Output piped into a program that stopped reading (``| head``): not an error.
        return 0
    return status


if __name__ == "__main__":
    raise SystemExit(main())
