"""A scenario run in virtual time: the operator, its ROVs, their links, vehicles and cameras.

The nodes are the protocol core's sessions (:mod:`umci.stack.operator_session`,
:mod:`umci.stack.rov_session`) driven by the scheduler's clock; frames cross
:class:`umci.simnet.channel.Channel`; each ROV has a :class:`Vehicle` that its
orders move and a :class:`SeabedCamera` whose views DEBT encodes with the current
image settings. The operator follows a script (:class:`OperatorScript`): sticks
over time, image settings, GoTo orders, a cancel, and a drive out of range that
exercises link-loss recovery.

For now the world has one link, the operator's, with every ROV on it (the MERBOTS
experiment); relays and several hops come with the multi-robot issue.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from umci.config import Node, Scenario
from umci.errors import ConfigError
from umci.simnet import SCRIPTS
from umci.simnet.channel import Channel
from umci.simnet.report import Recorder, direction_report, run_header
from umci.simnet.rov import DEFAULT_IMAGE_BYTES, SimRov, node_position
from umci.simnet.scheduler import Scheduler
from umci.stack.frame import BROADCAST_ADDRESS, Frame, Framing, encode_frame, split_packet
from umci.stack.operator_session import (
    OperatorParams,
    OperatorSession,
)
from umci.stack.orders import GoTo, ImageSettings, KeepOrientation, Move, NavMode
from umci.stack.profile import PROFILES, Profile
from umci.stack.recovery import Position
from umci.stack.rov_session import (
    RovParams,
)

Trace = Callable[[dict[str, Any]], None]
#: The bulk script's images: the largest an image may be (64 trunks).
BULK_IMAGE_BYTES = 65535


@dataclass(frozen=True)
class SimOptions:
    """How to run a scenario."""

    duration_s: float
    seed: int = 1
    profile: str = "default"
    #: Override every link's bit error rate (the paper's 0 and 0.07 % runs).
    ber: float | None = None
    trace: Trace | None = None
    #: ``mission``: the full operator script; ``teleop``: sticks and images only, the
    #: conditions of the paper's Table 4 (no orders, nobody leaves the link's range);
    #: ``bulk``: the largest images in bulk-image mode, the channel given to images.
    script: str = "mission"


def _sim_rov(world: World, node: Node) -> SimRov:
    """A ROV whose PDUs go straight onto the world's one link."""
    profile, model = world.profile, world.channel.model

    def send(pdus: list[bytes]) -> None:
        if pdus:
            frames = [world.frame(pdu, node.address, 0) for pdu in pdus]
            world.channel.send(node.name, *frames)

    params = RovParams(
        trunk_len=world.trunk_len,
        report_recovery=profile.report_recovery,
        hold_interval_s=world.channel.airtime(profile.rov_frame_max(world.trunk_len))
        + model.intrinsic_delay_ms / 1000,
        pipelined=profile.pipelined,
        burst_group=profile.burst_group(model, world.trunk_len),
        burst_interval_s=profile.burst_interval_s(model, world.trunk_len),
    )
    return SimRov(world.scheduler, node, params, seed=world.options.seed, send=send, log=world.log)


