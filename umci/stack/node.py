"""One node's stack above its links: routes, the TDMA of the links it masters, its queues.

A relay is a slave on its upstream link and the master of its downstream ones
(:mod:`umci.stack.mac`). On a link it masters it polls each slave in turn with the
frames queued for that slave's subtree (as many as the poll's budget takes), or a
bare poll, and waits for the reply or the worst-case exchange; on its upstream link
it answers every poll meant for it or its subtree with the frames waiting to go up
(up to the reply's budget), or a bare reply; when the poll sent frames down a link
much faster than its upstream one, it answers once their exchanges are over
(cut-through). Frames wait in per-flow queues (:mod:`umci.stack.gll`) and follow the
static routes (:mod:`umci.stack.routing`); frames for the node itself go to
``deliver``.

No I/O: the caller says what arrived on which link (:meth:`NodeStack.receive`) and
gives a ``transmit(link, packet)`` and a ``deliver(frame)`` callback and a clock. The
multi-hop simulator runs one stack per node on the virtual clock; ``umci node`` runs
one on the wall clock, with Zenoh GPLI keys as its links.

When the swarm authenticates its frames (a :class:`~umci.stack.frame_auth.FrameAuth`
given), the stack seals every frame it makes (its PDUs, its bare polls and
replies: a bare frame's PDU is empty) and opens every frame it would take from a
link: for itself, or to forward. A frame refused (a bad tag, a replayed counter)
is counted per link (:attr:`NodeStack.verdicts`) and goes nowhere, not up, not on,
and does not count as a poll or a reply; a frame accepted is forwarded as it came,
sealed by its sender (end to end), and handed up without its trailer. Single-bit
repair comes before the check, as for every frame.

Nothing the callbacks raise stops the TDMA. An exception from ``transmit`` costs that
transmission (a poll counts as sent and lost, so its deadline still comes), one from
``deliver`` costs that frame; both are reported to the clock
(:meth:`umci.stack.clock.Clock.fault`). A slot's timer callback that raises all the
same (a bug of the stack) costs that slot: the link is given its next one.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

from umci.stack.clock import Cancellable, Clock
from umci.stack.frame import BROADCAST_ADDRESS, Frame, Framing, encode_frame, split_packet
from umci.stack.frame_auth import FrameAuth, Verdict
from umci.stack.gll import FlowQueues
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.plan import Plan
from umci.stack.routing import Hop
from umci.stack.topology import Topology

Transmit = Callable[[str, bytes], None]
"""``transmit(link, packet)``: hand a packet to this node's modem on ``link``."""
Deliver = Callable[[Frame], None]
"""``deliver(frame)``: a frame for this node (or a broadcast) arrived."""


@dataclass
class MasteredLink:
    """A link this node masters: its TDMA state and the frames waiting to go down it."""

    name: str
    master: Master
    #: For each slave, the addresses reached through it (itself included).
    subtree: dict[int, frozenset[int]]
    queue: FlowQueues = field(default_factory=FlowQueues)
    poll_bare: bool = True
    timer: Cancellable | None = None


