"""The swarm as the stack sees it: nodes, links and each link's modem, as plain data.

The scenario schema (:mod:`umci.config`) checks a file and builds a
:class:`Topology` from it (``Scenario.topology()``); the stack reads only this, so
the protocol core depends on no parser, no schema and no file format, and a test
can build a topology by hand. It holds the swarm's frame authentication too (the
key read from the scenario's key file). The topology is a tree rooted at the operator (the
schema has checked that): each link's master is its end nearer the operator, the
parent of the link's other nodes, its slaves.

:func:`airtime_s` is the one air-time formula: every sizing of a cycle, an exchange
or a burst, and every simulated or emulated medium, times a transmission with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

from umci.errors import ConfigError
from umci.stack.frame_auth import AuthParams
from umci.stack.recovery import Position

#: A modem's latency stays within this many jitter deviations of its typical value.
JITTER_BOUND_SIGMAS = 4.0


class Named(Protocol):
    """A swarm's node or link, as the topology or the schema holds it."""

    @property
    def name(self) -> str: ...


N = TypeVar("N", bound=Named)


def by_name(items: Sequence[N], name: str, *, kind: str, swarm: str) -> N:
    """The ``kind`` (node, link) of ``swarm`` called ``name``; a :class:`ConfigError`
    naming those there are if none is (the topology and the schema look up alike)."""
    for item in items:
        if item.name == name:
            return item
    names = ", ".join(item.name for item in items)
    raise ConfigError(f"swarm {swarm} has no {kind} {name!r} ({kind}s: {names})")


@dataclass(frozen=True)
class LinkModel:
    """The modem physics a link's stack sizes its frames, slots and waits from.

    A subset of the scenario's modem model: the bit error rate and the other
    channel physics are the simulator's, not the protocol's.
    """

    bit_rate_bps: float
    #: A fixed delay before each transmission.
    intrinsic_delay_ms: float
    #: The deviation of that delay.
    jitter_ms: float
    propagation_ms_per_m: float
    max_range_m: float
    #: The range the medium allows: ``max_range_m``, shorter for light in turbid water.
    effective_max_range_m: float
    tx_fifo_bytes: int
    #: Largest frame payload.
    mtu_bytes: int
    #: Bytes the modem needs after each packet and sends with it (the S100's CR LF).
    terminator_bytes: int = 0
    #: The rate a driver feeds the modem a packet at, when the modem sends only once it
    #: has the whole packet (None: the packet is handed over at once).
    feed_bps: float | None = None

    @property
    def jitter_bound_ms(self) -> float:
        """The most the modem's latency strays from its typical value: 4 jitter deviations.

        The simulator draws jitter from a normal cut there, so a TDMA slot that waits
        this long for a reply cannot overlap the next one.
        """
        return JITTER_BOUND_SIGMAS * self.jitter_ms


def airtime_s(model: LinkModel, frame_bytes: int, *, packets: int = 1) -> float:
    """Seconds ``frame_bytes`` of frames are on the air, sent as ``packets``
    transmissions, each followed by the modem's terminator.

    ``packets=0`` times bytes that already hold their terminators (what a driver
    wrote to a transparent modem), or part of a packet.
    """
    return (frame_bytes + packets * model.terminator_bytes) * 8 / model.bit_rate_bps


@dataclass(frozen=True)
class TopologyNode:
    """One node: its name, its address on the wire and where it starts."""

    name: str
    #: 4 bits on the wire: 0 is the operator, 1..14 the ROVs.
    address: int
    is_operator: bool
    #: The configured (start) position, in the operator modem's NED frame.
    position: Position


@dataclass(frozen=True)
class TopologyLink:
    """One medium joining nodes: its master polls the others (its slaves)."""

    name: str
    #: Every node on the link, master included, in the scenario's order.
    nodes: tuple[str, ...]
    master: str
    model: LinkModel

    @property
    def slaves(self) -> tuple[str, ...]:
        """The nodes the master polls, in order."""
        return tuple(node for node in self.nodes if node != self.master)


@dataclass(frozen=True)
class Topology:
    """The swarm's nodes and links, and the tree queries the stack asks of them.

    At most 15 nodes: linear scans are cheap and keep it plain data.
    """

    swarm: str
    nodes: tuple[TopologyNode, ...]
    links: tuple[TopologyLink, ...]
    #: How every frame of the swarm is authenticated (None: it is not), one key for all:
    #: frames cross relays end to end (:mod:`umci.stack.frame_auth`).
    auth: AuthParams | None = None

    def node(self, name: str) -> TopologyNode:
        """The node called ``name``."""
        return by_name(self.nodes, name, kind="node", swarm=self.swarm)

    @property
    def operator(self) -> TopologyNode:
        """The one operator."""
        return next(node for node in self.nodes if node.is_operator)

    @property
    def rovs(self) -> tuple[TopologyNode, ...]:
        """Every ROV, in the scenario's order."""
        return tuple(node for node in self.nodes if not node.is_operator)

    def link(self, name: str) -> TopologyLink:
        """The link called ``name``."""
        return by_name(self.links, name, kind="link", swarm=self.swarm)

    def links_of(self, name: str) -> tuple[TopologyLink, ...]:
        """The links ``name`` is on, in order."""
        self.node(name)
        return tuple(link for link in self.links if name in link.nodes)

    def parent(self, name: str) -> tuple[str, str] | None:
        """``(parent node, link)`` toward the operator; None for the operator."""
        self.node(name)
        for link in self.links:
            if name in link.nodes and link.master != name:
                return link.master, link.name
        return None

    def children(self, name: str) -> tuple[str, ...]:
        """The nodes ``name`` polls as master, in link then node order."""
        self.node(name)
        return tuple(child for link in self.links if link.master == name for child in link.slaves)

    def path_to(self, name: str) -> tuple[str, ...]:
        """Node names from the operator down to ``name``, both included."""
        path = [name]
        step = self.parent(name)
        while step is not None:
            path.append(step[0])
            step = self.parent(step[0])
        return tuple(reversed(path))

    def hops(self, name: str) -> int:
        """Number of links between the operator and ``name`` (0 for the operator)."""
        return len(self.path_to(name)) - 1