class OperatorScript:
    """What the simulated operator does with each ROV, by time.

    Sticks sway on a slow sinusoid; image settings change twice (the second change
    cancels the image in flight); a GoTo a few metres away and back; a heading hold;
    a GoTo cancelled half way; and a drive straight out of range that the ROV's
    recovery must undo. Each step is repeated every ``period_s``.
    """

    period_s = 300.0

    def __init__(self, world: World):
        self.world = world

    def start(self, rov: Node, session: OperatorSession) -> None:
        home = node_position(rov)
        t0 = self.world.scheduler.now

        def at(offset: float, action: Callable[[], None]) -> None:
            self.world.scheduler.at(t0 + offset, action)

        def now() -> float:
            return self.world.scheduler.now

        self._sticks(session, t0)
        if self.world.options.script == "teleop":
            at(1, lambda: session.submit(ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES), now()))
            return
        if self.world.options.script == "bulk":
            at(1, lambda: session.submit(ImageSettings(size_bytes=BULK_IMAGE_BYTES), now()))
            at(1, lambda: session.set_bulk(True))
            return
        period = self.period_s
        for start in _repeat(period, self.world.options.duration_s):
            at(start + 5, lambda: session.submit(ImageSettings(size_bytes=398), now()))
            at(
                start + 30,
                lambda: session.submit(GoTo(home.north_m + 2, home.east_m, home.down_m, 0), now()),
            )
            at(
                start + 70,
                lambda: session.submit(GoTo(home.north_m, home.east_m, home.down_m, 0), now()),
            )
            at(start + 110, lambda: session.submit(KeepOrientation(90), now()))
            at(
                start + 130,
                lambda: session.submit(ImageSettings((100, 60, 220, 180), 3, True, 798), now()),
            )
            at(start + 150, lambda: self._goto_and_cancel(session, home))
            at(start + 200, lambda: session.set_move(Move(x=127, mode=NavMode.STABILIZE)))
            at(start + 212, lambda: session.set_move(Move(mode=NavMode.STABILIZE)))
            at(
                start + 260,
                lambda: session.submit(GoTo(home.north_m, home.east_m, home.down_m, 0), now()),
            )
        self._sticks(session, t0)

    def _goto_and_cancel(self, session: OperatorSession, home: Position) -> None:
        now = self.world.scheduler.now
        ticket = session.submit(GoTo(home.north_m + 4, home.east_m + 2, home.down_m, 0), now)
        self.world.scheduler.after(4.0, lambda: session.cancel(ticket.id, self.world.scheduler.now))

    def _sticks(self, session: OperatorSession, t0: float) -> None:
        """Sway back and forth (a cosine, so the ROV swings about where it started)."""
        t = self.world.scheduler.now - t0
        driving_out = self.world.options.script == "mission" and 200 <= t % self.period_s < 212
        if not driving_out:
            sway = round(40 * math.cos(2 * math.pi * t / 60))
            session.set_move(Move(y=sway, mode=NavMode.STABILIZE))
        self.world.scheduler.after(1.0, lambda: self._sticks(session, t0))


