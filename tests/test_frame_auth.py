"""Frame authentication (umci/stack/frame_auth.py): tags, counters, replays, the lockout,
restarts through the counter file, and single-bit repair never accepting a forgery."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.strategies import addresses
from umci.agents.frame_counters import CounterFile
from umci.errors import EncodeError
from umci.stack.crc import CRC_SIZE, crc16_bytes
from umci.stack.frame import MAX_PAYLOAD, Frame, decode_frame, encode_frame, scan_frames
from umci.stack.frame_auth import (
    COUNTER_LIMIT,
    MAX_GAP_CANDIDATES,
    AuthParams,
    FrameAuth,
    Verdict,
    reconstruct_counter,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
PARAMS = AuthParams(KEY)
#: no lockout, for tests that feed one receiver many bad frames on purpose
UNLIMITED = AuthParams(KEY, max_bad_tags=0)
MOVE = bytes.fromhex("00810aec000581")  # the paper's Move vector
ROOT = Path(__file__).resolve().parent.parent

#: docs/security.md's worked example: this key, this frame at counter 0 and at 300.
VECTOR_FRAME = Frame(MOVE, src=0, dst=3)
# 55 | 0->3 | LEN 11 | the Move | CTR | TAG | CRC
VECTOR_SEALED_0 = "55030b" + "00810aec000581" + "00" + "c6368f" + "4476"
VECTOR_SEALED_300 = "55030b" + "00810aec000581" + "2c" + "d77f0f" + "6e85"


def wire(frame: Frame) -> bytes:
    return encode_frame(frame)


def recrc(data: bytes | bytearray) -> bytes:
    """``data`` with its CRC made right again, as an attacker who changed it would."""
    body = bytes(data[: len(data) - CRC_SIZE])
    return body + crc16_bytes(body[1:])


def sealed_stream(auth: FrameAuth, count: int, frame: Frame = VECTOR_FRAME) -> list[Frame]:
    return [auth.seal(frame) for _ in range(count)]


def test_round_trip_through_the_wire() -> None:
    sender, receiver = FrameAuth(PARAMS), FrameAuth(PARAMS)
    for pdu in (b"", MOVE, bytes(MAX_PAYLOAD - PARAMS.trailer_bytes)):
        sealed = sender.seal(Frame(pdu, 0, 3))
        assert len(sealed.payload) == len(pdu) + PARAMS.trailer_bytes == len(pdu) + 4
        opened, verdict = receiver.open(decode_frame(wire(sealed)))
        assert (opened, verdict) == (Frame(pdu, 0, 3), Verdict.ACCEPTED)
    assert receiver.counts == {Verdict.ACCEPTED: 3}
    assert sender.send_counters() == {(0, 3): 3}
    assert receiver.receive_floors() == {(0, 3): 2}


def test_worked_vector_of_the_docs() -> None:
    sender = FrameAuth(PARAMS)
    assert wire(sender.seal(VECTOR_FRAME)).hex() == VECTOR_SEALED_0
    later = FrameAuth(PARAMS, send_counters={(0, 3): 300})
    assert wire(later.seal(VECTOR_FRAME)).hex() == VECTOR_SEALED_300
    doc = (ROOT / "docs" / "security.md").read_text()
    for text in (KEY.hex(), wire(VECTOR_FRAME).hex(), VECTOR_SEALED_0, VECTOR_SEALED_300):
        assert text in doc.replace(" ", "")


def test_params_are_checked() -> None:
    for bad in (
        {"key": b"short"},
        {"key": bytes(33)},
        {"key": KEY, "tag_bytes": 1},
        {"key": KEY, "tag_bytes": 17},
        {"key": KEY, "counter_bytes": 0},
        {"key": KEY, "counter_bytes": 5},
        {"key": KEY, "window": 129},
        {"key": KEY, "window": -1},
        {"key": KEY, "max_bad_tags": -1},
        {"key": KEY, "lockout_seconds": 0.0},
        {"key": KEY, "lockout_seconds": float("inf")},
        {"key": KEY, "lockout_seconds": float("nan")},
        {"key": KEY, "counter_bytes": 4, "window": 4097},
        {"key": KEY, "tag_bytes": True},
    ):
        with pytest.raises(EncodeError):
            AuthParams(**bad)  # type: ignore[arg-type]
    assert AuthParams(KEY, counter_bytes=2, window=4096).trailer_bytes == 5


def test_seal_refuses_what_it_cannot_carry() -> None:
    auth = FrameAuth(PARAMS)
    with pytest.raises(EncodeError, match="umci frames"):
        auth.seal(Frame(MOVE))
    with pytest.raises(EncodeError, match="trailer"):
        auth.seal(Frame(bytes(MAX_PAYLOAD - 3), 0, 1))


def test_counters_never_wrap() -> None:
    auth = FrameAuth(PARAMS, send_counters={(0, 1): COUNTER_LIMIT - 1})
    last = auth.seal(Frame(MOVE, 0, 1))
    with pytest.raises(EncodeError, match="new key"):
        auth.seal(Frame(MOVE, 0, 1))
    receiver = FrameAuth(PARAMS, receive_floors={(0, 1): COUNTER_LIMIT - 40})
    assert receiver.open(last)[1] is Verdict.ACCEPTED
    assert receiver.receive_floors() == {(0, 1): COUNTER_LIMIT - 1}
    # Other pairs are untouched.
    assert auth.seal(Frame(MOVE, 0, 2)).payload[len(MOVE)] == 0


def test_a_wrong_key_and_a_short_payload_are_refused() -> None:
    forged = FrameAuth(AuthParams(OTHER_KEY)).seal(VECTOR_FRAME)
    receiver = FrameAuth(PARAMS)
    assert receiver.open(forged) == (None, Verdict.TAG)
    assert receiver.open(Frame(b"\x01\x02\x03", 0, 3)) == (None, Verdict.SHORT)
    assert receiver.receive_floors() == {}


def test_every_single_bit_flip_with_a_recomputed_crc_is_refused() -> None:
    sealed = wire(FrameAuth(PARAMS).seal(VECTOR_FRAME))
    receiver = FrameAuth(UNLIMITED)
    length_byte = 2
    refused = 0
    # Every bit of the address byte, the PDU, CTR and TAG (a flipped LEN is no frame).
    for index in range(1, len(sealed) - CRC_SIZE):
        if index == length_byte:
            continue
        for bit in range(8):
            damaged = bytearray(sealed)
            damaged[index] ^= 0x80 >> bit
            frame = decode_frame(recrc(damaged))
            opened, verdict = receiver.open(frame)
            assert opened is None, (index, bit)
            assert verdict is Verdict.TAG, (index, bit)
            refused += 1
    assert refused == 8 * (1 + len(MOVE) + PARAMS.trailer_bytes)
    # None of it moved the receiver: the genuine frame is still fresh.
    assert receiver.open(decode_frame(sealed)) == (VECTOR_FRAME, Verdict.ACCEPTED)


def test_replays_immediate_and_ten_thousand_frames_later() -> None:
    sender, receiver = FrameAuth(PARAMS), FrameAuth(PARAMS)
    stream = sealed_stream(sender, 10_001)
    assert receiver.open(stream[0])[1] is Verdict.ACCEPTED
    assert receiver.open(stream[0]) == (None, Verdict.REPLAY)
    for frame in stream[1:]:
        assert receiver.open(frame)[1] is Verdict.ACCEPTED
    for old in (stream[0], stream[5000], stream[9999], stream[10_000]):
        assert receiver.open(old) == (None, Verdict.REPLAY)
    assert receiver.receive_floors() == {(0, 3): 10_000}


def test_out_of_order_within_the_window_once_behind_it_never() -> None:
    stream = sealed_stream(FrameAuth(PARAMS), 200)
    receiver = FrameAuth(PARAMS)
    assert receiver.open(stream[150])[1] is Verdict.ACCEPTED
    for counter in (150 - PARAMS.window, 120, 149):
        assert receiver.open(stream[counter])[1] is Verdict.ACCEPTED
        assert receiver.open(stream[counter])[1] is Verdict.REPLAY
    assert receiver.open(stream[150 - PARAMS.window - 1])[1] is Verdict.REPLAY
    assert receiver.open(stream[10])[1] is Verdict.REPLAY
    assert receiver.open(stream[151])[1] is Verdict.ACCEPTED


def test_counter_reconstruction_across_the_wrap_of_the_low_bits() -> None:
    # H = 250, window 64: the base is 186, so low bits 0..185 mean 256..441.
    assert reconstruct_counter(PARAMS, 186, 250) == 186
    assert reconstruct_counter(PARAMS, 251, 250) == 251
    assert reconstruct_counter(PARAMS, 4, 250) == 260
    assert reconstruct_counter(PARAMS, 185, 250) == 441
    assert reconstruct_counter(PARAMS, 7, -1) == 7
    stream = sealed_stream(FrameAuth(PARAMS), 700)
    receiver = FrameAuth(PARAMS)
    # Every third frame, and then a gap of 180 (within the reach M - window - 1).
    for counter in [*range(0, 520, 3), 699]:
        assert receiver.open(stream[counter])[1] is Verdict.ACCEPTED, counter
    assert receiver.receive_floors() == {(0, 3): 699}


def test_a_long_gap_costs_one_frame_and_is_bridged() -> None:
    stream = sealed_stream(FrameAuth(PARAMS), 3000)
    receiver = FrameAuth(PARAMS)
    assert receiver.open(stream[0])[1] is Verdict.ACCEPTED
    # 2,500 frames lost in a row: far past the reach of the low bits.
    assert receiver.open(stream[2501])[1] is Verdict.TAG
    assert receiver.open(stream[2502])[1] is Verdict.ACCEPTED
    assert receiver.open(stream[2501])[1] is Verdict.REPLAY
    assert receiver.receive_floors() == {(0, 3): 2502}
    # A forgery that lands past a gap is noted, but accepted only with a second good tag.
    forger = FrameAuth(AuthParams(OTHER_KEY), send_counters={(0, 3): 2503})
    assert receiver.open(forger.seal(VECTOR_FRAME))[1] is Verdict.TAG
    assert receiver.open(stream[2503])[1] is Verdict.ACCEPTED


def test_a_gap_beyond_the_search_is_never_bridged() -> None:
    far = (MAX_GAP_CANDIDATES + 2) * PARAMS.counter_modulus
    sender = FrameAuth(PARAMS, send_counters={(0, 3): far})
    receiver = FrameAuth(PARAMS, receive_floors={(0, 3): 0})
    assert [receiver.open(f)[1] for f in sealed_stream(sender, 5)] == [Verdict.TAG] * 5


def test_counters_are_per_pair() -> None:
    sender, receiver = FrameAuth(PARAMS), FrameAuth(PARAMS)
    for _ in range(300):
        sender.seal(Frame(MOVE, 0, 1))
    # The operator's 300 frames to ROV 1 are no gap for ROV 2.
    assert receiver.open(sender.seal(Frame(MOVE, 0, 2)))[1] is Verdict.ACCEPTED
    assert sender.send_counters() == {(0, 1): 300, (0, 2): 1}
    assert receiver.receive_floors() == {(0, 2): 0}


def test_the_lockout_bounds_the_tries_and_lifts() -> None:
    params = AuthParams(KEY, max_bad_tags=16, lockout_seconds=3600.0)
    receiver = FrameAuth(params)
    genuine = sealed_stream(FrameAuth(params), 3)
    rng = random.Random(1)
    forged = [Frame(MOVE + rng.randbytes(4), 0, 3) for _ in range(10_000)]
    # 10,000 forgeries spread over an hour: 16 tries at once, then 16 more as it refills.
    verdicts = [receiver.open(f, now=0.36 * i)[1] for i, f in enumerate(forged)]
    assert verdicts.count(Verdict.TAG) + verdicts.count(Verdict.REPLAY) <= 16 + 16
    assert verdicts.count(Verdict.ACCEPTED) == 0
    assert verdicts.count(Verdict.LOCKED) >= 10_000 - 32
    # The price: while the budget is spent, the genuine frame is refused unchecked too.
    while receiver.open(forged[0], now=3600.0)[1] is not Verdict.LOCKED:
        pass
    assert receiver.open(genuine[0], now=3600.0) == (None, Verdict.LOCKED)
    # One try refills in lockout_seconds / max_bad_tags = 225 s; a good tag spends none.
    for frame in genuine:
        assert receiver.open(frame, now=3600.0 + 225.0)[1] is Verdict.ACCEPTED


def test_a_restarted_sender_resumes_from_its_reservation(tmp_path: Path) -> None:
    file = CounterFile(tmp_path, "swarm", "operator", PARAMS.key_id)
    assert file.load() is None
    sender = FrameAuth(PARAMS, reserve=file.save)
    receiver = FrameAuth(PARAMS)
    sent = sealed_stream(sender, 130)
    for frame in sent:
        assert receiver.open(frame)[1] is Verdict.ACCEPTED
    # The process dies without a word; a new one starts from the file.
    loaded = file.load()
    assert loaded is not None
    send, floors = loaded
    assert send[(0, 3)] >= 130
    assert floors == {}
    restarted = FrameAuth(PARAMS, send_counters=send, receive_floors=floors, reserve=file.save)
    after = sealed_stream(restarted, 3)
    for frame in after:
        assert receiver.open(frame)[1] is Verdict.ACCEPTED
    assert receiver.receive_floors()[(0, 3)] == send[(0, 3)] + 2
    # No counter was used twice: every frame after the restart differs from every one before.
    assert not {f.payload for f in after} & {f.payload for f in sent}


def test_a_restarted_receiver_still_refuses_what_it_accepted(tmp_path: Path) -> None:
    file = CounterFile(tmp_path, "swarm", "rov1", PARAMS.key_id)
    stream = sealed_stream(FrameAuth(PARAMS), 20)
    receiver = FrameAuth(PARAMS, reserve=file.save)
    for frame in stream[:10]:
        assert receiver.open(frame)[1] is Verdict.ACCEPTED
    loaded = file.load()
    assert loaded is not None
    restarted = FrameAuth(PARAMS, send_counters=loaded[0], receive_floors=loaded[1])
    for frame in stream[:10]:
        assert restarted.open(frame)[1] is Verdict.REPLAY
    for frame in stream[10:]:
        assert restarted.open(frame)[1] is Verdict.ACCEPTED


def _forgeries() -> list[bytes]:
    """Frames with a right CRC and a wrong tag: another key's, and random tags."""
    rng = random.Random(18)
    out = [wire(f) for f in sealed_stream(FrameAuth(AuthParams(OTHER_KEY)), 3)]
    for pdu in (b"", MOVE, rng.randbytes(40)):
        out.append(wire(Frame(pdu + rng.randbytes(PARAMS.trailer_bytes), 0, 3)))
    return out


