"""The RCP sessions (operator and ROV) against each other, with no simulator in between.

A test drives both sides with an explicit clock: each cycle the operator builds its
PDU, the ROV answers it, the operator reads the answer. Losses are modelled by not
delivering a PDU.
"""

from __future__ import annotations

import pytest

from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.operator_session import (
    ImageDelivered,
    ImageDropped,
    ImageProgress,
    OperatorParams,
    OperatorSession,
    OrderState,
    OrderUpdate,
    StatusReceived,
)
from umci.stack.orders import (
    GoTo,
    HoldChannel,
    ImageBurst,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)
from umci.stack.recovery import Position, Recovery, RecoveryParams
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu
from umci.stack.rov_session import (
    Backtrack,
    CancelRunning,
    Execute,
    ImageWanted,
    LinkLost,
    LinkRestored,
    RovParams,
    RovSession,
    Teleop,
)

CYCLE = 0.64


class Pair:
    """An operator and a ROV session joined by a perfect link unless told otherwise."""

    def __init__(self, trunk_len: int = 40):
        self.now = 0.0
        self.op = OperatorSession(OperatorParams(trunk_len=trunk_len, accept_timeout_s=10.0))
        self.rov = RovSession(RovParams(trunk_len=trunk_len), self.now)
        self.op_events: list[object] = []
        self.rov_events: list[object] = []

    def cycle(self, *, down: bool = False, up: bool = False) -> None:
        """One TDMA cycle; ``down``/``up`` lose the operator's PDU or the ROV's reply."""
        self.now += CYCLE
        for pdu in self.rov.handle_timer(self.now):
            self.op.receive(pdu, self.now)
        self.op.handle_timer(self.now)
        pdu = self.op.next_pdu(self.now)
        if pdu is not None and not down:
            replies = self.rov.receive(pdu, self.now)
            assert replies
            if not up:
                for reply in replies:
                    self.op.receive(reply, self.now)
        self.op_events += self.op.pop_events()
        self.rov_events += self.rov.pop_events()

    def run(self, cycles: int, **loss: bool) -> None:
        for _ in range(cycles):
            self.cycle(**loss)

    def order_states(self, ticket: int) -> list[OrderState]:
        return [
            e.state for e in self.op_events if isinstance(e, OrderUpdate) and e.ticket == ticket
        ]


def test_every_valid_pdu_gets_exactly_one_reply() -> None:
    pair = Pair()
    pair.run(10)
    assert pair.op.pdus_sent == 10
    assert pair.rov.replies == 10
    assert sum(isinstance(e, StatusReceived) for e in pair.op_events) == 10
    assert pair.rov.receive(b"\x00", pair.now) == []  # not a PDU: no reply
    assert pair.rov.replies == 10


def test_teleoperation_is_sent_every_cycle_without_orders() -> None:
    pair = Pair()
    sticks = Move(x=50, r=-20, arm=True, mode=NavMode.STABILIZE)
    pair.op.set_move(sticks)
    pair.run(3)
    assert [e.move for e in pair.rov_events if isinstance(e, Teleop)] == [sticks] * 3


def test_goto_lifecycle_executes_once_and_ends_done() -> None:
    pair = Pair()
    goto = GoTo(3.0, -1.5, 2.0, 90)
    ticket = pair.op.submit(goto, pair.now)
    pair.run(3)
    assert [e.order for e in pair.rov_events if isinstance(e, Execute)] == [goto]
    assert pair.op.status is not None
    assert pair.op.status.eoid == 1
    assert not pair.op.status.ready
    assert ticket.state is OrderState.ACCEPTED
    # While the order runs the PDUs carry no sticks.
    assert not [e for e in pair.rov_events if isinstance(e, Teleop)]
    pair.rov.order_finished()
    pair.run(1)
    assert pair.order_states(ticket.id) == [
        OrderState.QUEUED,
        OrderState.SENT,
        OrderState.ACCEPTED,
        OrderState.DONE,
    ]
    pair.run(2)
    assert [e for e in pair.rov_events if isinstance(e, Teleop)]  # sticks again


