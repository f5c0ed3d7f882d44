"""A scenario run in virtual time: the operator, its ROVs, their links, vehicles and cameras.

The nodes are the protocol core's sessions (:mod:`umci.stack.operator_session`,
:mod:`umci.stack.rov_session`) driven by the scheduler's clock; frames cross
:class:`umci.models.channel.Channel`; each ROV has a :class:`Vehicle` that its
orders move and a :class:`SeabedCamera` whose views DEBT encodes with the current
image settings. The operator follows a script (:class:`OperatorScript`): sticks
over time, image settings, GoTo orders, a cancel, and a drive out of range that
exercises link-loss recovery.

For now the world has one link, the operator's, with every ROV on it (the MERBOTS
experiment); relays and several hops come with the multi-robot issue.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci.assembly.rov_core import RovCore, node_position
from umci.config import ModemModel, Node, Scenario
from umci.errors import ConfigError
from umci.models.channel import Channel, link_rng
from umci.simnet import SCRIPTS
from umci.simnet.report import Recorder, links_section, run_header
from umci.simnet.scheduler import Scheduler
from umci.stack.cycle import OneLink, OperatorCycle, is_one_link
from umci.stack.frame import OPERATOR_ADDRESS, Framing
from umci.stack.operator_session import (
    OperatorSession,
    Ticket,
)
from umci.stack.orders import (
    DEFAULT_IMAGE_BYTES,
    GoTo,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)
from umci.stack.plan import Plan
from umci.stack.profile import PROFILES, Profile
from umci.stack.recovery import Position

if TYPE_CHECKING:  # a run with no record loads no writer
    from umci.simnet.recording import SimRecording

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
    #: ``mission``: the full operator script; ``teleop``: sticks and images only (no
    #: orders, nobody leaves the link's range); ``paper``: images and an order in
    #: every PDU, the conditions of the paper's Table 4 (see OperatorScript);
    #: ``bulk``: the largest images in bulk-image mode, the channel given to images.
    script: str = "mission"
    #: Write the run's record here (:mod:`umci.simnet.recording`; None: no record).
    record: Path | None = None

    def run_metadata(self) -> dict[str, object]:
        """What ran, as a record's metadata says it."""
        return {"seed": self.seed, "profile": self.profile, "script": self.script,
                "ber": self.ber, "duration_s": self.duration_s}  # fmt: skip


def _sim_rov(world: World, node: Node) -> RovCore:
    """A ROV whose PDUs go straight onto the world's one link."""

    def send(pdus: list[bytes]) -> None:
        if pdus:
            world.channel.send(node.name, *world.link.packet(pdus, node.address, OPERATOR_ADDRESS))

    return RovCore(
        world.scheduler,
        node,
        world.link.rov_params(),
        seed=world.options.seed,
        send=send,
        log=world.log,
    )


