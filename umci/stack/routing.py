"""Routing: which link and neighbour a frame goes to next, from the swarm's tree.

Addresses are the ``umci`` frame's 4 bits: 0 the operator, 1..14 the ROVs, 15
broadcast (:mod:`umci.stack.frame`). The topology is a tree rooted at the operator
(:meth:`umci.stack.topology.Topology.parent`), so every node's table is static: a frame for
a node below it goes down the link toward that node's branch, a frame for any other
node of the swarm goes up to its parent. Two rules keep frames from wandering:

* a frame is never sent back over the link it arrived on (a bounce could only
  loop in a tree); it is dropped and counted;
* a frame for an address that is no node of the swarm is dropped where it is met
  and counted, not passed up for the operator to discard.

Broadcast travels down only: the operator's broadcast is delivered at every node and
forwarded on each link where that node is master, so every ROV receives it once.
Sans-IO like the rest of :mod:`umci.stack`: :meth:`RoutingTable.route` decides, the
link layer moves the bytes.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from umci.stack.frame import BROADCAST_ADDRESS
from umci.stack.topology import Topology


@dataclass(frozen=True)
class Hop:
    """The next step of a frame: the link to send it on and the neighbour it is for."""

    link: str
    #: The neighbour's address, or BROADCAST_ADDRESS for every node on the link.
    neighbour: int


@dataclass(frozen=True)
class Route:
    """What to do with a frame: take it here, and where to send it on (maybe nowhere)."""

    deliver: bool
    forward: tuple[Hop, ...] = ()
    #: Why the frame goes no further when it is neither delivered nor forwarded.
    dropped: str = ""


@dataclass
class RoutingTable:
    """One node's static routes."""

    address: int
    #: Toward the operator (None on the operator).
    upstream: Hop | None
    #: Each address below this node and the hop toward it.
    downstream: dict[int, Hop]
    #: The links on which this node is master (broadcast goes down each of them).
    downlinks: tuple[str, ...]
    #: Every address of the swarm.
    known: frozenset[int]
    #: Frames routed, by outcome: delivered, forwarded, unknown, bounce.
    counts: Counter[str] = field(default_factory=Counter)

    @classmethod
    def from_topology(cls, topology: Topology, name: str) -> RoutingTable:
        """The table of node ``name``, derived from the topology's links."""
        node = topology.node(name)
        parent = topology.parent(name)
        upstream = None
        if parent is not None:
            upstream = Hop(parent[1], topology.node(parent[0]).address)
        downstream: dict[int, Hop] = {}
        for other in topology.nodes:
            path = topology.path_to(other.name)
            if name in path and other.name != name:
                child = path[path.index(name) + 1]
                link = topology.parent(child)
                if link is not None:
                    downstream[other.address] = Hop(link[1], topology.node(child).address)
        downlinks = tuple(link.name for link in topology.links if link.master == name)
        return cls(
            address=node.address,
            upstream=upstream,
            downstream=downstream,
            downlinks=downlinks,
            known=frozenset(n.address for n in topology.nodes),
        )

    def next_hop(self, dst: int) -> Hop | None:
        """Where a frame for the unicast address ``dst`` goes from here (None: nowhere)."""
        if dst == self.address or dst not in self.known:
            return None
        return self.downstream.get(dst, self.upstream)

    def route(self, dst: int, arrived_on: str | None = None) -> Route:
        """Decide for a frame for ``dst`` that arrived on link ``arrived_on`` (None: made here)."""
        if dst == BROADCAST_ADDRESS:
            upstream = self.upstream.link if self.upstream is not None else None
            if arrived_on is not None and arrived_on != upstream:
                return self._drop("bounce")  # broadcast only travels down
            hops = tuple(Hop(link, BROADCAST_ADDRESS) for link in self.downlinks)
            deliver = arrived_on is not None
            self.counts["delivered"] += deliver
            self.counts["forwarded"] += bool(hops)
            return Route(deliver=deliver, forward=hops)
        if dst == self.address:
            self.counts["delivered"] += 1
            return Route(deliver=True)
        if dst not in self.known:
            return self._drop("unknown")
        hop = self.next_hop(dst)
        if hop is None or hop.link == arrived_on:
            return self._drop("bounce")
        self.counts["forwarded"] += 1
        return Route(deliver=False, forward=(hop,))

    def _drop(self, why: str) -> Route:
        self.counts[why] += 1
        return Route(deliver=False, dropped=why)