def test_lost_acknowledgement_repeats_the_order_and_the_rov_ignores_the_duplicate() -> None:
    pair = Pair()
    ticket = pair.op.submit(KeepOrientation(270), pair.now)
    pair.cycle(up=True)  # executed, but the reply with the new EOID is lost
    pair.cycle(up=True)
    pair.cycle()
    assert sum(isinstance(e, Execute) for e in pair.rov_events) == 1
    assert pair.rov.duplicates == 2
    assert ticket.state is OrderState.DONE
    assert pair.op.status is not None
    assert pair.op.status.hold_heading


def test_orders_run_one_after_another_and_alternate_oid() -> None:
    pair = Pair()
    first = pair.op.submit(KeepOrientation(10), pair.now)
    second = pair.op.submit(KeepOrientation(20), pair.now)
    pair.run(4)
    assert first.state is second.state is OrderState.DONE
    assert (first.oid, second.oid) == (0, 1)
    assert [e.order for e in pair.rov_events if isinstance(e, Execute)] == [
        KeepOrientation(10),
        KeepOrientation(20),
    ]


def test_cancel_queued_and_running_orders() -> None:
    pair = Pair()
    running = pair.op.submit(GoTo(10.0, 0.0, 5.0, 0), pair.now)
    queued = pair.op.submit(GoTo(20.0, 0.0, 5.0, 0), pair.now)
    pair.op.cancel(queued.id, pair.now)
    assert queued.state is OrderState.CANCELLED
    pair.run(2)
    assert running.state is OrderState.ACCEPTED
    pair.op.cancel(running.id, pair.now)
    pair.run(2)
    assert running.state is OrderState.CANCELLED
    assert any(isinstance(e, CancelRunning) for e in pair.rov_events)
    assert pair.op.status is not None
    assert pair.op.status.loc
    assert pair.op.status.ready
    assert sum(isinstance(e, Execute) for e in pair.rov_events) == 1


def test_an_unreachable_rov_fails_the_order_by_timeout() -> None:
    pair = Pair()
    ticket = pair.op.submit(GoTo(1.0, 1.0, 1.0, 0), pair.now)
    pair.run(int(12 / CYCLE), down=True)
    assert ticket.state is OrderState.FAILED
    assert "not accepted within 10 s" in ticket.reason


def test_a_64_trunk_image_arrives_with_progressive_prefixes() -> None:
    pair = Pair(trunk_len=40)
    image = bytes(range(256)) * 9 + bytes(range(254))  # 2558 bytes: 64 trunks with its CRC
    assert pair.rov.offer_image(image)
    pair.run(64)
    delivered = [e for e in pair.op_events if isinstance(e, ImageDelivered)]
    assert [e.image for e in delivered] == [image]
    prefixes = [e.prefix for e in pair.op_events if isinstance(e, ImageProgress)]
    assert len(prefixes) == 63
    assert all(image.startswith(p) for p in prefixes)
    assert [len(p) for p in prefixes] == sorted(len(p) for p in prefixes)
    assert ImageWanted() in pair.rov_events


def test_lost_trunks_are_asked_for_again() -> None:
    pair = Pair()
    image = bytes(range(200))
    pair.rov.offer_image(image)
    pair.cycle()
    pair.cycle(up=True)  # trunk 1 lost
    pair.cycle(up=True)  # asked again (RIT = 1), lost again
    pair.run(6)
    delivered = [e.image for e in pair.op_events if isinstance(e, ImageDelivered)]
    assert delivered == [image]


