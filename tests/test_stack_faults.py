"""Nothing a client hands the operator, and nothing a callback raises, stops a link.

Issue 17: an ``image_settings`` order with a negative ROI passed the command validator,
the encoder refused it inside the operator's cycle, the exception escaped the timer
and no PDU or status crossed the link for the rest of the run. Here the sessions
refuse what the wire cannot carry, fail an order that still does not encode when its
PDU is built, bound their queue, and the drivers (the one-link cycle, the multi-hop
poller, every node's TDMA slots) keep their timers whatever their work raises. The
runs are the virtual-time worlds of ``umci sim`` (MERBOTS: one link; TWINBOT: up to
three hops).
"""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable
from typing import Any

import pytest

from umci import config
from umci.runtime.clock import RealTimeClock
from umci.simnet.scheduler import Scheduler
from umci.simnet.world import SimOptions, World
from umci.stack.cycle import OperatorCycle
from umci.stack.frame import OPERATOR_ADDRESS, Frame, encode_frame
from umci.stack.mac import IDLE_POLL_S
from umci.stack.node import NodeStack
from umci.stack.operator_session import (
    OperatorEvent,
    OperatorParams,
    OperatorSession,
    OrderRejected,
    OrderState,
    OrderUpdate,
)
from umci.stack.orders import ImageSettings, KeepOrientation, Move
from umci.stack.plan import Plan
from umci.stack.profile import DEFAULT
from umci.stack.rov_session import RovParams, RovSession

MERBOTS = config.load_packaged("merbots")
TWINBOT = config.load_packaged("twinbot")
#: The issue's order: the validator checked the ROI's upper bound and order, not x0 >= 0.
NEGATIVE_ROI = (-5, -5, 10, 10)
REFUSAL = "image_settings.x0: -5 is out of range 0..1023"


# --- the session ------------------------------------------------------------------------


def test_an_order_the_wire_cannot_carry_is_rejected_and_nothing_is_queued() -> None:
    session = OperatorSession(OperatorParams())
    with pytest.raises(OrderRejected, match=re.escape(f"image_settings: {REFUSAL}")):
        session.submit(ImageSettings(roi=NEGATIVE_ROI, size_bytes=398), 0.0)
    with pytest.raises(OrderRejected, match=re.escape("heading_deg: 400 is out of range 0..360")):
        session.submit(KeepOrientation(400), 0.0)
    with pytest.raises(  # not even a tuple of numbers
        OrderRejected, match=re.escape("image_settings.roi: None is not (x0, y0, x1, y1)")
    ):
        session.submit(ImageSettings(roi=None, size_bytes=398), 0.0)  # type: ignore[arg-type]
    assert session.tickets == {}
    assert session.pop_events() == []
    assert session.next_pdu(0.0) is not None  # a plain teleoperation PDU


def test_a_move_the_wire_cannot_carry_is_rejected_and_the_last_one_stays() -> None:
    session = OperatorSession(OperatorParams())
    session.set_move(Move(x=100))
    refusal = "move: move.x: 200 is out of range -127..127"
    with pytest.raises(OrderRejected, match=re.escape(refusal)):
        session.set_move(Move(x=200))
    assert session.move == Move(x=100)


def test_the_seventeenth_waiting_order_is_rejected_with_the_reason() -> None:
    session = OperatorSession(OperatorParams())
    assert OperatorParams().max_queued == 16
    for k in range(16):
        session.submit(KeepOrientation(k), 0.0)
    with pytest.raises(OrderRejected, match="16 orders already wait"):
        session.submit(KeepOrientation(16), 0.0)
    assert len(session.tickets) == 16
    session.next_pdu(0.0)  # the first goes out: one waits less
    assert session.submit(KeepOrientation(16), 0.0).state is OrderState.QUEUED


def test_finished_tickets_are_forgotten_beyond_the_bound() -> None:
    session = OperatorSession(OperatorParams(finished_kept=2))
    ids = [session.submit(KeepOrientation(k), 0.0).id for k in range(3)]
    for ticket in ids:
        session.cancel(ticket, 0.0)
    assert sorted(session.tickets) == ids[1:]


