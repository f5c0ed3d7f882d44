"""``umci link sim|s100|s2cr``: a link plugin, one node's modem between its GPLI keys and
the device (the channel service, or a modem on a serial port)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from umci import config
from umci.commands.common import device_arguments, run_device

if TYPE_CHECKING:
    from umci.links.attachment import Attachment


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci link`` and its kinds."""
    link = subparsers.add_parser(
        "link",
        help="run a link plugin: one modem between a node's GPLI keys and the device",
        description="Run the plugin that owns one node's modem on one link.",
    )
    kinds = link.add_subparsers(dest="kind", metavar="KIND", required=True)
    sim = kinds.add_parser(
        "sim",
        help="a simulated modem, through the channel service (umci simnet)",
        description=(
            "Relay the node's umci/<swarm>/<node>/gpli/<link>/tx frames to the channel "
            "service and what the service delivers back to .../rx; publish the state "
            "(whether the channel service is up, counters) on .../state."
        ),
    )
    device_arguments(sim)
    sim.set_defaults(func=run_sim)

    s100 = kinds.add_parser(
        "s100",
        help="a WFS Seatooth S100 RF modem on a serial port",
        description=(
            "Own an S100 on a serial port (a device, or a pyserial URL such as "
            "socket://host:port): write the node's frames with the CR LF the modem "
            "needs, in 40-byte chunks paced at the air rate (unless --rtscts); read the "
            "port through the notification filter and the deframer; publish the frames "
            "on .../rx and the state on .../state; reopen the port when it fails."
        ),
    )
    device_arguments(s100)
    s100.add_argument("--port", required=True, help="serial device or pyserial URL")
    s100.add_argument("--baud", type=int, default=9600, help="serial speed (9600)")
    s100.add_argument("--rtscts", action="store_true", help="hardware flow control: no pacing")
    s100.set_defaults(func=run_s100)

    s2cr = kinds.add_parser(
        "s2cr",
        help="an EvoLogics S2CR acoustic modem on a serial port (AT command mode)",
        description=(
            "Own an S2CR on a serial port (or a pyserial URL such as socket://host:port "
            "for the modem's TCP interface): send each frame to the next hop's modem as an "
            "instant message (up to 64 bytes, acknowledged) or burst data, wait for OK, "
            "retry BUSY, drop on ERROR; publish RECVIM/RECV payloads on .../rx and the "
            "counters (delivered, failed, busy, errors) on .../state. Modem addresses are "
            "UMCI addresses + 1."
        ),
    )
    device_arguments(s2cr)
    s2cr.add_argument("--port", required=True, help="serial device or pyserial URL")
    s2cr.add_argument("--baud", type=int, default=19200, help="serial speed (19200)")
    s2cr.set_defaults(func=run_s2cr)


def run_sim(args: argparse.Namespace) -> int:
    """Run a simulated modem until stopped."""
    from umci.links.sim import SimLink

    plugin = run_device(
        args,
        "umci link sim",
        lambda at, scenario: SimLink(at, scenario.modem_of(at.link)),
    )
    print(f"umci link sim: stopped ({plugin.state()})", file=sys.stderr)
    return 0


def run_s100(args: argparse.Namespace) -> int:
    """Run an S100 plugin until stopped."""
    from umci.links.s100 import S100Link

    def make(at: Attachment, scenario: config.Scenario) -> S100Link:
        model = scenario.modem_of(at.link).link_model()
        return S100Link(at, args.port, model=model, baud=args.baud, rtscts=args.rtscts)

    run_device(args, "umci link s100", make, f" through {args.port}")
    return 0


def run_s2cr(args: argparse.Namespace) -> int:
    """Run an S2CR plugin until stopped."""
    from umci.links.s2cr import S2crLink

    run_device(
        args,
        "umci link s2cr",
        lambda at, scenario: S2crLink(at, scenario, args.port, baud=args.baud),
        f" through {args.port}",
    )
    return 0