def test_settings_change_cancels_the_image_once_and_the_next_one_survives() -> None:
    pair = Pair()
    pair.op.submit(ImageSettings((0, 0, 0, 0), 0, True, 398), pair.now)
    pair.run(2)
    pair.rov.offer_image(bytes(300))
    pair.run(2)
    pair.op.submit(ImageSettings((10, 10, 100, 100), 2, True, 798), pair.now)
    pair.cycle()  # the ROV takes the new settings and drops the image in flight
    # A new image comes before the operator acknowledged the cancel: refused, not lost.
    assert not pair.rov.offer_image(bytes(500))
    pair.run(2)
    assert [e.reason for e in pair.op_events if isinstance(e, ImageDropped)] == [
        "cancelled by the ROV"
    ]
    fresh = bytes(range(250))
    assert pair.rov.offer_image(fresh)
    pair.run(10)
    assert [e.image for e in pair.op_events if isinstance(e, ImageDelivered)] == [fresh]


def test_hold_channel_streams_images_while_the_operator_is_silent() -> None:
    pair = Pair()
    images = [bytes([k]) * 118 for k in range(1, 40)]  # 3 trunks each
    pair.rov.offer_image(images[0])
    ticket = pair.op.submit(HoldChannel(6), pair.now)
    pair.cycle()
    assert pair.rov.holding
    silent_until = pair.now + 6 + 1  # the hold, then the operator's margin
    k = 1
    while pair.now < silent_until - 0.1:
        pair.now += 0.05
        for pdu in pair.rov.handle_timer(pair.now):
            pair.op.receive(pdu, pair.now)
        if any(isinstance(e, ImageWanted) for e in pair.rov.pop_events()):
            pair.rov.offer_image(images[k])
            k += 1
        assert pair.op.next_pdu(pair.now) is None  # the operator stays silent
        pair.op_events += pair.op.pop_events()
    delivered = [e.image for e in pair.op_events if isinstance(e, ImageDelivered)]
    # 6 s at one 57-byte PDU per 0.25 s: 24 trunks, 8 images of 3 trunks.
    assert len(delivered) >= 7
    assert delivered == images[: len(delivered)]
    pair.run(2)
    assert ticket.state is OrderState.DONE
    assert not pair.rov.holding


def test_link_loss_starts_backtracking_and_the_operator_sees_the_recovery() -> None:
    pair = Pair()
    for step in range(10):  # the ROV moves north while the link is up
        pair.rov.update_vehicle(pair.now, position=Position(step * 1.0, 0, 5), heading_deg=0)
        pair.cycle()
        pair.now += 1.5
    lost_at = pair.now + 5.1
    pair.rov.handle_timer(lost_at)
    assert any(isinstance(e, LinkLost) for e in pair.rov.pop_events())
    pair.rov.update_vehicle(lost_at, position=Position(9.0, 0, 5), heading_deg=0)
    targets = [e.target for e in pair.rov.pop_events() if isinstance(e, Backtrack)]
    assert targets
    assert targets[-1] is not None
    assert targets[-1].north_m < 9.0
    pair.now = lost_at + 1
    pair.cycle()
    assert any(isinstance(e, LinkRestored) for e in pair.rov_events)
    recovered = [e.recovered for e in pair.op_events if isinstance(e, StatusReceived)]
    assert recovered[-1]
    assert not any(recovered[:-1])
    assert pair.rov.recovery.losses == pair.rov.recovery.recovered == 1


def _restart_after_an_order(resume: bool) -> int:
    """Executions of one GoTo whose acceptance is lost, the ROV restarting meanwhile."""
    pair = Pair()
    pair.run(2)
    pair.op.submit(GoTo(1.0, 0.0, 0.0, 0), pair.now)
    pair.cycle(up=True)  # executed, but the reply with the new EOID is lost
    executed = sum(isinstance(e, Execute) for e in pair.rov_events)
    stored = pair.rov.status.eoid  # what the ROV agent wrote before executing
    pair.rov = RovSession(RovParams(trunk_len=40), pair.now)  # kill -9 and restart
    if resume:
        pair.rov.resume(stored)
    pair.rov_events = []
    pair.run(5)
    return executed + sum(isinstance(e, Execute) for e in pair.rov_events)


