"""``umci swarm``: a whole scenario as real processes on one computer, supervised.

It starts a Zenoh router, the channel service, one ``umci link sim`` per node and
link (or, with ``emulated``, the real serial plugin on an emulated modem: ``s100``
for RF links, ``s2cr`` for acoustic ones), one ``umci vehicle-sim`` per ROV whose
vehicle is simulated (it answers the MAVLink of the ROV's ``vehicle.mavlink`` and
publishes the true pose the channel service reads), and one ``umci node`` per
node; restarts any child that dies (with a growing delay, so a child that cannot
start does not spin); and watches the client keys from its own session: every
ROV's statuses and images, every link plugin's state. A live table shows them; at
the end (``--duration``, Ctrl-C or SIGTERM) every child is stopped, none is left
behind, and the report is printed in the schema of ``umci sim`` (the fields real
time can fill, the links' figures from the channel service).

Children die with their supervisor, however it dies. They run in a process group of
their own, led by a *keeper*: a shell that waits on a pipe from the supervisor and,
when the pipe closes (the kernel closes it when the supervisor exits, even by
``kill -9``), kills the whole group, so a process a child started goes too. On Linux
each child also gets a parent-death signal (``PR_SET_PDEATHSIG``), so it is killed
the moment the supervisor goes, without waiting for the keeper. A normal stop kills
the group after the children's orderly SIGTERM. The group also keeps Ctrl-C at the
terminal to the supervisor, which then stops the children in order (the nodes
before the channel service and the router), rather than to every process at once.

First, a child of its own compiles DEBT's kernels (or, with numba's cache warm,
loads them in under a second), at a lower priority. The nodes start with the other
children and are told never to compile them (``--wait-for-coder``): on a fresh
install six nodes used to compile at once on the same cores (105 s before the first
status). Each node runs its stack and sends statuses at once, and loads the kernels,
then sends images, when the child is done (a cold compile takes longer than a
TWINBOT ROV's first status). The terminal says so and counts the kernels done.

The router starts first and alone: a swarm whose router cannot listen (the port of
another swarm) stops with one line before any other child could join that other
swarm under the same keys.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import logging
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from umci import keys
from umci.config import Medium, Scenario
from umci.console.address import TOKEN_ENV, ConsoleAddress
from umci.errors import DecodeError, UmciError
from umci.runtime import messages
from umci.runtime.untrusted import Refusals
from umci.runtime.zsession import open_session
from umci.simnet.report import StatusTimes

#: A child that dies in its first minute is started again after 0.2 s, then 0.4,
#: 0.8 ... up to 30 s; one that had run longer (a crash, not a crash loop) at once.
FIRST_BACKOFF_S = 0.2
MAX_BACKOFF_S = 30.0
#: A child that ran this long before dying starts its backoff afresh.
HEALTHY_S = 60.0
#: How long a child may take to stop after SIGTERM before it is killed.
STOP_TIMEOUT_S = 10.0
#: How long the report waits for the channel service's figures.
STATS_TIMEOUT_S = 5.0
#: How long the router may take to listen before the swarm gives up (it takes about
#: a second: the interpreter, then Zenoh).
ROUTER_START_TIMEOUT_S = 30.0
#: What ``umci router`` prints once it listens; the swarm waits for it in its log.
ROUTER_READY = "umci router: listening on"
#: How often the supervisor sums its children's memory for the report's peak.
RSS_SAMPLE_S = 1.0
#: The largest status, image or state sample the swarm reads: an image (the largest,
#: with its DEBT bytes and PNG) is tens of kilobytes; more is not one of the nodes'.
MAX_SAMPLE_BYTES = 1 << 20
#: The keeper (see the module's docstring): reads its standard input, the pipe from
#: the supervisor, until it closes, then kills its own process group.
KEEPER = ["/bin/sh", "-c", "read line; kill -s KILL 0"]
#: Linux's prctl option that asks for a signal when the parent thread exits.
PR_SET_PDEATHSIG = 1
#: The child that compiles (or loads) DEBT's kernels, started before any node; it says
#: what it does as JSON lines on stdout (:func:`umci.codecs.compiled.main`).
WARM_UP = [sys.executable, "-m", "umci.codecs.warm_up"]
#: How much lower the warm-up child's priority is than the nodes' (``nice``).
WARM_UP_NICE = 10
#: The console's niceness: a person's screen can wait a few milliseconds for a slot,
#: the nodes' TDMA slots and replies cannot (its imports at start competed with theirs).
CONSOLE_NICE = 5
#: How often the terminal hears how far a cold compile is.
PROGRESS_INTERVAL_S = 2.0

log = logging.getLogger(__name__)


@dataclass
class Child:
    """One supervised process."""

    name: str
    args: list[str]
    log: Path
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    backoff_s: float = FIRST_BACKOFF_S
    due: float = 0.0
    #: What it adds to this process's environment.
    env: dict[str, str] = field(default_factory=dict)
    #: How much lower its priority is than the swarm's.
    nice: int = 0


def _deal(names: list[str], hands: int) -> list[list[str]]:
    """``names`` dealt in turn into at most ``hands`` groups of about the same size."""
    hands = max(1, min(hands, len(names)))
    return [names[i::hands] for i in range(hands)]


@dataclass
class RovSeen:
    """What the swarm's own session saw of one ROV."""

    statuses: StatusTimes = field(default_factory=StatusTimes)
    #: Where its last status put it (north, east, down), when it said.
    position: tuple[float, float, float] | None = None
    images: int = 0
    image_bytes: int = 0
    #: When its first whole image came (monotonic), None before.
    first_image: float | None = None


