"""``umci router``, ``umci simnet`` and ``umci link``: the processes of the real-time runtime."""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from umci import config
from umci.console.address import DEFAULT_LISTEN
from umci.errors import UmciError
from umci.runtime.node_host import NodeOptions, serve_node, serve_on_loop
from umci.runtime.zsession import DEFAULT_ENDPOINT, ROUTER_ENDPOINT

log = logging.getLogger("umci")

#: How often ``umci simnet`` logs what it carried.
SIMNET_REPORT_S = 10.0
#: How often ``umci swarm`` looks for children that died: a relay's restart waits for it.
SUPERVISE_INTERVAL_S = 0.05
#: How often its live table is redrawn.
TABLE_INTERVAL_S = 0.5


def register(subparsers: Any) -> None:
    """Add ``umci router``, ``umci simnet``, ``umci link``, ``umci node`` and ``umci swarm``."""
    register_node(subparsers)
    register_swarm(subparsers)
    router = subparsers.add_parser(
        "router",
        help="run a Zenoh router (the meeting point of every UMCI process of a site)",
        description=(
            "Run a Zenoh session in router mode. Nodes, link plugins and the channel "
            "service connect to it; routers on other computers can connect to each other "
            "(--connect). Any zenohd does the same job. Stops on Ctrl-C or SIGTERM."
        ),
    )
    router.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {ROUTER_ENDPOINT})",
    )
    router.add_argument(
        "--connect", action="append", metavar="ENDPOINT", help="another router to join"
    )
    router.add_argument("--zenoh-config", type=Path, metavar="FILE", help="a Zenoh JSON5 file")
    router.set_defaults(func=run_router)

    simnet = subparsers.add_parser(
        "simnet",
        help="run the simulated media of a scenario in real time",
        description=(
            "The channel service: the simulator's channel models (airtime, modem delay "
            "and jitter, propagation, range, bit errors, collisions) on the wall clock. "
            "Simulated modems (umci link sim, umci modem-emu) transmit on "
            "umci/<swarm>/simnet/<link>/<node>/air and hear on .../heard; node positions "
            "come from <node>/nav/pose, else from the scenario; every event goes to "
            "simnet/events."
        ),
    )
    _scenario_argument(simnet)
    simnet.add_argument("--seed", type=int, default=1, help="random seed (1)")
    simnet.add_argument("--ber", type=float, help="bit error rate for every link")
    _session_arguments(simnet)
    simnet.set_defaults(func=run_simnet)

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
    _device_arguments(sim)
    sim.set_defaults(func=run_link_sim)
    register_serial(kinds, subparsers)


def _scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        metavar="SCENARIO",
        help="scenario file (default: the built-in TWINBOT one)",
    )