def test_a_restarted_rov_that_resumes_its_sequence_executes_no_order_twice() -> None:
    assert _restart_after_an_order(resume=True) == 1
    # Starting again from EOID 0 would carry the resent order out again.
    assert _restart_after_an_order(resume=False) == 2


@pytest.mark.parametrize("tolerance", [0.5, 0.1])
def test_breadcrumbs_are_popped_when_reached(tolerance: float) -> None:
    rec = Recovery(RecoveryParams(tolerance_m=tolerance), now=0.0)
    for t in range(9):
        rec.heard_operator(t - 0.5)
        rec.update(float(t), Position(float(t), 0.0, 0.0))
    assert rec.crumbs == 5  # one every 2 s: t = 0, 2, 4, 6, 8
    assert rec.check(7.5 + 5.0)
    assert rec.update(13.0, Position(8.0, 0.0, 0.0)) == Position(6.0, 0.0, 0.0)
    assert rec.update(14.0, Position(6.0 + tolerance / 2, 0.0, 0.0)) == Position(4.0, 0.0, 0.0)
    assert rec.heard_operator(15.0)
    assert rec.time_lost_s == pytest.approx(2.5)  # lost at 12.5, heard at 15
    assert rec.update(16.0, Position(4.0, 0.0, 0.0)) is None


def test_the_last_breadcrumb_stays_the_goal_until_the_operator_is_heard() -> None:
    """Stopping within the tolerance of the last crumb may be just outside the range."""
    rec = Recovery(RecoveryParams(tolerance_m=0.5), now=0.0)
    rec.update(0.0, Position(0.0, 0.0, 0.0))
    rec.heard_operator(1.0)
    rec.update(2.0, Position(1.0, 0.0, 0.0))
    assert rec.check(6.0)
    assert rec.update(7.0, Position(1.2, 0.0, 0.0)) == Position(0.0, 0.0, 0.0)
    for t in (8.0, 20.0):  # within the tolerance, still lost: keep heading for it
        assert rec.update(t, Position(0.4, 0.3, 0.0)) == Position(0.0, 0.0, 0.0)
    assert rec.crumbs == 1
    assert rec.heard_operator(21.0)
    assert rec.update(22.0, Position(0.0, 0.0, 0.0)) is None


def test_no_breadcrumb_where_the_operator_was_not_heard_since_the_last() -> None:
    rec = Recovery(RecoveryParams(), now=0.0)
    rec.update(0.0, Position(0.0, 0.0, 0.0))
    rec.heard_operator(1.0)
    for t in range(2, 12):  # silent: the ROV may already be out of range
        rec.update(float(t), Position(float(t), 0.0, 0.0))
    assert rec.crumbs == 2  # t = 0, and t = 2 after the PDU at 1; none after
    assert rec.check(6.0)
    assert rec.update(12.0, Position(11.0, 0.0, 0.0)) == Position(2.0, 0.0, 0.0)


def test_pipelined_poll_sends_new_trunks_while_the_operator_has_not_seen_the_last() -> None:
    rov = RovSession(RovParams(trunk_len=40, pipelined=True), 0.0)
    rov.offer_image(bytes(range(200)))  # 6 trunks with the CRC
    from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
    from umci.stack.rov_pdu import decode_rov_pdu

    def reply(rit: int) -> int:
        [data] = rov.receive(encode_operator_pdu(OperatorPdu(rit=rit)), 1.0)
        return decode_rov_pdu(data).itsn

    # The operator's RIT lags one reply: it asks again for the trunk just sent.
    assert [reply(0), reply(0), reply(1), reply(2)] == [0, 1, 2, 3]
    # A real loss: trunk 1 is asked for while 3 was the last sent: it is sent again,
    # and the repeat request that follows (not seen yet) moves on to new trunks.
    assert [reply(1), reply(1), reply(5)] == [1, 4, 5]


