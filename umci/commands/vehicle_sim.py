"""``umci vehicle-sim``: a simulated BlueROV that speaks MAVLink like ArduSub."""

from __future__ import annotations

import argparse
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import pydantic

from umci import config
from umci.commands.common import (
    client_session,
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
)
from umci.errors import UmciError
from umci.runtime.node_host import announce

#: Where ArduSub SITL behind MAVProxy, and QGroundControl, expect a vehicle.
DEFAULT_MAVLINK = "udpout:127.0.0.1:14550"
#: How often the true pose goes out on Zenoh (as the ROV agent's simulated vehicle does).
POSE_INTERVAL_S = 0.5


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci vehicle-sim``."""
    from umci.vehicle.params import DEFAULT_RATES, SPECS

    params = "; ".join(f"{s.name} ({s.default:g}): {s.doc}" for s in SPECS)
    rates = ", ".join(f"{name} {hz:g}" for name, hz in DEFAULT_RATES.items())
    parser = subparsers.add_parser(
        "vehicle-sim",
        help="a simulated BlueROV speaking MAVLink like ArduSub (for the ROV agent, MAVProxy)",
        description=(
            "Simulate a BlueROV (four axes: thrust limits, linear and quadratic drag, a "
            "little net buoyancy) behind an ArduSub-like MAVLink endpoint, in real time. "
            "It sends HEARTBEAT (MAV_TYPE_SUBMARINE, ArduPilot, the ArduSub mode as "
            "custom_mode, SAFETY_ARMED when armed) at 1 Hz and streams telemetry; it "
            "answers SET_MODE and MAV_CMD_DO_SET_MODE (STABILIZE 0, ACRO 1, ALT_HOLD 2, "
            "GUIDED 4, POSHOLD 16, MANUAL 19), MAV_CMD_COMPONENT_ARM_DISARM, "
            "REQUEST_DATA_STREAM, MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE "
            "(AUTOPILOT_VERSION, HEARTBEAT, the streams) and the parameter protocol, from a "
            "ground station of any system id (MAVSDK's 245, QGroundControl's 255); the GCS "
            "failsafe watches system SYSID_MYGCS once it has heard it. MANUAL_CONTROL flies "
            "it when armed in MANUAL, STABILIZE, ACRO, ALT_HOLD or POSHOLD, "
            "SET_POSITION_TARGET_LOCAL_NED in GUIDED. It starts disarmed in MANUAL. "
            "With --name it starts at that scenario node's pose and publishes its true "
            "pose on umci/<swarm>/<node>/nav/pose twice a second; without, it needs no "
            "Zenoh. Stops on Ctrl-C or SIGTERM."
        ),
        epilog=f"Parameters: {params}. Default stream rates (Hz): {rates}.",
    )
    parser.add_argument(
        "--mavlink",
        metavar="CONN",
        help=(
            "pymavlink connection string: udpout:HOST:PORT sends to a GCS or MAVProxy "
            "listening there, udpin:HOST:PORT listens and answers whoever writes first, "
            "tcpin:HOST:PORT listens for TCP, tcp:HOST:PORT connects (default: with --name, "
            "the other end of that node's vehicle.mavlink, e.g. udpin:127.0.0.1:14551 -> "
            f"udpout:127.0.0.1:14551; else {DEFAULT_MAVLINK})"
        ),
    )
    parser.add_argument(
        "--name", help="the scenario ROV this vehicle is: its start pose and Zenoh pose key"
    )
    scenario_argument(parser)
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter at start (repeatable), e.g. FS_PILOT_TIMEOUT=1",
    )
    parser.add_argument(
        "--rate",
        action="append",
        default=[],
        metavar="MESSAGE=HZ",
        help="a telemetry stream's rate (repeatable; 0 turns it off), e.g. ATTITUDE=20",
    )
    parser.add_argument(
        "--no-position",
        action="store_true",
        help="no position estimate (no DVL or GPS): no LOCAL_POSITION_NED, and GUIDED "
        "and POSHOLD are refused",
    )
    session_arguments(parser)
    parser.set_defaults(func=run_vehicle_sim)


def run_vehicle_sim(args: argparse.Namespace) -> int:
    """Run the simulated vehicle until stopped."""
    from umci.vehicle.params import DEFAULT_RATES, Params

    setup_logging()
    assignments = _assignments(args.param, "--param")
    Params(assignments)  # an unknown or out-of-range parameter is said before anything opens
    rates = _assignments(args.rate, "--rate")
    unknown = set(rates) - set(DEFAULT_RATES)
    if unknown:
        raise UmciError(f"--rate: no stream {', '.join(sorted(unknown))} "
                        f"(streams: {', '.join(DEFAULT_RATES)})")  # fmt: skip
    node, swarm = None, ""
    if args.name is not None:
        scenario = scenario_from_args(args)
        node, swarm = scenario.node(args.name), scenario.swarm
        if node.vehicle is None:
            raise UmciError(f"node {args.name!r} has no vehicle (it is the {node.role.value})")
    connection = _connection(args.mavlink, node)
    stop = stop_on_signals()
    session = None if node is None else client_session(args)
    try:
        options = VehicleOptions(assignments, rates, position_estimate=not args.no_position)
        serve_vehicle(connection, node, swarm, session, stop, options)
    finally:
        if session is not None:
            session.close()
    return 0


@dataclass(frozen=True)
class VehicleOptions:
    """What ``umci vehicle-sim`` takes beyond the vehicle and its connection."""

    params: dict[str, float] = field(default_factory=dict)
    rates: dict[str, float] = field(default_factory=dict)
    position_estimate: bool = True


def serve_vehicle(
    connection: str,
    node: config.Node | None,
    swarm: str,
    session: Any,
    stop: threading.Event,
    options: VehicleOptions,
) -> None:
    """Simulate ``node``'s vehicle (None: one at the origin) on ``connection`` in this thread
    until ``stop`` is set, its true pose on Zenoh when there is a ``session``: the body of
    ``umci vehicle-sim``, and of each vehicle of a pack."""
    from umci.models.vehicle import Vehicle
    from umci.stack.recovery import Position
    from umci.vehicle.ardusub import ArduSub
    from umci.vehicle.params import Params
    from umci.vehicle.sim import VehicleSim, open_link

    params = Params(options.params)
    pose = node.pose if node is not None else config.Pose()
    vehicle = Vehicle(Position(pose.north_m, pose.east_m, pose.down_m), pose.yaw_deg)
    link = open_link(connection, system=int(params["SYSID_THISMAV"]))
    try:
        autopilot = ArduSub(
            vehicle,
            time.monotonic(),
            params=params,
            rates=options.rates,
            position_estimate=options.position_estimate,
        )
        each_step = None
        where = "no Zenoh"
        if session is not None and node is not None:
            each_step, where = _pose_publisher(session, swarm, node.name)
        announce(f"umci vehicle-sim: MAVLink on {connection}, {where}")
        VehicleSim(link, autopilot, each_step=each_step).run(stop)
    finally:
        link.close()


def _assignments(items: list[str], option: str) -> dict[str, float]:
    """``NAME=NUMBER`` arguments as a mapping."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise UmciError(f"{option} {item!r}: expected NAME=NUMBER")
        out[name.strip().upper()] = number
    return out


