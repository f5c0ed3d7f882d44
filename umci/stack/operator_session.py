"""The operator's side of UMCI-RCP with one ROV: orders with a lifecycle, teleoperation, images.

Sans-IO: the link layer asks :meth:`OperatorSession.next_pdu` for the PDU of each
TDMA cycle (the operator sends one every cycle, forever: it is also the heartbeat)
and hands every ROV PDU to :meth:`OperatorSession.receive`. What a client must know
comes out of :meth:`OperatorSession.pop_events`: statuses, every change of an
order's state, image progress (each newly contiguous prefix, which a DEBT decoder
can already show) and finished images.

An order goes queued -> sent -> accepted (the ROV flipped EOID) -> done (the ROV is
ready again), or ends cancelled (the ROV reported LOC after a CLO) or failed (no
acceptance, or no completion, within its timeout: the original could wait forever).
One high-level order is in flight at a time; while it is, the PDU carries it (until
accepted) or NoOrder (until done) instead of the sticks, as in the original.

Nothing a client hands in can stop the session: :meth:`OperatorSession.submit` refuses
(:class:`OrderRejected`, with the reason) an order the wire cannot carry and an order
beyond the queue's bound (:attr:`OperatorParams.max_queued`), and an order that
still fails to encode when its PDU is built fails, with the reason in its
:class:`OrderUpdate`, while the PDU goes out without it. Undecodable ROV PDUs are
counted (:attr:`OperatorSession.undecodable`) and dropped.

In bulk-image mode (:meth:`OperatorSession.set_bulk`) every PDU without a client's
order asks for an :class:`~umci.stack.orders.ImageBurst` of the trunks still
missing, and the operator stays silent while the ROV sends them back to back: the
channel carries images instead of polls, and each burst repeats only what was lost.
"""

from __future__ import annotations

import enum
import itertools
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from umci.errors import DecodeError, EncodeError, UmciError
from umci.stack.image import MAX_TRUNKS, Reassembly
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.orders import (
    HoldChannel,
    ImageBurst,
    Move,
    NoOrder,
    Order,
    OrderType,
    Sticks,
    encode_order,
)
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu
from umci.stack.status import RovStatus


class OrderRejected(UmciError):  # noqa: N818 (the name clients catch; "Error" adds nothing)
    """An order the session will not queue; the message says why (for the client)."""


class OrderState(str, enum.Enum):
    """Where an order is in its lifecycle."""

    QUEUED = "queued"
    SENT = "sent"
    ACCEPTED = "accepted"
    DONE = "done"
    CANCELLED = "cancelled"
    FAILED = "failed"

    @property
    def final(self) -> bool:
        return self in (OrderState.DONE, OrderState.CANCELLED, OrderState.FAILED)


@dataclass
class Ticket:
    """An order as the operator tracks it."""

    id: int
    order: Order
    state: OrderState
    created: float
    updated: float
    reason: str = ""
    cancel_requested: bool = False
    #: The order id bit it is sent with (the ROV's EOID when it was first sent).
    oid: int | None = None
    #: The session's own order (a bulk-mode burst): no events, not in ``tickets``.
    internal: bool = False


# --- events ---------------------------------------------------------------------


@dataclass(frozen=True)
class StatusReceived:
    """A ROV status arrived."""

    status: RovStatus
    recovered: bool
    time: float


@dataclass(frozen=True)
class OrderUpdate:
    """An order changed state."""

    ticket: int
    order: Order
    state: OrderState
    time: float
    reason: str = ""


@dataclass(frozen=True)
class ImageProgress:
    """More of the image in transfer is contiguous: ``prefix`` decodes to a coarser image."""

    sequence: int
    prefix: bytes
    time: float


@dataclass(frozen=True)
class ImageDelivered:
    """An image arrived whole, CRC checked."""

    sequence: int
    image: bytes
    time: float


@dataclass(frozen=True)
class ImageDropped:
    """An image transfer ended without a whole image (CRC failure, cancel, gaps)."""

    sequence: int
    reason: str
    time: float


OperatorEvent = StatusReceived | OrderUpdate | ImageProgress | ImageDelivered | ImageDropped


