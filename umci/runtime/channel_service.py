"""``umci simnet``: the simulated media of a scenario, in real time, on Zenoh.

Each link of the scenario is the virtual-time simulator's
:class:`~umci.models.channel.Channel`, built as the simulator builds it
(:func:`umci.assembly.channels.link_channel`: airtime, modem latency and jitter,
propagation, range, bit errors, collisions, half duplex, TX FIFO), driven by the
wall clock (:class:`~umci.runtime.clock.RealTimeClock`) instead of the virtual one.
What a node's simulated modem transmits arrives on
``simnet/<link>/<node>/air``; what reaches a modem leaves on
``simnet/<link>/<node>/heard`` (attachment: the sender); every channel event goes to
``simnet/events``, and a query on ``simnet/stats`` gets each link direction's
traffic in the schema of ``umci sim``'s report (throughput, delay, jitter,
inter-arrival), so real and virtual time can be compared figure by figure.
Positions are the scenario's until a node publishes its ``<node>/nav/pose``.

Zenoh's callbacks run on its own threads; they only hand the bytes to the asyncio
loop, where all the channel state lives, through a bounded
:class:`~umci.runtime.untrusted.Handoff`. Every sample is anyone's: what is not
a possible transmission (empty, larger than the link's modem takes at once, from a
node not on the link) or pose (larger than a pose, not one, not finite, of an
unknown node) is refused, counted by kind under ``refused`` in the ``simnet/stats``
answer and logged once per kind every few seconds, so a client can neither hold a
medium beyond one transmission nor grow the service with a flood.

``attack`` puts the simulator's attacker (:class:`~umci.models.attacker.Attacker`) on
links, as ``umci sim --attack`` does: its modem joins the channel, hears what reaches
it and injects its frames in real time; what it did is under ``attack`` in the
``simnet/stats`` answer (the nodes count their refusals, ``auth_<cause>``, in their own
logs and state keys: the service does not hold the swarm's key's verdicts).
"""

from __future__ import annotations

import asyncio
import functools
import logging
import random
from collections.abc import Sequence
from typing import Any

import zenoh

from umci import keys
from umci.assembly.channels import link_channel, modem_models
from umci.config import Scenario
from umci.errors import ConfigError, DecodeError
from umci.models.attacker import ATTACKER, Attacker, AttackParams, placement, swarm_trailer
from umci.models.channel import Channel
from umci.runtime import messages
from umci.runtime.clock import RealTimeClock
from umci.runtime.untrusted import POSE_MAX_BYTES, Handoff, Refusals, max_air_bytes
from umci.simnet.report import direction_report
from umci.stack.frame import Framing, encode_frame, split_packet
from umci.stack.recovery import Position

log = logging.getLogger(__name__)


