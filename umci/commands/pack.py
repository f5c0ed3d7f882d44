"""``umci pack``: several simulated members of a swarm in one process.

``umci swarm`` runs a process per node, per node and link (its modem's plugin) and per
simulated vehicle: 51 for FLEET14, each with its own interpreter, Zenoh session and,
for the nodes, DEBT's compiled kernels and a camera's seabed, 5.8 GB in all. A pack
runs several of them as threads of one process on one Zenoh session, each member with
the very body of its own command (:func:`~umci.runtime.node_host.serve_node`, the
simulated modem's :meth:`~umci.links.sim.SimLink.run`,
:func:`~umci.commands.vehicle_sim.serve_vehicle`): the same keys, the same stacks, the
same code; what the members share is the interpreter, the libraries and the session.

It is for simulation on one computer only. A real deployment keeps a process per
computer, and the members of a pack fail together: a member that ends, by an error
or otherwise, stops the others and the pack exits (1 on an error), and ``umci swarm``
restarts it whole. The threads share Python's lock, which DEBT's kernels and most of
numpy's work release, so one ROV's image coding does not hold up another's slots.
"""

from __future__ import annotations

import argparse
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from umci import config
from umci.commands.common import (
    client_session,
    default_state_dir,
    node_on_link,
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
    wait_for_coder_argument,
)
from umci.errors import UmciError
from umci.runtime.node_host import NodeOptions, serve_node

log = logging.getLogger("umci.pack")

#: How long the members have to end once the pack stops (``umci swarm`` waits 10 s).
JOIN_TIMEOUT_S = 8.0


def register(subparsers: Any) -> None:
    """Add ``umci pack``."""
    pack = subparsers.add_parser(
        "pack",
        help="run several simulated nodes, modems and vehicles of a swarm in one process",
        description=(
            "Run members of a scenario as threads of one process on one Zenoh session, "
            "each with the code of its own command: --node as umci node, --link as umci "
            "link sim, --vehicle as umci vehicle-sim. What umci swarm --pack starts, to "
            "run a large fleet on one computer. Simulation only: a real deployment runs a "
            "process per computer. A member that fails stops the pack (exit 1)."
        ),
    )
    scenario_argument(pack)
    pack.add_argument(
        "--node", action="append", default=[], metavar="NAME", help="a node (repeatable)"
    )
    pack.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="LINK/NODE",
        help="a node's simulated modem on a link, e.g. rf1/iv1 (repeatable)",
    )
    pack.add_argument(
        "--vehicle",
        action="append",
        default=[],
        metavar="ROV",
        help="a ROV's simulated vehicle, on the other end of its vehicle.mavlink (repeatable)",
    )
    pack.add_argument("--seed", type=int, default=1, help="random seed of the cameras (1)")
    pack.add_argument(
        "--state-dir",
        type=Path,
        default=None,
        help="where the ROVs keep their order sequences (as umci node)",
    )
    wait_for_coder_argument(pack)
    session_arguments(pack)
    pack.set_defaults(func=run_pack)


@dataclass(frozen=True)
class Member:
    """One thread of the pack: its name (the thread's, in the log) and its body."""

    name: str
    serve: Callable[[Any, threading.Event], None]


def members(args: argparse.Namespace, scenario: config.Scenario) -> list[Member]:
    """The members asked for, each checked against the scenario before any starts."""
    from umci.commands.vehicle_sim import other_end

    found: list[Member] = []
    for item in args.link:
        link, sep, node = item.partition("/")
        if not sep:
            raise UmciError(f"--link {item!r}: expected LINK/NODE, e.g. rf1/iv1")
        node_on_link(scenario, node, link)
        body = partial(_modem, swarm=scenario.swarm, node=node, link=link,
                       modem=scenario.modem_of(link))  # fmt: skip
        found.append(Member(f"link {link}/{node}", body))
    for name in args.vehicle:
        rov = scenario.node(name)
        if rov.vehicle is None or not rov.vehicle.simulated:
            raise UmciError(f"--vehicle {name!r}: the scenario gives it no simulated vehicle")
        body = partial(_vehicle, connection=other_end(rov.vehicle.mavlink), rov=rov,
                       swarm=scenario.swarm)  # fmt: skip
        found.append(Member(f"vehicle {name}", body))
    options = NodeOptions(
        args.seed,
        state_dir=args.state_dir or default_state_dir(),
        compile_coder=not args.wait_for_coder,
    )
    for name in args.node:
        spec = scenario.node(name)
        body = partial(_node, scenario=scenario, name=spec.name, options=options)
        found.append(Member(f"node {spec.name}", body))
    names = [member.name for member in found]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise UmciError(f"umci pack: given twice: {', '.join(twice)}")
    if not found:
        raise UmciError("umci pack: nothing to run: give --node, --link or --vehicle")
    return found


def _modem(
    session: Any, stop: threading.Event, *, swarm: str, node: str, link: str,
    modem: config.ModemModel,
) -> None:  # fmt: skip
    from umci.links.attachment import Attachment
    from umci.links.sim import SimLink

    SimLink(Attachment(session, swarm, node, link), modem).run(stop)


def _vehicle(
    session: Any, stop: threading.Event, *, connection: str, rov: config.Node, swarm: str
) -> None:
    from umci.commands.vehicle_sim import VehicleOptions, serve_vehicle

    serve_vehicle(connection, rov, swarm, session, stop, VehicleOptions())


def _node(
    session: Any, stop: threading.Event, *, scenario: config.Scenario, name: str,
    options: NodeOptions,
) -> None:  # fmt: skip
    serve_node(scenario, name, session, stop, options)


def run_pack(args: argparse.Namespace) -> int:
    """Run the members until a signal, or one of them, stops the pack."""
    setup_logging(threads=True)
    scenario = scenario_from_args(args)
    pack = members(args, scenario)
    stop = stop_on_signals()
    session = client_session(args)
    failed: list[str] = []

    def run(member: Member) -> None:
        try:
            member.serve(session, stop)
        except Exception:
            log.exception("%s failed: the pack stops", member.name)
            failed.append(member.name)
        finally:
            stop.set()

    threads = [threading.Thread(target=run, args=(m,), name=m.name, daemon=True) for m in pack]
    log.info("%d members: %s", len(pack), ", ".join(m.name for m in pack))
    try:
        for thread in threads:
            thread.start()
        stop.wait()
        for thread in threads:
            thread.join(JOIN_TIMEOUT_S)
    finally:
        session.close()
    stuck = [thread.name for thread in threads if thread.is_alive()]
    if stuck:
        log.warning("members still running at exit: %s", ", ".join(stuck))
    if failed:
        log.error("stopped: %s failed", ", ".join(failed))
        return 1
    return 0
