"""What a swarm's link models imply for its multi-hop TDMA: trunks, slots, bounds.

Every node derives the same figures from the same topology, in the simulator and in
the real-time runtime alike: the trunk each ROV's images are cut into, the TDMA
master of each link (its slaves, what lies below each, its worst-case exchange),
the status interval the MAC guarantees a ROV (:meth:`Plan.status_bound_s`) and the
one to expect (:meth:`Plan.typical_interval_s`), from which the operator's patience
and the ROVs' heartbeat timeouts follow.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from umci.errors import ConfigError
from umci.stack.frame import Framing
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.profile import Profile
from umci.stack.recovery import RecoveryParams
from umci.stack.routing import RoutingTable
from umci.stack.rov_pdu import HEADER_SIZE as ROV_HEADER
from umci.stack.topology import LinkModel, Topology, TopologyLink

#: The trunk of a multi-hop run, where the path's smallest MTU allows it: about the
#: S100's one-link trunk, so an RF hop's slot stays near half a second.
MULTIHOP_TRUNK = 80
#: A relay cuts through a link it masters (waits for its exchanges before answering its
#: parent) when that link's worst exchange is at most this share of its upstream one.
CUT_THROUGH_SHARE = 0.1
#: An overdue reply: the operator polls again after this many typical status intervals.
OVERDUE_FACTOR = 2.0
#: A ROV counts its link as lost after this many typical status intervals of silence:
#: one lost PDU or reply costs the operator's patience (OVERDUE_FACTOR) and then the
#: resent PDU's interval, and one more is margin (never sooner than the one-link 5 s,
#: nor than one lost exchange can cost).
HEARTBEAT_FACTOR = OVERDUE_FACTOR + 2
#: An order may wait this many typical status intervals to be accepted (a few lost
#: exchanges in a row), and never less than the one-link 30 s.
ACCEPT_INTERVALS = 8


@dataclass(frozen=True)
class Hop:
    """One link of a ROV's path: the link, its slave toward the ROV, their distance."""

    link: str
    slave: int
    distance_m: float


