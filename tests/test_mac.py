"""Link queues (bounded per flow, round-robin) and the TDMA master's turns and waits."""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import pytest

from umci import config
from umci.config import MODEM_CATALOGUE
from umci.simnet.scheduler import Scheduler
from umci.stack.frame import Frame, encode_frame, split_packet
from umci.stack.gll import FlowQueues
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.node import NodeStack
from umci.stack.plan import Plan
from umci.stack.profile import DEFAULT
from umci.stack.topology import airtime_s

S100 = MODEM_CATALOGUE["s100"].link_model()


def test_flows_are_bounded_dropping_the_oldest_and_served_in_turn() -> None:
    queues = FlowQueues(per_flow=2)
    assert queues.push(3, b"a1")
    assert queues.push(3, b"a2")
    assert not queues.push(3, b"a3")  # a1, the stalest, is dropped
    queues.push(5, b"b1")
    assert queues.dropped == 1
    assert len(queues) == 3
    assert [queues.pop(), queues.pop(), queues.pop(), queues.pop()] == [b"a2", b"b1", b"a3", None]
    queues.push(3, b"c")
    queues.push(5, b"d")
    assert queues.has({5})
    assert not queues.has({7})
    assert queues.pop({5}) == b"d"  # only the flows asked for
    assert queues.pop({7}) is None


def test_exchange_bound_adds_both_airtimes_worst_latencies_and_propagation() -> None:
    slot = exchange_s(S100, 13, 101, 5.0)
    air = (13 + 2 + 101 + 2) * 8 / 1900
    latency = 2 * (85.28 + 4 * 13.2) / 1000
    assert slot == pytest.approx(air + latency + 2 * 5 * 3.336e-9 + 0.002)
    # A driver that feeds each packet at the air rate before the modem sends it (the
    # original S100 driver) costs one more airtime.
    paced = replace(S100, feed_bps=1900)
    assert exchange_s(paced, 13, 101, 5.0) == pytest.approx(slot + air)


def test_airtime_counts_one_terminator_per_transmission() -> None:
    """The S100 sends CR LF after each packet: a frame pays for it, two packets twice,
    bytes that already hold it (what a driver wrote) not again."""
    assert airtime_s(S100, 13) == (13 + 2) * 8 / 1900
    assert airtime_s(S100, 13 + 101, packets=2) == (13 + 101 + 4) * 8 / 1900
    assert airtime_s(S100, 15, packets=0) == 15 * 8 / 1900


def test_master_polls_in_turn_waits_for_the_reply_and_gives_up_at_the_deadline() -> None:
    master = Master("rf1", S100, slaves=[2, 4], reply_bytes_max=101, distance_m=5)
    assert master.next_slave(0.0, has_frame=[]) == 2
    deadline = master.polled(2, 0.0, 13)
    assert deadline == pytest.approx(master.slot_s(13))
    assert master.next_slave(0.1, has_frame=[4]) is None  # one exchange at a time
    master.heard(0.5, idle=False)
    assert master.next_slave(0.5, has_frame=[]) == 4
    master.polled(4, 0.5, 8)
    assert not master.expire(0.6)
    assert master.expire(0.5 + master.slot_s(8))
    assert (master.polls, master.replies, master.timeouts) == (2, 1, 1)


def test_an_idle_slave_waits_unless_a_frame_comes_for_it() -> None:
    master = Master("vlc1", MODEM_CATALOGUE["vlc"], slaves=[3], reply_bytes_max=101, distance_m=20)
    master.polled(3, 0.0, 5)
    master.heard(0.001, idle=True)
    assert master.next_slave(0.002, has_frame=[]) is None
    assert master.next_idle_time() == pytest.approx(0.001 + IDLE_POLL_S)
    assert master.next_slave(0.002, has_frame=[3]) == 3


def _operator_stack() -> tuple[Scheduler, NodeStack, list[float]]:
    """The TWINBOT operator's stack, polling the relay over the acoustic link."""
    clock = Scheduler()
    sent: list[float] = []
    stack = NodeStack(Plan(config.load_default().topology(), DEFAULT), "operator", clock,
                      lambda link, raw: sent.append(clock.now), lambda frame: None)  # fmt: skip
    stack.start()
    return clock, stack, sent