def test_undecodable_pdus_are_counted_on_both_sides() -> None:
    operator = OperatorSession(OperatorParams())
    rov = RovSession(RovParams(), 0.0)
    operator.receive(b"\x00", 0.0)
    assert rov.receive(b"", 0.0) == []
    assert rov.receive(b"\x00\x0f", 0.0) == []  # a reserved order type
    assert (operator.undecodable, rov.undecodable) == (1, 2)
    assert operator.pop_events() == []


def _changes_after_submit(session: OperatorSession, now: float) -> int:
    """Submit settings whose ROI is a list the client changes afterwards to the issue's
    negative corner: the order encodes at submit and no longer when its PDU is built."""
    roi = [0, 0, 10, 10]
    ticket = session.submit(ImageSettings(roi=roi, size_bytes=398), now)  # type: ignore[arg-type]
    roi[:] = NEGATIVE_ROI
    return ticket.id


def test_an_order_that_no_longer_encodes_fails_and_the_next_one_goes() -> None:
    session = OperatorSession(OperatorParams())
    bad = _changes_after_submit(session, 0.0)
    good = session.submit(KeepOrientation(90), 0.0).id
    session.pop_events()
    assert session.next_pdu(1.0) is not None
    events = session.pop_events()
    updates = [(e.ticket, e.state, e.reason) for e in events if isinstance(e, OrderUpdate)]
    assert len(updates) == len(events)
    assert updates == [
        (bad, OrderState.FAILED, f"does not encode: {REFUSAL}"),
        (good, OrderState.SENT, ""),
    ]
    assert session.unencodable == 1


# --- whole runs -------------------------------------------------------------------------


class Watch:
    """The order updates the operator's sessions report in a run."""

    def __init__(self) -> None:
        self.updates: dict[str, list[OrderUpdate]] = {}

    def wrap(
        self, events: Callable[[str, list[OperatorEvent]], None]
    ) -> Callable[[str, list[OperatorEvent]], None]:
        def collect(name: str, batch: list[OperatorEvent]) -> None:
            for event in batch:
                if isinstance(event, OrderUpdate):
                    self.updates.setdefault(name, []).append(event)
            events(name, batch)

        return collect


def _world(scenario: config.Scenario, duration: float) -> World:
    return World(scenario, SimOptions(duration_s=duration, seed=1))


def _statuses(world: World, name: str) -> list[float]:
    return world.recorder.records[name].statuses


def _status_bound(world: World, name: str) -> float:
    """The longest a status may take: the plan's bound, or a few one-link cycles."""
    if world.fixed_cycle is None:
        return world.plan.status_bound_s(name)
    return 4 * world.fixed_cycle.cycle_s


def _cycle(world: World) -> OperatorCycle:
    """The one-link operator's fixed cycle."""
    driver = world.operator.driver
    assert isinstance(driver, OperatorCycle)
    return driver


def _keeps_reporting(world: World, name: str, since: float) -> None:
    """Statuses from ``name`` arrived after ``since`` and up to the end of the run."""
    times = [t for t in _statuses(world, name) if t >= since]
    bound = _status_bound(world, name)
    assert times, f"{name}: no status after {since} s"
    gaps = [b - a for a, b in zip([since, *times], [*times, world.scheduler.now], strict=False)]
    assert max(gaps) <= 2 * bound, (name, max(gaps), bound)


