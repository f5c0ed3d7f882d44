"""``umci console``: the operator console in a browser (docs/console.md)."""

from __future__ import annotations

import argparse
import asyncio
import os
from typing import Any

from umci.commands.common import (
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
)
from umci.console.address import DEFAULT_LISTEN
from umci.errors import UmciError
from umci.runtime.node_host import announce, serve_on_loop
from umci.runtime.zsession import DEFAULT_ENDPOINT

#: The line ``umci console`` prints once it listens.
CONSOLE_READY = "umci console:"


def register(subparsers: Any) -> None:
    """Add ``umci console``."""
    console = subparsers.add_parser(
        "console",
        help="the operator console in a web browser: map, images, orders, teleop",
        description=(
            "Serve the operator console: every ROV of the swarm on a map with its link "
            "tree, a card per ROV with its status's age against its own pace, the selected "
            "ROV's image refining as it arrives (draw a rectangle on it for the region of "
            "interest), click-to-go, gamepad or keyboard teleop with a deadman, arm and "
            "mode with a confirmation, the orders, the alerts and the links. A Zenoh "
            "client of the site's router; every command goes through the operator agent's "
            "rov/<addr>/cmd queries. Every asset ships in the package: no internet needed. "
            "Stops on Ctrl-C or SIGTERM."
        ),
    )
    scenario_argument(console)
    console.add_argument(
        "--listen",
        default=DEFAULT_LISTEN,
        metavar="HOST:PORT",
        help=f"where browsers connect ({DEFAULT_LISTEN}: this computer only; any other "
        "address needs the access token printed at start)",
    )
    console.add_argument(
        "--swarm", help="the swarm to show (default: the scenario's; e.g. a replay's name)"
    )
    session_arguments(console)
    console.set_defaults(func=run_console)


def run_console(args: argparse.Namespace) -> int:
    """Serve the console until stopped."""
    from umci import keys
    from umci.console.address import TOKEN_ENV, ConsoleAddress, parse_listen
    from umci.console.fleet import Fleet
    from umci.console.server import Console, serve
    from umci.runtime.zsession import open_session

    setup_logging()
    scenario = scenario_from_args(args)
    try:
        host, port = parse_listen(args.listen)
        swarm = keys.check_name(args.swarm, "swarm") if args.swarm else scenario.swarm
    except ValueError as exc:
        raise UmciError(str(exc)) from None
    address = ConsoleAddress.for_listen(host, port, os.environ.get(TOKEN_ENV))
    console = Console(Fleet(scenario, swarm), address.token)
    connect = args.connect or [DEFAULT_ENDPOINT]

    def session() -> Any:
        return open_session("client", connect=connect, config_file=args.zenoh_config)

    def ready(url: str) -> None:
        announce(f"{CONSOLE_READY} {url} (swarm {swarm}, router {', '.join(connect)})")

    async def body(_loop: asyncio.AbstractEventLoop, done: asyncio.Event) -> None:
        await serve(console, address, session, done, ready)

    try:
        serve_on_loop(body, stop_on_signals())
    except OSError as exc:
        raise UmciError(str(exc)) from None
    return 0
