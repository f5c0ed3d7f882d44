"""``umci router``: a Zenoh router, the meeting point of every UMCI process of a site."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from umci.commands.common import setup_logging, stop_on_signals
from umci.runtime.zsession import ROUTER_ENDPOINT

log = logging.getLogger("umci")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci router``."""
    router = subparsers.add_parser(
        "router",
        help="run a Zenoh router (the meeting point of every UMCI process of a site)",
        description=(
            "Run a Zenoh session in router mode. Nodes, link plugins and the channel "
            "service connect to it; routers on other computers can connect to each other "
            "(--connect). Any zenohd does the same job. Stops on Ctrl-C or SIGTERM. "
            f"It listens on {ROUTER_ENDPOINT} (this computer only) unless --listen or the "
            "Zenoh file says otherwise. A router that other computers reach lets each of "
            "them command every ROV unless the site is secured: TLS with mutual TLS and "
            "access control (umci certs, deploy/zenoh/router-secure.json5, "
            "docs/security.md); one listening beyond loopback without them says so "
            "at start."
        ),
    )
    router.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {ROUTER_ENDPOINT}, or the Zenoh "
        "file's listen/endpoints)",
    )
    router.add_argument(
        "--connect", action="append", metavar="ENDPOINT", help="another router to join"
    )
    router.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="a Zenoh JSON5 file (a secured site's: umci certs zenoh writes it)",
    )
    router.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the router until stopped."""
    from umci.runtime.swarm import ROUTER_READY
    from umci.runtime.zsession import endpoints, exposure_warnings, open_configured, zenoh_config

    setup_logging()
    conf = zenoh_config(
        "router", listen=args.listen, connect=args.connect, config_file=args.zenoh_config
    )
    listen = endpoints(conf, "listen")
    for warning in exposure_warnings(conf):
        print(f"umci router: WARNING: {warning}", file=sys.stderr, flush=True)
    stop = stop_on_signals()
    # Any: Zenoh's stubs leave the session's methods untyped.
    session: Any = open_configured(conf, "router")
    log.info("router listening on %s", ", ".join(listen))
    print(f"{ROUTER_READY} {', '.join(listen)}", flush=True)  # what umci swarm waits for
    try:
        stop.wait()
    finally:
        session.close()
    log.info("router stopped")
    return 0
