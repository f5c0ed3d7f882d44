"""``umci node``: one operator or ROV agent (relays included) on Zenoh.

The node's body is :func:`umci.runtime.node_host.serve_node`, which ``umci pack`` runs too;
this module only parses its arguments and opens its session.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from umci.commands.common import (
    client_session,
    default_state_dir,
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
    wait_for_coder_argument,
)
from umci.runtime.node_host import NodeOptions, serve_node


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci node``."""
    node = subparsers.add_parser(
        "node",
        help="run one operator or ROV agent (relays included) on Zenoh",
        description=(
            "Run one node of the scenario: its protocol stack (routes, the TDMA of the "
            "links it masters, queues) on the wall clock, its links being the GPLI keys "
            "of its link plugins. The operator serves umci/<swarm>/rov/<addr>/status and "
            "/image and answers /cmd/<command> queries; a ROV runs its session, flies its "
            "vehicle over MAVLink (the scenario's vehicle.mavlink: ArduSub, or umci "
            "vehicle-sim) and captures its camera's images."
        ),
    )
    scenario_argument(node)
    node.add_argument("--name", required=True, help="the node to run (a scenario node name)")
    node.add_argument("--seed", type=int, default=1, help="random seed of the camera (1)")
    node.add_argument(
        "--builtin-vehicle",
        action="store_true",
        help="a ROV flies the simulator's built-in vehicle model instead of the scenario's "
        "MAVLink vehicle (no ArduSub or umci vehicle-sim needed)",
    )
    node.add_argument(
        "--state-dir",
        type=Path,
        default=None,
        help="where a ROV keeps its order sequence, so that a restarted node does not carry "
        "out an order twice (default: $XDG_STATE_HOME/umci or ~/.local/state/umci)",
    )
    wait_for_coder_argument(node)
    session_arguments(node)
    node.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run one node until stopped."""
    setup_logging()
    scenario = scenario_from_args(args)
    spec = scenario.node(args.name)
    session = client_session(args)
    options = NodeOptions(
        args.seed,
        args.builtin_vehicle,
        args.state_dir or default_state_dir(),
        compile_coder=not args.wait_for_coder,
    )
    try:
        serve_node(scenario, spec.name, session, stop_on_signals(), options)
    finally:
        session.close()
    return 0
