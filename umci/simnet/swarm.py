"""A multi-hop scenario in virtual time: routing, relays and the TDMA of every link.

Every link of the scenario's tree is a :class:`~umci.simnet.channel.Channel` with one
master, its end nearer the operator (:mod:`umci.stack.mac`): the master polls its
slaves in turn, each poll carrying the next frame queued for that slave's subtree
(or nothing), each reply the slave's next frame toward the operator (or nothing),
and it waits for the reply, or for the longest a reply can take, before it sends
again. Frames wait in per-flow bounded queues (:mod:`umci.stack.gll`) and find
their way with static next-hop tables (:mod:`umci.stack.routing`). A relay is a
slave on its upstream link and the master of its downstream ones.

The operator runs one RCP session per ROV, self-clocked end to end: its next PDU
for a ROV goes out when that ROV's reply arrives, or when a reply is overdue (the
status interval to expect, :meth:`SwarmWorld.typical_interval_s`, with a margin), so a
ROV three hops away is polled less often and never starved. ROVs are the same
:class:`~umci.simnet.rov.SimRov` objects as in the one-link world.
"""

from __future__ import annotations

import random
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from umci.config import Link, ModemModel, Node, Scenario
from umci.errors import ConfigError
from umci.simnet.channel import Channel, mean_std
from umci.simnet.report import Recorder, direction_report, run_header
from umci.simnet.rov import SimRov, node_position
from umci.simnet.scheduler import Scheduler, Timer
from umci.simnet.swarm_script import SwarmScript
from umci.simnet.world import SimOptions
from umci.stack.frame import BROADCAST_ADDRESS, Frame, Framing, encode_frame, split_packet
from umci.stack.gll import FlowQueues
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.operator_session import OperatorParams, OperatorSession
from umci.stack.profile import PROFILES, Profile
from umci.stack.recovery import Position, RecoveryParams
from umci.stack.routing import Hop, RoutingTable
from umci.stack.rov_pdu import HEADER_SIZE as ROV_HEADER
from umci.stack.rov_session import RovParams

#: The trunk of a multi-hop run, where the path's smallest MTU allows it: about the
#: S100's one-link trunk, so an RF hop's slot stays near half a second.
MULTIHOP_TRUNK = 80
#: An overdue reply: the operator polls again after this many typical status intervals.
OVERDUE_FACTOR = 2.0
#: An order may wait this many typical status intervals to be accepted (a few lost
#: exchanges in a row), and never less than the one-link 30 s.
ACCEPT_INTERVALS = 8
#: How long a silent operator session (hold channel) waits before it is asked again.
SILENT_RETRY_S = 0.5
#: A ROV counts its link as lost after this many typical status intervals of silence
#: (and never sooner than the one-link 5 s).
HEARTBEAT_FACTOR = 3.0


@dataclass
class _Link:
    """One link's medium, its master's state and the frames waiting to go down it."""

    spec: Link
    model: ModemModel
    channel: Channel
    master: Master
    master_address: int
    #: For each slave, the addresses reached through it (itself included).
    subtree: dict[int, frozenset[int]]
    queue: FlowQueues = field(default_factory=FlowQueues)
    poll_bare: bool = True
    timer: Timer | None = None


@dataclass
class _Node:
    """One node's routes, its upstream link and what waits to go up it."""

    spec: Node
    routing: RoutingTable
    up: str | None
    up_queue: FlowQueues = field(default_factory=FlowQueues)
    rov: SimRov | None = None

    @property
    def address(self) -> int:
        return self.spec.address


