"""The operator's sessions with every ROV of a multi-hop swarm, each self-clocked.

The operator sends a ROV its next PDU as soon as the answer to the last one arrives
(the status echoes the PDU's poll parity, so a late answer to an older PDU does not
count), or when that answer is overdue (:meth:`umci.stack.plan.Plan.overdue_s`). A
ROV three hops away is so polled less often than one next to the operator, and
none is starved. A session that is silent (the ROV holds the channel or sends an image
burst) is asked again when its timer says the silence ends (its ``next_timer()``).
Before every PDU the session handles what fell due (its ``handle_timer(now)``): an
order's timeout is so noticed by the poll that follows it, at most an overdue time
later, and while the session may speak it needs no other wake-up.

Each ROV's next PDU is scheduled in a ``finally``, so that whatever building or
sending one raises (reported to :meth:`umci.stack.clock.Clock.fault`) costs that
PDU, never the ROV's place in the polling: it is asked again when the answer would
have been overdue.
"""

from __future__ import annotations

from collections.abc import Callable

from umci.stack.clock import Cancellable, Clock
from umci.stack.frame import OPERATOR_ADDRESS, Frame
from umci.stack.node import NodeStack
from umci.stack.operator_session import OperatorEvent, OperatorSession
from umci.stack.plan import Plan

Events = Callable[[str, list[OperatorEvent]], None]
"""``events(rov, events)``: what the session with ``rov`` reported."""
Sent = Callable[[str, bytes], None]
"""``sent(rov, pdu)``: a PDU for ``rov`` went to the stack."""


class OperatorPoller:
    """Drives one :class:`OperatorSession` per ROV over the operator's node stack."""

    def __init__(
        self,
        plan: Plan,
        clock: Clock,
        stack: NodeStack,
        sessions: dict[str, OperatorSession],
        events: Events,
        sent: Sent | None = None,
    ):
        self.clock = clock
        self.stack = stack
        self.sessions = sessions
        self.events = events
        self.sent = sent
        self.overdue_s = {name: plan.overdue_s(name) for name in sessions}
        self.address = {name: plan.topology.node(name).address for name in sessions}
        self._by_address = {address: name for name, address in self.address.items()}
        self._waiting: dict[str, Cancellable] = {}

    def start(self) -> None:
        """Send every ROV its first PDU."""
        for name in self.sessions:
            self._next(name)

    def resend(self, name: str) -> None:
        """Send ``name`` its next PDU now, without waiting for the overdue answer (a relay
        on its path restarted and lost what it held)."""
        waiting = self._waiting.pop(name, None)
        if waiting is not None:
            waiting.cancel()
        self._next(name)

    def arrived(self, frame: Frame) -> None:
        """A frame for the operator: the ``deliver`` of its stack (built before this
        poller, which sends through it, so the assembly passes this method on)."""
        name = self._by_address.get(frame.src if frame.src is not None else -1)
        if name is None:
            return
        session = self.sessions[name]
        try:
            session.receive(frame.payload, self.clock.now)
            self.events(name, session.pop_events())
        except Exception as exc:
            self.clock.fault("operator receive", exc)
        if not session.answered:
            return  # a late reply to an older PDU: the latest one's clocks the next
        waiting = self._waiting.pop(name, None)
        if waiting is not None:
            waiting.cancel()
            self._next(name)

    def _next(self, name: str) -> None:
        """The next PDU for ``name``: now, then again when the answer is overdue (or,
        while the session is silent, when its silence ends)."""
        self._waiting.pop(name, None)
        silent = False
        try:
            silent = not self._send(name)
        except Exception as exc:
            self.clock.fault("operator poll", exc)
        finally:
            if silent:
                due = self.sessions[name].next_timer()
            else:
                due = self.clock.now + self.overdue_s[name]
            self._waiting[name] = self.clock.at(due, lambda: self._next(name))

    def _send(self, name: str) -> bool:
        """Send ``name`` its session's next PDU; False when the session is silent."""
        session = self.sessions[name]
        session.handle_timer(self.clock.now)
        pdu = session.next_pdu(self.clock.now)
        self.events(name, session.pop_events())
        if pdu is None:
            return False
        if self.sent is not None:
            self.sent(name, pdu)
        # A PDU still queued for this ROV (an answer overdue, a relay restarted) is
        # stale: the session's next one carries the latest sticks and the pending order.
        self.stack.send(Frame(pdu, OPERATOR_ADDRESS, self.address[name]), supersede=True)
        return True