def _session_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh router to connect to (repeatable; default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--zenoh-config", type=Path, metavar="FILE", help="a Zenoh JSON5 file")


def _device_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of every process that stands for one node's modem on one link."""
    _scenario_argument(parser)
    parser.add_argument("--node", required=True, help="the node whose modem this is")
    parser.add_argument("--link", required=True, help="the link (a scenario link the node is on)")
    _session_arguments(parser)


def _client(args: argparse.Namespace) -> Any:
    """The process's client session, to the router it was told of (or the default one)."""
    from umci.runtime.zsession import open_session

    return open_session(
        "client", connect=args.connect or [DEFAULT_ENDPOINT], config_file=args.zenoh_config
    )


def _run_device(
    args: argparse.Namespace,
    title: str,
    make: Callable[[Any, config.Scenario, config.Link], Any],
    where: str = "",
) -> Any:
    """Run a plugin or emulator of one node's modem until SIGINT or SIGTERM.

    ``make(session, scenario, link)`` builds it; it must have ``run(stop)``. Returns it,
    stopped, for a last word.
    """
    _logging()
    scenario = _scenario(args)
    link = _node_on_link(scenario, args.node, args.link)
    stop = _stop_on_signals()
    session = _client(args)
    try:
        device = make(session, scenario, link)
        print(f"{title}: {args.node} on {args.link}{where}", flush=True)
        device.run(stop)
    finally:
        session.close()
    return device


def _run_on_loop(
    session: Any, body: Callable[[asyncio.AbstractEventLoop, asyncio.Event], Any]
) -> None:
    """Run the coroutine ``body(loop, stop)`` on an asyncio loop; ``stop`` is set by SIGINT
    or SIGTERM; the session is closed at the end."""
    try:
        serve_on_loop(body, _stop_on_signals())
    finally:
        session.close()


def _scenario(args: argparse.Namespace) -> config.Scenario:
    return config.load_scenario(args.config) if args.config else config.load_default()


def _stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def _logging(threads: bool = False) -> None:
    """Log lines with their time and logger; ``threads``: and the thread, the member of a
    pack (``umci pack``) that logs."""
    where = "%(threadName)s %(name)s" if threads else "%(name)s"
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {where}: %(message)s")


def run_router(args: argparse.Namespace) -> int:
    """Run the router until stopped."""
    from umci.runtime.swarm import ROUTER_READY
    from umci.runtime.zsession import open_session

    _logging()
    listen = args.listen or [ROUTER_ENDPOINT]
    stop = _stop_on_signals()
    session = open_session(
        "router", listen=listen, connect=args.connect, config_file=args.zenoh_config
    )
    log.info("router listening on %s", ", ".join(listen))
    print(f"{ROUTER_READY} {', '.join(listen)}", flush=True)  # what umci swarm waits for
    try:
        stop.wait()
    finally:
        session.close()
    log.info("router stopped")
    return 0


def run_simnet(args: argparse.Namespace) -> int:
    """Run the channel service until stopped."""
    from umci.runtime.channel_service import ChannelService

    _logging()
    scenario = _scenario(args)
    session = _client(args)

    async def serve(loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        service = ChannelService(scenario, session, loop, seed=args.seed, ber=args.ber)
        links = ", ".join(service.channels)
        print(f"umci simnet: {scenario.swarm}: simulating {links}", flush=True)
        try:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(stop.wait(), SIMNET_REPORT_S)
                except TimeoutError:
                    _log_traffic(service.stats())
        finally:
            service.close()

    _run_on_loop(session, serve)
    return 0


def _log_traffic(stats: dict[str, Any]) -> None:
    busy = {k: v for k, v in stats.items() if v["sent"]}
    for key, entry in busy.items():
        lost = {cause: n for cause, n in entry["lost"].items() if n}
        log.info(
            "%s: %d sent, %d received, lost %s", key, entry["sent"], entry["received"], lost or 0
        )


def run_link_sim(args: argparse.Namespace) -> int:
    """Run a simulated modem until stopped."""
    from umci.links.sim import SimLink

    plugin = _run_device(
        args,
        "umci link sim",
        lambda session, scenario, link: SimLink(
            session, scenario.swarm, args.node, link.name, scenario.modem_of(link.name)
        ),
    )
    print(f"umci link sim: stopped ({plugin.state()})", file=sys.stderr)
    return 0


def register_node(subparsers: Any) -> None:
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
    _scenario_argument(node)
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
    _session_arguments(node)
    node.set_defaults(func=run_node)


def wait_for_coder_argument(parser: argparse.ArgumentParser) -> None:
    """``--wait-for-coder``, for the nodes of ``umci swarm`` (which compiles the coder)."""
    parser.add_argument(
        "--wait-for-coder",
        action="store_true",
        help="never compile the image coder's kernels: on a cold cache, send statuses "
        "without images until another process (umci swarm's warm-up) has compiled them",
    )


def run_node(args: argparse.Namespace) -> int:
    """Run one node until stopped."""
    _logging()
    scenario = _scenario(args)
    spec = scenario.node(args.name)
    session = _client(args)
    options = NodeOptions(
        args.seed,
        args.builtin_vehicle,
        args.state_dir or _state_dir(),
        compile_coder=not args.wait_for_coder,
    )
    try:
        serve_node(scenario, spec.name, session, _stop_on_signals(), options)
    finally:
        session.close()
    return 0


def _state_dir() -> Path:
    """Where nodes keep what must outlive a restart, by the XDG convention."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "umci"


def register_swarm(subparsers: Any) -> None:
    """Add ``umci swarm``."""
    swarm = subparsers.add_parser(
        "swarm",
        help="run a whole scenario as real processes: router, channel, plugins, nodes",
        description=(
            "Start a Zenoh router, the channel service, a simulated modem per node and "
            "link, and every node, as child processes on this computer; restart any that "
            "dies; show a live table of the ROVs (statuses, positions, images) on stderr; "
            "at the end (--duration, Ctrl-C or SIGTERM) stop them all and print a report "
            "(the JSON schema of umci sim with --json, with each ROV's first_status_s and "
            "first_image_s: seconds from the command). Each child's output goes to a log "
            "file (--logs). A child compiles the image coder's kernels once (a fresh install: "
            "about 15 s, said on stderr; later runs load them in under a second); the nodes "
            "never compile them, they send statuses meanwhile and images once it is done. "
            "With no scenario, the built-in TWINBOT."
        ),
    )
    swarm.add_argument("scenario", metavar="SCENARIO", nargs="?", type=Path, help="scenario file")
    swarm.add_argument("--duration", type=float, help="seconds to run (default: until stopped)")
    swarm.add_argument("--json", action="store_true", help="print the report as one JSON object")
    swarm.add_argument(
        "--listen",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help=f"where the router listens (default {DEFAULT_ENDPOINT})",
    )
    swarm.add_argument("--logs", type=Path, metavar="DIR", help="where the children's logs go")
    swarm.add_argument(
        "--modems",
        choices=["sim", "emulated"],
        default="sim",
        help="sim: simulated modems (umci link sim); emulated: the real serial plugins "
        "(s100 for RF, s2cr for acoustic links) on emulated modems on ptys",
    )
    swarm.add_argument(
        "--pack",
        action="store_true",
        help="simulation on one computer: run every simulated modem in one process, every "
        "simulated vehicle in one and the nodes in a few (--pack-processes) with umci pack, "
        "rather than a process each; a large fleet then fits a laptop's memory",
    )
    swarm.add_argument(
        "--pack-processes",
        type=int,
        metavar="N",
        help="with --pack, how many processes the nodes are dealt into (default: one per core)",
    )
    swarm.add_argument(
        "--console",
        default=DEFAULT_LISTEN,
        metavar="HOST:PORT",
        help="where the operator console (umci console) listens; its URL is printed at "
        f"start (default {DEFAULT_LISTEN}: this computer only)",
    )
    swarm.add_argument(
        "--no-console", action="store_true", help="do not start the operator console"
    )
    swarm.add_argument(
        "--record",
        type=Path,
        metavar="FILE.mcap",
        help="record every sample of the swarm's keys into this MCAP file (umci record)",
    )
    swarm.set_defaults(func=run_swarm)


def run_swarm(args: argparse.Namespace) -> int:
    """Run the swarm until the duration ends or a signal stops it."""
    import json
    import tempfile
    import time

    from umci.runtime.swarm import Swarm, process_started

    command_started = process_started()
    if args.pack_processes is not None and (not args.pack or args.pack_processes < 1):
        raise UmciError(f"--pack-processes {args.pack_processes}: expected 1 or more, with --pack")
    packs = (args.pack_processes or os.cpu_count() or 1) if args.pack else 0
    logs = args.logs or Path(tempfile.mkdtemp(prefix="umci-swarm-"))
    logs.mkdir(parents=True, exist_ok=True)
    path = args.scenario
    if path is None:  # the children read a file: give them the embedded one's text
        path = logs / "scenario.yaml"
        path.write_text(config.packaged_text())
    scenario = config.load_scenario(path)
    for warning in config.scenario_warnings(scenario):  # what umci config check says
        print(f"{path}: warning: {warning}", file=sys.stderr)
    if args.record is not None and args.record.suffix != ".mcap":
        raise UmciError(f"--record {args.record}: an MCAP file's name ends in .mcap")
    console = None if args.no_console else _console_url(args.console)
    stop = _stop_on_signals()
    swarm = Swarm(
        scenario,
        path,
        args.listen,
        logs,
        emulated=args.modems == "emulated",
        pack=packs,
        command_started=command_started,
        console=console,
        record=args.record,
    )

    def say(line: str) -> None:
        print(f"umci swarm: {line}", file=sys.stderr, flush=True)

    try:
        swarm.start(say)  # a router that cannot listen raises, one line, before the others
        say(
            f"{scenario.swarm}, {len(swarm.children)} processes, router on {args.listen}, "
            f"logs in {logs}"
        )
        if console is not None:
            say(f"operator console: {console.url}")
        deadline = None if args.duration is None else time.monotonic() + args.duration
        with _live_table(swarm) as refresh:
            shown = 0.0
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                for note in swarm.supervise():
                    say(note)
                if time.monotonic() - shown >= TABLE_INTERVAL_S:
                    refresh()
                    shown = time.monotonic()
                stop.wait(SUPERVISE_INTERVAL_S)
    finally:
        swarm.stop()
    report = swarm.report()
    print(json.dumps(report) if args.json else _swarm_summary(report), flush=True)
    return 0


def _console_url(listen: str) -> Any:
    """The console the swarm starts, checked before anything starts: a port already in
    use would otherwise show only in the console's log."""
    import socket

    from umci.console.address import ConsoleAddress, parse_listen

    try:
        host, port = parse_listen(listen)
    except ValueError as exc:
        raise UmciError(str(exc).replace("--listen", "--console")) from None
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise UmciError(
                f"the console cannot listen on {listen}: {exc.strerror or exc}; "
                "choose another with --console HOST:PORT, or --no-console"
            ) from None
    return ConsoleAddress.for_listen(host, port)


def _live_table(swarm: Any) -> Any:
    """A context giving a refresh function: a rich live table on a terminal, else a
    plain line every 10 s."""
    import contextlib
    import time

    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    console = Console(stderr=True)

    def table() -> Table:
        t = Table(title=f"umci swarm: {swarm.scenario.swarm}")
        for column in ("ROV", "hops", "statuses", "last status", "position (N, E, D)", "images"):
            t.add_column(column)
        for row in swarm.rows():
            age = "-" if row["last_status_s"] is None else f"{row['last_status_s']:g} s ago"
            pos = (
                "-"
                if row["position"] is None
                else "{:.1f}, {:.1f}, {:.1f}".format(*row["position"])
            )
            t.add_row(
                row["rov"], str(row["hops"]), str(row["statuses"]), age, pos, str(row["images"])
            )
        return t

    if console.is_terminal:

        @contextlib.contextmanager
        def live() -> Any:
            with Live(table(), console=console, refresh_per_second=2) as display:
                yield lambda: display.update(table())

        return live()
    last = [0.0]

    def plain() -> None:
        if time.monotonic() - last[0] >= 10:
            last[0] = time.monotonic()
            rows = ", ".join(
                f"{r['rov']} {r['statuses']} st/{r['images']} img" for r in swarm.rows()
            )
            print(f"umci swarm: {rows}", file=sys.stderr, flush=True)

    return contextlib.nullcontext(plain)


def _swarm_summary(report: dict[str, Any]) -> str:
    lines = [f"{report['scenario']}: {report['wall_seconds']:g} s in real time"]
    for name, rov in report["rovs"].items():
        first = rov.get("first_status_s")
        lines.append(
            f"  {name} ({rov['hops']} hops): status every {rov['status_interval_s_mean']:g} s "
            f"(max {rov['status_interval_s_max']:g}, first after "
            f"{'-' if first is None else f'{first:g} s'}), {rov['images_delivered']} images "
            f"({rov['image_goodput_bps']:g} bit/s)"
        )
    lines.append(
        f"  children: {report['children_rss_mb']:g} MB resident at the peak, "
        f"{report['cpu_fraction']:.0%} of the cores"
    )
    if report["restarts"]:
        lines.append(f"  restarts: {report['restarts']}")
    return "\n".join(lines)


def register_serial(link_kinds: Any, subparsers: Any) -> None:
    """Add ``umci link s100`` and ``umci modem-emu s100``."""
    s100 = link_kinds.add_parser(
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
    _device_arguments(s100)
    s100.add_argument("--port", required=True, help="serial device or pyserial URL")
    s100.add_argument("--baud", type=int, default=9600, help="serial speed (9600)")
    s100.add_argument("--rtscts", action="store_true", help="hardware flow control: no pacing")
    s100.set_defaults(func=run_link_s100)

    s2cr = link_kinds.add_parser(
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
    _device_arguments(s2cr)
    s2cr.add_argument("--port", required=True, help="serial device or pyserial URL")
    s2cr.add_argument("--baud", type=int, default=19200, help="serial speed (19200)")
    s2cr.set_defaults(func=run_link_s2cr)

    emu = subparsers.add_parser(
        "modem-emu",
        help="emulate a modem on a pseudo-terminal, over the channel service",
        description="Emulate a modem's serial side on a pty, carrying traffic through umci simnet.",
    )
    kinds = emu.add_subparsers(dest="kind", metavar="KIND", required=True)
    emu_s100 = kinds.add_parser(
        "s100",
        help="an S100: packets end with CR LF, notifications in the stream",
        description=(
            "Open a pty and link --pty PATH to it; what a host writes there, cut at CR LF, "
            "goes on the simulated water as the node's modem; what the channel service "
            "delivers comes back with CR LF. Writes a +++S100 READY notification first."
        ),
    )
    _device_arguments(emu_s100)
    emu_s100.add_argument("--pty", required=True, type=Path, help="path to link to the pty")
    emu_s100.set_defaults(func=run_emu_s100)
    emu_s2cr = kinds.add_parser(
        "s2cr",
        help="an S2CR in AT command mode: SENDIM/SEND, RECVIM/RECV, DELIVEREDIM/FAILEDIM",
        description=(
            "Open a pty and link --pty PATH to it; answer the S2CR's AT commands there "
            "(AT*SENDIM, AT*SEND, AT!AL) and carry the messages through umci simnet, "
            "acknowledging instant messages over the simulated water."
        ),
    )
    _device_arguments(emu_s2cr)
    emu_s2cr.add_argument("--pty", required=True, type=Path, help="path to link to the pty")
    emu_s2cr.set_defaults(func=run_emu_s2cr)


def _node_on_link(scenario: config.Scenario, node: str, link_name: str) -> config.Link:
    from umci.errors import ConfigError

    scenario.node(node)
    link = scenario.link(link_name)
    if node not in link.nodes:
        raise ConfigError(f"node {node!r} is not on link {link_name!r} ({', '.join(link.nodes)})")
    return link


def run_link_s100(args: argparse.Namespace) -> int:
    """Run an S100 plugin until stopped."""
    from umci.links.s100 import S100Link

    def make(session: Any, scenario: config.Scenario, link: config.Link) -> S100Link:
        model = scenario.modem_of(link.name)
        return S100Link(session, scenario.swarm, args.node, link.name, args.port,
                        baud=args.baud, air_bps=model.bit_rate_bps,
                        fifo_bytes=model.tx_fifo_bytes, rtscts=args.rtscts)  # fmt: skip

    _run_device(args, "umci link s100", make, f" through {args.port}")
    return 0


def run_emu_s100(args: argparse.Namespace) -> int:
    """Run an S100 emulator until stopped."""
    from umci.links.emulator import S100Emulator
    from umci.runtime.untrusted import max_transmission_bytes

    def make(session: Any, scenario: config.Scenario, link: config.Link) -> S100Emulator:
        most = max_transmission_bytes(scenario.modem_of(link.name))
        return S100Emulator(session, scenario.swarm, args.node, link.name, args.pty, most)

    _run_device(args, "umci modem-emu s100", make, f" at {args.pty}")
    return 0


def run_link_s2cr(args: argparse.Namespace) -> int:
    """Run an S2CR plugin until stopped."""
    from umci.links.s2cr import S2crLink

    _run_device(
        args,
        "umci link s2cr",
        lambda session, scenario, link: S2crLink(
            session, scenario, args.node, link.name, args.port, baud=args.baud
        ),
        f" through {args.port}",
    )
    return 0


def run_emu_s2cr(args: argparse.Namespace) -> int:
    """Run an S2CR emulator until stopped."""
    from umci.links.emulator import S2crEmulator
    from umci.links.s2cr import modem_address
    from umci.runtime.untrusted import max_transmission_bytes

    def make(session: Any, scenario: config.Scenario, link: config.Link) -> S2crEmulator:
        return S2crEmulator(
            session, scenario.swarm, args.node, link.name, args.pty,
            max_transmission_bytes(scenario.modem_of(link.name)),
            address=modem_address(scenario.node(args.node).address),
            bit_rate_bps=scenario.modem_of(link.name).bit_rate_bps,
        )  # fmt: skip

    _run_device(args, "umci modem-emu s2cr", make, f" at {args.pty}")
    return 0