def test_pipelined_poll_sends_the_queued_image_ahead_and_still_repairs_a_loss() -> None:
    from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
    from umci.stack.rov_pdu import decode_rov_pdu

    rov = RovSession(RovParams(trunk_len=40, pipelined=True), 0.0)
    rov.offer_image(bytes(78))  # 2 trunks
    rov.offer_image(bytes([7]) * 118)  # queued: 3 trunks

    def reply(rit: int, eisn: int) -> tuple[int, int, int]:
        [data] = rov.receive(encode_operator_pdu(OperatorPdu(rit=rit, eisn=eisn)), 1.0)
        pdu = decode_rov_pdu(data)
        return pdu.isn, pdu.itsn, pdu.trunk[0]

    assert reply(0, 0) == (0, 0, 0)
    assert reply(0, 0) == (0, 1, 0)  # RIT lags: trunk 1 next
    assert reply(1, 0) == (1, 0, 7)  # all sent: the queued image goes ahead, next ISN
    assert reply(1, 0) == (0, 1, 0)  # trunk 1 was lost after all: sent again
    # The operator closes the first image (EISN toggles): the queued one carries on.
    assert reply(0, 1) == (1, 1, 7)
    assert reply(1, 1) == (1, 2, 7)


def _decode_all(pdus: list[bytes]) -> list[RovPdu]:
    return [decode_rov_pdu(p) for p in pdus]


def test_image_burst_sends_what_the_operator_lacks_packed_in_transmissions() -> None:
    rov = RovSession(RovParams(trunk_len=40, burst_group=3, burst_interval_s=2.0), 0.0)
    rov.offer_image(bytes(range(256)) * 2)  # 514 bytes with the CRC: 13 trunks
    order = encode_operator_pdu(OperatorPdu(order=ImageBurst(have=0b1011), oid=0))
    first = _decode_all(rov.receive(order, 1.0))
    # Trunks 0, 1 and 3 arrived: the burst starts at 2, three PDUs per transmission,
    # the status (order accepted, not ready) in the first only.
    assert [p.itsn for p in first] == [2, 4, 5]
    assert first[0].status is not None
    assert first[0].status.eoid == 1
    assert not first[0].status.ready
    assert [p.status for p in first[1:]] == [None, None]
    assert rov.bursting
    assert rov.next_timer() == pytest.approx(3.0)
    transmissions = [first]
    now = 3.0
    while rov.bursting:
        assert rov.handle_timer(now - 0.1) == []  # not due yet
        transmissions.append(_decode_all(rov.handle_timer(now)))
        now += 2.0
    assert [p.itsn for t in transmissions for p in t] == [2, *range(4, 13)]
    last = transmissions[-1][0].status
    assert last is not None
    assert last.ready  # the last transmission says it is over
    assert transmissions[-1][-1].lt
    # The order again (its first transmission lost): a duplicate, one plain reply.
    [again] = _decode_all(rov.receive(order, now))
    assert rov.duplicates == 1
    assert again.status is not None
    assert again.status.ready


def test_an_operator_pdu_during_a_burst_stops_it() -> None:
    rov = RovSession(RovParams(trunk_len=40, burst_group=2, burst_interval_s=2.0), 0.0)
    rov.offer_image(bytes(400))  # 11 trunks
    rov.receive(encode_operator_pdu(OperatorPdu(order=ImageBurst(), oid=0)), 1.0)
    assert rov.bursting
    [reply] = _decode_all(rov.receive(encode_operator_pdu(OperatorPdu(oid=1, rit=2)), 2.0))
    assert not rov.bursting
    assert reply.status is not None
    assert reply.status.ready
    assert reply.itsn == 2