@pytest.mark.parametrize("restart_s", [1.0, 5.0])
@pytest.mark.parametrize("restarted", ["slave", "medium"])
def test_a_restarted_slave_is_awaited_a_typical_exchange_not_the_worst(
    restart_s: float, restarted: str
) -> None:
    """The operator polls the TWINBOT relay, which dies (or the channel service does):
    when the new process says it runs, the lost poll is given up a typical exchange
    after it was sent, or at once if that has passed, not after the acoustic worst
    case."""
    scenario = config.load_default()
    clock, stack, sent = _operator_stack()
    (link,) = stack.links.values()
    master = link.master
    relay = scenario.node("relay").address
    assert master.awaiting == relay
    worst = master.deadline
    clock.run(restart_s)
    if restarted == "slave":
        stack.slave_restarted(relay)
    else:
        stack.medium_restarted()
    clock.run(worst)
    # A typical exchange where the relay is, not at the acoustic link's 3.5 km range.
    distance = Plan(scenario.topology(), DEFAULT).hops("relay")[-1].distance_m
    typical = exchange_s(master.model, 0, master.reply_bytes_max, distance, worst=False)
    assert sent[1] == pytest.approx(max(restart_s, typical))
    assert sent[1] < worst - 3.0
    assert master.timeouts >= 1


def test_a_poll_carries_a_frame_for_every_node_below_and_a_reply_all_that_waits() -> None:
    """The relay of TWINBOT has five ROVs below it on the acoustic link: one poll takes
    the operator's PDU to each, one reply brings up what all five have queued."""
    scenario = config.load_default()
    plan = Plan(scenario.topology(), DEFAULT)
    clock = Scheduler()
    packets: list[tuple[str, str, bytes]] = []
    stacks: dict[str, NodeStack] = {}
    for name in ("operator", "relay"):
        stacks[name] = NodeStack(plan, name, clock, lambda link, raw, name=name: packets.append(
            (name, link, raw)), lambda frame: None)  # fmt: skip
    rovs = [r.address for r in scenario.rovs]
    stacks["relay"].start()  # bare polls on rf1
    stacks["operator"].start()  # a bare poll of the relay
    stacks["relay"].send(Frame(b"own", 1, 0))  # the relay's own reply, and its children's
    for address in rovs[1:]:
        stacks["relay"].up_queue.push(address, encode_frame(Frame(bytes(90), address, 0)))
    for address in rovs:  # the operator's next PDUs wait for the reply
        stacks["operator"].send(Frame(bytes([address]) * 10, 0, address))
    (first_poll,) = [raw for n, lk, raw in packets if n == "operator"]
    stacks["relay"].receive("ac0", first_poll)
    node, link, reply = packets[-1]
    assert (node, link) == ("relay", "ac0")
    assert len(reply) <= plan.master(plan.topology.link("ac0")).reply_bytes_max
    assert sorted(f.src for f in split_packet(reply)[0]) == rovs
    stacks["operator"].receive("ac0", reply)
    node, link, poll = packets[-1]
    assert (node, link) == ("operator", "ac0")
    assert sorted(f.dst for f in split_packet(poll)[0]) == rovs
    # The PDUs go on down rf1, those for each slave's subtree in one poll (each slave
    # answers the bare poll it got at the start first).
    stacks["relay"].receive("ac0", poll)
    for slave in (2, 4):
        stacks["relay"].receive("rf1", encode_frame(Frame(b"", slave, 1)))
    down = [split_packet(raw)[0] for n, lk, raw in packets if (n, lk) == ("relay", "rf1")]
    assert [{f.dst for f in frames} for frames in down[-2:]] in ([{2, 3}, {4, 5}], [{4, 5}, {2, 3}])


def test_a_full_flow_waits_for_the_next_transmission() -> None:
    queues = FlowQueues()
    queues.push(3, b"a" * 60)
    queues.push(3, b"b" * 60)
    queues.push(5, b"c" * 30)
    queues.push(5, b"d" * 50)
    # In turn: a (60), c (30); then neither b (60) nor d (50) fits in what is left.
    assert queues.pop_fitting(100) == [b"a" * 60, b"c" * 30]
    assert queues.pop_fitting(10) == [b"b" * 60]  # a frame too big alone still goes
    assert queues.pop_fitting(100, {5}) == [b"d" * 50]
    assert queues.pop_fitting(100) == []


def test_a_newer_frame_supersedes_what_its_flow_still_holds() -> None:
    queues = FlowQueues()
    queues.push(3, b"old1")
    queues.push(3, b"old2")
    queues.push(5, b"other")
    assert queues.supersede(3, b"new") == 2
    assert queues.superseded == 2
    assert [queues.pop(), queues.pop(), queues.pop()] == [b"new", b"other", None]