@pytest.mark.parametrize(("scenario", "rov"), [(MERBOTS, "bluerov"), (TWINBOT, "iv2")])
def test_the_issues_order_is_refused_and_the_link_keeps_reporting(
    scenario: config.Scenario, rov: str
) -> None:
    """At 20 s the issue's order comes straight to the session (no validator): it is
    rejected; an order that changes after submit fails when its PDU is built. The link
    carries statuses for the rest of the run, and a later order is still carried out."""
    world = _world(scenario, 150.0)
    watch = Watch()
    driver = world.operator.driver
    driver.events = watch.wrap(driver.events)
    session = world.sessions[rov]
    rejected: list[str] = []
    tickets: dict[str, int] = {}

    def client() -> None:
        now = world.scheduler.now
        try:
            session.submit(ImageSettings(roi=NEGATIVE_ROI, size_bytes=398), now)
        except OrderRejected as exc:
            rejected.append(str(exc))
        tickets["bad"] = _changes_after_submit(session, now)
        tickets["good"] = session.submit(KeepOrientation(45), now).id

    world.scheduler.at(20.0, client)
    world.scheduler.run(150.0)
    assert rejected == [f"image_settings: {REFUSAL}"]
    states = {
        key: [(u.state, u.reason) for u in watch.updates[rov] if u.ticket == ticket]
        for key, ticket in tickets.items()
    }
    assert states["bad"] == [
        (OrderState.QUEUED, ""),
        (OrderState.FAILED, f"does not encode: {REFUSAL}"),
    ]
    assert states["good"][-1][0] is OrderState.DONE
    assert session.unencodable == 1
    assert world.scheduler.faults.total == 0  # the session settled it: no driver faulted
    _keeps_reporting(world, rov, since=20.0)


class RaisesOnce:
    """A callback that raises ``error`` the first time it is called at or after ``at``
    seconds (by default what a modem's port that went away raises)."""

    def __init__(
        self,
        clock: Scheduler,
        at: float,
        wrapped: Callable[..., Any],
        error: Exception | None = None,
    ):
        self.clock, self.at, self.wrapped = clock, at, wrapped
        self.error = error or OSError("the modem's port went away")
        self.raised: float | None = None

    def __call__(self, *args: Any) -> Any:
        if self.raised is None and self.clock.now >= self.at:
            self.raised = self.clock.now
            raise self.error
        return self.wrapped(*args)


def test_a_transmit_that_raises_in_a_relays_slot_costs_that_slot_only() -> None:
    """TWINBOT's relay masters rf1 and answers the operator on ac0: its transmit raises
    once, in the middle of the run. In real time's manner (strict off) the fault is
    counted, and every ROV keeps reporting to the end."""
    world = World(TWINBOT, SimOptions(duration_s=150.0, seed=1))
    world.scheduler.strict = False
    relay = world.stacks["relay"]
    relay.transmit = failing = RaisesOnce(world.scheduler, 60.0, relay.transmit)
    world.scheduler.run(150.0)
    assert failing.raised is not None
    assert world.scheduler.faults.total == 1
    ((where, count),) = world.scheduler.faults.counts().items()
    assert where in ("transmit on rf1", "transmit on ac0")
    assert count == 1
    for rov in world.sessions:
        _keeps_reporting(world, rov, since=failing.raised)


def test_a_raising_cycle_is_surfaced_in_virtual_time_but_the_cycle_goes_on() -> None:
    """MERBOTS's operator cycle: its transmit raises once. A strict scheduler (the
    default) raises it out of run(), so a test sees the bug; the next cycle was
    scheduled all the same, and the link reports as before when the run goes on."""
    world = World(MERBOTS, SimOptions(duration_s=120.0, seed=1, script="teleop"))
    cycle = _cycle(world)
    cycle.transmit = failing = RaisesOnce(world.scheduler, 30.0, cycle.transmit)
    with pytest.raises(OSError, match="port went away"):
        world.scheduler.run(120.0)
    assert failing.raised is not None
    assert world.scheduler.faults.counts() == {"operator cycle": 1}
    world.scheduler.run(120.0)
    _keeps_reporting(world, "bluerov", since=failing.raised)


def test_a_raising_event_callback_costs_neither_the_cycle_nor_the_packet() -> None:
    """The agent's ``events`` callback (it publishes statuses on Zenoh) raises once on a
    received status, with strict off: the operator's cycle and the statuses go on."""
    world = World(MERBOTS, SimOptions(duration_s=120.0, seed=1, script="teleop"))
    world.scheduler.strict = False
    cycle = _cycle(world)
    cycle.events = failing = RaisesOnce(world.scheduler, 30.0, cycle.events)
    world.scheduler.run(120.0)
    assert failing.raised is not None
    assert world.scheduler.faults.total == 1
    _keeps_reporting(world, "bluerov", since=failing.raised)


