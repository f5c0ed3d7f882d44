"""The simulated medium: timing, range, bit errors, collisions, FIFO overflow; determinism."""

from __future__ import annotations

import itertools
import random

import pytest

from umci.config import MODEM_CATALOGUE
from umci.errors import DecodeError
from umci.models.channel import Channel, mean_std
from umci.simnet.scheduler import Scheduler
from umci.stack.frame import Frame, Framing, decode_frame, encode_frame, split_packet
from umci.stack.recovery import Position

S100 = MODEM_CATALOGUE["s100"]


def make(model=S100, positions=None, seed=1, terminator=0):  # type: ignore[no-untyped-def]
    sched = Scheduler()
    got: list[tuple[float, str, str, bytes]] = []
    where = positions or {"op": Position(0, 0, 0), "rov": Position(2, 0, 0)}
    channel = Channel(
        "rf0",
        model,
        list(where),
        scheduler=sched,
        rng=random.Random(seed),
        position=lambda n: where[n],
        deliver=lambda r, s, f: got.append((sched.now, r, s, f)),
        terminator_bytes=terminator,
    )
    return sched, channel, got, where


def frame(n: int = 11) -> bytes:
    return encode_frame(Frame(bytes(n - 4)), Framing.PAPER)


def test_scheduler_runs_in_time_order_and_keeps_ties_in_order() -> None:
    sched = Scheduler()
    out: list[str] = []
    sched.at(2.0, lambda: out.append("c"))
    sched.at(1.0, lambda: out.append("a"))
    sched.at(1.0, lambda: out.append("b"))
    cancelled = sched.at(1.5, lambda: out.append("x"))
    cancelled.cancel()
    sched.run(until=1.9)
    assert out == ["a", "b"]
    assert sched.now == 1.9
    sched.run(until=5)
    assert out == ["a", "b", "c"]


def test_delay_is_intrinsic_plus_airtime_plus_propagation() -> None:
    model = S100.model_copy(update={"jitter_ms": 0.0})
    sched, channel, got, _ = make(model, terminator=2)
    channel.send("op", frame(14))
    sched.run(10)
    ((t, receiver, sender, data),) = got
    expected = 0.08528 + 16 * 8 / 1900 + 2 * model.propagation_ms_per_m / 1000
    assert t == pytest.approx(expected)
    assert (receiver, sender, data) == ("rov", "op", frame(14))
    stats = channel.stats["op->rov"]
    assert stats.frames_received == 1
    assert stats.bytes_received == 16


def test_jitter_is_a_normal_spread_of_the_delay() -> None:
    sched, channel, _, _ = make(seed=7)
    for k in range(400):
        sched.at(k * 1.0, lambda: channel.send("op", frame()))
    sched.run(1000)
    _, std = mean_std(channel.stats["op->rov"].delays)
    assert std == pytest.approx(S100.jitter_ms / 1000, rel=0.15)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_a_drifting_latency_follows_the_last_by_its_correlation(rho: float) -> None:
    # Each transmission's delay is the same constants plus its jitter, so successive
    # delays correlate as the jitters do, and each keeps the jitter's deviation.
    n = 20_000
    sched, channel, _, _ = make(S100.model_copy(update={"jitter_correlation": rho}), seed=3)
    for k in range(n):
        sched.at(k * 1.0, lambda: channel.send("op", frame()))
    sched.run(n + 10)
    delays = channel.stats["op->rov"].delays
    mean, std = mean_std(delays)
    lag1 = sum((a - mean) * (b - mean) for a, b in itertools.pairwise(delays))
    lag1 /= (len(delays) - 1) * std * std
    # The lag-one estimate of an AR(1) process has a standard error near
    # sqrt((1 - rho^2) / n); 5 of them, and the deviation's own (its relative error
    # about sqrt((1 + rho^2) / (2 n (1 - rho^2)))) likewise.
    assert lag1 == pytest.approx(rho, abs=5 * ((1 - rho**2) / n) ** 0.5)
    spread = 5 * ((1 + rho**2) / (2 * n * (1 - rho**2))) ** 0.5
    assert std == pytest.approx(S100.jitter_ms / 1000, rel=spread)


def test_a_jitter_correlation_of_one_or_more_is_refused() -> None:
    with pytest.raises(ValueError, match="jitter_correlation"):
        S100.model_validate({**S100.model_dump(), "jitter_correlation": 1.0})


def test_out_of_range_is_lost_with_its_cause() -> None:
    sched, channel, got, _ = make(positions={"op": Position(0, 0, 0), "rov": Position(9, 0, 0)})
    channel.send("op", frame())
    sched.run(10)
    assert got == []
    assert channel.stats["op->rov"].lost["range"] == 1


def test_bit_errors_corrupt_frames_so_their_crc_fails() -> None:
    model = S100.model_copy(update={"ber": 0.01})
    sched, channel, got, _ = make(model)
    for k in range(200):
        sched.at(k * 0.5, lambda: channel.send("op", frame(30)))
    sched.run(1000)
    stats = channel.stats["op->rov"]
    assert stats.lost["ber"] > 150  # 1 - 0.99**240 = 91 % of frames hit
    bad = [f for *_, f in got if f != frame(30)]
    assert len(bad) == stats.lost["ber"]
    for f in bad:  # each is rejected by the receiver's frame decoder
        with pytest.raises(DecodeError):
            decode_frame(f, Framing.PAPER)
    # i.i.d. errors: 240 bits at 1 % carry two or more errors in most hit frames.
    flips = [sum(bin(a ^ b).count("1") for a, b in zip(f, frame(30), strict=True)) for f in bad]
    assert sum(n >= 2 for n in flips) > len(flips) / 2