@dataclass(frozen=True)
class OperatorParams:
    """Protocol parameters of the operator side (a profile chooses them)."""

    trunk_len: int = 40
    #: How long an order may wait for the ROV to accept it.
    accept_timeout_s: float = 30.0
    #: How long an accepted order may run before it counts as failed (GoTo legs are long).
    done_timeout_s: float = 600.0
    #: Extra silence after a hold-channel period, for the ROV's last PDUs to arrive.
    hold_margin_s: float = 1.0
    #: After asking for a burst: how long to wait, silent, for its first transmission.
    burst_reply_s: float = 2.5
    #: After each burst transmission: how long to wait, silent, for the next one.
    burst_gap_s: float = 2.5
    #: Trunk PDUs the ROV packs into one burst transmission.
    burst_group: int = 1
    #: Send Sticks instead of a Move that changes neither flight mode nor arming.
    compact_sticks: bool = False
    #: Orders that may wait behind the one in flight. Orders run one at a time, each
    #: for at least an exchange and often minutes (a GoTo leg): sixteen are more work
    #: than an operator plans ahead, and a client that queues more is broken or
    #: hostile, and would otherwise grow the queue without bound.
    max_queued: int = 16
    #: Finished tickets kept for clients to look up (cancel, state); older ones are
    #: forgotten, so that a long run's tickets do not grow without bound.
    finished_kept: int = 256


