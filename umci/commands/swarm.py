"""``umci swarm``: a whole scenario as supervised real processes on this computer, its
live table on stderr and its report at the end.

The processes themselves are :class:`umci.runtime.swarm.Swarm`'s; this module parses the
arguments, checks what would otherwise fail only in a child's log (the console's port),
and shows the ROVs while it runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci import config
from umci.commands.common import stop_on_signals
from umci.console.address import DEFAULT_LISTEN
from umci.errors import UmciError
from umci.runtime.zsession import DEFAULT_ENDPOINT, SECURE_ENDPOINT

if TYPE_CHECKING:
    from rich.table import Table

    from umci.console.address import ConsoleAddress
    from umci.runtime.swarm import Swarm

#: How often ``umci swarm`` looks for children that died: a relay's restart waits for it.
SUPERVISE_INTERVAL_S = 0.05
#: How often its live table is redrawn.
TABLE_INTERVAL_S = 0.5
#: How often a plain line stands for the table when stderr is not a terminal.
PLAIN_INTERVAL_S = 10.0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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
        metavar="ENDPOINT",
        help=f"where the router listens (default {DEFAULT_ENDPOINT}; with --secure "
        f"{SECURE_ENDPOINT})",
    )
    swarm.add_argument(
        "--secure",
        action="store_true",
        help="secure the run's Zenoh router as a site's should be: a fresh CA and a "
        "certificate per process in the logs' site/ directory, the router TLS only with "
        "mutual TLS and access control, every child a TLS client with its own certificate; "
        "and over the water, unless the scenario has a security: block of its own, every "
        "frame authenticated under a fresh key (docs/security.md); not with --pack",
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
    swarm.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the swarm until the duration ends or a signal stops it."""
    import json
    import tempfile
    import time

    from umci.runtime.children import SwarmOptions
    from umci.runtime.processes import process_started
    from umci.runtime.swarm import Swarm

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
    if args.secure and args.pack:
        raise UmciError("--secure with --pack: a packed process would hold several identities")
    listen = args.listen or (SECURE_ENDPOINT if args.secure else DEFAULT_ENDPOINT)
    site = None
    if args.secure:
        from umci.site.swarm_site import make_swarm_site

        site = make_swarm_site(scenario, logs / "site", listen)
        if scenario.security is None:  # and the water: every frame authenticated
            # The site's files are the run's: the last run's key goes with its CA.
            (site.directory / "frames.key").unlink(missing_ok=True)
            scenario = config.with_fresh_key(scenario, site.directory)
            path = site.directory / "scenario.yaml"  # what the children read
            path.write_text(config.dump_scenario(scenario))
    console = None if args.no_console else _console_url(args.console)
    stop = stop_on_signals()
    swarm = Swarm(
        scenario,
        path,
        listen,
        logs,
        SwarmOptions(
            emulated=args.modems == "emulated", pack=packs, console=console, record=args.record
        ),
        command_started=command_started,
        site=site,
    )

    def say(line: str) -> None:
        print(f"umci swarm: {line}", file=sys.stderr, flush=True)

    try:
        swarm.start(say)  # a router that cannot listen raises, one line, before the others
        say(
            f"{scenario.swarm}, {len(swarm.children)} processes, router on {listen}"
            f"{' (TLS, mutual TLS, access control)' if site else ''}, logs in {logs}"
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


def _console_url(listen: str) -> ConsoleAddress:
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


def _live_table(swarm: Swarm) -> contextlib.AbstractContextManager[Callable[[], None]]:
    """A context giving a refresh function: a rich live table on a terminal, else a
    plain line every :data:`PLAIN_INTERVAL_S`."""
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
        def live() -> Iterator[Callable[[], None]]:
            with Live(table(), console=console, refresh_per_second=2) as display:
                yield lambda: display.update(table())

        return live()
    last = [0.0]

    def plain() -> None:
        if time.monotonic() - last[0] >= PLAIN_INTERVAL_S:
            last[0] = time.monotonic()
            rows = ", ".join(
                f"{r['rov']} {r['statuses']} st/{r['images']} img" for r in swarm.rows()
            )
            print(f"umci swarm: {rows}", file=sys.stderr, flush=True)

    return contextlib.nullcontext(plain)


def _swarm_summary(report: dict[str, Any]) -> str:
    """The report in a few lines, for a reader rather than a program (``--json``)."""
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
