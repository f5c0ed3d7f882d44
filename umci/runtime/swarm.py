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

A secured swarm (``site``, ``umci swarm --secure``) runs the same children, each with
the Zenoh file of its identity (:mod:`umci.site.swarm_site`): the router TLS only with
mutual TLS and access control, every child (and the swarm's own session, an observer)
a TLS client with its certificate.

Which children a scenario needs is :mod:`umci.runtime.children`; the warm-up child
:mod:`umci.runtime.coder_warm_up`; the questions to the operating system (process
groups, /proc, a free port) :mod:`umci.runtime.processes`. This module supervises
and watches.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from umci import keys
from umci.config import Scenario
from umci.errors import DecodeError, UmciError
from umci.runtime import messages
from umci.runtime.children import FIRST_BACKOFF_S, Child, SwarmOptions, swarm_children
from umci.runtime.coder_warm_up import WARM_UP_NICE, CoderWarmUp
from umci.runtime.processes import (
    KEEPER,
    check_endpoint_free,
    cpu_seconds,
    group_rss_mb,
    in_group,
    read_from,
    shorten,
)
from umci.runtime.untrusted import Refusals
from umci.runtime.zsession import open_session
from umci.simnet.report import StatusTimes, rov_section

if TYPE_CHECKING:  # umci.site loads cryptography: only a secured swarm needs it
    from umci.site.swarm_site import SwarmSite

#: A child that dies in its first minute is started again after FIRST_BACKOFF_S, then
#: twice that ... up to this; one that had run longer (a crash, not a crash loop) at once.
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

log = logging.getLogger(__name__)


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
        options: SwarmOptions | None = None,
        *,
        command_started: float | None = None,
        site: SwarmSite | None = None,
    ):
        """``options``: which children the swarm has (:class:`SwarmOptions`; default none
        of them).
        ``command_started``: when the user's command began (monotonic; default now),
        what the report's ``first_status_s`` and ``first_image_s`` count from.
        ``site``: a secured swarm's Zenoh files (``endpoint`` a ``tls/`` one); None: plain."""
        self.scenario = scenario
        self.endpoint = endpoint
        self.log_dir = log_dir
        self.site = site
        self.children = swarm_children(
            scenario, config_path, endpoint, log_dir, options or SwarmOptions()
        )
        if site is not None:
            for child in self.children:
                child.args += ["--zenoh-config", str(_zenoh_file(site, scenario, child))]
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
        #: The child warming DEBT's kernels up, and what it said.
        self.warm_up = CoderWarmUp(log_dir)
        #: The process groups the children were started in (a new one if the keeper died).
        self._groups: list[int] = []
        self.command_started = time.monotonic() if command_started is None else command_started
        self.started = time.monotonic()
        #: When the swarm stopped listening to the keys: the end of the report's run.
        self.stopped: float | None = None
        self.cpu_s = 0.0
        #: The peak of the children's total resident memory, sampled while supervising.
        self.children_rss_mb = 0.0
        self._rss_sampled = 0.0

    @property
    def warm_up_s(self) -> float | None:
        """How long the kernels' warm-up took (None: not done)."""
        return self.warm_up.seconds

    @property
    def compiled(self) -> bool:
        """Whether the warm-up compiled the kernels (a cold cache) rather than loaded them."""
        return self.warm_up.compiled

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
        # TLS is TCP underneath: the same port check holds.
        check_endpoint_free(self.endpoint.replace("tls/", "tcp/", 1))
        router, *others = self.children
        self.warm_up.begin(in_group(self._group(), os.getpid(), nice=WARM_UP_NICE))
        self.started = time.monotonic()
        self._start_router(router)
        threading.Thread(
            target=self.warm_up.follow, args=(say, lambda: self.stopped is not None), daemon=True
        ).start()
        for child in others:
            self._spawn(child)
        self.listen()

    def listen(self) -> None:
        """Subscribe to the ROVs' statuses and images and the plugins' states (what the
        live table and the report show)."""
        swarm = self.scenario.swarm
        watcher = None
        if self.site is not None:
            from umci.site.roles import Role

            watcher = self.site.client(Role.OBSERVER, "swarm")
        self._session = open_session(connect=[self.endpoint], config_file=watcher)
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
            said = read_from(router.log, offset)
            if ROUTER_READY in said:
                return
            if router.proc.poll() is not None:
                self._kill_group()
                last = said.strip().splitlines()[-1:] or ["(nothing in its log)"]
                raise UmciError(
                    f"the router exited ({router.proc.returncode}) instead of listening on "
                    f"{self.endpoint}: {shorten(last[0])}"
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
            preexec_fn=in_group(self._group(), os.getpid(), nice=child.nice),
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
        for proc in [self._keeper, self.warm_up.proc, *(c.proc for c in self.children)]:
            if proc is not None:
                proc.wait()
        self.warm_up.proc = None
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
                # Seconds from the user's command (compiling included) to the first.
                rovs[rov.name] = rov_section(
                    self.scenario.hops(rov.name),
                    seen.statuses.intervals(self.started, end),
                    seen.statuses.first - self.command_started if seen.statuses.count else None,
                    seen.images,
                    seen.image_bytes,
                    traffic,
                    undecodable=None,  # not on any key the swarm reads
                    first_image_s=(
                        None
                        if seen.first_image is None
                        else round(seen.first_image - self.command_started, 3)
                    ),
                )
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


def _zenoh_file(site: SwarmSite, scenario: Scenario, child: Child) -> Path:
    """The Zenoh file of ``child``'s identity, told from its command line (``umci
    <command> ... --node N`` or ``--name N``): what the router's ACL lets it do."""
    from umci.site.roles import Role

    command = child.args[3]  # after the interpreter, -m and umci
    if command == "router":
        return site.router
    args = child.args
    named = {flag: args[i + 1] for i, flag in enumerate(args[:-1]) if flag in ("--node", "--name")}
    if command in ("link", "modem-emu"):
        return site.client(Role.LINK, named["--node"])
    if command in ("node", "vehicle-sim"):
        name = named["--name"]
        operator = name == scenario.operator.name and command == "node"
        return site.client(Role.OPERATOR if operator else Role.NODE, name)
    fixed = {
        "simnet": (Role.CHANNEL, "channel"),
        "console": (Role.CONSOLE, "console"),
        "record": (Role.OBSERVER, "recorder"),
    }
    if command not in fixed:  # umci pack hosts several identities in one process
        raise UmciError(f"a secured swarm cannot run {child.name!r} (umci {command}); no --pack")
    return site.client(*fixed[command])
