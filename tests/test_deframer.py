"""The stream deframer: any chunking, garbage, false preambles, corrupted lengths."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.strategies import paper_frames, umci_frames
from umci.stack.deframer import Deframer
from umci.stack.frame import Frame, Framing, encode_frame


def feed_in_chunks(deframer: Deframer, stream: bytes, cuts: list[int]) -> list[Frame]:
    out: list[Frame] = []
    pos = 0
    for cut in [*sorted(set(cuts)), len(stream)]:
        out += deframer.feed(stream[pos:cut])
        pos = max(pos, cut)
    return out


# Derandomized: garbage can, once in 65536 false starts, hold a valid frame of its own
# that overlaps a real one; fixed examples keep the suite from flaking on that.
@settings(max_examples=200, derandomize=True)
@given(
    st.sampled_from(list(Framing)),
    st.data(),
)
def test_recovers_every_frame_between_garbage(framing: Framing, data: st.DataObject) -> None:
    frames = data.draw(
        st.lists(umci_frames if framing is Framing.UMCI else paper_frames, max_size=8)
    )
    garbage = data.draw(
        st.lists(st.binary(max_size=40), min_size=len(frames) + 1, max_size=len(frames) + 1)
    )
    stream = garbage[0] + b"".join(
        encode_frame(f, framing) + g for f, g in zip(frames, garbage[1:], strict=False)
    )
    cuts = data.draw(st.lists(st.integers(0, max(len(stream), 1)), max_size=10))
    deframer = Deframer(framing)
    got = feed_in_chunks(deframer, stream, cuts) + deframer.idle()
    # Every real frame comes out, in order. Garbage may by chance contain a valid frame
    # of its own (a preamble, a length and a matching CRC): those are extra, never a loss.
    it = iter(got)
    assert all(any(g == f for g in it) for f in frames)
    assert deframer.pending == 0


def test_byte_by_byte_and_counters() -> None:
    frames = [Frame(bytes([i] * i), src=0, dst=i % 15 + 1) for i in range(10)]
    noise = b"\x01\x02\x03"
    stream = noise + b"".join(encode_frame(f) for f in frames)
    d = Deframer()
    got = [f for b in stream for f in d.feed(bytes([b]))]
    assert got == frames
    assert d.stats.frames == 10
    assert d.stats.bytes_skipped == len(noise)
    assert d.stats.crc_failures == 0


def test_false_preamble_inside_garbage_does_not_hide_next_frame() -> None:
    good = encode_frame(Frame(b"hello", src=3, dst=0))
    # A stray 0x55 whose "length" swallows the start of the good frame.
    stream = b"\x55\x30\x40" + good
    d = Deframer()
    assert d.feed(stream) == []  # the false start is waiting for its 64 payload bytes
    assert d.idle() == [Frame(b"hello", src=3, dst=0)]
    assert d.stats.bytes_skipped == 3


def test_corrupted_length_is_resolved_by_following_traffic() -> None:
    frames = [encode_frame(Frame(bytes([n]) * 20, src=n, dst=0)) for n in range(1, 6)]
    broken = bytearray(frames[0])
    broken[2] = 200  # length byte hit by noise: the deframer waits for 205 bytes
    d = Deframer()
    out = d.feed(bytes(broken))
    for f in frames[1:]:
        out += d.feed(f)
    out += d.feed(bytes(300))  # more traffic (or silence, see idle) settles the false start
    assert [f.src for f in out] == [2, 3, 4, 5]
    assert d.stats.crc_failures >= 1


def test_impossible_length_is_dropped_at_once() -> None:
    d = Deframer(max_payload=64)
    good = encode_frame(Frame(b"x" * 10, src=0, dst=1))
    assert d.feed(b"\x55\x12\xff" + good) == [Frame(b"x" * 10, src=0, dst=1)]
    assert d.stats.length_errors == 1


def test_empty_payload_is_a_frame() -> None:
    d = Deframer()
    assert d.feed(encode_frame(Frame(b"", src=0, dst=2))) == [Frame(b"", src=0, dst=2)]


def test_paper_framing_preamble_in_payload() -> None:
    payloads = [bytes([0x55] * n) for n in range(1, 30)]
    stream = b"".join(encode_frame(Frame(p), Framing.PAPER) for p in payloads)
    d = Deframer(Framing.PAPER)
    assert [f.payload for f in d.feed(stream)] == payloads


def test_random_noise_then_frames_long_run() -> None:
    rng = random.Random(7)
    frames = [
        Frame(rng.randbytes(rng.randint(0, 60)), src=0, dst=rng.randint(1, 14)) for _ in range(300)
    ]
    parts = []
    for f in frames:
        parts.append(rng.randbytes(rng.randint(0, 30)))
        parts.append(encode_frame(f))
    stream = b"".join(parts)
    d = Deframer()
    got: list[Frame] = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 64)
        got += d.feed(stream[pos : pos + n])
        pos += n
    got += d.idle()
    it = iter(got)
    assert all(any(g == f for g in it) for f in frames)


def test_bad_max_payload() -> None:
    with pytest.raises(ValueError, match="max_payload"):
        Deframer(max_payload=300)