def test_overlapping_receptions_collide_and_half_duplex_blocks() -> None:
    where = {"a": Position(0, 0, 0), "b": Position(1, 0, 0), "c": Position(2, 0, 0)}
    model = S100.model_copy(update={"jitter_ms": 0.0})
    sched, channel, got, _ = make(model, positions=where)
    channel.send("a", frame(40))
    channel.send("c", frame(40))
    sched.run(10)
    assert channel.stats["a->b"].lost["collision"] == 1
    assert channel.stats["c->b"].lost["collision"] == 1
    # a and c transmit at the same time: half duplex, neither hears the other.
    assert channel.stats["a->c"].lost["collision"] == 1
    assert got == []


def test_a_busy_modem_queues_then_overflows() -> None:
    model = S100.model_copy(update={"jitter_ms": 0.0, "tx_fifo_bytes": 50})
    sched, channel, got, _ = make(model)
    results = [channel.send("op", frame(20)) for _ in range(5)]
    assert results == [True, True, True, False, False]  # one on air, two (40 B) queued
    sched.run(10)
    assert len(got) == 3
    assert channel.stats["op->rov"].lost["overflow"] == 2
    times = [t for t, *_ in got]
    # Every queued frame pays the intrinsic delay again, after the previous one.
    assert times[1] - times[0] == pytest.approx(0.08528 + 20 * 8 / 1900 + 100e-6, rel=1e-3)


def test_same_seed_same_run() -> None:
    def run(seed: int) -> list[float]:
        model = S100.model_copy(update={"ber": 0.002})
        sched, channel, got, _ = make(model, seed=seed)
        for k in range(50):
            sched.at(k * 0.7, lambda: channel.send("op", frame(20)))
        sched.run(100)
        return [t for t, *_ in got]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_one_transmission_of_several_frames_counts_each_and_pays_one_latency() -> None:
    model = S100.model_copy(update={"jitter_ms": 0.0, "ber": 0.004})
    sched, channel, got, _ = make(model, terminator=2)
    frames = [encode_frame(Frame(bytes([k]) * 60, 1, 0)) for k in range(5)]
    for k in range(100):
        sched.at(k * 3.0, lambda: channel.send("op", *frames))
    sched.run(400)
    stats = channel.stats["op->rov"]
    assert len(got) == 100  # one delivery per transmission, its frames back to back
    assert stats.frames_sent == 500
    assert stats.frames_received + stats.lost["ber"] == 500
    # Bit errors hit frames one by one (1 - 0.996**520 = 87 % each), not the whole packet.
    intact = [sum(f in packet for f in frames) for *_, packet in got]
    assert sum(intact) == stats.frames_received
    assert any(0 < n < 5 for n in intact)
    # One latency and one terminator for the 5 frames of 65 bytes.
    assert got[0][0] == pytest.approx(0.08528 + (5 * 65 + 2) * 8 / 1900, rel=1e-6)


def test_split_packet_finds_each_frame_and_repairs_only_where_one_is_due() -> None:
    frames = [encode_frame(Frame(bytes([0x55, k]) * 20, 2, 0)) for k in range(3)]
    packet = b"".join(frames)
    assert split_packet(packet) == ([decode_frame(f) for f in frames], 0)
    one = bytearray(packet)
    one[len(frames[0]) + 9] ^= 0x10  # one bit of the second frame's payload
    found, repaired = split_packet(bytes(one), repair=True)
    assert (found, repaired) == ([decode_frame(f) for f in frames], 1)
    # Without repair the second frame is lost; the hunt still finds the third behind it.
    assert split_packet(bytes(one)) == ([decode_frame(frames[0]), decode_frame(frames[2])], 0)
    two = bytearray(packet)
    two[len(frames[0]) + 9] ^= 0x11  # two bits: detected, not repaired
    assert split_packet(bytes(two), repair=True)[0] == [
        decode_frame(frames[0]),
        decode_frame(frames[2]),
    ]


def test_a_modem_with_its_own_mac_waits_for_a_quiet_medium() -> None:
    where = {"a": Position(0, 0, 0), "b": Position(150, 0, 0), "c": Position(300, 0, 0)}
    for own_mac, collisions in ((False, 1), (True, 0)):
        model = MODEM_CATALOGUE["s2cr-burst"].model_copy(
            update={"own_mac": own_mac, "jitter_ms": 0.0}
        )
        sched, channel, got, _ = make(model, positions=where)
        channel.send("a", frame(40))
        channel.send("c", frame(40))  # both at once: only D-MAC keeps them apart at b
        sched.run(20)
        assert (
            channel.stats["a->b"].lost["collision"] + channel.stats["c->b"].lost["collision"]
            == 2 * collisions
        )
        if own_mac:
            arrivals = sorted(t for t, receiver, *_ in got if receiver == "b")
            assert len(arrivals) == 2
            # c waited until a's frame had reached everyone (300 m at 0.67 ms/m).
            assert arrivals[1] - arrivals[0] >= 40 * 8 / 1620 + 0.15 - 1e-9