def test_a_slot_that_raises_inside_the_stack_is_given_its_next_one() -> None:
    """A bug of the stack in a poll slot (here its queue raises once while the TWINBOT
    operator polls the relay, which never answers): the slot is lost, the link is
    polled again an idle wait later, and every later deadline brings a poll."""
    clock = Scheduler(strict=False)
    sent: list[float] = []
    stack = NodeStack(Plan(config.load_default().topology(), DEFAULT), "operator", clock,
                      lambda link, raw: sent.append(clock.now), lambda frame: None)  # fmt: skip
    (link,) = stack.links.values()
    broken = RaisesOnce(clock, 0.0, link.queue.pop_fitting, AssertionError("a bug in the queue"))
    stack.start()  # the first poll goes
    link.queue.pop_fitting = broken  # type: ignore[method-assign,assignment]
    deadline = link.master.deadline
    clock.run(deadline + 3 * link.master.slot_s(0))
    assert broken.raised == pytest.approx(deadline)
    assert clock.faults.counts() == {"slot on ac0": 1}
    assert sent[0] == 0.0
    assert sent[1] == pytest.approx(deadline + IDLE_POLL_S)
    assert len(sent) >= 3  # and the deadlines after it poll on


def test_a_raising_deliver_loses_that_frame_only() -> None:
    """A node's ``deliver`` (the ROV's session, the operator's poller) raises on one
    frame of a packet: the next frame of the same packet is still delivered."""
    clock = Scheduler(strict=False)
    plan = Plan(config.load_default().topology(), DEFAULT)
    got: list[bytes] = []

    def deliver(frame: Frame) -> None:
        if frame.payload == b"bad":
            raise ValueError("the agent could not take it")
        got.append(frame.payload)

    stack = NodeStack(plan, "relay", clock, lambda link, raw: None, deliver)
    relay = stack.address
    packet = encode_frame(Frame(b"bad", OPERATOR_ADDRESS, relay)) + encode_frame(
        Frame(b"good", OPERATOR_ADDRESS, relay)
    )
    stack.receive(stack.up or "", packet)
    assert got == [b"good"]
    assert clock.faults.counts() == {"deliver": 1}


# --- the clocks -------------------------------------------------------------------------


def test_a_site_that_keeps_faulting_is_logged_once_per_interval(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The first fault of a site comes with its traceback; a fault every cycle after it
    is one line per interval with the count, not a traceback per cycle."""
    clock = Scheduler(strict=False)
    for k in range(30):  # one a second, over 30 s of virtual time
        clock.run(float(k))
        clock.fault("operator cycle", ValueError(f"fault {k}"))
    clock.fault("slot on rf1", ValueError("elsewhere"))
    assert clock.faults.counts() == {"operator cycle": 30, "slot on rf1": 1}
    lines = [r for r in caplog.records if r.name == "umci.simnet.scheduler"]
    assert [r.getMessage() for r in lines] == [
        "operator cycle: ValueError: fault 0",
        "operator cycle: ValueError: fault 10 (9 more since the last one logged, 11 in all)",
        "operator cycle: ValueError: fault 20 (9 more since the last one logged, 21 in all)",
        "slot on rf1: ValueError: elsewhere",
    ]
    assert lines[0].exc_info is not None  # the traceback, once
    assert lines[1].exc_info is None


def test_the_real_time_clock_counts_a_raising_timer_and_runs_the_next() -> None:
    """On the wall clock a timer that raises is counted and logged; the loop and the
    timers after it run as ever."""

    async def main() -> tuple[RealTimeClock, list[str]]:
        clock = RealTimeClock(asyncio.get_running_loop())
        ran: list[str] = []
        done = asyncio.Event()

        def broken() -> None:
            raise RuntimeError("a bug")

        def after() -> None:
            ran.append("next")
            done.set()

        clock.after(0.0, broken)
        clock.after(0.002, after)
        await asyncio.wait_for(done.wait(), 10)
        clock.fault("operator cycle", ValueError("reported"))
        return clock, ran

    clock, ran = asyncio.run(main())
    assert ran == ["next"]
    assert clock.faults.counts() == {"timer": 1, "operator cycle": 1}
