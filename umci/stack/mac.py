"""Multi-hop TDMA: on every link the master polls its slaves in turn, one exchange at a time.

The end of a link nearer the operator is its master. It sends each slave in turn a
poll: the frames queued for that slave's subtree, as many as fit in the poll's
budget, or a bare poll (a frame with no payload) when none is. The slave answers
every poll with one transmission: the frames it has toward the operator (its own RCP
reply, those it forwards) up to the reply's budget, or a bare reply. The master
sends nothing else until the reply has arrived, or, if it was lost, until the
longest time a reply can take (:func:`exchange_s`), so two transmissions of one link
never overlap: no collisions by construction.

The budgets (:meth:`umci.stack.plan.Plan.master`) let one exchange carry a frame of
every ROV of the subtree: on an acoustic link, where each exchange costs a second of
modem latency before a byte moves, five ROVs behind one relay then share that second
instead of paying it one after the other.

A slave that had nothing to say and got nothing is polled again only after
``idle_poll_s`` (unless a frame for it arrives first), so a fast optical link does
not spin through thousands of empty exchanges a second.

Sans-IO: :class:`Master` says whom to poll and until when to wait; the node builds
the frames and moves the bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from umci.stack.frame import frame_format
from umci.stack.topology import LinkModel, airtime_s

#: Slack added to every wait, for the node's own processing.
SLOT_MARGIN_S = 0.002
#: The longest a slave with nothing to send waits for its next poll.
IDLE_POLL_S = 0.25


def exchange_s(
    model: LinkModel,
    poll_bytes: int,
    reply_bytes: int,
    distance_m: float,
    *,
    worst: bool = True,
    io_latency_s: float = 0.0,
) -> float:
    """The longest a poll and its reply take, from handing the poll to the modem to the
    reply's last byte: both airtimes, both modems' latency at its worst (intrinsic
    delay and the jitter bound), propagation both ways, and a small margin.

    ``worst=False`` gives the typical exchange instead: latency without jitter. A
    modem that sends only once its driver has fed it the whole packet
    (``feed_bps``) adds that feeding time for both frames, and ``io_latency_s`` is
    what each frame spends between a node and its modem's air (nothing in virtual
    time; Zenoh, link plugins and serial lines in real time), both ways.
    """
    jitter = model.jitter_bound_ms if worst else 0.0
    latency = 2 * (model.intrinsic_delay_ms + jitter) / 1000
    propagation = 2 * model.propagation_ms_per_m * distance_m / 1000
    air = airtime_s(model, poll_bytes) + airtime_s(model, reply_bytes)
    if model.feed_bps is not None:
        air += (poll_bytes + reply_bytes + 2 * model.terminator_bytes) * 8 / model.feed_bps
    return air + latency + propagation + 2 * io_latency_s + SLOT_MARGIN_S


def bare_frame_bytes() -> int:
    """Bytes of a bare poll or reply: a ``umci`` frame with no payload."""
    return frame_format("umci").size(0)


@dataclass
class Master:
    """The polling order and the wait of one link's master."""

    link: str
    model: LinkModel
    #: The slaves' addresses, in polling order.
    slaves: Sequence[int]
    #: Bytes a slave's reply may carry (its frames back to back).
    reply_bytes_max: int
    #: Distance bound for propagation (the link's range).
    distance_m: float
    #: Each frame's time between a node and the air, outside the modem (see exchange_s).
    io_latency_s: float = 0.0
    #: Bytes a poll may carry (0: one frame).
    poll_bytes_max: int = 0
    #: The longest a slave may hold its reply before sending it (a relay cutting
    #: through a fast link below it, :meth:`umci.stack.plan.Plan.cut_through_s`).
    hold_s: float = 0.0
    polls: int = 0
    replies: int = 0
    timeouts: int = 0
    #: The slave whose reply is awaited, when its poll went, and the time after which
    #: it is given up.
    awaiting: int | None = None
    polled_at: float = 0.0
    deadline: float = 0.0
    _turn: int = 0
    #: When each slave may next be polled with nothing to carry.
    _idle_until: dict[int, float] = field(default_factory=dict)

    def slot_s(self, poll_bytes: int, distance_m: float | None = None) -> float:
        """How long an exchange with a poll of ``poll_bytes`` may take (at the link's
        range, or at ``distance_m``)."""
        distance = self.distance_m if distance_m is None else distance_m
        return self.hold_s + exchange_s(
            self.model, poll_bytes, self.reply_bytes_max, distance, io_latency_s=self.io_latency_s
        )

    def round_s(self, poll_bytes: int, distance_m: float | None = None) -> float:
        """The longest a slave waits from the end of one of its exchanges to the end of
        the next: the other slaves' slots or its idle wait, then its own slot."""
        slot = self.slot_s(poll_bytes, distance_m)
        return max((len(self.slaves) - 1) * slot, IDLE_POLL_S) + slot

    def next_slave(self, now: float, has_frame: Sequence[int]) -> int | None:
        """Whom to poll now (None: nobody yet); ``has_frame`` lists slaves with a frame queued.

        Slaves take turns; one with nothing queued is skipped while its idle wait runs.
        """
        if self.awaiting is not None:
            return None
        for k in range(len(self.slaves)):
            slave = self.slaves[(self._turn + k) % len(self.slaves)]
            if slave in has_frame or now >= self._idle_until.get(slave, 0.0):
                self._turn = (self._turn + k + 1) % len(self.slaves)
                return slave
        return None

    def polled(self, slave: int, now: float, poll_bytes: int) -> float:
        """A poll of ``poll_bytes`` went to ``slave``: wait for its reply; returns the deadline."""
        self.polls += 1
        self.awaiting = slave
        self.polled_at = now
        self.deadline = now + self.slot_s(poll_bytes)
        return self.deadline

    def heard(self, now: float, *, idle: bool) -> None:
        """The awaited reply ended (whole or not); ``idle``: neither side carried a payload."""
        if self.awaiting is None:
            return
        self.replies += 1
        self._idle_until[self.awaiting] = now + IDLE_POLL_S if idle else now
        self.awaiting = None

    def expire(self, now: float) -> bool:
        """The deadline passed without a reply: poll on. True if one was awaited."""
        if self.awaiting is None or now < self.deadline:
            return False
        self.timeouts += 1
        self._idle_until[self.awaiting] = now
        self.awaiting = None
        return True

    def give_up(self) -> None:
        """Await no reply any more (the node lost the slot that awaited it to a fault);
        a reply that still comes is late."""
        self.awaiting = None

    def next_idle_time(self) -> float:
        """When the first idle slave may be polled again."""
        return min((self._idle_until.get(s, 0.0) for s in self.slaves), default=0.0)
