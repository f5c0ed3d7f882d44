"""A scenario run in virtual time: the operator, its ROVs, their links, vehicles and cameras.

The nodes are the ones both runtimes build (:mod:`umci.assembly`): the protocol
core's sessions (:mod:`umci.stack.operator_session`, :mod:`umci.stack.rov_session`)
on their medium (the operator's fixed cycle on one link, the multi-hop TDMA on
many), driven by the scheduler's clock; frames cross
:class:`umci.models.channel.Channel`; each ROV has a :class:`Vehicle` that its
orders move and a :class:`SeabedCamera` whose views DEBT encodes with the current
image settings. The operator follows a script: on one link
(:mod:`umci.simnet.link_script`) sticks over time, image settings, GoTo orders, a
cancel, and a drive out of range that exercises link-loss recovery; on many
(:mod:`umci.simnet.swarm_script`) the TWINBOT mission. An attacker may be put on
any of its links (``SimOptions.attack``, :mod:`umci.simnet.attack`).
"""

from __future__ import annotations

import functools
import random
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci.assembly.channels import link_channel, modem_models
from umci.assembly.medium import Medium, Transmit, auth_figures
from umci.assembly.node import operator_node, rov_node
from umci.assembly.params import fixed_cycle, operator_link
from umci.assembly.rov_core import OnOffer, RovCore, seabed_camera
from umci.camera import Camera
from umci.config import Scenario
from umci.errors import ConfigError
from umci.models.attacker import ATTACKER, Attacker, AttackParams, placement, swarm_trailer
from umci.models.channel import Deliver, mean_std
from umci.models.vehicle import VehicleParams
from umci.simnet import SCRIPTS
from umci.simnet.attack import AttackLedger
from umci.simnet.link_script import OperatorScript
from umci.simnet.report import (
    Recorder,
    Undecodable,
    links_section,
    rov_section,
    run_header,
    status_intervals,
)
from umci.simnet.scheduler import Scheduler
from umci.simnet.swarm_script import SwarmScript
from umci.stack.clock import Clock
from umci.stack.cycle import is_one_link
from umci.stack.frame import Framing
from umci.stack.node import NodeStack
from umci.stack.operator_session import OperatorEvent, OperatorSession
from umci.stack.plan import Plan
from umci.stack.profile import PROFILES, Profile
from umci.stack.recovery import Position

if TYPE_CHECKING:  # a run with no record loads no writer
    from umci.simnet.recording import SimRecording

Trace = Callable[[dict[str, Any]], None]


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
    #: every PDU, the conditions of the paper's Table 4 (see
    #: :class:`~umci.simnet.link_script.OperatorScript`);
    #: ``bulk``: the largest images in bulk-image mode, the channel given to images.
    script: str = "mission"
    #: Write the run's record here (:mod:`umci.simnet.recording`; None: no record).
    record: Path | None = None
    #: The links an attacker is put on (:mod:`umci.simnet.attack`), each with its own.
    attack: tuple[str, ...] = ()
    #: How they attack (None: at the full bit rate, every kind, the late replays at
    #: half the run's duration or an hour, whichever is shorter).
    attack_params: AttackParams | None = None

    def run_metadata(self) -> dict[str, object]:
        """What ran, as a record's metadata says it."""
        return {"seed": self.seed, "profile": self.profile, "script": self.script,
                "ber": self.ber, "duration_s": self.duration_s}  # fmt: skip


