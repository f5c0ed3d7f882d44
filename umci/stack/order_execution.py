"""Order execution on the ROV: the original's 1-bit handshake, and whether an order runs.

An order is executed only when its OID equals the ROV's EOID, which then flips (the
operator's acknowledgement); a repeat of an order already taken has OID != EOID and
is ignored (counted in :attr:`OrderExecution.duplicates`). CLO with OID == EOID
cancels the running order and sets LOC (the original never set it, so its operator
could not tell a cancel from a completion). Teleoperation (Move, Sticks) is not
sequenced: every one received is applied.

A long order (a GoTo, a hold channel, a burst with trunks to send) runs until it
finishes; the others take effect at once. A new order while one runs, or a CLO,
first stops the running one (:class:`CancelRunning`). The mode is ``idle`` or
``running``; the table is in :mod:`umci.stack.rov_session` and the code reads
:data:`TRANSITIONS`. A short order leaves a running one's mode as it was: the
vehicle layer is told to stop it, and says when it has (``finished``).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, replace

from umci.stack.operator_pdu import OperatorPdu
from umci.stack.orders import Move, NoOrder, Order, Sticks
from umci.stack.status import RovStatus


@dataclass(frozen=True)
class Teleop:
    """Sticks, arm/disarm and flight mode from the operator's latest Move."""

    move: Move


@dataclass(frozen=True)
class Execute:
    """Start a high-level order (GoTo, heading hold, hold channel, image settings)."""

    order: Order


@dataclass(frozen=True)
class CancelRunning:
    """Stop the running order (the operator cancelled it, or a new one replaces it)."""


ExecutionEvent = Teleop | Execute | CancelRunning


class Execution(str, enum.Enum):
    """Whether a long order runs."""

    IDLE = "idle"
    RUNNING = "running"


class OrderInput(str, enum.Enum):
    """What changes the mode (the events of :data:`TRANSITIONS`)."""

    LONG_ORDER = "long order"
    SHORT_ORDER = "short order"
    CLO = "clo"
    FINISHED = "finished"


TRANSITIONS: dict[tuple[Execution, OrderInput], Execution] = {
    (Execution.IDLE, OrderInput.LONG_ORDER): Execution.RUNNING,
    (Execution.IDLE, OrderInput.SHORT_ORDER): Execution.IDLE,
    (Execution.IDLE, OrderInput.CLO): Execution.IDLE,
    (Execution.IDLE, OrderInput.FINISHED): Execution.IDLE,
    (Execution.RUNNING, OrderInput.LONG_ORDER): Execution.RUNNING,
    (Execution.RUNNING, OrderInput.SHORT_ORDER): Execution.RUNNING,
    (Execution.RUNNING, OrderInput.CLO): Execution.IDLE,
    (Execution.RUNNING, OrderInput.FINISHED): Execution.IDLE,
}
"""(state, event) -> next state."""


class OrderExecution:
    """The handshake's side on the ROV; events for the vehicle go to ``emit``."""

    def __init__(self, emit: Callable[[ExecutionEvent], None]):
        self.mode = Execution.IDLE
        #: Sequenced PDUs ignored as repeats (an order, or a CLO, already taken).
        self.duplicates = 0
        self._emit = emit

    def take(self, event: OrderInput) -> None:
        """Move by the table."""
        self.mode = TRANSITIONS[self.mode, event]

    def receive(self, pdu: OperatorPdu, status: RovStatus) -> tuple[RovStatus, Order | None]:
        """The order ``pdu`` carries: the status after it, and a new order to start (its
        EOID flipped already) or None. The caller starts it and takes ``long order`` or
        ``short order``."""
        order = pdu.order
        if isinstance(order, Move):
            self._emit(Teleop(order))
            return status, None
        if isinstance(order, Sticks):
            self._emit(Teleop(Move(order.x, order.y, order.z, order.r, mode=status.mode)))
            return status, None
        if pdu.oid != status.eoid:
            if not isinstance(order, NoOrder) or pdu.clo:
                self.duplicates += 1
            return status, None
        if pdu.clo:
            self._stop_running()
            self.take(OrderInput.CLO)
            return replace(status, ready=True, loc=True), None
        if isinstance(order, NoOrder):
            return status, None
        self._stop_running()
        return replace(status, eoid=1 - status.eoid, loc=False), order

    def _stop_running(self) -> None:
        if self.mode is Execution.RUNNING:
            self._emit(CancelRunning())
