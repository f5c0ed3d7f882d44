"""The sessions' small machines: their tables, and the operator's timer API.

Each session's module docstring shows its machines' transitions as one table; the
machines move by their ``TRANSITIONS`` dicts. The first tests hold the two to each
other, so that the table a reader sees is the one the code runs. The others drive
:meth:`OperatorSession.next_timer` / :meth:`OperatorSession.handle_timer` against a
real ROV session, and the multi-hop poller, which wakes a silent session when its
timer says, not on a fixed retry.
"""

from __future__ import annotations

import math
import re
from enum import Enum
from types import ModuleType

import pytest

from umci import config
from umci.simnet.scheduler import Scheduler
from umci.stack import (
    channel_turn,
    image_reception,
    image_transmission,
    operator_session,
    order_execution,
    order_tracking,
    recovery,
    rov_channel,
    rov_session,
)
from umci.stack.frame import OPERATOR_ADDRESS, Frame
from umci.stack.operator_session import OperatorParams, OperatorSession, OrderState
from umci.stack.orders import HoldChannel, KeepOrientation
from umci.stack.plan import Plan
from umci.stack.poller import OperatorPoller
from umci.stack.profile import DEFAULT
from umci.stack.rov_session import RovParams, RovSession

ROW = re.compile(r"^\s*\|\s*(\w+)\s*\|\s*([\w ]+?)\s*\|\s*([\w ]+?)\s*\|\s*([\w ]+?)\s*\|$")


def _docstring_rows(module: ModuleType) -> set[tuple[str, str, str, str]]:
    matches = [ROW.match(line) for line in (module.__doc__ or "").splitlines()]
    rows = {(m[1], m[2], m[3], m[4]) for m in matches if m is not None}
    return {row for row in rows if row[0] != "machine"}


def _code_rows(machines: dict[str, ModuleType]) -> set[tuple[str, str, str, str]]:
    rows = set()
    for name, module in machines.items():
        table: dict[tuple[Enum, Enum], Enum] = module.TRANSITIONS
        for (state, event), after in table.items():
            rows.add((name, state.value, event.value, after.value))
    return rows


@pytest.mark.parametrize(
    ("session", "machines"),
    [
        (
            operator_session,
            {"order": order_tracking, "reception": image_reception, "turn": channel_turn},
        ),
        (
            rov_session,
            {
                "execution": order_execution,
                "sending": image_transmission,
                "channel": rov_channel,
                "link": recovery,
            },
        ),
    ],
)
def test_the_docstring_table_is_the_table_the_code_runs(
    session: ModuleType, machines: dict[str, ModuleType]
) -> None:
    shown = _docstring_rows(session)
    assert len(shown) > len(machines)
    assert shown == _code_rows(machines)


class Link:
    """An operator and a ROV session; every PDU arrives unless told otherwise."""

    def __init__(self, params: OperatorParams):
        self.op = OperatorSession(params)
        self.rov = RovSession(RovParams(trunk_len=40), 0.0)

    def poll(self, now: float, *, lost: bool = False) -> bytes | None:
        self.op.handle_timer(now)
        pdu = self.op.next_pdu(now)
        if pdu is not None and not lost:
            for reply in self.rov.receive(pdu, now):
                self.op.receive(reply, now)
        return pdu


def test_the_hold_channel_silence_ends_at_the_operators_timer() -> None:
    link = Link(OperatorParams(hold_margin_s=1.3))
    ticket = link.op.submit(HoldChannel(6), 0.0)
    link.poll(1.0)  # sent, executed, accepted by the reply
    assert ticket.state is OrderState.ACCEPTED
    assert link.op.silent
    end = link.op.next_timer()
    assert end == pytest.approx(1.0 + 6 + 1.3)
    link.op.handle_timer(math.nextafter(end, 0.0))
    assert link.op.next_pdu(end - 1e-9) is None  # still the ROV's turn
    link.op.handle_timer(end)
    assert not link.op.silent
    assert ticket.state is OrderState.DONE
    assert link.op.next_pdu(end) is not None
    assert link.op.next_timer() == math.inf  # nothing in flight, nothing due


def test_the_accept_timeout_is_a_timer_and_fires_when_due() -> None:
    link = Link(OperatorParams(accept_timeout_s=10.0))
    ticket = link.op.submit(KeepOrientation(90), 0.0)
    link.poll(2.0, lost=True)
    assert ticket.state is OrderState.SENT
    due = link.op.next_timer()
    assert due == math.nextafter(12.0, math.inf)  # the first instant past 10 s
    link.op.handle_timer(12.0)
    assert ticket.state is OrderState.SENT
    link.op.handle_timer(due)
    failed = link.op.tickets[ticket.id]
    assert failed.state is OrderState.FAILED
    assert failed.reason == "not accepted within 10 s"


class FakeStack:
    """What the poller needs of a node stack: a send that records."""

    def __init__(self) -> None:
        self.sent: list[tuple[float, bytes]] = []
        self.clock: Scheduler | None = None

    def send(self, frame: Frame, *, supersede: bool = False) -> None:
        assert self.clock is not None
        self.sent.append((self.clock.now, frame.payload))


def test_the_poller_asks_a_silent_session_again_when_its_silence_ends() -> None:
    """With a fixed 0.5 s retry the PDU after a 7.3 s hold went at 7.5 s; now at 7.3 s."""
    topology = config.load_packaged("twinbot").topology()
    plan = Plan(topology, DEFAULT)
    clock = Scheduler()
    stack = FakeStack()
    stack.clock = clock
    session = OperatorSession(OperatorParams(hold_margin_s=1.3))
    rov = RovSession(RovParams(trunk_len=40), 0.0)
    address = topology.node("relay").address
    poller = OperatorPoller(plan, clock, stack, {"relay": session}, lambda n, e: None)  # type: ignore[arg-type]
    ticket = session.submit(HoldChannel(6), 0.0)
    clock.at(1.0, poller.start)

    def answer() -> None:
        for reply in rov.receive(stack.sent[-1][1], clock.now):
            poller.arrived(Frame(reply, address, OPERATOR_ADDRESS))

    clock.at(1.5, answer)
    clock.run(until=1.5 + 7.3 + 0.1)
    assert ticket.state is OrderState.DONE
    times = [t for t, _ in stack.sent]
    assert times == [1.0, pytest.approx(1.5 + 6 + 1.3)]
