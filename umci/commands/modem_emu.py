"""``umci modem-emu s100|s2cr``: a modem's serial side emulated on a pseudo-terminal, its
traffic carried through the channel service (the hardware-in-the-loop swap)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from umci import config
from umci.commands.common import device_arguments, run_device

if TYPE_CHECKING:
    from umci.links.attachment import Attachment


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci modem-emu`` and its kinds."""
    emu = subparsers.add_parser(
        "modem-emu",
        help="emulate a modem on a pseudo-terminal, over the channel service",
        description="Emulate a modem's serial side on a pty, carrying traffic through umci simnet.",
    )
    kinds = emu.add_subparsers(dest="kind", metavar="KIND", required=True)
    s100 = kinds.add_parser(
        "s100",
        help="an S100: packets end with CR LF, notifications in the stream",
        description=(
            "Open a pty and link --pty PATH to it; what a host writes there, cut at CR LF, "
            "goes on the simulated water as the node's modem; what the channel service "
            "delivers comes back with CR LF. Writes a +++S100 READY notification first."
        ),
    )
    device_arguments(s100)
    s100.add_argument("--pty", required=True, type=Path, help="path to link to the pty")
    s100.set_defaults(func=run_s100)
    s2cr = kinds.add_parser(
        "s2cr",
        help="an S2CR in AT command mode: SENDIM/SEND, RECVIM/RECV, DELIVEREDIM/FAILEDIM",
        description=(
            "Open a pty and link --pty PATH to it; answer the S2CR's AT commands there "
            "(AT*SENDIM, AT*SEND, AT!AL) and carry the messages through umci simnet, "
            "acknowledging instant messages over the simulated water."
        ),
    )
    device_arguments(s2cr)
    s2cr.add_argument("--pty", required=True, type=Path, help="path to link to the pty")
    s2cr.set_defaults(func=run_s2cr)


def run_s100(args: argparse.Namespace) -> int:
    """Run an S100 emulator until stopped."""
    from umci.links.emulator import S100Emulator
    from umci.runtime.untrusted import max_transmission_bytes

    def make(at: Attachment, scenario: config.Scenario) -> S100Emulator:
        return S100Emulator(at, args.pty, max_transmission_bytes(scenario.modem_of(at.link)))

    run_device(args, "umci modem-emu s100", make, f" at {args.pty}")
    return 0


def run_s2cr(args: argparse.Namespace) -> int:
    """Run an S2CR emulator until stopped."""
    from umci.links.emulator import S2crEmulator
    from umci.links.s2cr import modem_address
    from umci.runtime.untrusted import max_transmission_bytes

    def make(at: Attachment, scenario: config.Scenario) -> S2crEmulator:
        model = scenario.modem_of(at.link)
        return S2crEmulator(
            at,
            args.pty,
            max_transmission_bytes(model),
            address=modem_address(scenario.node(at.node).address),
            model=model.link_model(),
        )

    run_device(args, "umci modem-emu s2cr", make, f" at {args.pty}")
    return 0