def _iv1_and_iv2(answer: bool) -> tuple[Scheduler, NodeStack, list[tuple[float, bytes]]]:
    """TWINBOT's iv1 (slave on rf1, master of the optical vlc1) and iv2 below it, the
    optical link a 1 ms hop each way; iv2 answers every PDU (if ``answer``)."""
    scenario = config.load_default()
    plan = Plan(scenario.topology(), DEFAULT)
    clock = Scheduler()
    up: list[tuple[float, bytes]] = []
    stacks: dict[str, NodeStack] = {}

    def transmit(node: str, link: str, raw: bytes) -> None:
        if link == "rf1":
            up.append((clock.now, raw))
        elif answer:
            other = "iv2" if node == "iv1" else "iv1"
            clock.after(0.001, lambda: stacks[other].receive("vlc1", raw))

    answers = {"iv1": Frame(b"iv1 answer", 2, 0), "iv2": Frame(b"iv2 answer", 3, 0)}
    for name in ("iv1", "iv2"):
        answer_up = partial(lambda node, frame: stacks[node].send(answers[node]), name)
        stacks[name] = NodeStack(plan, name, clock, partial(transmit, name), answer_up)
        stacks[name].start()
    return clock, stacks["iv1"], up


@pytest.mark.parametrize("answer", [True, False])
def test_a_relay_cuts_through_a_fast_link_below_it(answer: bool) -> None:
    """iv1 is polled on RF with PDUs for itself and for iv2, behind the optical link:
    it answers once iv2's answer is in, so both go up in one reply; with iv2 silent,
    when the hold its master allows for it is over, with its own answer alone."""
    clock, iv1, up = _iv1_and_iv2(answer)
    plan = Plan(config.load_default().topology(), DEFAULT)
    hold = plan.cut_through_s("iv1")
    assert 0 < hold < 0.1 * plan.master(plan.topology.link("rf1")).slot_s(0)
    poll = encode_frame(Frame(b"pdu", 1, 2)) + encode_frame(Frame(b"pdu", 1, 3))
    iv1.receive("rf1", poll)
    clock.run(1.0)
    ((when, reply),) = up
    sources = sorted(f.src for f in split_packet(reply)[0])
    if answer:
        assert sources == [2, 3]
        assert 0 < when < hold
    else:
        assert sources == [2]
        assert when == pytest.approx(hold)


def test_a_flow_never_served_goes_before_those_served() -> None:
    # A relay already forwarding two ROVs' images hears a third ROV's first status:
    # it leaves in the next transmission, not behind a round of the others.
    queues = FlowQueues()
    queues.push(3, b"img3a")
    queues.push(5, b"img5a")
    assert queues.pop_fitting(5) == [b"img3a"]
    queues.push(3, b"img3b")
    queues.push(9, b"status9")
    queues.push(7, b"status7")
    # 5, 9 and 7 were never served (they go in the order they came), then 3.
    assert [queues.pop() for _ in range(5)] == [b"img5a", b"status9", b"status7", b"img3b", None]


def test_a_relay_sends_first_frames_alone_with_its_own() -> None:
    # A relay (address 1) forwarding ROV 3's images hears ROVs 7 and 9 for the first
    # time: its next reply carries their first frames and one of its own, not a
    # trunk's worth of 3's image behind them; the reply after that is as before.
    queues = FlowQueues(first_frames_alone=1)
    for flow, frame in ((1, b"own-a"), (3, b"img3a")):
        queues.push(flow, frame)
    assert queues.pop_fitting(100) == [b"own-a", b"img3a"]
    for flow, frame in ((3, b"img3b"), (3, b"img3c"), (1, b"own-b"), (1, b"own-c")):
        queues.push(flow, frame)
    queues.push(9, b"first9")
    queues.push(7, b"first7")
    queues.push(9, b"second9")
    assert queues.pop_fitting(100) == [b"first9", b"first7", b"own-b"]
    assert queues.pop_fitting(100) == [b"img3b", b"second9", b"own-c", b"img3c"]
    # Without the rule, the same queues fill the budget round-robin.
    plain = FlowQueues()
    for flow, frame in ((1, b"own-a"), (3, b"img3a"), (3, b"img3b"), (9, b"first9")):
        plain.push(flow, frame)
    assert plain.pop_fitting(100) == [b"own-a", b"img3a", b"first9", b"img3b"]