class ChannelService:
    """The channels of one scenario on one session."""

    def __init__(
        self,
        scenario: Scenario,
        session: zenoh.Session,
        loop: asyncio.AbstractEventLoop,
        *,
        seed: int = 1,
        ber: float | None = None,
        events: bool = True,
        attack: Sequence[str] = (),
        attack_params: AttackParams | None = None,
    ):
        self.scenario = scenario
        self.session = session
        self.clock = RealTimeClock(loop)
        self.swarm = scenario.swarm
        self.positions: dict[str, Position] = {
            n.name: n.position for n in scenario.topology().nodes
        }
        #: Samples refused, by kind (see the module).
        self.refused = Refusals(log)
        self._handoff = Handoff(self.clock.call_soon, self.refused)
        self.channels: dict[str, Channel] = {}
        #: Per link, the largest packet a modem may put on its air.
        self.max_air: dict[str, int] = {}
        for name, model in modem_models(scenario, ber).items():
            self.max_air[name] = max_air_bytes(scenario.modem_of(name))
            self.channels[name] = link_channel(
                scenario,
                name,
                model,
                clock=self.clock,
                seed=seed,
                position=self.positions.__getitem__,
                deliver=functools.partial(self._deliver, name),
                trace=self._event if events else None,
            )
        #: Each attacked link's attacker (see the module).
        self.attackers = self._attackers(attack, attack_params or AttackParams(), seed)
        self._events = session.declare_publisher(
            keys.simnet_events(self.swarm), encoding=zenoh.Encoding(messages.MSGPACK)
        )
        # Events are packed and sent only while someone listens (half the work per frame).
        self._events_wanted = False
        self._events_listener = self._events.declare_matching_listener(self._on_matching)
        self._subscribers = [
            session.declare_subscriber(keys.simnet_air_all(self.swarm), self._on_air),
            session.declare_subscriber(keys.nav_pose_all(self.swarm), self._on_pose),
        ]
        self._stats = session.declare_queryable(keys.simnet_stats(self.swarm), self._on_stats)
        #: When the first transmission came: throughputs are over the time since then.
        self.first_tx: float | None = None
        self._token = session.liveliness().declare_token(keys.simnet_alive(self.swarm))

    def _attackers(
        self, links: Sequence[str], params: AttackParams, seed: int
    ) -> dict[str, Attacker]:
        """An attacker on each of ``links``, amid its nodes, seeded as in ``umci sim``."""
        attackers: dict[str, Attacker] = {}
        for link in links:
            channel = self.channels.get(link)
            if channel is None or link in attackers:
                why = "one attacker a link" if link in attackers else "no such link"
                raise ConfigError(f"--attack {link}: {why} ({', '.join(self.channels)})")
            name = f"{ATTACKER}-{link}"
            if name in self.positions:
                raise ConfigError(f"--attack {link}: the scenario has a node named {name}")
            self.positions[name] = placement(self.scenario, link)
            attackers[link] = Attacker(
                channel,
                params,
                clock=self.clock,
                rng=random.Random(f"{seed}:attack:{link}"),
                trailer=swarm_trailer(self.scenario),
                name=name,
            )
            attackers[link].start()
        return attackers

    def close(self) -> None:
        """Stop listening and withdraw the liveliness token."""
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._token.undeclare()
        self._stats.undeclare()
        self._events_listener.undeclare()
        self._events.undeclare()

    # --- from Zenoh's threads -------------------------------------------------------

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        self._events_wanted = status.matching

    def _on_air(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        parsed = keys.parse(key)
        channel = None if parsed is None or parsed.link is None else self.channels.get(parsed.link)
        if parsed is None or parsed.node is None or channel is None:
            self.refused.refuse("air_unknown", f"{key[:100]}: no such link")
            return
        if parsed.node not in channel.nodes:
            self.refused.refuse("air_unknown", f"{key[:100]}: the node is not on the link")
            return
        size, most = len(sample.payload), self.max_air[channel.name]
        if not self.refused.within("air", size, most, f"{key}: a {size}-byte packet"):
            return
        self._handoff.submit(key, self._air, channel, parsed.node, sample.payload.to_bytes())

    def _on_pose(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        parsed = keys.parse(key)
        if parsed is None or parsed.node not in self.positions:
            self.refused.refuse("pose_unknown", f"{key[:100]}: not a node of the scenario")
            return
        if len(sample.payload) > POSE_MAX_BYTES:
            self.refused.refuse(
                "pose_too_large", f"{key}: {len(sample.payload)} bytes (a pose is 62)"
            )
            return
        self._handoff.submit(key, self._pose, parsed.node, sample.payload.to_bytes())

    def _on_stats(self, query: zenoh.Query) -> None:
        if not self._handoff.submit("a stats query", self._answer_stats, query):
            try:  # every query gets an answer, even one that comes in a flood
                query.reply_err(messages.pack({"error": "the channel service is busy"}))
            finally:
                query.drop()

    # --- on the loop -------------------------------------------------------------------

    def _air(self, channel: Channel, node: str, packet: bytes) -> None:
        """A modem transmits: one packet, cut into its frames for per-frame accounting."""
        found, _ = split_packet(packet, Framing.UMCI)
        frames = [encode_frame(f) for f in found]
        body = b"".join(frames)
        if frames and packet.endswith(body):
            # A device header before the frames (the emulated S2CR's) rides with the first.
            frames[0] = packet[: len(packet) - len(body)] + frames[0]
        else:
            frames = [packet]  # not UMCI frames: carry the bytes as they are
        if self.first_tx is None:
            self.first_tx = self.clock.now
        channel.send(node, *frames)

    def _pose(self, node: str, data: bytes) -> None:
        try:
            self.positions[node] = messages.decode_pose(data)
        except DecodeError as exc:
            self.refused.refuse("pose_invalid", f"a pose of {node}: {exc}")

    def _deliver(self, link: str, receiver: str, sender: str, packet: bytes) -> None:
        attacker = self.attackers.get(link)
        if attacker is not None and receiver == attacker.name:
            attacker.heard(packet)
            return
        self.session.put(
            keys.simnet_heard(self.swarm, link, receiver),
            packet,
            attachment=messages.pack({"from": sender, "link": link}),
        )

    def _event(self, event: dict[str, Any]) -> None:
        if self._events_wanted:
            self._events.put(messages.pack(event))

    def _answer_stats(self, query: zenoh.Query) -> None:
        try:
            query.reply(query.key_expr, messages.pack(self.report()))
        finally:
            query.drop()

    def report(self) -> dict[str, Any]:
        """Each link direction's figures since the first transmission, as ``umci sim``
        reports them."""
        duration = self.clock.now - self.first_tx if self.first_tx is not None else 0.0
        attack = {link: a.counts.figures() for link, a in self.attackers.items()}
        return {
            "duration_s": round(duration, 3),
            "refused": self.refused.counts(),
            "links": {
                key: direction_report(s, duration) if duration > 0 else {}
                for channel in self.channels.values()
                for key, s in channel.stats.items()
            },
            **({"attack": attack} if attack else {}),
        }

    def stats(self) -> dict[str, Any]:
        """Frames sent, received and lost per direction of every link."""
        return {
            key: {"sent": s.frames_sent, "received": s.frames_received, "lost": dict(s.lost)}
            for channel in self.channels.values()
            for key, s in channel.stats.items()
        }