def _repeat(period: float, duration: float) -> list[float]:
    return [k * period for k in range(int(duration // period) + 1)]


class World:
    """Everything of one run."""

    def __init__(self, scenario: Scenario, options: SimOptions):
        if options.profile not in PROFILES:
            raise ConfigError(f"unknown profile {options.profile!r}: {', '.join(PROFILES)}")
        if options.script not in SCRIPTS:
            raise ConfigError(f"unknown script {options.script!r}: {', '.join(SCRIPTS)}")
        if options.script == "relay-loss":
            raise ConfigError(
                f"{scenario.swarm} has no relay: relay-loss is for multi-hop scenarios"
            )
        self.scenario = scenario
        self.options = options
        self.profile: Profile = PROFILES[options.profile]
        self.scheduler = Scheduler()
        operator = scenario.operator
        if not is_one_link(scenario):
            raise ConfigError(
                f"{scenario.swarm}: relays and several hops run in the multi-hop world "
                "(umci.simnet.swarm); this one runs one link"
            )
        link = scenario.links_of(operator.name)[0]
        model = scenario.modem_of(link.name)
        if options.ber is not None:
            model = model.model_copy(update={"ber": options.ber})
        if self.profile.framing is Framing.PAPER and len(scenario.rovs) != 1:
            raise ConfigError("the paper profile's frames carry no address: one ROV only")
        self.rovs: dict[str, SimRov] = {}
        self.channel = Channel(
            link.name,
            model,
            list(link.nodes),
            scheduler=self.scheduler,
            rng=random.Random(options.seed),
            position=self._where,
            deliver=self._deliver,
            terminator_bytes=model.terminator_bytes,
            trace=options.trace,
        )
        self.cycle_s = self.profile.cycle_s(model)
        self.trunk_len = self.profile.trunk(model)
        self.operator_name = operator.name
        self.operator_position = node_position(operator)
        burst_reply_s, burst_gap_s = self.profile.burst_wait_s(model, self.trunk_len)
        params = OperatorParams(
            trunk_len=self.trunk_len,
            burst_reply_s=burst_reply_s,
            burst_gap_s=burst_gap_s,
            burst_group=self.profile.burst_group(model, self.trunk_len),
            compact_sticks=self.profile.compact_sticks,
        )
        self.sessions = {rov.name: OperatorSession(params) for rov in scenario.rovs}
        self.repaired = 0
        for node in scenario.rovs:
            self.rovs[node.name] = _sim_rov(self, node)
        self.recorder = Recorder(self.rovs, self.log)
        script = OperatorScript(self)
        for node in scenario.rovs:
            script.start(node, self.sessions[node.name])
        self._poll_order = [r.name for r in scenario.rovs]
        self._turn = 0
        self.scheduler.at(self.cycle_s, self._cycle)

    # --- frames --------------------------------------------------------------------

    def frame(self, pdu: bytes, src: int, dst: int) -> bytes:
        if self.profile.framing is Framing.UMCI:
            return encode_frame(Frame(pdu, src, dst), Framing.UMCI)
        return encode_frame(Frame(pdu), self.profile.framing)

    def payloads(self, packet: bytes, address: int) -> list[bytes]:
        """The PDUs of a received packet's good frames that are addressed to ``address``."""
        frames, repaired = split_packet(
            packet, self.profile.framing, repair=self.profile.repair_single_bit
        )
        self.repaired += repaired
        return [f.payload for f in frames if f.dst in (None, address, BROADCAST_ADDRESS)]

    def log(self, event: dict[str, Any]) -> None:
        if self.options.trace is not None:
            self.options.trace({"t": self.scheduler.now, **event})

    # --- the operator --------------------------------------------------------------

    def _where(self, name: str) -> Position:
        return (
            self.operator_position
            if name == self.operator_name
            else self.rovs[name].vehicle.position
        )

    def _cycle(self) -> None:
        name = self._poll_order[self._turn % len(self._poll_order)]
        self._turn += 1
        now = self.scheduler.now
        session = self.sessions[name]
        pdu = session.next_pdu(now)
        if pdu is not None:
            address = self.scenario.node(name).address
            self.channel.send(self.operator_name, self.frame(pdu, 0, address))
        self._collect(name)
        self.scheduler.after(self.cycle_s, self._cycle)

    def _deliver(self, receiver: str, sender: str, packet: bytes) -> None:
        if receiver != self.operator_name:
            rov = self.rovs[receiver]
            rov.receive(self.payloads(packet, rov.node.address))
            return
        for payload in self.payloads(packet, 0):
            self.sessions[sender].receive(payload, self.scheduler.now)
        self._collect(sender)

    def _collect(self, name: str) -> None:
        self.recorder.collect(name, self.sessions[name].pop_events())

    # --- running and reporting -------------------------------------------------------

    def run(self) -> dict[str, Any]:
        started = time.perf_counter()
        self.scheduler.run(self.options.duration_s)
        wall = time.perf_counter() - started
        return self.report(wall)

    def report(self, wall_seconds: float) -> dict[str, Any]:
        duration = self.scheduler.now
        links = {k: direction_report(v, duration) for k, v in self.channel.stats.items()}
        return {
            **run_header(
                self.scenario.swarm, self.profile.name, self.options.seed, duration, wall_seconds
            ),
            "cycle_ms": round(self.cycle_s * 1000, 2),
            "trunk_bytes": self.trunk_len,
            "frames_repaired": self.repaired,
            "links": links,
            **self.recorder.sections(duration),
        }


def simulate(scenario: Scenario, options: SimOptions) -> dict[str, Any]:
    """Run ``scenario`` for ``options.duration_s`` of virtual time; return the report.

    A scenario whose ROVs all sit on the operator's one link runs in :class:`World`
    (the operator's cycle is the TDMA); any other in the multi-hop world.
    """
    if is_one_link(scenario):
        return World(scenario, options).run()
    from umci.simnet.swarm import SwarmWorld

    return SwarmWorld(scenario, options).run()


def is_one_link(scenario: Scenario) -> bool:
    """Whether every ROV is on the operator's one link (the MERBOTS experiment)."""
    links = scenario.links_of(scenario.operator.name)
    return len(links) == 1 and all(scenario.hops(r.name) == 1 for r in scenario.rovs)
