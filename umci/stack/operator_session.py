"""The operator's side of UMCI-RCP with one ROV: orders with a lifecycle, teleoperation, images.

Sans-IO, in aioquic's shape: the link layer asks :meth:`OperatorSession.next_pdu`
for the PDU of each TDMA cycle (the operator sends one every cycle, forever: it is
also the heartbeat; None while the ROV has the channel), hands every ROV PDU to
:meth:`OperatorSession.receive`, and calls :meth:`OperatorSession.handle_timer` when
:meth:`OperatorSession.next_timer` is due (and before each PDU it asks for): that is
where orders time out and the ROV's turn on the channel ends. What a client must
know comes out of :meth:`OperatorSession.pop_events`: statuses, every change of an
order's state, image progress (each newly contiguous prefix, which a DEBT decoder
can already show) and finished images.

The session is three small machines, each with an explicit mode, and bulk mode:

- order tracking (:mod:`umci.stack.order_tracking`): one high-level order in flight
  at a time; while it is, the PDU carries it (until accepted) or NoOrder (until
  done) instead of the sticks, as in the original;
- image reception (:mod:`umci.stack.image_reception`): trunks asked for with
  EISN/RIT, or streamed by the ROV during a hold channel;
- the channel's turn (:mod:`umci.stack.channel_turn`): silent while the ROV holds
  the channel or sends a burst;
- bulk mode (:class:`~umci.stack.channel_turn.BulkMode`, :meth:`OperatorSession.set_bulk`):
  every PDU without a client's order asks for an
  :class:`~umci.stack.orders.ImageBurst` of the trunks still missing, and the
  operator stays silent while the ROV sends them back to back; each burst repeats
  only what was lost. The burst is the session's own order in flight, through the
  same handshake as a client's, but no ticket.

Their transitions, (machine, state, event) -> next state, which the code reads from
each module's ``TRANSITIONS``::

    | machine   | state         | event          | next state    |
    |-----------|---------------|----------------|---------------|
    | order     | queued        | sent           | sent          |
    | order     | queued        | withdrawn      | cancelled     |
    | order     | queued        | unencodable    | failed        |
    | order     | sent          | unencodable    | failed        |
    | order     | sent          | eoid flipped   | accepted      |
    | order     | sent          | loc            | cancelled     |
    | order     | sent          | accept timeout | failed        |
    | order     | accepted      | ready          | done          |
    | order     | accepted      | hold over      | done          |
    | order     | accepted      | loc            | cancelled     |
    | order     | accepted      | done timeout   | failed        |
    | reception | requesting    | ci             | acknowledging |
    | reception | requesting    | no ci          | requesting    |
    | reception | acknowledging | ci             | acknowledging |
    | reception | acknowledging | no ci          | requesting    |
    | turn      | speaking      | hold accepted  | hold          |
    | turn      | speaking      | burst asked    | burst         |
    | turn      | speaking      | burst heard    | burst         |
    | turn      | speaking      | burst over     | speaking      |
    | turn      | burst         | burst heard    | burst         |
    | turn      | burst         | burst over     | speaking      |
    | turn      | burst         | time up        | speaking      |
    | turn      | hold          | time up        | speaking      |

An order goes queued -> sent -> accepted (a status shows the EOID flipped) -> done
(the ROV is ready again, or its hold channel ended), or ends cancelled (withdrawn
before it was sent, or the ROV reported LOC after a CLO) or failed (it no longer
encodes, or no acceptance, or no completion, within its timeout: the original
could wait forever). An accepted hold channel gives the ROV the turn
(``hold accepted``) and its image stream; a burst order sent gives it the turn
(``burst asked``) until its first transmission is due, each transmission heard
until the next one is, and the burst's end (its order done or failed) takes it
back. The ROV's CI (it dropped the image) makes reception drop the transfer,
toggle EISN and say IC until CI stops.

Nothing a client hands in can stop the session: :meth:`OperatorSession.submit` refuses
(:class:`OrderRejected`, with the reason) an order the wire cannot carry and an order
beyond the queue's bound (:attr:`OperatorParams.max_queued`), and an order that
still fails to encode when its PDU is built fails, with the reason in its
:class:`OrderUpdate`, while the PDU goes out without it. Undecodable ROV PDUs are
counted (:attr:`OperatorSession.undecodable`) and dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

from umci.errors import DecodeError
from umci.stack.channel_turn import BulkMode, ChannelTurn, Turn, TurnEvent
from umci.stack.image_reception import (
    ImageDelivered,
    ImageDropped,
    ImageProgress,
    ImageReception,
)
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.order_tracking import (
    Change,
    OrderRejected,
    OrderState,
    OrderTracker,
    OrderUpdate,
    Ticket,
    describe,
    encoding_error,
)
from umci.stack.orders import HoldChannel, ImageBurst, Move, NoOrder, Order, Sticks
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu
from umci.stack.status import RovStatus

__all__ = [
    "ImageDelivered",
    "ImageDropped",
    "ImageProgress",
    "OperatorEvent",
    "OperatorParams",
    "OperatorSession",
    "OrderRejected",
    "OrderState",
    "OrderUpdate",
    "StatusReceived",
    "Ticket",
]


@dataclass(frozen=True)
class StatusReceived:
    """A ROV status arrived."""

    status: RovStatus
    recovered: bool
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
        self.pdus_sent = 0
        #: ROV PDUs that did not decode (dropped).
        self.undecodable = 0
        #: Orders failed because they did not encode when their PDU was built.
        self.unencodable = 0
        self._events: list[OperatorEvent] = []
        self.orders = OrderTracker(
            self._events.append,
            accept_timeout_s=params.accept_timeout_s,
            done_timeout_s=params.done_timeout_s,
            max_queued=params.max_queued,
            finished_kept=params.finished_kept,
        )
        self.images = ImageReception(params.trunk_len, self._events.append)
        self.turn = ChannelTurn()
        self.bulk = BulkMode(params.burst_group, params.burst_gap_s)
        # The poll parity of the last PDU, and whether a status has echoed it.
        self._pp = False
        self._answered = True

    @property
    def tickets(self) -> dict[int, Ticket]:
        """Tickets by id: those waiting or in flight, and the latest finished ones."""
        return self.orders.tickets

    @property
    def bursts(self) -> int:
        """Image bursts asked for and finished (bulk mode)."""
        return self.bulk.bursts

    # --- commands from clients ----------------------------------------------------

    def set_move(self, move: Move) -> None:
        """The latest teleoperation order, sent whenever no high-level order is in flight.

        Raises :class:`OrderRejected` (the previous one stays) when the wire cannot
        carry it: it goes in every PDU, so one bad Move would stop them all.
        """
        refused = encoding_error(move)
        if refused is not None:
            raise OrderRejected(f"move: {refused}")
        self.move = move

    def set_bulk(self, on: bool) -> None:
        """Bulk-image mode on or off (see the module); client orders still go first."""
        self.bulk.on = on

    def submit(self, order: Order, now: float) -> Ticket:
        """Queue a high-level order; its progress comes out as :class:`OrderUpdate` events.

        Raises :class:`OrderRejected` (and queues nothing) when the wire cannot carry
        the order (it is encoded once here, so that a value the validator let through
        cannot reach the cycle) or when :attr:`OperatorParams.max_queued` orders wait.
        """
        return self.orders.submit(order, now)

    def cancel(self, ticket_id: int, now: float) -> None:
        """Cancel an order: at once if still queued, else with CLO until the ROV confirms."""
        self.orders.cancel(ticket_id, now)

    # --- the link ------------------------------------------------------------------

    @property
    def answered(self) -> bool:
        """A status has answered the last PDU (its poll echo matched): a self-clocked
        link may send the next one. A reply to an older PDU does not count."""
        return self._answered

    @property
    def silent(self) -> bool:
        """True while the ROV holds the channel or bursts: the operator must not transmit."""
        return self.turn.mode is not Turn.SPEAKING

    def next_timer(self) -> float:
        """When :meth:`handle_timer` wants to run: the ROV's turn on the channel ends,
        or the order in flight times out (inf: nothing is due)."""
        return min(self.turn.next_timer(), self.orders.next_timer())

    def handle_timer(self, now: float) -> None:
        """Fail an order that waited too long; end the ROV's turn when its time is up.

        Safe to call at any time: it does what is due by ``now``. A driver calls it
        when :meth:`next_timer` is due and before each :meth:`next_pdu`.
        """
        self._react(self.orders.check_timeouts(now), now)
        if self.turn.expire(now) is Turn.HOLD:
            # The ROV dropped what it was streaming; the hold channel order is done.
            self.images.end_stream(now)
            self._react(self.orders.hold_over(now), now)

    def next_pdu(self, now: float) -> bytes | None:
        """The PDU for this cycle, or None while the ROV holds the channel or bursts.

        A client's order that does not encode (:meth:`submit` checked it, but an
        order object can change after, a list given as its ROI for one) fails, with
        the encoder's message as the reason, and the PDU is built again without it:
        the cycle goes on. A PDU of the session's own that does not encode is a bug,
        and raises.
        """
        if self.silent:
            return None
        while True:
            pdu = self._build(now)
            flight = self.orders.flight
            try:
                data = encode_operator_pdu(pdu)
            except Exception as exc:
                if flight is None or flight.ticket is None or pdu.order is not flight.order:
                    raise
                self.unencodable += 1
                self._react(
                    [self.orders.unencodable(now, f"does not encode: {describe(exc)}")], now
                )
                continue
            break
        self.orders.sent(now)
        self._pp, self._answered = pdu.pp, False
        self.pdus_sent += 1
        if isinstance(pdu.order, ImageBurst):
            # Silent until the burst's first transmission is due (see _burst_heard).
            self.turn.take(TurnEvent.BURST_ASKED, now + self.params.burst_reply_s)
            self.bulk.asked()
        return data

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
            self._react(self.orders.heard(pdu.status, now), now)
        if self.turn.mode is Turn.HOLD:
            self.images.stream(pdu, now)
            return
        self._burst_heard(pdu, now)
        self.images.receive(pdu, now)

    def pop_events(self) -> list[OperatorEvent]:
        """What happened since the last call, oldest first."""
        events = list(self._events)
        self._events.clear()  # the machines append to this very list
        return events

    # --- what the machines' changes mean for the others -----------------------------

    def _react(self, changes: list[Change], now: float) -> None:
        """An accepted hold channel gives the ROV the turn and starts its stream; a
        burst that ended (done, or failed: it never came) gives the turn back."""
        for flight, state in changes:
            order = flight.order
            if state is OrderState.ACCEPTED and isinstance(order, HoldChannel):
                until = now + order.seconds + self.params.hold_margin_s
                self.turn.take(TurnEvent.HOLD_ACCEPTED, until)
                self.images.start_stream(now)
            elif state.final and isinstance(order, ImageBurst):
                self.bulk.over()
                self.turn.take(TurnEvent.BURST_OVER)

    def _burst_heard(self, pdu: RovPdu, now: float) -> None:
        """A PDU of the burst arrived: stay silent for the transmissions still to come.

        The last transmission says ready, which ends the burst (its order is done);
        a burst that never starts (its order lost) ends the silence after one reply
        time, and the next PDU asks again. A burst that went quiet without saying it
        was over (its last transmission lost) is settled by the next PDU: the ROV
        stops bursting and replies.
        """
        flight = self.orders.flight
        if flight is None or not isinstance(flight.order, ImageBurst) or not pdu.trunk:
            return
        if pdu.status is not None and flight.state is not OrderState.ACCEPTED:
            return  # a reply from before the burst
        quiet = self.bulk.heard(pdu.itsn, flight.order.have, self.images.last_index)
        self.turn.take(TurnEvent.BURST_HEARD, now + quiet)

    # --- the PDU -----------------------------------------------------------------------

    def _build(self, now: float) -> OperatorPdu:
        eoid = self.status.eoid if self.status is not None else 0
        flight = self.orders.next_flight()
        if flight is None and self.bulk.on and not self.images.ic:
            flight = self.orders.fly_own(ImageBurst(have=self.images.bitmap), now)
        if flight is None:
            return self._pdu(self._teleop(), eoid)
        if flight.cancel_requested:
            return self._pdu(NoOrder(), eoid, clo=True)
        oid = self.orders.oid(eoid)  # it is SENT once its PDU encodes (next_pdu)
        order = flight.order if flight.state is not OrderState.ACCEPTED else NoOrder()
        return self._pdu(order, oid)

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
        """A PDU with the reception's image flags and the next poll parity (the session
        takes it once the PDU encodes)."""
        return OperatorPdu(
            order=order,
            oid=oid,
            clo=clo,
            eisn=self.images.eisn,
            ic=self.images.ic,
            rit=self.images.rit,
            pp=not self._pp,
        )
