"""Link queues (bounded per flow, round-robin) and the TDMA master's turns and waits."""

from __future__ import annotations

import pytest

from umci import config
from umci.config import MODEM_CATALOGUE
from umci.simnet.scheduler import Scheduler
from umci.stack.gll import FlowQueues
from umci.stack.mac import IDLE_POLL_S, Master, exchange_s
from umci.stack.node import NodeStack
from umci.stack.plan import Plan
from umci.stack.profile import DEFAULT

S100 = MODEM_CATALOGUE["s100"]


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
    paced = S100.model_copy(update={"feed_bps": 1900})
    assert exchange_s(paced, 13, 101, 5.0) == pytest.approx(slot + air)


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


def test_a_restarted_slave_is_awaited_a_typical_exchange_not_the_worst() -> None:
    """The operator polls the TWINBOT relay, which dies: when its new process says it
    runs, the lost poll is given up after a typical exchange, not the acoustic worst."""
    scenario = config.load_default()
    clock = Scheduler()
    sent: list[tuple[float, str]] = []
    stack = NodeStack(Plan(scenario, DEFAULT), "operator", clock, lambda link, raw: sent.append(
        (clock.now, link)))  # fmt: skip
    stack.start()
    (link,) = stack.links.values()
    master = link.master
    relay = scenario.node("relay").address
    assert master.awaiting == relay
    worst = master.deadline
    clock.run(1.0)
    stack.slave_restarted(relay)
    clock.run(worst)
    second = sent[1][0]
    # A typical exchange where the relay is, not at the acoustic link's 3.5 km range.
    distance = Plan(scenario, DEFAULT).hops("relay")[-1].distance_m
    typical = exchange_s(master.model, 0, master.reply_bytes_max, distance, worst=False)
    assert second == pytest.approx(1.0 + typical)
    assert typical < 2.5
    assert second < worst - 1.0
    assert master.timeouts >= 1


def test_a_newer_frame_supersedes_what_its_flow_still_holds() -> None:
    queues = FlowQueues()
    queues.push(3, b"old1")
    queues.push(3, b"old2")
    queues.push(5, b"other")
    assert queues.supersede(3, b"new") == 2
    assert queues.superseded == 2
    assert [queues.pop(), queues.pop(), queues.pop()] == [b"new", b"other", None]
