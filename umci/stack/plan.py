"""What a scenario's link models imply for its multi-hop TDMA: trunks, slots, bounds.

Every node derives the same figures from the same scenario, in the simulator and in
the real-time runtime alike: the trunk each ROV's images are cut into, the TDMA
master of each link (its slaves, what lies below each, its worst-case exchange),
the status interval the MAC guarantees a ROV (:meth:`Plan.status_bound_s`) and the
one to expect (:meth:`Plan.typical_interval_s`), from which the operator's patience
and the ROVs' heartbeat timeouts follow.
"""

from __future__ import annotations

from dataclasses import dataclass

from umci.config import Link, ModemModel, Scenario
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.profile import Profile
from umci.stack.recovery import Position, RecoveryParams
from umci.stack.routing import RoutingTable
from umci.stack.rov_pdu import HEADER_SIZE as ROV_HEADER

#: The trunk of a multi-hop run, where the path's smallest MTU allows it: about the
#: S100's one-link trunk, so an RF hop's slot stays near half a second.
MULTIHOP_TRUNK = 80
#: An overdue reply: the operator polls again after this many typical status intervals.
OVERDUE_FACTOR = 2.0
#: A ROV counts its link as lost after this many typical status intervals of silence
#: (and never sooner than the one-link 5 s).
HEARTBEAT_FACTOR = 3.0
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
    """The multi-hop figures of one scenario under one profile."""

    def __init__(
        self,
        scenario: Scenario,
        profile: Profile,
        models: dict[str, ModemModel] | None = None,
        *,
        io_latency_s: float = 0.0,
    ):
        """``io_latency_s``: what a frame spends between a node and its modem's air, each
        way (0 in virtual time; the real-time runtime's Zenoh path and plugins)."""
        self.scenario = scenario
        self.profile = profile
        self.io_latency_s = io_latency_s
        self.models = models or {link.name: scenario.modem_of(link.name) for link in scenario.links}
        self.routing = {
            n.name: RoutingTable.from_scenario(scenario, n.name) for n in scenario.nodes
        }
        self.trunk = {r.name: self._trunk(r.name) for r in scenario.rovs}

    def _trunk(self, name: str) -> int:
        """MULTIHOP_TRUNK, or less where a link on the ROV's path has a smaller MTU."""
        mtus = [self.models[hop.link].mtu_bytes for hop in self.hops(name)]
        return max(1, min(MULTIHOP_TRUNK, *(m - ROV_HEADER for m in mtus)))

    def subtree(self, link: Link) -> dict[int, frozenset[int]]:
        """For each slave of ``link``, the addresses reached through it (itself included)."""
        out = {}
        for slave in link.nodes:
            if slave != link.master:
                address = self.scenario.node(slave).address
                out[address] = frozenset({address, *self.routing[slave].downstream})
        return out

    def master(self, link: Link) -> Master:
        """The TDMA master of ``link``: its slaves in turn, replies up to the largest trunk."""
        slaves = [n for n in link.nodes if n != link.master]
        trunk = max((self.trunk[s] for s in slaves if s in self.trunk), default=MULTIHOP_TRUNK)
        model = self.models[link.name]
        return Master(
            link.name,
            model,
            slaves=[self.scenario.node(s).address for s in slaves],
            reply_bytes_max=self.profile.rov_frame_max(trunk),
            distance_m=model.effective_max_range_m,
            io_latency_s=self.io_latency_s,
        )

    def hops(self, name: str) -> list[Hop]:
        """The path from the operator to ``name``, where the scenario places the nodes."""
        hops = []
        for child in self.scenario.path_to(name)[1:]:
            parent = self.scenario.parent(child)
            assert parent is not None  # only the operator has none
            distance = _position(self.scenario, parent[0]).distance_to(
                _position(self.scenario, child)
            )
            hops.append(Hop(parent[1], self.scenario.node(child).address, distance))
        return hops

    def _share(self, hop: Hop) -> int:
        link = self.scenario.link(hop.link)
        return len(self.subtree(link)[hop.slave])

    def status_bound_s(self, name: str) -> float:
        """The longest the MAC lets a status interval of ``name`` be, with no loss.

        On each hop of the path (link L, slave c toward ``name``), the operator's PDU
        waits behind at most one frame of every other node of c's subtree (the
        operator has one PDU in flight per ROV) and so for at most that many of c's
        polls, each at most a round of L apart; the reply waits as long going up.
        """
        poll_max = self.profile.operator_frame_max()
        total = 0.0
        for hop in self.hops(name):
            master = self.master(self.scenario.link(hop.link))
            total += 2 * self._share(hop) * master.round_s(poll_max, hop.distance_m)
        return total

    def typical_interval_s(self, name: str) -> float:
        """How often ``name``'s status comes in the usual case: on each hop of its path,
        one typical exchange (no jitter, the scenario's distances) per node of the
        subtree it serves, or the idle poll interval if longer."""
        poll = self.profile.operator_frame_max()
        reply = self.profile.rov_frame_max(self.trunk[name])
        total = 0.0
        for hop in self.hops(name):
            typical = exchange_s(
                self.models[hop.link],
                poll,
                reply,
                hop.distance_m,
                worst=False,
                io_latency_s=self.io_latency_s,
            )
            total += max(self._share(hop) * typical, IDLE_POLL_S)
        return total

    def overdue_s(self, name: str) -> float:
        """How long the operator waits for ``name``'s reply before it sends again."""
        return OVERDUE_FACTOR * self.typical_interval_s(name)

    def heartbeat_timeout_s(self, name: str) -> float:
        """How long ``name`` may go without an operator PDU before it counts the link lost."""
        return max(RecoveryParams().timeout_s, HEARTBEAT_FACTOR * self.typical_interval_s(name))

    def accept_timeout_s(self, name: str, one_link: float) -> float:
        """How long an order to ``name`` may wait to be accepted."""
        return max(one_link, ACCEPT_INTERVALS * self.typical_interval_s(name))


def _position(scenario: Scenario, name: str) -> Position:
    pose = scenario.node(name).pose
    return Position(pose.north_m, pose.east_m, pose.down_m)
