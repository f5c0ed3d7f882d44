"""A node's medium access: the operator's fixed cycle on one link, or the multi-hop TDMA.

A medium takes what the node's modems hear (:meth:`receive`, per link, with the
sender when the channel knows it) and transmits through the ``transmit(link,
frames)`` callable it is given: one transmission on ``link``, made of ``frames``
(the simulator's channel counts them one by one; the real-time runtime joins them
into the one packet its link plugin sends). What differs between one link and many
lives here, and nowhere above:

* :class:`FixedCycle`: the operator of a one-link scenario polls each ROV in turn
  every cycle (:class:`~umci.stack.cycle.OperatorCycle`), and a ROV
  (:class:`OneLinkRov`) answers on the link itself;
* :class:`Stacked`: every node of a multi-hop scenario has its
  :class:`~umci.stack.node.NodeStack` (routes, the TDMA of the links it masters, the
  per-flow queues), and a ROV's PDUs go through it (:class:`StackedRov`).

When the swarm authenticates its frames, every medium is given its node's
:class:`~umci.stack.frame_auth.FrameAuth` and says what it refused per link
(:attr:`Medium.verdicts`), beside what single-bit repair saved.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from umci.stack.clock import Clock
from umci.stack.cycle import Events, OneLink, OperatorCycle
from umci.stack.frame import OPERATOR_ADDRESS, Frame
from umci.stack.frame_auth import FrameAuth, Verdict
from umci.stack.node import Deliver as FrameDeliver
from umci.stack.node import NodeStack
from umci.stack.operator_session import OperatorSession
from umci.stack.plan import Plan

Transmit = Callable[[str, Sequence[bytes]], None]
"""``transmit(link, frames)``: one transmission on ``link``, made of ``frames``."""
Deliver = Callable[[list[bytes]], None]
"""``deliver(payloads)``: the PDUs for this node that one reception brought."""


class Medium(Protocol):
    """What a runtime needs of a node's medium access."""

    @property
    def stack(self) -> NodeStack | None:
        """The node's stack on a multi-hop scenario (None: the fixed cycle)."""

    @property
    def repaired(self) -> int:
        """Frames saved by single-bit repair so far."""

    @property
    def auth(self) -> FrameAuth | None:
        """The node's frame authentication (None: frames are not authenticated)."""

    @property
    def verdicts(self) -> Mapping[str, Counter[Verdict]]:
        """Frame authentication's verdicts on the frames the node took, per link (none
        when frames are not authenticated)."""

    def receive(self, link: str, packet: bytes, sender: str | None = None) -> None:
        """One transmission the node's modem on ``link`` heard (maybe damaged)."""

    def start(self) -> None:
        """Start the medium access (the links this node masters)."""


class FixedCycle:
    """The operator's side of one link: its sessions polled in turn every cycle."""

    stack = None

    def __init__(
        self,
        link: OneLink,
        link_name: str,
        clock: Clock,
        sessions: dict[str, OperatorSession],
        addresses: dict[str, int],
        transmit: Transmit,
        events: Events,
        auth: FrameAuth | None = None,
    ):
        self.link_name = link_name
        self.auth = auth
        self.cycle = OperatorCycle(
            link,
            clock,
            sessions,
            addresses,
            lambda frame: transmit(link_name, (frame,)),
            events,
            auth,
        )

    @property
    def repaired(self) -> int:
        return self.cycle.repaired

    @property
    def verdicts(self) -> Mapping[str, Counter[Verdict]]:
        return _one_link_verdicts(self.link_name, self.auth)

    def receive(self, link: str, packet: bytes, sender: str | None = None) -> None:
        self.cycle.receive(packet, sender)

    def start(self) -> None:
        """Nothing: the cycle is the operator's driver, started with its sessions."""


class OneLinkRov:
    """A ROV's side of one link: it answers on the link itself, framed as the profile says."""

    stack = None

    def __init__(
        self,
        link: OneLink,
        link_name: str,
        address: int,
        transmit: Transmit,
        deliver: Deliver,
        *,
        clock: Clock,
        auth: FrameAuth | None = None,
    ):
        self.link = link
        self.link_name = link_name
        self.address = address
        self.transmit = transmit
        self.deliver = deliver
        self.clock = clock
        self.auth = auth
        self.repaired = 0

    @property
    def verdicts(self) -> Mapping[str, Counter[Verdict]]:
        return _one_link_verdicts(self.link_name, self.auth)

    def send(self, pdus: list[bytes]) -> None:
        """The session's PDUs, together in one transmission to the operator."""
        if pdus:
            packet = self.link.packet(pdus, self.address, OPERATOR_ADDRESS, self.auth)
            self.transmit(self.link_name, packet)

    def receive(self, link: str, packet: bytes, sender: str | None = None) -> None:
        """The good frames addressed to this ROV go up, even none: the core then takes
        its turn (events, an image to code) as after any reception."""
        frames, repaired = self.link.split(packet, self.address, self.auth, self.clock.now)
        self.repaired += repaired
        self.deliver([frame.payload for frame in frames])

    def start(self) -> None:
        """Nothing: the operator's cycle clocks the link."""


class Stacked:
    """A node's :class:`~umci.stack.node.NodeStack` on a multi-hop scenario."""

    def __init__(
        self,
        plan: Plan,
        name: str,
        clock: Clock,
        transmit: Transmit,
        deliver: FrameDeliver,
        auth: FrameAuth | None = None,
    ):
        """``deliver(frame)``: each frame for this node, as the stack takes it."""
        self.auth = auth
        self.stack: NodeStack = NodeStack(
            plan,
            name,
            clock,
            lambda link, packet: transmit(link, (packet,)),
            deliver,
            repair=plan.profile.repair_single_bit,
            auth=auth,
        )

    @property
    def repaired(self) -> int:
        return self.stack.repaired

    @property
    def verdicts(self) -> Mapping[str, Counter[Verdict]]:
        return self.stack.verdicts if self.auth is not None else {}

    def receive(self, link: str, packet: bytes, sender: str | None = None) -> None:
        self.stack.receive(link, packet)

    def start(self) -> None:
        self.stack.start()


class StackedRov(Stacked):
    """A ROV's stack: its own PDUs go to the operator through it, one frame each, and
    the frames for it come up one by one (the stack relays the others')."""

    def __init__(
        self,
        plan: Plan,
        name: str,
        clock: Clock,
        transmit: Transmit,
        deliver: Deliver,
        auth: FrameAuth | None = None,
    ):
        super().__init__(plan, name, clock, transmit, lambda frame: deliver([frame.payload]), auth)

    def send(self, pdus: list[bytes]) -> None:
        for pdu in pdus:
            self.stack.send(Frame(pdu, self.stack.address, OPERATOR_ADDRESS))


def _one_link_verdicts(link: str, auth: FrameAuth | None) -> Mapping[str, Counter[Verdict]]:
    """On one link, every frame a node checks came from it."""
    return {} if auth is None else {link: auth.counts}


def auth_figures(counts: Mapping[Verdict, int]) -> dict[str, Any]:
    """A node's (or a link's) frames under frame authentication, as both runtimes report
    them: how many were accepted, and how many refused by cause, every cause named."""
    return {
        "accepted": counts.get(Verdict.ACCEPTED, 0),
        "rejected": {v.value: counts.get(v, 0) for v in Verdict if v is not Verdict.ACCEPTED},
    }
