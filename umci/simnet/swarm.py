"""A multi-hop scenario in virtual time: routing, relays and the TDMA of every link.

Every node is a :class:`~umci.stack.node.NodeStack` (routes, the TDMA of the links it
masters, per-flow queues) on the virtual clock, and every link a
:class:`~umci.models.channel.Channel`: the same stack objects as ``umci node`` runs
on the wall clock, with channels in place of Zenoh and modems. The operator's
sessions are self-clocked end to end (:class:`~umci.stack.poller.OperatorPoller`);
the ROVs are the same :class:`~umci.assembly.rov_core.RovCore` objects as in the one-link
world. Figures the link models imply (trunks, the status bound, the typical status
interval) come from :class:`~umci.stack.plan.Plan`.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Any

from umci.assembly.rov_core import RovCore, node_position
from umci.config import Scenario
from umci.errors import ConfigError
from umci.models.channel import Channel, link_rng, mean_std
from umci.simnet.report import Recorder, links_section, run_header, status_intervals
from umci.simnet.scheduler import Scheduler
from umci.simnet.swarm_script import SwarmScript
from umci.simnet.world import SimOptions
from umci.stack.frame import OPERATOR_ADDRESS, Frame, Framing
from umci.stack.node import NodeStack
from umci.stack.operator_session import OperatorEvent, OperatorParams, OperatorSession
from umci.stack.plan import Plan
from umci.stack.poller import OperatorPoller
from umci.stack.profile import PROFILES, Profile
from umci.stack.recovery import Position, RecoveryParams
from umci.stack.rov_session import RovParams

if TYPE_CHECKING:  # a run with no record loads no writer
    from umci.simnet.recording import SimRecording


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
        models = {link.name: scenario.modem_of(link.name) for link in scenario.links}
        if options.ber is not None:
            models = {k: m.model_copy(update={"ber": options.ber}) for k, m in models.items()}
        self.plan = Plan(scenario, self.profile, models)
        self.trunk = self.plan.trunk
        self.channels = {
            link.name: Channel(
                link.name,
                models[link.name],
                list(link.nodes),
                scheduler=self.scheduler,
                rng=link_rng(options.seed, link.name, scenario),
                position=self.position,
                deliver=lambda receiver, sender, packet, name=link.name: self.stacks[
                    receiver
                ].receive(name, packet),
                terminator_bytes=models[link.name].terminator_bytes,
                trace=options.trace,
            )
            for link in scenario.links
        }
        self.stacks = {
            node.name: NodeStack(
                self.plan,
                node.name,
                self.scheduler,
                lambda link, packet, name=node.name: self._transmit(name, link, packet),
                repair=self.profile.repair_single_bit,
            )
            for node in scenario.nodes
        }
        self.rovs = {rov.name: self._make_rov(rov.name) for rov in scenario.rovs}
        #: Where the nodes that do not move are (the channel asks for every frame).
        self._fixed = {n.name: node_position(n) for n in scenario.nodes if n.name not in self.rovs}
        self.recorder = Recorder(self.rovs, self.log)
        self.bounds = {r.name: self.plan.status_bound_s(r.name) for r in scenario.rovs}
        self.typical = {r.name: self.plan.typical_interval_s(r.name) for r in scenario.rovs}
        self.recording = self._recording()
        self.sessions = {
            r.name: OperatorSession(self._operator_params(r.name)) for r in scenario.rovs
        }
        self._sent: dict[str, deque[tuple[bytes, float]]] = {r.name: deque() for r in scenario.rovs}
        self.command_delays: dict[str, list[float]] = {r.name: [] for r in scenario.rovs}
        self.poller = OperatorPoller(
            self.plan,
            self.scheduler,
            self.stacks[scenario.operator.name],
            self.sessions,
            self._collect,
            sent=lambda name, pdu: self._sent[name].append((pdu, self.scheduler.now)),
        )
        SwarmScript(self).start()
        self.poller.start()
        for stack in self.stacks.values():
            stack.start()

    # --- construction ----------------------------------------------------------------

    def _recording(self) -> SimRecording | None:
        """The run's record, if asked for (:mod:`umci.simnet.recording`)."""
        if self.options.record is None:
            return None
        from umci.simnet.recording import SimRecording

        recording = SimRecording(
            self.options.record,
            self.scenario,
            self.scheduler,
            self.rovs,
            typical_s=self.typical,
            bound_s=self.bounds,
            run=self.options.run_metadata(),
        )
        for channel in self.channels.values():
            channel.trace = recording.channel_trace(self.options.trace)
        return recording

    def _operator_params(self, name: str) -> OperatorParams:
        """The one-link defaults, with an acceptance timeout long enough for the path."""
        return OperatorParams(
            trunk_len=self.trunk[name],
            compact_sticks=self.profile.compact_sticks,
            accept_timeout_s=self.plan.accept_timeout_s(name, OperatorParams().accept_timeout_s),
        )

    def _make_rov(self, name: str) -> RovCore:
        stack = self.stacks[name]

        def send(pdus: list[bytes]) -> None:
            for pdu in pdus:
                stack.send(Frame(pdu, stack.address, OPERATOR_ADDRESS))

        params = RovParams(
            trunk_len=self.trunk[name],
            report_recovery=self.profile.report_recovery,
            status_first=self.profile.status_first,
            recovery=RecoveryParams(timeout_s=self.plan.heartbeat_timeout_s(name)),
        )
        spec = self.scenario.node(name)
        rov = RovCore(self.scheduler, spec, params, seed=self.options.seed, send=send, log=self.log)

        def deliver(frame: Frame) -> None:
            self._command_delay(name, frame.payload)
            rov.receive([frame.payload])

        stack.deliver = deliver
        return rov

    def _transmit(self, node: str, link: str, packet: bytes) -> None:
        self.channels[link].send(node, packet)

    # --- what the operator sees --------------------------------------------------------

    def _collect(self, name: str, events: list[OperatorEvent]) -> None:
        self.recorder.collect(name, events)
        if self.recording is not None:
            self.recording.operator(name, events)

    def _command_delay(self, name: str, payload: bytes) -> None:
        """From the operator's send request to the ROV, for the PDU just received."""
        sent = self._sent[name]
        while sent:
            pdu, at = sent.popleft()
            if pdu == payload:
                self.command_delays[name].append(self.scheduler.now - at)
                return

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
        links = links_section(self.scenario, self.channels, duration)
        sections = self.recorder.sections(duration)
        rovs = {}
        for rov in self.scenario.rovs:
            record = self.recorder.records[rov.name]
            delays = self.command_delays[rov.name]
            rovs[rov.name] = {
                "hops": self.scenario.hops(rov.name),
                **status_intervals(record.statuses, 0.0, duration),
                # When the operator first heard it (simulated seconds), as the real-time
                # report counts from the command; None if it never was.
                "first_status_s": round(record.statuses[0], 3) if record.statuses else None,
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
            "frames_repaired": sum(stack.repaired for stack in self.stacks.values()),
            "links": links,
            **sections,
            "rovs": rovs,
            "routing": {name: dict(stack.routing.counts) for name, stack in self.stacks.items()},
            "queue_drops": {name: stack.dropped for name, stack in self.stacks.items()},
        }