class Plan:
    """The multi-hop figures of one topology under one profile."""

    def __init__(
        self,
        topology: Topology,
        profile: Profile,
        models: dict[str, LinkModel] | None = None,
        *,
        io_latency_s: float = 0.0,
    ):
        """``io_latency_s``: what a frame spends between a node and its modem's air, each
        way (0 in virtual time; the real-time runtime's Zenoh path and plugins).
        ``models``: each link's model, where it is not the topology's own."""
        self.topology = topology
        self.profile = _authenticated(profile, topology)
        self.io_latency_s = io_latency_s
        self.models = models or {link.name: link.model for link in topology.links}
        self.routing = {
            n.name: RoutingTable.from_topology(topology, n.name) for n in topology.nodes
        }
        self.trunk = {r.name: self._trunk(r.name) for r in topology.rovs}

    def _trunk(self, name: str) -> int:
        """MULTIHOP_TRUNK, or less where a link on the ROV's path has a smaller MTU."""
        mtus = [self.models[hop.link].mtu_bytes for hop in self.hops(name)]
        header = ROV_HEADER + self.profile.trailer_bytes
        return max(1, min(MULTIHOP_TRUNK, *(m - header for m in mtus)))

    def subtree(self, link: TopologyLink) -> dict[int, frozenset[int]]:
        """For each slave of ``link``, the addresses reached through it (itself included)."""
        out = {}
        for slave in link.nodes:
            if slave != link.master:
                address = self.topology.node(slave).address
                out[address] = frozenset({address, *self.routing[slave].downstream})
        return out

    def master(self, link: TopologyLink) -> Master:
        """The TDMA master of ``link``: its slaves in turn, each exchange with room for a
        frame of every node below the slave (see :mod:`umci.stack.mac`), within what the
        modem's TX FIFO takes in one transmission, and time for a slave that cuts
        through (:meth:`cut_through_s`) to hold its reply."""
        hold = max((self.cut_through_s(n) for n in link.nodes if n != link.master), default=0.0)
        return replace(self._base_master(link), hold_s=hold)

    def _base_master(self, link: TopologyLink) -> Master:
        slaves = [n for n in link.nodes if n != link.master]
        model = self.models[link.name]
        room = model.tx_fifo_bytes - model.terminator_bytes
        poll = reply = frame = 0
        for below in self.subtree(link).values():
            trunk = self._largest_trunk(below)
            frame = max(frame, self.profile.rov_frame_max(trunk))
            poll = max(poll, len(below) * self.profile.operator_frame_max())
            reply = max(reply, len(below) * self.profile.rov_frame_max(trunk))
        return Master(
            link.name,
            model,
            slaves=[self.topology.node(s).address for s in slaves],
            reply_bytes_max=max(frame, min(reply, room)),
            distance_m=model.effective_max_range_m,
            io_latency_s=self.io_latency_s,
            poll_bytes_max=min(poll, room),
        )

    def fast_links(self, name: str) -> list[str]:
        """The links ``name`` masters whose worst exchange is at most CUT_THROUGH_SHARE of
        its own upstream one (an optical link below an RF one)."""
        parent = self.topology.parent(name)
        if parent is None:
            return []
        up = self._base_master(self.topology.link(parent[1]))
        up_slot = up.slot_s(up.poll_bytes_max)
        return [
            link.name
            for link in self.topology.links
            if link.master == name and self._slot(link) <= CUT_THROUGH_SHARE * up_slot
        ]

    def cut_through_s(self, name: str) -> float:
        """How long ``name`` may hold its answer to its parent's poll while the frames
        that poll brought go down its fast links and their answers come back, so that
        one reply takes them up: two worst exchanges of its slowest fast link (one may
        be under way when the frames arrive), or 0 with none."""
        slots = [self._slot(self.topology.link(link)) for link in self.fast_links(name)]
        return 2 * max(slots, default=0.0)

    def _slot(self, link: TopologyLink) -> float:
        master = self.master(link)
        return master.slot_s(master.poll_bytes_max)

    def hops(self, name: str) -> list[Hop]:
        """The path from the operator to ``name``, where the scenario places the nodes."""
        hops = []
        for child in self.topology.path_to(name)[1:]:
            parent = self.topology.parent(child)
            assert parent is not None  # only the operator has none
            here = self.topology.node(child)
            distance = self.topology.node(parent[0]).position.distance_to(here.position)
            hops.append(Hop(parent[1], here.address, distance))
        return hops

    def _largest_trunk(self, addresses: frozenset[int]) -> int:
        """The largest trunk of the ROVs at ``addresses``."""
        return max(self.trunk[n.name] for n in self.topology.rovs if n.address in addresses)

    def status_bound_s(self, name: str) -> float:
        """The longest the MAC lets a status interval of ``name`` be, with no loss.

        On each hop of the path (link L, slave c toward ``name``), the operator's PDU
        waits behind at most one frame of every other node of c's subtree (the
        operator has one PDU in flight per ROV): at most as many polls of c as it takes
        to carry a frame of each, each poll at most a round of L apart; the reply waits
        likewise going up.
        """
        operator_frame = self.profile.operator_frame_max()
        total = 0.0
        for hop in self.hops(name):
            master = self.master(self.topology.link(hop.link))
            below = self.subtree(self.topology.link(hop.link))[hop.slave]
            share = len(below)
            reply_frame = self.profile.rov_frame_max(self._largest_trunk(below))
            polls = _polls(share, master.poll_bytes_max, operator_frame) + _polls(
                share, master.reply_bytes_max, reply_frame
            )
            poll_max = max(master.poll_bytes_max, operator_frame)
            total += polls * master.round_s(poll_max, hop.distance_m)
        return total

    def typical_interval_s(self, name: str) -> float:
        """How often ``name``'s status comes in the usual case, with no jitter.

        The operator's PDU and the answer to it cross each hop in the polls of the
        slave toward ``name``: one round of the link for the hop to ``name`` itself
        (it answers before its reply is packed), two for a hop above it (the answer
        goes up in the poll after the one that took the PDU down). The slowest hop
        sets the pace, as the others' exchanges fit in its waits. A slave's exchange
        carries its own frame every time and every other one of its subtree's (each
        ROV's PDU and answer alternate), so a frame and half of the rest each way.
        """
        slowest = IDLE_POLL_S
        for hop in self.hops(name):
            link = self.topology.link(hop.link)
            rounds = 1 if hop.slave == self.topology.node(name).address else 2
            slowest = max(slowest, rounds * self._typical_round_s(link, hop.distance_m))
        return slowest

    def _typical_round_s(self, link: TopologyLink, distance_m: float) -> float:
        """One typical exchange with each slave of ``link`` in turn."""
        total = 0.0
        for below in self.subtree(link).values():
            frames = 1 + (len(below) - 1) / 2
            trunk = self._largest_trunk(below)
            total += exchange_s(
                self.models[link.name],
                round(frames * self.profile.operator_frame_max()),
                round(frames * self.profile.rov_frame_max(trunk)),
                distance_m,
                worst=False,
                io_latency_s=self.io_latency_s,
            )
        return total

    def overdue_s(self, name: str) -> float:
        """How long the operator waits for ``name``'s reply before it sends again."""
        return OVERDUE_FACTOR * self.typical_interval_s(name)

    def heartbeat_timeout_s(self, name: str) -> float:
        """How long ``name`` may go without an operator PDU before it counts the link lost.

        HEARTBEAT_FACTOR typical intervals, but never less than what one frame lost on the path
        costs: a master on it waiting out its worst-case exchange (at the link's range;
        seconds on an acoustic link, longer than a few typical intervals once each
        exchange serves a whole subtree), then the usual interval.
        """
        typical = self.typical_interval_s(name)
        masters = [self.master(self.topology.link(hop.link)) for hop in self.hops(name)]
        one_loss = typical + max(m.slot_s(m.poll_bytes_max) for m in masters)
        return max(RecoveryParams().timeout_s, HEARTBEAT_FACTOR * typical, one_loss)

    def accept_timeout_s(self, name: str, one_link: float) -> float:
        """How long an order to ``name`` may wait to be accepted."""
        return max(one_link, ACCEPT_INTERVALS * self.typical_interval_s(name))


def _authenticated(profile: Profile, topology: Topology) -> Profile:
    """``profile`` with the topology's frame authentication counted in every frame size;
    a :class:`ConfigError` for a profile whose frames carry no addresses (the paper's),
    which the tag covers and the counters are kept by."""
    if topology.auth is None:
        return profile
    if profile.framing is not Framing.UMCI:
        raise ConfigError(
            f"swarm {topology.swarm} authenticates its frames (security:), and the "
            f"{profile.name} profile's frames carry no addresses, which frame "
            "authentication needs: use the default profile, or a scenario without security"
        )
    return replace(profile, trailer_bytes=topology.auth.trailer_bytes)


def _polls(share: int, budget: int, frame_bytes: int) -> int:
    """Polls it takes to carry a frame of each of ``share`` nodes, ``budget`` bytes each."""
    per_poll = max(1, budget // frame_bytes)
    return -(-share // per_poll)