class World:
    """Everything of one run: the scenario's nodes on their channels, and a script.

    The nodes are built by :mod:`umci.assembly` on the virtual clock, as the
    real-time agents build theirs on the wall clock; whether the operator runs the
    fixed cycle of one link or the multi-hop TDMA is their medium's business. The
    script (:class:`~umci.simnet.link_script.OperatorScript` on one link,
    :class:`~umci.simnet.swarm_script.SwarmScript` on many) sees this world as a
    :class:`~umci.simnet.stage.Stage`.
    """

    def __init__(self, scenario: Scenario, options: SimOptions):
        if options.profile not in PROFILES:
            raise ConfigError(f"unknown profile {options.profile!r}: {', '.join(PROFILES)}")
        if options.script not in SCRIPTS:
            raise ConfigError(f"unknown script {options.script!r}: {', '.join(SCRIPTS)}")
        self.profile: Profile = PROFILES[options.profile]
        topology = scenario.topology()
        one_link = is_one_link(topology)
        _check(scenario, self.profile, options, one_link)
        self.scenario = scenario
        self.options = options
        self.scheduler = Scheduler()
        models = modem_models(scenario, options.ber)
        if one_link:  # the operator's link is the world: a ROV-to-ROV link carries nothing
            link = operator_link(topology)
            models = {link: models[link]}
        self.plan = Plan(
            topology,
            self.profile,
            {name: model.link_model() for name, model in models.items()},
        )
        #: The operator's fixed cycle on one link (None: the multi-hop TDMA).
        self.fixed_cycle = fixed_cycle(self.plan)
        self.recording = self._recording()
        trace = options.trace
        if self.recording is not None:
            trace = self.recording.channel_trace(options.trace)
        self.channels = {
            name: link_channel(
                scenario,
                name,
                model,
                clock=self.scheduler,
                seed=options.seed,
                position=self.position,
                deliver=self._receiver(name),
                trace=trace,
            )
            for name, model in models.items()
        }
        #: Each PDU the operator's stack took, per ROV, until the ROV hears it.
        self._sent: dict[str, deque[tuple[bytes, float]]] = {r.name: deque() for r in scenario.rovs}
        self.command_delays: dict[str, list[float]] = {r.name: [] for r in scenario.rovs}
        self.operator = operator_node(
            self.plan,
            self.scheduler,
            self._transmitter(scenario.operator.name),
            self._collect,
            sent=lambda name, pdu: self._sent[name].append((pdu, self.scheduler.now)),
        )
        self._media: dict[str, Medium] = {scenario.operator.name: self.operator.medium}
        self.rovs: dict[str, RovCore] = {}
        for rov in scenario.rovs:
            camera: Camera | None = None
            on_offer: OnOffer | None = None
            if self.recording is not None:
                truth = self.recording.ground_truth(rov.name, seabed_camera(rov, options.seed))
                camera, on_offer = truth.witness, truth.offered
            node = rov_node(
                self.plan,
                rov,
                self.scheduler,
                self._transmitter(rov.name),
                seed=options.seed,
                log=self.log,
                camera=camera,
                heard=functools.partial(self._command_delay, rov.name),
                on_offer=on_offer,
            )
            self.rovs[rov.name] = node.core
            self._media[rov.name] = node.medium
        #: Where the nodes that do not move are (the channel asks for every frame).
        self._fixed = {n.name: n.pose.position() for n in scenario.nodes if n.name not in self.rovs}
        #: Each attacked link's attacker and what it did (:mod:`umci.simnet.attack`).
        self.attacks: dict[str, AttackLedger] = self._attackers()
        self.recorder = Recorder(self.rovs, self.log)
        if self.recording is not None:
            self.recording.start(self.rovs)
        (OperatorScript(self) if one_link else SwarmScript(self)).start()
        self.operator.start()
        for spec in scenario.nodes:
            self._media[spec.name].start()
        for ledger in self.attacks.values():
            ledger.attacker.start()

    # --- construction ----------------------------------------------------------------

    def _recording(self) -> SimRecording | None:
        """The run's record, if asked for (:mod:`umci.simnet.recording`), with the status
        figures the operator agent would publish (:class:`~umci.stack.plan.Plan`'s)."""
        if self.options.record is None:
            return None
        from umci.simnet.recording import SimRecording

        names = [rov.name for rov in self.scenario.rovs]
        return SimRecording(
            self.options.record,
            self.scenario,
            self.scheduler,
            typical_s={n: self.plan.typical_interval_s(n) for n in names},
            bound_s={n: self.plan.status_bound_s(n) for n in names},
            run=self.options.run_metadata(),
        )

    def _attackers(self) -> dict[str, AttackLedger]:
        """An attacker on each link of ``options.attack``, amid the link's nodes, seeded
        from the run's seed and the link (a fixed-seed run stays reproducible)."""
        options = self.options
        params = options.attack_params or AttackParams(late_s=min(3600.0, options.duration_s / 2))
        ledgers = {}
        if options.attack and self.profile.framing is not Framing.UMCI:
            raise ConfigError(
                f"--attack: the {self.profile.name} profile's frames carry no addresses and "
                "no tag to forge; attack a run of the default profile"
            )
        for link in options.attack:
            if link in ledgers:
                raise ConfigError(f"--attack {link}: one attacker a link")
            if link not in self.channels:
                names = ", ".join(self.channels)
                known = link in {spec.name for spec in self.scenario.links}
                why = "carries nothing in a one-link run" if known else "is no link of the scenario"
                raise ConfigError(f"--attack {link}: {link} {why} (attack one of: {names})")
            name = f"{ATTACKER}-{link}"
            if name in self._fixed or name in self.rovs:
                raise ConfigError(f"--attack {link}: the scenario has a node named {name}")
            self._fixed[name] = placement(self.scenario, link)
            channel = self.channels[link]
            attacker = Attacker(
                channel,
                params,
                clock=self.scheduler,
                rng=random.Random(f"{options.seed}:attack:{link}"),
                trailer=swarm_trailer(self.scenario),
                name=name,
            )
            ledgers[link] = AttackLedger(link, channel, attacker, self._media, self.plan)
        return ledgers

    def _receiver(self, link: str) -> Deliver:
        """Where what ``link``'s channel delivers goes: the receiving node's medium (or,
        on an attacked link, through what follows the attacker's frames)."""

        def deliver(receiver: str, sender: str, packet: bytes) -> None:
            ledger = self.attacks.get(link)
            if ledger is not None:
                ledger.deliver(receiver, sender, packet)
                return
            self._media[receiver].receive(link, packet, sender)

        return deliver

    def _transmitter(self, node: str) -> Transmit:
        """How ``node``'s modems transmit: onto the link's channel, frame by frame."""

        def transmit(link: str, frames: Sequence[bytes]) -> None:
            self.channels[link].send(node, *frames)

        return transmit

    # --- what the operator sees --------------------------------------------------------

    def _collect(self, name: str, events: list[OperatorEvent]) -> None:
        self.recorder.collect(name, events)
        if self.recording is not None:
            self.recording.operator(name, events)

    def _command_delay(self, name: str, payload: bytes) -> None:
        """From the operator's send request to the ROV, for the PDU just received (the
        multi-hop stack says when it took each; the fixed cycle sends at once)."""
        sent = self._sent[name]
        while sent:
            pdu, at = sent.popleft()
            if pdu == payload:
                self.command_delays[name].append(self.scheduler.now - at)
                return

    @property
    def stacks(self) -> dict[str, NodeStack]:
        """Each node's multi-hop stack, by name (none on one link)."""
        return {name: m.stack for name, m in self._media.items() if m.stack is not None}

    # --- what a script sees (Stage) ------------------------------------------------------

    @property
    def clock(self) -> Clock:
        return self.scheduler

    @property
    def sessions(self) -> dict[str, OperatorSession]:
        return self.operator.sessions

    @property
    def script(self) -> str:
        return self.options.script

    @property
    def duration_s(self) -> float:
        return self.options.duration_s

    @property
    def cycle_s(self) -> float:
        if self.fixed_cycle is None:
            raise ConfigError(f"{self.scenario.swarm} runs the multi-hop TDMA: no fixed cycle")
        return self.fixed_cycle.cycle_s

    def vehicle_limits(self, rov: str) -> VehicleParams:
        model = self.rovs[rov].model
        assert model is not None  # virtual time flies the built-in model
        return model.params

    # --- positions, logs ----------------------------------------------------------------

    def position(self, name: str) -> Position:
        rov = self.rovs.get(name)
        return rov.vehicle.position if rov is not None else self._fixed[name]

    def log(self, event: dict[str, Any]) -> None:
        if self.options.trace is not None:
            self.options.trace({"t": self.scheduler.now, **event})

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
        header = run_header(
            self.scenario.swarm, self.profile.name, self.options.seed, duration, wall_seconds
        )
        repaired = sum(medium.repaired for medium in self._media.values())
        links = links_section(self.scenario, self.channels, duration)
        for ledger in self.attacks.values():  # the attacker's directions are in its section
            links = {k: v for k, v in links.items() if ledger.attacker.name not in k.split("->")}
        if self.fixed_cycle is not None:
            return {
                **header,
                "cycle_ms": round(self.fixed_cycle.cycle_s * 1000, 2),
                "trunk_bytes": self.fixed_cycle.trunk_len,
                "frames_repaired": repaired,
                "links": links,
                **self.recorder.sections(duration),
                **self._auth_section(),
                **self._attack_section(duration),
            }
        stacks = self.stacks
        return {
            **header,
            "trunk_bytes": min(self.plan.trunk.values()),
            "frames_repaired": repaired,
            "links": links,
            **self.recorder.sections(duration),
            "rovs": self._rov_sections(duration),
            "routing": {name: dict(stack.routing.counts) for name, stack in stacks.items()},
            "queue_drops": {name: stack.dropped for name, stack in stacks.items()},
            **self._auth_section(),
            **self._attack_section(duration),
        }

    def _attack_section(self, duration: float) -> dict[str, Any]:
        """The report's ``attack`` (:meth:`~umci.simnet.attack.AttackLedger.section`),
        only when an attacker ran, so that a run without one reports as it did."""
        if not self.attacks:
            return {}
        return {"attack": {link: a.section(duration) for link, a in self.attacks.items()}}

    def _auth_section(self) -> dict[str, Any]:
        """The report's ``auth`` when the scenario authenticates its frames: each node's
        frames accepted and refused by cause (:func:`~umci.assembly.medium.auth_figures`),
        the operator first; nothing otherwise, so that a plain run's report is as it was."""
        if self.plan.topology.auth is None:
            return {}
        return {
            "auth": {
                name: auth_figures(medium.auth.counts)
                for name, medium in self._media.items()
                if medium.auth is not None
            }
        }

    def _rov_sections(self, duration: float) -> dict[str, Any]:
        """The report's ``rovs`` (:func:`~umci.simnet.report.rov_section`); the first
        status in simulated seconds, as the real-time report counts from the command."""
        rovs = {}
        for rov in self.scenario.rovs:
            record = self.recorder.records[rov.name]
            delays = self.command_delays[rov.name]
            rovs[rov.name] = rov_section(
                self.scenario.hops(rov.name),
                status_intervals(record.statuses, 0.0, duration),
                record.statuses[0] if record.statuses else None,
                record.images,
                record.image_bytes,
                duration,
                undecodable=Undecodable(
                    self.operator.sessions[rov.name].undecodable,
                    self.rovs[rov.name].session.undecodable,
                ),
                status_interval_bound_s=round(self.plan.status_bound_s(rov.name), 3),
                status_interval_typical_s=round(self.plan.typical_interval_s(rov.name), 3),
                command_delay_ms_mean=round(mean_std(delays)[0] * 1000, 1),
            )
        return rovs


def _check(scenario: Scenario, profile: Profile, options: SimOptions, one_link: bool) -> None:
    """Refuse what the scenario cannot run: relays need addressed frames, the paper's
    frames carry no address, and only a relay can be lost."""
    if one_link:
        if options.script == "relay-loss":
            raise ConfigError(
                f"{scenario.swarm} has no relay: relay-loss is for multi-hop scenarios"
            )
        if profile.framing is Framing.PAPER and len(scenario.rovs) != 1:
            raise ConfigError("the paper profile's frames carry no address: one ROV only")
    elif profile.framing is not Framing.UMCI:
        raise ConfigError(
            f"the {profile.name} profile's frames carry no addresses, which "
            "relays need: use the default profile"
        )


def simulate(scenario: Scenario, options: SimOptions) -> dict[str, Any]:
    """Run ``scenario`` for ``options.duration_s`` of virtual time; return the report."""
    return World(scenario, options).run()