class OperatorScript:
    """What the simulated operator does with each ROV, by time.

    Sticks sway on a slow sinusoid; image settings change twice (the second change
    cancels the image in flight); a GoTo a few metres away and back; a heading hold;
    a GoTo cancelled half way; and a drive straight out of range that the ROV's
    recovery must undo. Each step is repeated every ``period_s``.

    The ``paper`` script is the operator of the paper's Table 4, as far as the table
    tells (docs/simulator.md, "The paper script"): every operator PDU carries a
    10-byte order, the 16-byte frames the table's operator throughput counts.
    Image settings go back to back (the ones in force: new ones would cancel the
    image in flight), and every ``paper_goto_s`` a GoTo to the ROV's station. The
    ROV says it is busy until it is there, so the next PDU carries NoOrder, a
    shorter frame: rare enough to leave the operator's delay jitter as the table has it.
    """

    period_s = 300.0
    paper_goto_s = 300.0
    #: Orders the paper script keeps submitted: the one in flight and the next ones,
    #: so that the PDU after an order's last one carries the next.
    paper_orders_ahead = 3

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
        if self.world.options.script == "paper":
            self._orders_in_every_pdu(session, home)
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

    def _orders_in_every_pdu(self, session: OperatorSession, home: Position) -> None:
        """The paper script: once a cycle, keep ``paper_orders_ahead`` orders submitted,
        each an image-settings order unless a GoTo to the station is due."""
        scheduler, cycle_s = self.world.scheduler, self.world.link.cycle_s
        t0 = scheduler.now
        waiting: list[Ticket] = []
        gotos = 0

        def top_up() -> None:
            nonlocal gotos
            now = scheduler.now
            waiting[:] = [ticket for ticket in waiting if not ticket.state.final]
            while len(waiting) < self.paper_orders_ahead:
                order: GoTo | ImageSettings = ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES)
                if (now - t0) // self.paper_goto_s > gotos:
                    order, gotos = GoTo(home.north_m, home.east_m, home.down_m, 0), gotos + 1
                waiting.append(session.submit(order, now))
            scheduler.after(cycle_s, top_up)

        top_up()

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
        self.rovs: dict[str, RovCore] = {}
        self.channel = Channel(
            link.name,
            model,
            list(link.nodes),
            scheduler=self.scheduler,
            rng=link_rng(options.seed, link.name, scenario),
            position=self._where,
            deliver=self._deliver,
            terminator_bytes=model.terminator_bytes,
            trace=options.trace,
        )
        self.link = OneLink(self.profile, model)
        self.repaired = 0
        self.operator_name = operator.name
        self.operator_position = node_position(operator)
        params = self.link.operator_params()
        self.sessions = {rov.name: OperatorSession(params) for rov in scenario.rovs}
        for node in scenario.rovs:
            self.rovs[node.name] = _sim_rov(self, node)
        self.recorder = Recorder(self.rovs, self.log)
        self.recording = self._recording(model)
        script = OperatorScript(self)
        for node in scenario.rovs:
            script.start(node, self.sessions[node.name])
        self.cycle = OperatorCycle(
            self.link,
            self.scheduler,
            self.sessions,
            {rov.name: rov.address for rov in scenario.rovs},
            lambda frame: self.channel.send(self.operator_name, frame),
            self.recorder.collect
            if self.recording is None
            else self.recording.tee(self.recorder.collect),
        )
        self.cycle.start()

    def _recording(self, model: ModemModel) -> SimRecording | None:
        """The run's record, if asked for, with the status figures the operator agent
        would publish (:class:`~umci.stack.plan.Plan`'s, as on every scenario)."""
        if self.options.record is None:
            return None
        from umci.simnet.recording import SimRecording

        plan = Plan(self.scenario, self.profile, {self.channel.name: model})
        names = [rov.name for rov in self.scenario.rovs]
        recording = SimRecording(
            self.options.record,
            self.scenario,
            self.scheduler,
            self.rovs,
            typical_s={n: plan.typical_interval_s(n) for n in names},
            bound_s={n: plan.status_bound_s(n) for n in names},
            run=self.options.run_metadata(),
        )
        self.channel.trace = recording.channel_trace(self.options.trace)
        return recording

    def log(self, event: dict[str, Any]) -> None:
        if self.options.trace is not None:
            self.options.trace({"t": self.scheduler.now, **event})

    def _where(self, name: str) -> Position:
        return (
            self.operator_position
            if name == self.operator_name
            else self.rovs[name].vehicle.position
        )

    def _deliver(self, receiver: str, sender: str, packet: bytes) -> None:
        if receiver == self.operator_name:
            self.cycle.receive(packet, sender)
            return
        rov = self.rovs[receiver]
        frames, repaired = self.link.split(packet, rov.node.address)
        self.repaired += repaired
        rov.receive([f.payload for f in frames])

    # --- running and reporting -------------------------------------------------------

    def run(self) -> dict[str, Any]:
        started = time.perf_counter()
        self.scheduler.run(self.options.duration_s)
        wall = time.perf_counter() - started
        if self.recording is not None:
            self.recording.close()
        return self.report(wall)

    def report(self, wall_seconds: float) -> dict[str, Any]:
        duration = self.scheduler.now
        links = links_section(self.scenario, {self.channel.name: self.channel}, duration)
        return {
            **run_header(
                self.scenario.swarm, self.profile.name, self.options.seed, duration, wall_seconds
            ),
            "cycle_ms": round(self.link.cycle_s * 1000, 2),
            "trunk_bytes": self.link.trunk_len,
            "frames_repaired": self.repaired + self.cycle.repaired,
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