class OperatorSession:
    """The operator's protocol state for one ROV."""

    def __init__(self, params: OperatorParams):
        self.params = params
        self.move = Move()
        self.status: RovStatus | None = None
        self.tickets: dict[int, Ticket] = {}
        self.pdus_sent = 0
        #: ROV PDUs that did not decode (dropped).
        self.undecodable = 0
        #: Orders failed because they did not encode when their PDU was built.
        self.unencodable = 0
        self._ids = itertools.count(1)
        self._queue: list[Ticket] = []
        self._finished: deque[int] = deque()
        self._current: Ticket | None = None
        self._events: list[OperatorEvent] = []
        self._eisn = 0
        self._ic = False
        self._cancelling_image = False
        self._image = Reassembly(params.trunk_len)
        self._image_seq = 0
        self._shown = 0
        self._silent_until = -1.0
        self._holding = False
        self._hold_isn: int | None = None
        self.bulk = False
        #: Image bursts asked for and finished (bulk mode).
        self.bursts = 0
        # The highest trunk index the burst in progress has brought.
        self._burst_seen = -1
        # The poll parity of the last PDU, and whether a status has echoed it.
        self._pp = False
        self._answered = True

    # --- commands from clients ----------------------------------------------------

    def set_move(self, move: Move) -> None:
        """The latest teleoperation order, sent whenever no high-level order is in flight.

        Raises :class:`OrderRejected` (the previous one stays) when the wire cannot
        carry it: it goes in every PDU, so one bad Move would stop them all.
        """
        refused = _encoding_error(move)
        if refused is not None:
            raise OrderRejected(f"move: {refused}")
        self.move = move

    def set_bulk(self, on: bool) -> None:
        """Bulk-image mode on or off (see the module); client orders still go first."""
        self.bulk = on

    def submit(self, order: Order, now: float) -> Ticket:
        """Queue a high-level order; its progress comes out as :class:`OrderUpdate` events.

        Raises :class:`OrderRejected` (and queues nothing) when the wire cannot carry
        the order (it is encoded once here, so that a value the validator let through
        cannot reach the cycle) or when :attr:`OperatorParams.max_queued` orders wait.
        """
        if isinstance(order, Move | Sticks | NoOrder | ImageBurst):
            raise ValueError(
                "sticks are sent with set_move, NoOrder needs no ticket and bursts come "
                "with set_bulk"
            )
        refused = _encoding_error(order)
        if refused is not None:
            raise OrderRejected(f"{_label(order)}: {refused}")
        if len(self._queue) >= self.params.max_queued:
            raise OrderRejected(
                f"{_label(order)}: {len(self._queue)} orders already wait "
                f"(at most {self.params.max_queued}); cancel one or wait"
            )
        ticket = Ticket(next(self._ids), order, OrderState.QUEUED, now, now)
        self.tickets[ticket.id] = ticket
        self._queue.append(ticket)
        self._emit(ticket, OrderState.QUEUED, now)
        return ticket

    def cancel(self, ticket_id: int, now: float) -> None:
        """Cancel an order: at once if still queued, else with CLO until the ROV confirms."""
        ticket = self.tickets[ticket_id]
        if ticket.state is OrderState.QUEUED:
            self._queue.remove(ticket)
            self._finish(ticket, OrderState.CANCELLED, now, "cancelled before it was sent")
        elif not ticket.state.final:
            ticket.cancel_requested = True

    # --- the link ------------------------------------------------------------------

    @property
    def answered(self) -> bool:
        """A status has answered the last PDU (its poll echo matched): a self-clocked
        link may send the next one. A reply to an older PDU does not count."""
        return self._answered

    @property
    def silent(self) -> bool:
        """True while the ROV holds the channel or bursts: the operator must not transmit."""
        return self._silent_until >= 0

    def next_pdu(self, now: float) -> bytes | None:
        """The PDU for this cycle, or None while the ROV holds the channel or bursts.

        A client's order that does not encode (:meth:`submit` checked it, but an
        order object can change after, a list given as its ROI for one) fails, with
        the encoder's message as the reason, and the PDU is built again without it:
        the cycle goes on. A PDU of the session's own that does not encode is a bug,
        and raises.
        """
        self._check_timeouts(now)
        if self._silent_until >= 0:
            if now < self._silent_until:
                return None
            self._end_silence(now)
        while True:
            pdu = self._build(now)
            ticket = self._current
            try:
                data = encode_operator_pdu(pdu)
            except Exception as exc:
                if ticket is None or ticket.internal or pdu.order is not ticket.order:
                    raise
                self.unencodable += 1
                reason = f"does not encode: {_describe(exc)}"
                self._finish(ticket, OrderState.FAILED, now, reason)
                continue
            break
        if ticket is not None and ticket.state is OrderState.QUEUED:
            self._emit(ticket, OrderState.SENT, now)
        self._pp, self._answered = pdu.pp, False
        self.pdus_sent += 1
        if isinstance(pdu.order, ImageBurst):
            # Silent until the burst's first transmission is due (see _burst_heard).
            self._silent_until = now + self.params.burst_reply_s
            self._burst_seen = -1
        return data

    def _burst_heard(self, pdu: RovPdu, now: float) -> None:
        """A PDU of the burst arrived: stay silent for the transmissions still to come.

        The ROV sends the missing trunks in index order, so those above the highest
        one seen are still to come (up to trunk 63 while the image's length is
        unknown). The silence lasts while any are, through one lost transmission but
        not longer: past the ROV's heartbeat timeout it would start link-loss
        recovery, which costs far more than a PDU that collides with a late
        transmission. The last transmission says ready, which ends the silence; a
        burst that never starts (its order lost) ends it after one reply time.
        """
        ticket = self._current
        if ticket is None or not isinstance(ticket.order, ImageBurst) or not pdu.trunk:
            return
        if pdu.status is not None and ticket.state is not OrderState.ACCEPTED:
            return  # a reply from before the burst
        self._burst_seen = max(self._burst_seen, pdu.itsn)
        image, have = self._image, ticket.order.have
        total = MAX_TRUNKS if image.last_index is None else image.last_index + 1
        to_come = sum(1 for k in range(self._burst_seen + 1, total) if not have >> k & 1)
        transmissions = -(-to_come // max(self.params.burst_group, 1))
        self._silent_until = now + min(transmissions, 2) * self.params.burst_gap_s

    def receive(self, data: bytes, now: float) -> None:
        """Handle one ROV PDU; bytes that do not decode are counted and dropped."""
        try:
            pdu = decode_rov_pdu(data)
        except DecodeError:
            self.undecodable += 1
            return
        if pdu.status is not None:
            self._answered |= pdu.status.poll_echo == self._pp
            self.status = pdu.status
            self._events.append(StatusReceived(pdu.status, pdu.recovered, now))
            self._orders_from(pdu.status, now)
        if self._holding:
            self._hold_image(pdu, now)
            return
        self._burst_heard(pdu, now)
        self._image_from(pdu, now)

    def pop_events(self) -> list[OperatorEvent]:
        """What happened since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    # --- orders ------------------------------------------------------------------------

    def _build(self, now: float) -> OperatorPdu:
        eoid = self.status.eoid if self.status is not None else 0
        ticket = self._current
        if ticket is None and self._queue:
            ticket = self._current = self._queue.pop(0)
        if ticket is None and self.bulk and not self._cancelling_image:
            burst = ImageBurst(have=self._image.bitmap)
            ticket = self._current = Ticket(0, burst, OrderState.QUEUED, now, now, internal=True)
        if ticket is None:
            return self._pdu(self._teleop(), eoid)
        if ticket.cancel_requested:
            return self._pdu(NoOrder(), eoid, clo=True)
        if ticket.oid is None:
            ticket.oid = eoid  # it is SENT once its PDU encodes (next_pdu)
        order = ticket.order if ticket.state is not OrderState.ACCEPTED else NoOrder()
        return self._pdu(order, ticket.oid)

    def _teleop(self) -> Move | Sticks:
        """The latest Move, or its sticks alone when the ROV already flies as it asks."""
        move, status = self.move, self.status
        if (
            self.params.compact_sticks
            and status is not None
            and status.mode == move.mode
            and not (move.arm or move.disarm)
        ):
            return Sticks(move.x, move.y, move.z, move.r)
        return move

    def _pdu(self, order: Order, oid: int, *, clo: bool = False) -> OperatorPdu:
        """A PDU with this session's image flags (RIT asks for the lowest missing trunk)
        and the next poll parity (the session takes it once the PDU encodes)."""
        return OperatorPdu(
            order=order,
            oid=oid,
            clo=clo,
            eisn=self._eisn,
            ic=self._ic,
            rit=min(self._image.lowest_missing, 63),
            pp=not self._pp,
        )

    def _orders_from(self, status: RovStatus, now: float) -> None:
        ticket = self._current
        if ticket is None:
            return
        oid = ticket.oid
        if ticket.cancel_requested and ticket.state is not OrderState.QUEUED:
            if status.loc:
                self._finish(ticket, OrderState.CANCELLED, now, "cancelled by the operator")
            elif ticket.state is OrderState.ACCEPTED and status.ready and status.eoid != oid:
                self._finish(ticket, OrderState.DONE, now, "finished before the cancel arrived")
            return
        if ticket.state is OrderState.SENT and oid is not None and status.eoid != oid:
            self._emit(ticket, OrderState.ACCEPTED, now)
            if isinstance(ticket.order, HoldChannel):
                self._start_hold(ticket.order, now)
        if ticket.state is OrderState.ACCEPTED and status.ready and not self._holding:
            self._finish(ticket, OrderState.DONE, now)

    def _check_timeouts(self, now: float) -> None:
        ticket = self._current
        if ticket is None or ticket.state.final:
            return
        if ticket.state is OrderState.SENT and now - ticket.updated > self.params.accept_timeout_s:
            self._finish(
                ticket,
                OrderState.FAILED,
                now,
                f"not accepted within {self.params.accept_timeout_s:g} s",
            )
        elif (
            ticket.state is OrderState.ACCEPTED
            and now - ticket.updated > self.params.done_timeout_s
        ):
            self._finish(
                ticket, OrderState.FAILED, now, f"not done within {self.params.done_timeout_s:g} s"
            )

    def _emit(self, ticket: Ticket, state: OrderState, now: float, reason: str = "") -> None:
        ticket.state, ticket.updated, ticket.reason = state, now, reason
        if not ticket.internal:
            self._events.append(OrderUpdate(ticket.id, ticket.order, state, now, reason))

    def _finish(self, ticket: Ticket, state: OrderState, now: float, reason: str = "") -> None:
        self._emit(ticket, state, now, reason)
        if self._current is ticket:
            self._current = None
        if not ticket.internal:
            self._finished.append(ticket.id)
            while len(self._finished) > self.params.finished_kept:
                self.tickets.pop(self._finished.popleft(), None)
        if isinstance(ticket.order, ImageBurst):
            # The burst is over (or never came): the operator may speak again.
            self.bursts += 1
            self._silent_until = -1.0

    # --- images ------------------------------------------------------------------------

    def _image_from(self, pdu: RovPdu, now: float) -> None:
        if pdu.ci:
            if not self._cancelling_image:
                # The ROV dropped the image: start over, and say so until it stops saying CI.
                self._next_image(now, "cancelled by the ROV")
                self._ic = True
                self._cancelling_image = True
            return
        self._cancelling_image = False
        self._ic = False
        if not pdu.trunk or pdu.isn != self._eisn:
            return
        self._store(pdu, now, self._next_image)

    def _store(self, pdu: RovPdu, now: float, close: Callable[[float, str | None], None]) -> None:
        """Add a trunk; ``close`` ends the transfer when it is whole or broken."""
        try:
            if not self._image.add(pdu.itsn, pdu.trunk, last=pdu.lt):
                return
        except DecodeError as exc:
            close(now, f"inconsistent trunk: {exc}")
            return
        if self._image.complete:
            try:
                image = self._image.image()
            except DecodeError as exc:
                close(now, str(exc))
                return
            self._events.append(ImageDelivered(self._image_seq, image, now))
            close(now, None)
            return
        prefix = self._image.prefix()
        if len(prefix) > self._shown:
            self._shown = len(prefix)
            self._events.append(ImageProgress(self._image_seq, prefix, now))

    def _next_image(self, now: float, dropped: str | None) -> None:
        """Close the transfer and ask for the next image: EISN toggles (the ROV's cue)."""
        self._reset_image(now, dropped)
        self._eisn ^= 1

    def _reset_image(self, now: float, dropped: str | None) -> None:
        """Forget the transfer in progress; report it if it ended without a whole image."""
        if dropped is not None and self._image.count:
            self._events.append(ImageDropped(self._image_seq, dropped, now))
        self._image = Reassembly(self.params.trunk_len)
        self._image_seq += 1
        self._shown = 0

    # --- hold channel ------------------------------------------------------------------

    def _start_hold(self, order: HoldChannel, now: float) -> None:
        self._silent_until = now + order.seconds + self.params.hold_margin_s
        self._holding = True
        self._hold_isn = None
        self._reset_image(now, "the ROV took the channel")

    def _hold_image(self, pdu: RovPdu, now: float) -> None:
        """The ROV streams on its own: its ISN is its own image bit, nothing is repeated."""
        if not pdu.trunk:
            return
        if self._hold_isn is not None and pdu.isn != self._hold_isn:
            self._reset_image(now, "incomplete when the next image began")
        self._hold_isn = pdu.isn
        self._store(pdu, now, self._reset_image)

    def _end_silence(self, now: float) -> None:
        """The silence ran out: a hold channel period ended, or a burst went quiet.

        A burst that went quiet without saying it was over (its last transmission
        lost) is settled by the next PDU: the ROV stops bursting and replies.
        """
        self._silent_until = -1.0
        if self._holding:
            self._end_hold(now)

    def _end_hold(self, now: float) -> None:
        self._holding = False
        self._hold_isn = None
        # The ROV dropped what it was streaming; the next image starts from trunk 0.
        self._reset_image(now, "incomplete when the hold channel ended")
        ticket = self._current
        if ticket is not None and ticket.state is OrderState.ACCEPTED:
            self._finish(ticket, OrderState.DONE, now)


def _label(order: Order) -> str:
    """The order's name for a message (``image_settings``), whatever object it is."""
    kind = getattr(order, "TYPE", None)
    return kind.label if isinstance(kind, OrderType) else type(order).__name__


def _describe(exc: Exception) -> str:
    """An encoder's refusal for a client: EncodeError's message names the field; any
    other exception (a value of a type the encoder did not expect) says its type."""
    return str(exc) if isinstance(exc, EncodeError) else f"{type(exc).__name__}: {exc}"


def _encoding_error(order: Order) -> str | None:
    """Why ``order`` does not encode, or None if it does.

    An order is a client's data: whatever its encoding raises (EncodeError for a value
    out of range, TypeError for one of the wrong type) is a reason to refuse it, not
    a fault of the session.
    """
    try:
        encode_order(order)
    except Exception as exc:
        return _describe(exc)
    return None