class NodeStack:
    """Routing, TDMA and queues of one node."""

    def __init__(
        self,
        plan: Plan,
        name: str,
        clock: Clock,
        transmit: Transmit,
        deliver: Deliver,
        *,
        repair: bool = False,
        auth: FrameAuth | None = None,
    ):
        """``auth``: this node's frame authentication (None: frames are not
        authenticated; see the module)."""
        topology: Topology = plan.topology
        self.name = name
        self.address = topology.node(name).address
        self.clock = clock
        self.transmit = transmit
        self.deliver = deliver
        self.repair = repair
        self.auth = auth
        #: Frame authentication's verdicts on the frames this node took, per link.
        self.verdicts: dict[str, Counter[Verdict]] = {
            link.name: Counter() for link in topology.links_of(name)
        }
        self.routing = plan.routing[name]
        parent = topology.parent(name)
        self.up: str | None = None if parent is None else parent[1]
        self.parent_address = None if parent is None else topology.node(parent[0]).address
        self.up_queue = FlowQueues(first_frames_alone=self.address)
        #: What one reply to the parent may carry (that link master's reply budget).
        self.up_budget = (
            0 if parent is None else plan.master(topology.link(parent[1])).reply_bytes_max
        )
        self.links = {
            link.name: MasteredLink(link.name, plan.master(link), plan.subtree(link))
            for link in topology.links
            if link.master == name
        }
        #: Each slave's distance where the topology places it (for a typical exchange).
        self._distance = {
            topology.node(slave).address: plan.hops(slave)[-1].distance_m
            for link in topology.links
            if link.master == name
            for slave in link.nodes
            if slave != name
        }
        #: While a packet's frames are queued: the links whose polls wait for the rest.
        self._holding: set[str] | None = None
        self._started = False
        #: Links this node cuts through when answering its parent, and for how long.
        self._fast = frozenset(plan.fast_links(name))
        self._hold_s = plan.cut_through_s(name)
        #: An answer to the parent held for fast links' exchanges: those still awaited.
        self._awaited: set[str] | None = None
        self._answer_timer: Cancellable | None = None
        #: Frames repaired from a single wrong bit.
        self.repaired = 0
        #: Replies that arrived after their poll's deadline.
        self.late_replies = 0

    def start(self) -> None:
        """Start polling the links this node masters: the first polls carry what was
        sent before (the operator's first PDU to every ROV, not only the first's)."""
        self._started = True
        for link in self.links.values():
            self._poll(link)

    def send(self, frame: Frame, *, supersede: bool = False) -> None:
        """Send a frame this node made toward its destination. ``supersede``: it makes
        stale whatever this node still holds for the same destination on the way down
        (the operator's next PDU to a ROV carries everything the older one did)."""
        self._route(frame, None, supersede=supersede, wire=self._seal(frame))

    def _seal(self, frame: Frame) -> Frame:
        """``frame`` as it goes on the air: sealed when frames are authenticated."""
        return frame if self.auth is None else self.auth.seal(frame)

    def _open(self, link: str, frame: Frame) -> Frame | None:
        """``frame`` as it came from ``link``, its trailer checked and removed; None
        when frame authentication refuses it (counted in :attr:`verdicts`)."""
        if self.auth is None:
            return frame
        plain, verdict = self.auth.open(frame, self.clock.now)
        self.verdicts[link][verdict] += 1
        return plain

    # --- what arrives ------------------------------------------------------------------

    def receive(self, link_name: str, packet: bytes) -> None:
        """A packet (one transmission, maybe several frames, maybe damaged) arrived.

        Its frames are all queued before any link below is polled, so that one poll
        takes on every frame of the packet for the polled slave's subtree.
        """
        frames, repaired = split_packet(packet, Framing.UMCI, repair=self.repair)
        self.repaired += repaired
        link = self.links.get(link_name)
        polled = False
        self._holding = set()
        try:
            if link is not None:
                self._reply(link, frames)
            elif link_name == self.up:
                polled = self._polled(frames)
        finally:
            held, self._holding = self._holding, None
        for name in held:
            self._poll(self.links[name])
        if polled:
            self._answer_parent(held & self._fast)

    def _reply(self, link: MasteredLink, frames: list[Frame]) -> None:
        """On a link this node masters, only the polled slave talks: this is its reply.

        A reply that comes after its deadline (a real device path slower than the
        link model) is still routed, so its frames are not lost; it only no longer
        paces the polls.
        """
        checked = [(self._open(link.name, wire), wire) for wire in frames]
        genuine = [(plain, wire) for plain, wire in checked if plain is not None]
        if frames and not genuine:
            return  # all refused: not the awaited reply (only checked frames refuse)
        for plain, wire in genuine:
            if plain.payload:
                self._route(plain, link.name, wire=wire)
        if link.master.awaiting is None:
            self.late_replies += 1
            return
        idle = link.poll_bare and not any(plain.payload for plain, _ in genuine)
        link.master.heard(self.clock.now, idle=idle)
        self._poll(link)
        done = link.master.awaiting is None and not link.queue.has()
        if self._awaited is not None and done:
            self._awaited.discard(link.name)
            if not self._awaited:
                self._answer_now()

    def _polled(self, frames: list[Frame]) -> bool:
        """On the upstream link: route what a poll brought; whether it polled this node
        (a frame for it or its subtree)."""
        if self._awaited is not None:
            self._answer_now()  # a poll before the held answer went: it goes first
        assert self.up is not None  # only a node with a parent is polled
        polled = False
        for wire in frames:
            broadcast = wire.dst == BROADCAST_ADDRESS
            if not (broadcast or wire.dst == self.address or wire.dst in self.routing.downstream):
                continue  # another slave's: overheard, never checked nor counted
            frame = self._open(self.up, wire)
            if frame is None:
                continue
            if broadcast:
                self._route(frame, self.up, wire=wire)
                continue
            polled = True
            if frame.payload:
                self._route(frame, self.up, wire=wire)
        return polled

    def _answer_parent(self, fast: set[str]) -> None:
        """Answer the parent's poll now, or, when the poll sent frames down fast links
        (cut-through, :meth:`~umci.stack.plan.Plan.cut_through_s`), once their exchanges
        are over, so that the answers they bring go up in this reply, or when the hold
        the parent allows for it ends."""
        if not fast:
            self._answer_now()
            return
        self._awaited = set(fast)
        self._answer_timer = self.clock.after(self._hold_s, self._held_answer)

    def _held_answer(self) -> None:
        """The cut-through hold ended: answer the parent (a fault costs the answer,
        which the parent's deadline covers)."""
        try:
            self._answer_now()
        except Exception as exc:
            self.clock.fault("answer", exc)

    def _answer_now(self) -> None:
        self._awaited = None
        if self._answer_timer is not None:
            self._answer_timer.cancel()
            self._answer_timer = None
        if self.up is None or self.parent_address is None:
            return
        reply = self.up_queue.pop_fitting(self.up_budget)
        if not reply:
            reply = [encode_frame(self._seal(Frame(b"", self.address, self.parent_address)))]
        self._transmit(self.up, b"".join(reply))

    def _transmit(self, link: str, packet: bytes) -> None:
        """Hand ``packet`` to the modem; what ``transmit`` raises loses the packet only."""
        try:
            self.transmit(link, packet)
        except Exception as exc:
            self.clock.fault(f"transmit on {link}", exc)

    def _deliver(self, frame: Frame) -> None:
        """Hand ``frame`` to this node; what ``deliver`` raises loses the frame only."""
        try:
            self.deliver(frame)
        except Exception as exc:
            self.clock.fault("deliver", exc)

    # --- the MAC ---------------------------------------------------------------------

    def _poll(self, link: MasteredLink) -> None:
        """Start the link's next exchange if its master is free (and the stack started)."""
        master, now = link.master, self.clock.now
        if master.awaiting is not None or not self._started:
            return
        if link.timer is not None:
            link.timer.cancel()
            link.timer = None
        slave: int | None
        if link.queue.has({BROADCAST_ADDRESS}):
            flows: frozenset[int] = frozenset({BROADCAST_ADDRESS})
            slave = BROADCAST_ADDRESS
        else:
            has = [s for s in master.slaves if link.queue.has(link.subtree[s])]
            slave = master.next_slave(now, has)
            if slave is None:
                wake = max(master.next_idle_time(), now + 1e-4)
                link.timer = self.clock.at(wake, partial(self._slot, link, self._poll))
                return
            flows = link.subtree[slave]
        frames = link.queue.pop_fitting(master.poll_bytes_max, flows)
        link.poll_bare = not frames
        bare = Frame(b"", self.address, slave)
        raw = b"".join(frames) if frames else encode_frame(self._seal(bare))
        self._transmit(link.name, raw)
        deadline = master.polled(slave, now, len(raw))
        link.timer = self.clock.at(deadline, partial(self._slot, link, self._expire))

    def _expire(self, link: MasteredLink) -> None:
        link.timer = None
        if link.master.expire(self.clock.now):
            self._poll(link)

    def _slot(self, link: MasteredLink, action: Callable[[MasteredLink], None]) -> None:
        """Run a timer callback of ``link``'s TDMA (a poll, a deadline).

        A fault in it costs that slot, never the link's polling: when it left the link
        with no timer to come, whatever the slot awaited is given up and the next
        slot comes an idle poll's wait later. That is scheduled before the fault is
        reported, since a strict clock raises it again.
        """
        try:
            action(link)
        except Exception as exc:
            timer = link.timer
            if timer is None or timer.time <= self.clock.now:
                link.master.give_up()
                link.timer = self.clock.after(IDLE_POLL_S, partial(self._slot, link, self._poll))
            self.clock.fault(f"slot on {link.name}", exc)

    def slave_restarted(self, address: int) -> None:
        """A slave's process started again: a poll it is awaited on most likely reached
        nobody. Wait for its reply (one the new process may still send) no longer than
        a typical exchange from the poll, not the worst case, which on an acoustic link
        is seconds; a poll older than that is given up at once."""
        for link in self.links.values():
            if link.master.awaiting == address:
                self._give_up_soon(link)

    def medium_restarted(self) -> None:
        """The simulated water (the channel service) is back: what was on it is gone,
        so every awaited poll is given up as for a restarted slave."""
        for link in self.links.values():
            if link.master.awaiting is not None:
                self._give_up_soon(link)

    def _give_up_soon(self, link: MasteredLink) -> None:
        master = link.master
        assert master.awaiting is not None
        typical = exchange_s(
            master.model,
            0,
            master.reply_bytes_max,
            self._distance.get(master.awaiting, master.distance_m),
            worst=False,
            io_latency_s=master.io_latency_s,
        )
        give_up = max(self.clock.now, master.polled_at + typical)
        if give_up < master.deadline:
            master.deadline = give_up
            if link.timer is not None:
                link.timer.cancel()
            link.timer = self.clock.at(give_up, partial(self._slot, link, self._expire))

    # --- routing ---------------------------------------------------------------------

    def _route(
        self, frame: Frame, arrived_on: str | None, *, wire: Frame, supersede: bool = False
    ) -> None:
        """Deliver ``frame`` here and forward ``wire`` (the same frame as it goes on the
        air: sealed, when frames are authenticated), as the routes say."""
        assert frame.dst is not None  # umci frames always carry addresses
        route = self.routing.route(frame.dst, arrived_on)
        if route.deliver:
            self._deliver(frame)
        for hop in route.forward:
            self._queue(hop, wire, supersede=supersede)

    def _queue(self, hop: Hop, frame: Frame, *, supersede: bool = False) -> None:
        raw = encode_frame(frame)
        assert frame.src is not None  # umci frames always carry both addresses
        assert frame.dst is not None
        if hop.link == self.up:
            self.up_queue.push(frame.src, raw)  # waits for the parent's poll
            return
        link = self.links[hop.link]
        if supersede:
            link.queue.supersede(frame.dst, raw)
        else:
            link.queue.push(frame.dst, raw)
        if self._holding is not None:
            self._holding.add(link.name)
        else:
            self._poll(link)

    @property
    def dropped(self) -> int:
        """Frames dropped from this node's queues (a full flow drops its oldest)."""
        return self.up_queue.dropped + sum(link.queue.dropped for link in self.links.values())