def _connection(given: str | None, node: config.Node | None) -> str:
    """The connection string to open: checked as the scenario model checks one."""
    if given is None:
        if node is None or node.vehicle is None:
            return DEFAULT_MAVLINK
        given = other_end(node.vehicle.mavlink)
    try:
        config.Vehicle(mavlink=given)
    except pydantic.ValidationError as exc:
        message = str(exc.errors()[0]["msg"]).removeprefix("Value error, ")
        raise UmciError(f"--mavlink {given!r}: {message}") from None
    return given


def other_end(connection: str) -> str:
    """The connection string that meets ``connection``: a vehicle behind an agent that
    listens on udpin:127.0.0.1:14551 sends to udpout:127.0.0.1:14551, and so on."""
    kind, _, rest = connection.partition(":")
    host, _, port = rest.rpartition(":")
    if kind in ("udpin", "udp"):
        return f"udpout:{_reachable(host)}:{port}"
    if kind == "tcpin":
        return f"tcp:{_reachable(host)}:{port}"
    if kind == "udpout":
        return f"udpin:0.0.0.0:{port}"
    if kind == "tcp":
        return f"tcpin:0.0.0.0:{port}"
    raise UmciError(
        f"the node's vehicle is on {connection!r}, which a simulated vehicle cannot "
        "take the other end of: give --mavlink"
    )


def _reachable(host: str) -> str:
    """Where to reach a listener bound to ``host`` (the wildcard: this computer)."""
    return "127.0.0.1" if host in ("0.0.0.0", "") else host


def _pose_publisher(session: Any, swarm: str, node: str) -> tuple[Any, str]:
    """A step callback that puts the true pose on ``<node>/nav/pose`` twice a second."""
    import zenoh

    from umci import keys
    from umci.runtime import messages

    key = keys.nav_pose(swarm, node)
    publisher = session.declare_publisher(key, encoding=zenoh.Encoding(messages.MSGPACK))
    due = [0.0]

    def publish(vehicle: Any, now: float) -> None:
        if now >= due[0]:
            due[0] = now + POSE_INTERVAL_S
            publisher.put(messages.encode_pose(vehicle.position, vehicle.heading_deg))

    return publish, f"pose on {key}"