class SwarmWorld:
    """Everything of one multi-hop run."""

    def __init__(self, scenario: Scenario, options: SimOptions):
        if options.profile not in PROFILES:
            raise ConfigError(f"unknown profile {options.profile!r}: {', '.join(PROFILES)}")
        self.profile: Profile = PROFILES[options.profile]
        if self.profile.framing is not Framing.UMCI:
            raise ConfigError(
                f"the {self.profile.name} profile's frames carry no addresses, which "
                "relays need: use the default profile"
            )
        self.scenario = scenario
        self.options = options
        self.scheduler = Scheduler()
        self.repaired = 0
        self.nodes = {
            n.name: _Node(n, RoutingTable.from_scenario(scenario, n.name), self._up_link(n.name))
            for n in scenario.nodes
        }
        self.by_address = {node.address: node for node in self.nodes.values()}
        self.trunk = {r.name: self._trunk(r.name) for r in scenario.rovs}
        self.links = {spec.name: self._make_link(spec) for spec in scenario.links}
        for rov in scenario.rovs:
            self.nodes[rov.name].rov = self._make_rov(rov)
        rovs = {name: node.rov for name, node in self.nodes.items() if node.rov is not None}
        self.recorder = Recorder(rovs, self.log)
        self.bounds = {r.name: self.status_bound_s(r.name) for r in scenario.rovs}
        self.typical = {r.name: self.typical_interval_s(r.name) for r in scenario.rovs}
        self.sessions = {
            r.name: OperatorSession(self._operator_params(r.name)) for r in scenario.rovs
        }
        self._overdue: dict[str, Timer] = {}
        self._sent: dict[str, deque[tuple[bytes, float]]] = {r.name: deque() for r in scenario.rovs}
        self.command_delays: dict[str, list[float]] = {r.name: [] for r in scenario.rovs}
        SwarmScript(self).start()
        for rov in scenario.rovs:
            self._op_next(rov.name)
        for link in self.links.values():
            self._poll(link)

    # --- construction ----------------------------------------------------------------

    def _up_link(self, name: str) -> str | None:
        parent = self.scenario.parent(name)
        return None if parent is None else parent[1]

    def _model(self, link: Link) -> ModemModel:
        model = self.scenario.modem_of(link.name)
        if self.options.ber is not None:
            model = model.model_copy(update={"ber": self.options.ber})
        return model

    def _trunk(self, name: str) -> int:
        """The trunk for a ROV: MULTIHOP_TRUNK, or less where a link on its path is small."""
        path = self.scenario.path_to(name)
        mtus = []
        for child in path[1:]:
            parent = self.scenario.parent(child)
            if parent is not None:
                mtus.append(self.scenario.modem_of(parent[1]).mtu_bytes)
        return max(1, min(MULTIHOP_TRUNK, *(m - ROV_HEADER for m in mtus)))

    def _make_link(self, spec: Link) -> _Link:
        model = self._model(spec)
        channel = Channel(
            spec.name,
            model,
            list(spec.nodes),
            scheduler=self.scheduler,
            rng=random.Random(f"{self.options.seed}:{spec.name}"),
            position=self.position,
            deliver=lambda receiver, sender, packet: self._deliver(spec.name, receiver, packet),
            terminator_bytes=model.terminator_bytes,
            trace=self.options.trace,
        )
        slaves = [n for n in spec.nodes if n != spec.master]
        subtree = {}
        for slave in slaves:
            below = self.nodes[slave].routing.downstream
            subtree[self.scenario.node(slave).address] = frozenset(
                {self.scenario.node(slave).address, *below}
            )
        trunk = max((self.trunk[s] for s in slaves if s in self.trunk), default=MULTIHOP_TRUNK)
        master = Master(
            spec.name,
            model,
            slaves=[self.scenario.node(s).address for s in slaves],
            reply_bytes_max=self.profile.rov_frame_max(trunk),
            distance_m=model.effective_max_range_m,
        )
        return _Link(spec, model, channel, master, self.scenario.node(spec.master).address, subtree)

    def _operator_params(self, name: str) -> OperatorParams:
        """The one-link defaults, with an acceptance timeout long enough for the path."""
        accept = max(OperatorParams().accept_timeout_s, ACCEPT_INTERVALS * self.typical[name])
        return OperatorParams(
            trunk_len=self.trunk[name],
            compact_sticks=self.profile.compact_sticks,
            accept_timeout_s=accept,
        )

    def _make_rov(self, spec: Node) -> SimRov:
        node = self.nodes[spec.name]

        def send(pdus: list[bytes]) -> None:
            for pdu in pdus:
                self._forward(node, Frame(pdu, spec.address, 0))

        timeout = max(
            RecoveryParams().timeout_s, HEARTBEAT_FACTOR * self.typical_interval_s(spec.name)
        )
        params = RovParams(
            trunk_len=self.trunk[spec.name],
            report_recovery=self.profile.report_recovery,
            recovery=RecoveryParams(timeout_s=timeout),
        )
        return SimRov(self.scheduler, spec, params, seed=self.options.seed, send=send, log=self.log)

    # --- the MAC ---------------------------------------------------------------------

    def _poll(self, link: _Link) -> None:
        """Start the link's next exchange if its master is free."""
        master, now = link.master, self.scheduler.now
        if master.awaiting is not None:
            return
        if link.timer is not None:
            link.timer.cancel()
            link.timer = None
        if link.queue.has({BROADCAST_ADDRESS}):
            raw = link.queue.pop({BROADCAST_ADDRESS})
            slave: int | None = BROADCAST_ADDRESS
        else:
            has = [s for s in master.slaves if link.queue.has(link.subtree[s])]
            slave = master.next_slave(now, has)
            if slave is None:
                wake = max(master.next_idle_time(), now + 1e-4)
                link.timer = self.scheduler.at(wake, lambda: self._poll(link))
                return
            raw = link.queue.pop(link.subtree[slave])
        link.poll_bare = raw is None
        if raw is None:
            raw = encode_frame(Frame(b"", link.master_address, slave))
        link.channel.send(link.spec.master, raw)
        deadline = master.polled(slave, now, len(raw))
        link.timer = self.scheduler.at(deadline, lambda: self._expire(link))

    def _expire(self, link: _Link) -> None:
        link.timer = None
        if link.master.expire(self.scheduler.now):
            self._poll(link)

    def _deliver(self, link_name: str, receiver: str, packet: bytes) -> None:
        link, node = self.links[link_name], self.nodes[receiver]
        frames, repaired = split_packet(packet, Framing.UMCI, repair=self.profile.repair_single_bit)
        self.repaired += repaired
        if receiver == link.spec.master:
            if link.master.awaiting is None:
                return  # only the polled slave talks: nothing else can arrive
            for frame in frames:
                if frame.payload:
                    self._route(node, frame, link_name)
            idle = link.poll_bare and not any(f.payload for f in frames)
            link.master.heard(self.scheduler.now, idle=idle)
            self._poll(link)
            return
        if node.up != link_name:
            return
        polled = False
        for frame in frames:
            if frame.dst == BROADCAST_ADDRESS:
                self._route(node, frame, link_name)
            elif frame.dst == node.address or frame.dst in node.routing.downstream:
                polled = True
                if frame.payload:
                    self._route(node, frame, link_name)
        if polled:
            raw = node.up_queue.pop()
            if raw is None:
                raw = encode_frame(Frame(b"", node.address, link.master_address))
            link.channel.send(receiver, raw)

    # --- routing ---------------------------------------------------------------------

    def _route(self, node: _Node, frame: Frame, arrived_on: str | None) -> None:
        assert frame.dst is not None  # umci frames always carry addresses
        route = node.routing.route(frame.dst, arrived_on)
        if route.deliver:
            self._arrived(node, frame)
        for hop in route.forward:
            self._queue(node, hop, frame)

    def _forward(self, node: _Node, frame: Frame) -> None:
        """Send a frame this node made toward its destination."""
        self._route(node, frame, None)

    def _queue(self, node: _Node, hop: Hop, frame: Frame) -> None:
        raw = encode_frame(frame)
        assert frame.src is not None  # umci frames always carry both addresses
        assert frame.dst is not None
        if hop.link == node.up:
            node.up_queue.push(frame.src, raw)  # waits for the parent's poll
            return
        link = self.links[hop.link]
        link.queue.push(frame.dst, raw)
        self._poll(link)

    def _arrived(self, node: _Node, frame: Frame) -> None:
        """A frame for this node (or a broadcast) reached it: hand the PDU up."""
        now = self.scheduler.now
        if node.rov is not None:
            self._command_delay(node.spec.name, frame.payload, now)
            node.rov.receive([frame.payload])
            return
        sender = self.by_address.get(frame.src if frame.src is not None else -1)
        if sender is None or sender.spec.name not in self.sessions:
            return
        name = sender.spec.name
        session = self.sessions[name]
        session.receive(frame.payload, now)
        self._collect(name)
        if not session.answered:
            return  # a late reply to an older PDU: the latest one's clocks the next
        overdue = self._overdue.pop(name, None)
        if overdue is not None:
            overdue.cancel()
            self._op_next(name)

    # --- the operator ----------------------------------------------------------------

    def _op_next(self, name: str) -> None:
        """The operator's next PDU for ``name``: now, then again when the reply is overdue."""
        now = self.scheduler.now
        self._overdue.pop(name, None)
        pdu = self.sessions[name].next_pdu(now)
        self._collect(name)
        if pdu is None:  # the ROV holds the channel: ask the session again shortly
            self._overdue[name] = self.scheduler.after(SILENT_RETRY_S, lambda: self._op_next(name))
            return
        self._sent[name].append((pdu, now))
        address = self.scenario.node(name).address
        self._forward(self.nodes[self.scenario.operator.name], Frame(pdu, 0, address))
        wait = OVERDUE_FACTOR * self.typical[name]
        self._overdue[name] = self.scheduler.after(wait, lambda: self._op_next(name))

    def _collect(self, name: str) -> None:
        self.recorder.collect(name, self.sessions[name].pop_events())

    def _command_delay(self, name: str, payload: bytes, now: float) -> None:
        """From the operator's send request to the ROV, for the PDU just received."""
        sent = self._sent[name]
        while sent:
            pdu, at = sent.popleft()
            if pdu == payload:
                self.command_delays[name].append(now - at)
                return

    # --- bounds, positions, logs -------------------------------------------------------

    def status_bound_s(self, name: str) -> float:
        """The longest the MAC lets a status interval of ``name`` be, with no loss.

        On each hop of the path (link L, slave c toward ``name``), the operator's PDU
        waits behind at most one frame of every other node of c's subtree (the
        operator has one PDU in flight per ROV) and so for at most that many of c's
        polls, each at most a round of L apart; the reply waits as long going up.
        """
        poll_max = self.profile.operator_frame_max()
        total = 0.0
        for link, child, distance in self._hops(name):
            share = len(link.subtree[child])
            total += 2 * share * link.master.round_s(poll_max, distance)
        return total

    def _hops(self, name: str) -> list[tuple[_Link, int, float]]:
        """The path to ``name``: each link, the slave on it toward ``name`` and the
        distance between that slave and its master where the scenario puts them."""
        hops = []
        for child in self.scenario.path_to(name)[1:]:
            parent = self.scenario.parent(child)
            assert parent is not None
            distance = node_position(self.scenario.node(parent[0])).distance_to(
                node_position(self.scenario.node(child))
            )
            hops.append((self.links[parent[1]], self.scenario.node(child).address, distance))
        return hops

    def typical_interval_s(self, name: str) -> float:
        """How often ``name``'s status comes in the usual case: on each hop of its path,
        one typical exchange (no jitter, the scenario's distances) per node of the
        subtree it serves, or the idle poll interval if longer."""
        total = 0.0
        poll, reply = (
            self.profile.operator_frame_max(),
            self.profile.rov_frame_max(self.trunk[name]),
        )
        for child in self.scenario.path_to(name)[1:]:
            parent = self.scenario.parent(child)
            assert parent is not None
            link = self.links[parent[1]]
            distance = node_position(self.scenario.node(parent[0])).distance_to(
                node_position(self.scenario.node(child))
            )
            typical = exchange_s(link.model, poll, reply, distance, worst=False)
            share = len(link.subtree[self.scenario.node(child).address])
            total += max(share * typical, IDLE_POLL_S)
        return total

    def position(self, name: str) -> Position:
        rov = self.nodes[name].rov
        return rov.vehicle.position if rov is not None else node_position(self.nodes[name].spec)

    def log(self, event: dict[str, Any]) -> None:
        if self.options.trace is not None:
            self.options.trace({"t": self.scheduler.now, **event})

    # --- running and reporting -------------------------------------------------------

    def run(self) -> dict[str, Any]:
        started = time.perf_counter()
        self.scheduler.run(self.options.duration_s)
        return self.report(time.perf_counter() - started)

    def report(self, wall_seconds: float) -> dict[str, Any]:
        duration = self.scheduler.now
        links: dict[str, Any] = {}
        for link in self.links.values():
            collisions = sum(s.lost["collision"] for s in link.channel.stats.values())
            utilization = round(link.channel.utilisation(duration), 4)
            for key, stats in link.channel.stats.items():
                if link.spec.master not in key.split("->"):
                    continue  # two slaves overhearing each other carry nothing
                links[key] = {
                    **direction_report(stats, duration),
                    "link": link.spec.name,
                    "utilization": utilization,
                    "collisions": collisions,
                }
        sections = self.recorder.sections(duration)
        rovs = {}
        for rov in self.scenario.rovs:
            record = self.recorder.records[rov.name]
            gaps = [b - a for a, b in zip(record.statuses, record.statuses[1:], strict=False)]
            delays = self.command_delays[rov.name]
            rovs[rov.name] = {
                "hops": self.scenario.hops(rov.name),
                "status_interval_s_mean": round(mean_std(gaps)[0], 3),
                "status_interval_s_max": round(max(gaps, default=0.0), 3),
                "status_interval_bound_s": round(self.bounds[rov.name], 3),
                "status_interval_typical_s": round(self.typical[rov.name], 3),
                "command_delay_ms_mean": round(mean_std(delays)[0] * 1000, 1),
                "image_goodput_bps": sections["images"][rov.name]["goodput_bps"],
                "images_delivered": sections["images"][rov.name]["delivered"],
            }
        return {
            **run_header(
                self.scenario.swarm, self.profile.name, self.options.seed, duration, wall_seconds
            ),
            "trunk_bytes": min(self.trunk.values()),
            "frames_repaired": self.repaired,
            "links": links,
            **sections,
            "rovs": rovs,
            "routing": {name: dict(node.routing.counts) for name, node in self.nodes.items()},
            "queue_drops": {
                name: node.up_queue.dropped
                + sum(k.queue.dropped for k in self.links.values() if k.spec.master == name)
                for name, node in self.nodes.items()
            },
        }