def test_bulk_mode_repeats_only_lost_trunks_and_the_operator_keeps_silent() -> None:
    group, interval = 4, 2.0
    op = OperatorSession(
        OperatorParams(trunk_len=40, burst_reply_s=2.5, burst_gap_s=2.2, burst_group=group)
    )
    rov = RovSession(RovParams(trunk_len=40, burst_group=group, burst_interval_s=interval), 0.0)
    images = [bytes([k]) * 598 for k in range(1, 8)]  # 15 trunks each
    offered = 0
    lose = {(0, 5), (0, 9), (1, 14)}  # (image, trunk) lost the first time they are sent
    sent: list[tuple[int, int]] = []
    delivered: list[bytes] = []
    op.set_bulk(True)

    def deliver(pdus: list[bytes], now: float) -> None:
        for data in pdus:
            pdu = decode_rov_pdu(data)
            key = (len(delivered), pdu.itsn)
            if pdu.trunk:
                sent.append(key)
            if key in lose and sent.count(key) == 1:
                continue
            op.receive(data, now)

    now = 0.0
    while len(delivered) < 3 and now < 300:
        now = round(now + 0.02, 2)
        rov.pop_events()
        if rov.wants_image and rov.offer_image(images[offered]):
            offered += 1
        deliver(rov.handle_timer(now), now)
        if now % 0.64 < 0.02:  # one poll per cycle
            op.handle_timer(now)
            pdu = op.next_pdu(now)
            if pdu is not None:
                assert not rov.bursting, "the operator spoke during a burst"
                deliver(rov.receive(pdu, now), now)
        delivered += [e.image for e in op.pop_events() if isinstance(e, ImageDelivered)]
    assert delivered == images[:3]
    # Every trunk of the three images once, and each lost one once more.
    first_three = [k for k in sent if k[0] < 3]
    assert len(first_three) == 3 * 15 + len(lose)
    assert op.bursts >= 3


def test_teleoperation_goes_as_sticks_unless_it_changes_mode_or_arming() -> None:
    op = OperatorSession(OperatorParams(compact_sticks=True))
    rov = RovSession(RovParams(), 0.0)
    rov.update_vehicle(0.0, position=Position(0, 0, 0), heading_deg=0, mode=NavMode.STABILIZE)

    def exchange(move: Move) -> tuple[int, list[Teleop]]:
        op.set_move(move)
        pdu = op.next_pdu(0.0)
        assert pdu is not None
        for reply in rov.receive(pdu, 0.0):
            op.receive(reply, 0.0)
        return len(pdu), [e for e in rov.pop_events() if isinstance(e, Teleop)]

    # Before any status the operator cannot know the mode: a whole Move.
    assert exchange(Move(x=10, mode=NavMode.STABILIZE))[0] == 7
    size, teleop = exchange(Move(x=20, r=-5, mode=NavMode.STABILIZE))
    assert size == 6  # sticks alone: one byte less
    assert teleop == [Teleop(Move(x=20, r=-5, mode=NavMode.STABILIZE))]
    assert exchange(Move(x=20, arm=True, mode=NavMode.STABILIZE))[0] == 7
    size, teleop = exchange(Move(mode=NavMode.DEPTH_HOLD))
    assert size == 7
    assert teleop == [Teleop(Move(mode=NavMode.DEPTH_HOLD))]


@pytest.mark.parametrize("status_first", [False, True])
def test_a_status_first_session_answers_its_first_poll_with_the_status_alone(
    status_first: bool,
) -> None:
    """With ``status_first`` (the default profile) the first reply of a session carries
    no trunk even though an image is ready; the next ones carry its trunks. Without it
    (the paper's), the first reply already carries trunk 0."""
    rov = RovSession(RovParams(trunk_len=40, status_first=status_first), 0.0)
    rov.offer_image(bytes(78))  # 2 trunks with the CRC

    def reply() -> RovPdu:
        [data] = rov.receive(encode_operator_pdu(OperatorPdu(rit=0)), 1.0)
        return decode_rov_pdu(data)

    first, second = reply(), reply()
    assert first.status is not None
    assert second.status is not None
    assert (first.trunk == b"") is status_first
    assert second.trunk != b""
