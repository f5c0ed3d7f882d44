"""Order tracking on the operator: each order from submission to its end, one in flight.

An order is a client's :class:`Ticket`; the one on the wire is the :class:`Flight`,
which is either a ticket or the session's own order (a bulk-mode
:class:`~umci.stack.orders.ImageBurst`, which clients never see). Both go through
the original's 1-bit handshake: sent with the ROV's EOID as its OID, accepted when
a status shows the EOID flipped, done when the ROV is ready again. A flight moves
only by :data:`TRANSITIONS` (the ``order`` rows of the table in
:mod:`umci.stack.operator_session`).

``withdrawn`` is a cancel before the order was sent; a cancel after it makes the
PDUs carry CLO until a status says LOC (or ready, the order having finished first).
An accepted hold channel ends when its period does (``hold over``), not when a
status says ready. The timeouts exist because the original could wait forever.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from umci.errors import EncodeError, UmciError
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


class Trigger(str, enum.Enum):
    """What moves an order on (the events of :data:`TRANSITIONS`)."""

    SENT = "sent"
    WITHDRAWN = "withdrawn"
    UNENCODABLE = "unencodable"
    EOID_FLIPPED = "eoid flipped"
    LOC = "loc"
    READY = "ready"
    HOLD_OVER = "hold over"
    ACCEPT_TIMEOUT = "accept timeout"
    DONE_TIMEOUT = "done timeout"


_Q, _S, _A = OrderState.QUEUED, OrderState.SENT, OrderState.ACCEPTED
TRANSITIONS: dict[tuple[OrderState, Trigger], OrderState] = {
    (_Q, Trigger.SENT): _S,
    (_Q, Trigger.WITHDRAWN): OrderState.CANCELLED,
    (_Q, Trigger.UNENCODABLE): OrderState.FAILED,
    (_S, Trigger.UNENCODABLE): OrderState.FAILED,
    (_S, Trigger.EOID_FLIPPED): _A,
    (_S, Trigger.LOC): OrderState.CANCELLED,
    (_S, Trigger.ACCEPT_TIMEOUT): OrderState.FAILED,
    (_A, Trigger.READY): OrderState.DONE,
    (_A, Trigger.HOLD_OVER): OrderState.DONE,
    (_A, Trigger.LOC): OrderState.CANCELLED,
    (_A, Trigger.DONE_TIMEOUT): OrderState.FAILED,
}
"""(state, event) -> next state."""


@dataclass
class Ticket:
    """An order as the operator tracks it for its client."""

    id: int
    order: Order
    state: OrderState
    created: float
    updated: float
    reason: str = ""
    cancel_requested: bool = False
    #: The order id bit it is sent with (the ROV's EOID when it was first sent).
    oid: int | None = None


@dataclass
class Flight:
    """The order on the wire: a client's ticket, or the session's own (``ticket`` None)."""

    order: Order
    ticket: Ticket | None
    state: OrderState
    #: When it last changed state (its timeouts count from there).
    since: float
    oid: int | None = None

    @property
    def cancel_requested(self) -> bool:
        return self.ticket is not None and self.ticket.cancel_requested


@dataclass(frozen=True)
class OrderUpdate:
    """An order changed state."""

    ticket: int
    order: Order
    state: OrderState
    time: float
    reason: str = ""


Change = tuple[Flight, OrderState]
"""A flight and the state it moved to, for the session to act on (a hold begins, a
burst ends)."""


class OrderTracker:
    """Client orders queued, the one in flight, and the finished ones kept for lookup.

    Order updates go to ``emit`` (the session's event list, so that they keep their
    place among the session's other events).
    """

    def __init__(
        self,
        emit: Callable[[OrderUpdate], None],
        *,
        accept_timeout_s: float,
        done_timeout_s: float,
        max_queued: int,
        finished_kept: int,
    ):
        self.accept_timeout_s = accept_timeout_s
        self.done_timeout_s = done_timeout_s
        self.max_queued = max_queued
        self.finished_kept = finished_kept
        self.tickets: dict[int, Ticket] = {}
        self.flight: Flight | None = None
        self._emit = emit
        self._ids = itertools.count(1)
        self._queue: list[Ticket] = []
        self._finished: deque[int] = deque()

    # --- clients -----------------------------------------------------------------------

    def submit(self, order: Order, now: float) -> Ticket:
        """Queue a client's order (see :meth:`OperatorSession.submit`)."""
        if isinstance(order, Move | Sticks | NoOrder | ImageBurst):
            raise ValueError(
                "sticks are sent with set_move, NoOrder needs no ticket and bursts come "
                "with set_bulk"
            )
        refused = encoding_error(order)
        if refused is not None:
            raise OrderRejected(f"{_label(order)}: {refused}")
        if len(self._queue) >= self.max_queued:
            raise OrderRejected(
                f"{_label(order)}: {len(self._queue)} orders already wait "
                f"(at most {self.max_queued}); cancel one or wait"
            )
        ticket = Ticket(next(self._ids), order, OrderState.QUEUED, now, now)
        self.tickets[ticket.id] = ticket
        self._queue.append(ticket)
        self._emit(OrderUpdate(ticket.id, order, OrderState.QUEUED, now))
        return ticket

    def cancel(self, ticket_id: int, now: float) -> None:
        """Withdraw a queued order at once; mark one in flight for CLO."""
        ticket = self.tickets[ticket_id]
        if ticket.state is OrderState.QUEUED:
            self._queue.remove(ticket)
            state = TRANSITIONS[ticket.state, Trigger.WITHDRAWN]
            self._tell(ticket, state, now, "cancelled before it was sent")
        elif not ticket.state.final:
            ticket.cancel_requested = True

    # --- the flight -------------------------------------------------------------------

    def next_flight(self) -> Flight | None:
        """The flight, or the next queued order taken off the queue (None: none)."""
        if self.flight is None and self._queue:
            ticket = self._queue.pop(0)
            self.flight = Flight(ticket.order, ticket, ticket.state, ticket.updated)
        return self.flight

    def fly_own(self, order: Order, now: float) -> Flight:
        """Put the session's own order in flight (nothing else may be)."""
        assert self.flight is None, "one order in flight at a time"
        self.flight = Flight(order, None, OrderState.QUEUED, now)
        return self.flight

    def oid(self, eoid: int) -> int:
        """The flight's OID: the ROV's EOID when it is first sent, kept for its repeats."""
        flight = self.flight
        assert flight is not None
        if flight.oid is None:
            flight.oid = eoid
            if flight.ticket is not None:
                flight.ticket.oid = eoid
        return flight.oid

    def sent(self, now: float) -> None:
        """The flight's PDU encoded and goes out: a queued order is sent."""
        flight = self.flight
        if flight is not None and flight.state is OrderState.QUEUED:
            self._fire(flight, Trigger.SENT, now)

    def unencodable(self, now: float, reason: str) -> Change:
        """The flight's order did not encode when its PDU was built: it fails."""
        assert self.flight is not None
        return self._fire(self.flight, Trigger.UNENCODABLE, now, reason)

    def heard(self, status: RovStatus, now: float) -> list[Change]:
        """A status arrived: the handshake moves the flight on."""
        flight = self.flight
        if flight is None:
            return []
        oid = flight.oid
        if flight.cancel_requested and flight.state is not OrderState.QUEUED:
            if status.loc:
                return [self._fire(flight, Trigger.LOC, now, "cancelled by the operator")]
            if flight.state is OrderState.ACCEPTED and status.ready and status.eoid != oid:
                reason = "finished before the cancel arrived"
                return [self._fire(flight, Trigger.READY, now, reason)]
            return []
        changes = []
        if flight.state is OrderState.SENT and oid is not None and status.eoid != oid:
            changes.append(self._fire(flight, Trigger.EOID_FLIPPED, now))
        holds = isinstance(flight.order, HoldChannel)
        if flight.state is OrderState.ACCEPTED and status.ready and not holds:
            changes.append(self._fire(flight, Trigger.READY, now))
        return changes

    def hold_over(self, now: float) -> list[Change]:
        """The hold-channel period ended: an accepted order in flight is done."""
        flight = self.flight
        if flight is None or flight.state is not OrderState.ACCEPTED:
            return []
        return [self._fire(flight, Trigger.HOLD_OVER, now)]

    def next_timer(self) -> float:
        """The first instant the flight's timeout has passed (inf: no timeout runs)."""
        deadline = self._deadline()
        return math.inf if deadline is None else math.nextafter(deadline[0], math.inf)

    def check_timeouts(self, now: float) -> list[Change]:
        """Fail the flight if it waited too long for acceptance or completion."""
        deadline = self._deadline()
        if deadline is None or not now > deadline[0]:
            return []
        assert self.flight is not None
        _, trigger, reason = deadline
        return [self._fire(self.flight, trigger, now, reason)]

    def _deadline(self) -> tuple[float, Trigger, str] | None:
        flight = self.flight
        if flight is None:
            return None
        if flight.state is OrderState.SENT:
            limit = self.accept_timeout_s
            return flight.since + limit, Trigger.ACCEPT_TIMEOUT, f"not accepted within {limit:g} s"
        if flight.state is OrderState.ACCEPTED:
            limit = self.done_timeout_s
            return flight.since + limit, Trigger.DONE_TIMEOUT, f"not done within {limit:g} s"
        return None

    def _fire(self, flight: Flight, trigger: Trigger, now: float, reason: str = "") -> Change:
        """Move ``flight`` by the table; tell its client; land it once it is final."""
        state = TRANSITIONS[flight.state, trigger]
        flight.state, flight.since = state, now
        if flight.ticket is not None:
            self._tell(flight.ticket, state, now, reason)
        if state.final and self.flight is flight:
            self.flight = None
        return flight, state

    def _tell(self, ticket: Ticket, state: OrderState, now: float, reason: str) -> None:
        """A client's order changed state: update its ticket, emit the update, and keep
        only the latest :attr:`finished_kept` finished tickets."""
        ticket.state, ticket.updated, ticket.reason = state, now, reason
        self._emit(OrderUpdate(ticket.id, ticket.order, state, now, reason))
        if state.final:
            self._finished.append(ticket.id)
            while len(self._finished) > self.finished_kept:
                self.tickets.pop(self._finished.popleft(), None)


def _label(order: Order) -> str:
    """The order's name for a message (``image_settings``), whatever object it is."""
    kind = getattr(order, "TYPE", None)
    return kind.label if isinstance(kind, OrderType) else type(order).__name__


def describe(exc: Exception) -> str:
    """An encoder's refusal for a client: EncodeError's message names the field; any
    other exception (a value of a type the encoder did not expect) says its type."""
    return str(exc) if isinstance(exc, EncodeError) else f"{type(exc).__name__}: {exc}"


def encoding_error(order: Order) -> str | None:
    """Why ``order`` does not encode, or None if it does.

    An order is a client's data: whatever its encoding raises (EncodeError for a value
    out of range, TypeError for one of the wrong type) is a reason to refuse it, not
    a fault of the session.
    """
    try:
        encode_order(order)
    except Exception as exc:
        return describe(exc)
    return None