def test_single_bit_repair_never_turns_a_forgery_into_an_accepted_frame() -> None:
    repaired = 0
    for forged in _forgeries():
        for bit in range(8 * len(forged)):
            damaged = bytearray(forged)
            damaged[bit // 8] ^= 0x80 >> (bit % 8)
            scan = scan_frames(bytes(damaged), repair=True)
            repaired += scan.repaired
            receiver = FrameAuth(PARAMS)
            for frame in scan.frames:
                assert receiver.open(frame)[0] is None, (forged.hex(), bit)
    # The repair did act: nearly every flip was put back (a flipped LEN is no frame).
    assert repaired >= sum(8 * (len(f) - 1) for f in _forgeries())


def test_single_bit_repair_still_restores_a_genuine_frame_once() -> None:
    sealed = wire(FrameAuth(PARAMS).seal(VECTOR_FRAME))
    receiver = FrameAuth(PARAMS)
    damaged = bytearray(sealed)
    damaged[5] ^= 0x10
    (frame,) = scan_frames(bytes(damaged), repair=True).frames
    assert receiver.open(frame) == (VECTOR_FRAME, Verdict.ACCEPTED)
    assert receiver.open(frame) == (None, Verdict.REPLAY)


pdus = st.binary(max_size=MAX_PAYLOAD - PARAMS.trailer_bytes)


@given(pdus, addresses, addresses, st.integers(0, COUNTER_LIMIT - 1))
def test_seal_then_open_is_the_identity(pdu: bytes, src: int, dst: int, counter: int) -> None:
    frame = Frame(pdu, src, dst)
    sealed = FrameAuth(PARAMS, send_counters={(src, dst): counter}).seal(frame)
    receiver = FrameAuth(PARAMS, receive_floors={(src, dst): counter - 1} if counter else None)
    assert receiver.open(decode_frame(wire(sealed))) == (frame, Verdict.ACCEPTED)


@given(pdus, addresses, addresses, st.data())
def test_any_change_of_a_sealed_frame_is_refused(
    pdu: bytes, src: int, dst: int, data: st.DataObject
) -> None:
    sealed = wire(FrameAuth(PARAMS).seal(Frame(pdu, src, dst)))
    # Change any bytes but the preamble, LEN (the frame would not parse) and the CRC.
    positions = [1, *range(3, len(sealed) - CRC_SIZE)]
    changed = bytearray(sealed)
    for index in data.draw(st.lists(st.sampled_from(positions), min_size=1, unique=True)):
        changed[index] ^= data.draw(st.integers(1, 255))
    opened, verdict = FrameAuth(PARAMS).open(decode_frame(recrc(changed)))
    assert opened is None
    assert verdict is not Verdict.ACCEPTED