class Swarm:
    """The processes of one scenario and what their keys say."""

    def __init__(
        self,
        scenario: Scenario,
        config_path: Path,
        endpoint: str,
        log_dir: Path,
        *,
        emulated: bool = False,
        pack: int = 0,
        command_started: float | None = None,
        console: ConsoleAddress | None = None,
        record: Path | None = None,
    ):
        """``pack``: run the simulated modems in one process (``umci pack``), the simulated
        vehicles in another and the nodes in ``pack`` (0: a process for each).
        ``command_started``: when the user's command began (monotonic; default now),
        what the report's ``first_status_s`` and ``first_image_s`` count from.
        ``console``: where the operator console (``umci console``) listens; None: none.
        ``record``: the MCAP file a recorder (``umci record``) writes everything to."""
        self.scenario = scenario
        self.endpoint = endpoint
        self.log_dir = log_dir
        umci = [sys.executable, "-m", "umci"]
        common = ["--config", str(config_path), "--connect", endpoint]
        self.children = [
            Child("router", [*umci, "router", "--listen", endpoint], log_dir / "router.log")
        ]
        if record is not None:  # right after the router: it hears the others start
            self.children.append(
                Child(
                    "recorder",
                    [*umci, "record", *common, "-o", str(record.resolve())],
                    log_dir / "recorder.log",
                )
            )
        self.children.append(Child("simnet", [*umci, "simnet", *common], log_dir / "simnet.log"))
        packed: dict[str, list[str]] = {"--link": [], "--vehicle": []}
        for link in scenario.links:
            device = _device(scenario, link.name) if emulated else "sim"
            for node in link.nodes:
                where = ["--node", node, "--link", link.name]
                if device == "sim" and pack:
                    packed["--link"].append(f"{link.name}/{node}")
                    continue
                if device != "sim":
                    pty = log_dir / f"pty-{link.name}-{node}"
                    self.children.append(
                        Child(
                            f"modem {link.name}/{node}",
                            [*umci, "modem-emu", device, *common, *where, "--pty", str(pty)],
                            log_dir / f"modem-{link.name}-{node}.log",
                        )
                    )
                    where += ["--port", str(pty)]
                self.children.append(
                    Child(
                        f"link {link.name}/{node}",
                        [*umci, "link", device, *common, *where],
                        log_dir / f"link-{link.name}-{node}.log",
                    )
                )
        for rov in scenario.rovs:
            if rov.vehicle is not None and rov.vehicle.simulated:
                if pack:
                    packed["--vehicle"].append(rov.name)
                    continue
                self.children.append(
                    Child(
                        f"vehicle {rov.name}",
                        [*umci, "vehicle-sim", *common, "--name", rov.name],
                        log_dir / f"vehicle-{rov.name}.log",
                    )
                )
        for option, kind in (("--link", "links"), ("--vehicle", "vehicles")):
            if packed[option]:
                members = [arg for item in packed[option] for arg in (option, item)]
                self.children.append(
                    Child(kind, [*umci, "pack", *common, *members], log_dir / f"{kind}.log")
                )
        # A restarted ROV node resumes its order sequence from the state directory; the
        # nodes never compile the image coder (the warm-up child does, see start).
        state = ["--state-dir", str(log_dir / "state"), "--wait-for-coder"]
        if pack:
            for i, names in enumerate(_deal([n.name for n in scenario.nodes], pack), 1):
                members = [arg for name in names for arg in ("--node", name)]
                self.children.append(
                    Child(
                        f"nodes {i}",
                        [*umci, "pack", *common, *members, *state],
                        log_dir / f"nodes-{i}.log",
                    )
                )
        else:
            for node in scenario.nodes:
                self.children.append(
                    Child(
                        f"node {node.name}",
                        [*umci, "node", *common, "--name", node.name, *state],
                        log_dir / f"node-{node.name}.log",
                    )
                )
        if console is not None:
            self.children.append(
                Child(
                    "console",
                    [*umci, "console", *common, "--listen", console.listen],
                    log_dir / "console.log",
                    env={TOKEN_ENV: console.token} if console.token else {},
                    nice=CONSOLE_NICE,
                )
            )
        self.rovs = {rov.address: RovSeen() for rov in scenario.rovs}
        self.plugins: dict[str, dict[str, Any]] = {}
        #: The plugins a state may come from: ``<link>/<node>`` of the scenario's links.
        self.plugin_names = {
            f"{link.name}/{node}" for link in scenario.links for node in link.nodes
        }
        self.channel: dict[str, Any] = {}
        self.refused = Refusals(log)
        self._lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._keeper: subprocess.Popen[bytes] | None = None
        #: The child warming DEBT's kernels up, while it runs, and what it says.
        self._warming: subprocess.Popen[bytes] | None = None
        self._warm_events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._warm_started = 0.0
        #: The process groups the children were started in (a new one if the keeper died).
        self._groups: list[int] = []
        self.command_started = time.monotonic() if command_started is None else command_started
        self.started = time.monotonic()
        #: How long the kernels' warm-up took, and whether it compiled (a cold cache).
        self.warm_up_s: float | None = None
        self.compiled = False
        #: When the swarm stopped listening to the keys: the end of the report's run.
        self.stopped: float | None = None
        self.cpu_s = 0.0
        #: The peak of the children's total resident memory, sampled while supervising.
        self.children_rss_mb = 0.0
        self._rss_sampled = 0.0

    # --- processes ---------------------------------------------------------------------

    def start(self, say: Callable[[str], None] = lambda line: None) -> None:
        """Start every child: DEBT's warm-up child and the router first, the router
        alone until it listens, then the others.

        The nodes are told to wait for the coder (``--wait-for-coder``), never to
        compile it: each runs its stack and sends statuses at once, and loads the
        kernels, then sends images, once the warm-up child has compiled or loaded them,
        which is followed in the background (``say`` hears its progress). Raises
        :class:`UmciError` (one line) when the router cannot listen, with no other child
        started and the router stopped.
        """
        self.log_dir.mkdir(parents=True, exist_ok=True)
        check_endpoint_free(self.endpoint)
        router, *others = self.children
        self._begin_warm_up()
        self.started = time.monotonic()
        self._start_router(router)
        threading.Thread(target=self._follow_warm_up, args=(say,), daemon=True).start()
        for child in others:
            self._spawn(child)
        self.listen()

    def _begin_warm_up(self) -> None:
        """Start the child that compiles (or loads) DEBT's kernels; its log: compile.log."""
        self.warm_up_s = None
        with (self.log_dir / "compile.log").open("ab") as out:
            self._warming = subprocess.Popen(
                WARM_UP,
                stdout=subprocess.PIPE,
                stderr=out,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
                # The nodes run while it compiles: their slots come first.
                preexec_fn=_in_group(self._group(), os.getpid(), nice=WARM_UP_NICE),
            )
        self._warm_started = time.monotonic()
        self._warm_events = queue.Queue()
        threading.Thread(
            target=_read_events, args=(self._warming, self._warm_events), daemon=True
        ).start()

    def _follow_warm_up(self, say: Callable[[str], None]) -> None:
        """Say what the warm-up child says until it ends, and how it went."""
        self._watch_warm_up(say)
        try:
            self._warm_up_done(say)
        except UmciError as exc:
            if self.stopped is None:  # not killed by the swarm's own stop
                say(f"{exc}: no node can send images")

    def _watch_warm_up(self, say: Callable[[str], None]) -> None:
        """Say what the warm-up child says (and how far a cold compile is) until it ends."""
        path = self.log_dir / "compile.log"
        # A cold compile's numba index files, when it began (wall clock), and how many
        # of them were last said to be written.
        indexes: list[str] | None = None
        since, shown = 0.0, -1
        while True:
            try:
                event = self._warm_events.get(timeout=PROGRESS_INTERVAL_S)
            except queue.Empty:
                event = {}
            if event is None:
                return
            phase = event.get("phase")
            if phase == "waiting":
                say(f"waiting for another process compiling the image coder (see {path})")
            elif phase == "compiling":
                indexes, since, shown = event.get("indexes", []), event.get("since", 0), 0
                say(
                    f"compiling the image coder, first run only: ~{event.get('estimate_s')} s "
                    f"({len(indexes)} kernels); the nodes run meanwhile and send "
                    "images once it is done"
                )
            elif phase == "done":
                self.compiled = bool(event.get("compiled"))
            if indexes is not None and phase != "done":
                done = _fresh(indexes, since)
                if done != shown:
                    shown = done
                    elapsed = time.monotonic() - self._warm_started
                    say(
                        f"compiling the image coder: {done}/{len(indexes)} kernels, {elapsed:.0f} s"
                    )

    def _warm_up_done(self, say: Callable[[str], None]) -> None:
        """The warm-up child has said all: reap it, say how it went, raise if it failed."""
        proc = self._warming
        if proc is None:
            return
        proc.wait()
        self._warming = None
        self.warm_up_s = time.monotonic() - self._warm_started
        if proc.returncode != 0:
            path = self.log_dir / "compile.log"
            last = _read_from(path, 0).strip().splitlines()[-1:] or ["(nothing in its log)"]
            raise UmciError(
                f"the image coder did not compile (exit {proc.returncode}): "
                f"{_shorten(last[0])}; see {path}"
            )
        if self.compiled:
            say(f"image coder compiled in {self.warm_up_s:.0f} s; the nodes load it now")

    def listen(self) -> None:
        """Subscribe to the ROVs' statuses and images and the plugins' states (what the
        live table and the report show)."""
        swarm = self.scenario.swarm
        self._session = open_session(connect=[self.endpoint])
        self._subscribers = [
            self._session.declare_subscriber(
                f"{keys.swarm_prefix(swarm)}/rov/*/status", self._on_status
            ),
            self._session.declare_subscriber(
                f"{keys.swarm_prefix(swarm)}/rov/*/image", self._on_image
            ),
            self._session.declare_subscriber(keys.gpli_all(swarm), self._on_gpli),
        ]

    def _start_router(self, router: Child) -> None:
        """Spawn the router and wait until its log says it listens; if it exits first
        (or never listens), stop it and raise with its last words."""
        offset = router.log.stat().st_size if router.log.exists() else 0
        self._spawn(router)
        assert router.proc is not None
        deadline = time.monotonic() + ROUTER_START_TIMEOUT_S
        while time.monotonic() < deadline:
            said = _read_from(router.log, offset)
            if ROUTER_READY in said:
                return
            if router.proc.poll() is not None:
                self._kill_group()
                last = said.strip().splitlines()[-1:] or ["(nothing in its log)"]
                raise UmciError(
                    f"the router exited ({router.proc.returncode}) instead of listening on "
                    f"{self.endpoint}: {_shorten(last[0])}"
                )
            time.sleep(0.05)
        self._kill_group()
        raise UmciError(
            f"the router did not listen on {self.endpoint} within "
            f"{ROUTER_START_TIMEOUT_S:g} s; see {router.log}"
        )

    def _spawn(self, child: Child) -> None:
        out = child.log.open("ab")
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **child.env}
        child.proc = subprocess.Popen(
            child.args,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            # Only setpgid and prctl run between fork and exec (glibc's malloc is
            # fork-safe, so the Zenoh threads of this process cannot deadlock them).
            preexec_fn=_in_group(self._group(), os.getpid(), nice=child.nice),
        )
        out.close()
        child.started = time.monotonic()

    def _group(self) -> int:
        """The children's process group: the keeper's, started on first use (or again,
        should it have died, in a new group)."""
        if self._keeper is None or self._keeper.poll() is not None:
            self._keeper = subprocess.Popen(
                KEEPER,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                preexec_fn=os.setpgrp,
            )
            self._groups.append(self._keeper.pid)
        return self._keeper.pid

    def _kill_group(self) -> None:
        """Kill what is left in the children's groups (what the children started too),
        the keeper with it, and reap the keeper and the children."""
        for group in self._groups:
            with contextlib.suppress(ProcessLookupError):  # every member is gone already
                os.killpg(group, signal.SIGKILL)
        for proc in [self._keeper, self._warming, *(c.proc for c in self.children)]:
            if proc is not None:
                proc.wait()
        self._warming = None
        if self._keeper is not None and self._keeper.stdin is not None:
            self._keeper.stdin.close()
        self._keeper = None
        self._groups = []

    def supervise(self) -> list[str]:
        """Restart the children that died; what happened, for the log. Also samples
        the children's memory (at most every :data:`RSS_SAMPLE_S`) for the report."""
        now = time.monotonic()
        if now - self._rss_sampled >= RSS_SAMPLE_S:
            self._rss_sampled = now
            self.children_rss_mb = max(self.children_rss_mb, group_rss_mb(self._groups))
        notes = []
        for child in self.children:
            proc = child.proc
            if proc is not None and proc.poll() is not None:
                if now - child.started > HEALTHY_S:
                    child.backoff_s = 0.0
                child.due = now + child.backoff_s
                notes.append(
                    f"{child.name} exited ({proc.returncode}); restarting in {child.backoff_s:g} s"
                )
                child.backoff_s = min(max(FIRST_BACKOFF_S, child.backoff_s * 2), MAX_BACKOFF_S)
                child.proc = None
            if child.proc is None and now >= child.due:
                child.restarts += 1
                self._spawn(child)
                notes.append(f"{child.name} restarted")
        return notes

    def stop(self) -> None:
        """Stop every child: SIGTERM, then SIGKILL for those still running, then the
        whole process group (whatever a child started, and the keeper)."""
        self.cpu_s = sum(cpu_seconds(c.proc.pid) for c in self.children if c.proc is not None)
        if self._session is not None:
            self.channel = self._channel_report(self._session)
            self._session.close()
            self._session = None
        if self.stopped is None:
            self.stopped = time.monotonic()
        running = [
            c.proc for c in reversed(self.children) if c.proc is not None and c.proc.poll() is None
        ]
        for proc in running:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for proc in running:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._kill_group()

    # --- what the keys say -------------------------------------------------------------

    def _on_status(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.addr not in self.rovs:
            return
        status = self._map(sample, "status")
        if status is None:
            return
        position = tuple(status.get(axis) for axis in ("x_m", "y_m", "z_m"))
        with self._lock:
            seen = self.rovs[parsed.addr]
            seen.statuses.add(time.monotonic())
            if all(messages.is_finite_number(v) for v in position):
                seen.position = position  # type: ignore[assignment]

    def _on_image(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.addr not in self.rovs:
            return
        image = self._map(sample, "image")
        if image is not None and image.get("complete") is True:
            data = image.get("debt")
            with self._lock:
                seen = self.rovs[parsed.addr]
                if seen.first_image is None:
                    seen.first_image = time.monotonic()
                seen.images += 1
                seen.image_bytes += len(data) if isinstance(data, bytes) else 0

    def _on_gpli(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.stream is not keys.GpliStream.STATE:
            return
        plugin = f"{parsed.link}/{parsed.node}"
        if plugin not in self.plugin_names:
            self.refused.refuse("state_unknown", "a state of no plugin of the scenario")
            return
        state = self._map(sample, "state")
        if state is not None:
            with self._lock:
                self.plugins[plugin] = state

    def _map(self, sample: zenoh.Sample, kind: str) -> dict[str, Any] | None:
        """A sample's msgpack map, or None (refused as ``<kind>_invalid``): anyone on the
        router can put on these keys, and a callback that raised would lose the rest of
        the sample's work while a garbage field would break the live table."""
        data = sample.payload.to_bytes()
        if len(data) > MAX_SAMPLE_BYTES:
            self.refused.refuse(f"{kind}_too_large", f"{len(data)} bytes")
            return None
        try:
            value = messages.unpack(data)
        except DecodeError as exc:
            self.refused.refuse(f"{kind}_invalid", str(exc))
            return None
        if not isinstance(value, dict):
            self.refused.refuse(f"{kind}_invalid", f"a {type(value).__name__}, not a map")
            return None
        return value

    def _channel_report(self, session: zenoh.Session) -> dict[str, Any]:
        """The channel service's traffic figures (empty when it does not answer)."""
        for reply in session.get(keys.simnet_stats(self.scenario.swarm), timeout=STATS_TIMEOUT_S):
            if reply.ok is not None:
                report: dict[str, Any] = messages.unpack(reply.ok.payload.to_bytes())
                return report
        return {}

    # --- reporting ---------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """One row per ROV for the live table."""
        now = time.monotonic()
        rows = []
        with self._lock:
            for rov in self.scenario.rovs:
                seen = self.rovs[rov.address]
                age = now - seen.statuses.last if seen.statuses.count else None
                rows.append(
                    {
                        "rov": rov.name,
                        "hops": self.scenario.hops(rov.name),
                        "statuses": seen.statuses.count,
                        "last_status_s": None if age is None else round(age, 1),
                        "position": seen.position,
                        "images": seen.images,
                    }
                )
        return rows

    def report(self) -> dict[str, Any]:
        """The run in the schema of ``umci sim``, for what real time can fill."""
        end = self.stopped if self.stopped is not None else time.monotonic()
        duration = end - self.started
        # Rates over the time traffic flowed (the children take a few seconds to start).
        traffic = self.channel.get("duration_s") or duration
        with self._lock:
            rovs = {}
            for rov in self.scenario.rovs:
                seen = self.rovs[rov.address]
                rovs[rov.name] = {
                    "hops": self.scenario.hops(rov.name),
                    **seen.statuses.intervals(self.started, end),
                    "image_goodput_bps": round(seen.image_bytes * 8 / traffic, 2),
                    "images_delivered": seen.images,
                    # Seconds from the user's command (compiling included) to the first.
                    "first_status_s": (
                        round(seen.statuses.first - self.command_started, 3)
                        if seen.statuses.count
                        else None
                    ),
                    "first_image_s": (
                        None
                        if seen.first_image is None
                        else round(seen.first_image - self.command_started, 3)
                    ),
                }
            plugins = dict(self.plugins)
        return {
            "scenario": self.scenario.swarm,
            "profile": "default",
            "sim_seconds": round(duration, 3),
            "wall_seconds": round(duration, 3),
            # The channel service's figures, over the time since the first transmission.
            "links": self.channel.get("links", {}),
            "traffic_seconds": round(traffic, 3),
            "rovs": rovs,
            "plugins": plugins,
            "restarts": {c.name: c.restarts for c in self.children if c.restarts},
            # CPU the children used, as a share of this computer's cores over the run.
            "cpu_fraction": round(self.cpu_s / (duration * (os.cpu_count() or 1)), 3),
            # The peak of the children's total resident memory (MB), every process of
            # their groups counted.
            "children_rss_mb": round(self.children_rss_mb, 1),
            # The kernels' warm-up (begun before any node): seconds, and whether it compiled.
            "codec_warm_up_s": None if self.warm_up_s is None else round(self.warm_up_s, 3),
            "codec_compiled": self.compiled,
        }


def _read_events(proc: subprocess.Popen[bytes], events: queue.Queue[dict[str, Any] | None]) -> None:
    """Put each JSON line of the warm-up child's stdout on ``events``, then None."""
    assert proc.stdout is not None
    with proc.stdout:
        for line in proc.stdout:
            with contextlib.suppress(ValueError):
                event = json.loads(line)
                if isinstance(event, dict):
                    events.put(event)
    events.put(None)


def _fresh(indexes: list[str], since: float) -> int:
    """How many of numba's index files were written since ``since`` (wall clock): the
    kernels compiled so far (numba writes a kernel's index once it is compiled)."""
    done = 0
    for index in indexes:
        with contextlib.suppress(OSError):
            done += os.stat(index).st_mtime >= since
    return done


def process_started() -> float:
    """When this process started, on the monotonic clock: what a user counts from
    (the interpreter's start and the imports included). Linux's /proc gives it in
    clock ticks since boot; elsewhere, now."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return time.monotonic()
    return time.monotonic() - max(0.0, age)


def _device(scenario: Scenario, link: str) -> str:
    """The plugin that drives a link's emulated modems: RF is an S100, acoustic an S2CR;
    optical links (no serial modem of their own here) stay simulated."""
    medium = scenario.modem_of(link).medium
    return {Medium.RF: "s100", Medium.ACOUSTIC: "s2cr"}.get(medium, "sim")


def _in_group(group: int, supervisor: int, nice: int = 0) -> Callable[[], None]:
    """What a child runs before its program: join ``group``, and on Linux ask to be
    killed when the supervisor goes; ``nice``: lower its priority by that much.

    The signal comes when the thread that started the child exits: the swarm starts
    and restarts its children from its main thread only. A supervisor that died
    before the request (a child's parent is then no longer ``supervisor``) means the
    child kills itself at once.
    """
    prctl = _prctl()

    def setup() -> None:
        os.setpgid(0, group)
        if nice:
            os.nice(nice)
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
            if os.getppid() != supervisor:
                os.kill(os.getpid(), signal.SIGKILL)

    return setup


def _prctl() -> Callable[[int, int], int] | None:
    """libc's prctl on Linux, looked up before a fork (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        function: Callable[[int, int], int] = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return function


#: A Zenoh TCP or UDP endpoint, ``tcp/HOST:PORT`` (an IPv6 host in brackets).
_ENDPOINT = re.compile(r"^(?P<proto>tcp|udp)/\[?(?P<host>[^\]]*?)\]?:(?P<port>\d{1,5})$")


def check_endpoint_free(endpoint: str) -> None:
    """Raise :class:`UmciError` if nothing can listen on ``endpoint`` (someone does).

    Binds a socket there for a moment, as a listener would (address reuse on, so the
    connections a previous run left in TIME_WAIT do not count). Endpoints of other
    kinds are left to the router, whose early exit :meth:`Swarm.start` reports.
    """
    match = _ENDPOINT.match(endpoint.split("#", 1)[0])
    if match is None:
        return
    kind = socket.SOCK_STREAM if match["proto"] == "tcp" else socket.SOCK_DGRAM
    try:
        family, _, _, _, address = socket.getaddrinfo(match["host"], int(match["port"]), type=kind)[
            0
        ]
        with socket.socket(family, kind) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind(address)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise UmciError(
                f"cannot start the router: {endpoint} is in use (another swarm or router "
                f"listens there); stop it or choose another --listen"
            ) from None
        raise UmciError(f"cannot start the router on {endpoint}: {exc.strerror or exc}") from None


def _read_from(path: Path, offset: int) -> str:
    try:
        with path.open("rb") as log:
            log.seek(offset)
            return log.read().decode("utf-8", errors="replace")
    except OSError:
        return ""


def _shorten(line: str, limit: int = 300) -> str:
    return line if len(line) <= limit else line[: limit - 3] + "..."


def group_rss_mb(groups: list[int]) -> float:
    """Resident memory of every process in the process ``groups`` (Linux /proc; 0
    elsewhere): the children and whatever they started (the operator's image worker)."""
    wanted = set(groups)
    page = os.sysconf("SC_PAGE_SIZE")
    total = 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            group = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[2])
            if group in wanted:
                total += int((entry / "statm").read_text().split()[1]) * page
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile, or not ours to read
    return total / 2**20


def cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of a running process (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
