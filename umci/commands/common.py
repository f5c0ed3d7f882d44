"""What the commands of the real-time runtime share: their common arguments, their Zenoh
client session, their scenario, their logging, their stop on a signal.

Every process of a site (``umci node``, ``umci link``, ``umci console``, ``umci pack`` ...)
takes the same ``--config`` and ``--connect`` arguments and stops the same way, so that a
line of ``umci swarm``'s that starts one reads like any other.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci import config
from umci.errors import ConfigError
from umci.runtime.zsession import DEFAULT_ENDPOINT

if TYPE_CHECKING:
    from umci.links.attachment import Attachment


def scenario_argument(parser: argparse.ArgumentParser) -> None:
    """``--config SCENARIO``: the scenario file, the built-in TWINBOT one by default."""
    parser.add_argument(
        "--config",
        type=Path,
        metavar="SCENARIO",
        help="scenario file (default: the built-in TWINBOT one)",
    )


def session_arguments(parser: argparse.ArgumentParser) -> None:
    """``--connect`` and ``--zenoh-config``: where the process's client session goes."""
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh router to connect to (repeatable; default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--zenoh-config", type=Path, metavar="FILE", help="a Zenoh JSON5 file")


def device_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of every process that stands for one node's modem on one link
    (``umci link``, ``umci modem-emu``)."""
    scenario_argument(parser)
    parser.add_argument("--node", required=True, help="the node whose modem this is")
    parser.add_argument("--link", required=True, help="the link (a scenario link the node is on)")
    session_arguments(parser)


def wait_for_coder_argument(parser: argparse.ArgumentParser) -> None:
    """``--wait-for-coder``, for the nodes of ``umci swarm`` (which compiles the coder)."""
    parser.add_argument(
        "--wait-for-coder",
        action="store_true",
        help="never compile the image coder's kernels: on a cold cache, send statuses "
        "without images until another process (umci swarm's warm-up) has compiled them",
    )


def client_session(args: argparse.Namespace) -> Any:
    """The process's client session, to the router it was told of (or the default one).

    Typed ``Any``: Zenoh's stubs leave the session's methods untyped."""
    from umci.runtime.zsession import open_session

    return open_session(
        "client", connect=args.connect or [DEFAULT_ENDPOINT], config_file=args.zenoh_config
    )


def scenario_from_args(args: argparse.Namespace) -> config.Scenario:
    """The scenario of ``--config``, else the built-in one."""
    return config.load_scenario(args.config) if args.config else config.load_default()


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def setup_logging(threads: bool = False) -> None:
    """Log lines with their time and logger; ``threads``: and the thread, the member of a
    pack (``umci pack``) that logs."""
    where = "%(threadName)s %(name)s" if threads else "%(name)s"
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {where}: %(message)s")


def default_state_dir() -> Path:
    """Where nodes keep what must outlive a restart, by the XDG convention."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "umci"


def node_on_link(scenario: config.Scenario, node: str, link_name: str) -> config.Link:
    """The scenario's link ``link_name``, checked to have ``node`` on it."""
    scenario.node(node)
    link = scenario.link(link_name)
    if node not in link.nodes:
        raise ConfigError(f"node {node!r} is not on link {link_name!r} ({', '.join(link.nodes)})")
    return link


def run_device(
    args: argparse.Namespace,
    title: str,
    make: Callable[[Attachment, config.Scenario], Any],
    where: str = "",
) -> Any:
    """Run a plugin or emulator of one node's modem (:func:`device_arguments`) until SIGINT
    or SIGTERM.

    ``make(at, scenario)`` builds it for ``at`` (the node on the link, on the session);
    it must have ``run(stop)``. Returns it, stopped, for a last word.
    """
    from umci.links.attachment import Attachment

    setup_logging()
    scenario = scenario_from_args(args)
    link = node_on_link(scenario, args.node, args.link)
    stop = stop_on_signals()
    session = client_session(args)
    try:
        device = make(Attachment(session, scenario.swarm, args.node, link.name), scenario)
        print(f"{title}: {args.node} on {args.link}{where}", flush=True)
        device.run(stop)
    finally:
        session.close()
    return device
