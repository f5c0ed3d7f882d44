"""Round trips over the full range of every field, and untrusted bytes."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from tests.strategies import (
    dcmac_frames,
    operator_pdus,
    orders,
    paper_frames,
    rov_pdus,
    statuses,
    umci_frames,
)
from umci.errors import DecodeError, EncodeError
from umci.frame_json import frame_from_json, frame_to_json
from umci.stack.dcmac import DcMacFrame, encode_dcmac, inspect_dcmac
from umci.stack.frame import Frame, Framing, decode_frame, encode_frame, inspect_frame
from umci.stack.image import Reassembly, image_from_object
from umci.stack.operator_pdu import OperatorPdu, decode_operator_pdu, encode_operator_pdu
from umci.stack.orders import (
    GoTo,
    HoldChannel,
    KeepOrientation,
    Move,
    Order,
    decode_order,
    encode_order,
)
from umci.stack.rov_pdu import MAX_TRUNK, RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import RovStatus, decode_status, encode_status


@given(orders)
def test_order_round_trip(order: Order) -> None:
    assert decode_order(order.TYPE, encode_order(order), 0) == order


@given(operator_pdus)
def test_operator_pdu_round_trip(pdu: OperatorPdu) -> None:
    data = encode_operator_pdu(pdu)
    assert len(data) == 2 + pdu.order.LAYOUT.size
    assert decode_operator_pdu(data) == pdu


@given(statuses)
def test_status_round_trip(status: RovStatus) -> None:
    assert decode_status(encode_status(status)) == status


@given(rov_pdus)
def test_rov_pdu_round_trip(pdu: RovPdu) -> None:
    assert decode_rov_pdu(encode_rov_pdu(pdu)) == pdu


@given(umci_frames)
def test_umci_frame_round_trip(frame: Frame) -> None:
    assert decode_frame(encode_frame(frame)) == frame


@given(paper_frames, st.sampled_from([Framing.PAPER, Framing.WAFRAME]))
def test_unaddressed_frame_round_trip(frame: Frame, framing: Framing) -> None:
    assert decode_frame(encode_frame(frame, framing), framing) == frame


@given(dcmac_frames)
def test_dcmac_round_trip(frame: DcMacFrame) -> None:
    data = encode_dcmac(frame)
    assert inspect_dcmac(data) == (frame, True)
    assert frame_from_json(frame_to_json(data, framing="dcmac")) == data


@given(st.one_of(operator_pdus, rov_pdus), st.integers(1, 14))
def test_json_round_trip(pdu: OperatorPdu | RovPdu, rov: int) -> None:
    if isinstance(pdu, OperatorPdu):
        raw = encode_frame(Frame(encode_operator_pdu(pdu), src=0, dst=rov))
    else:
        raw = encode_frame(Frame(encode_rov_pdu(pdu), src=rov, dst=0))
    obj = frame_to_json(raw)
    assert "error" not in obj
    assert frame_from_json(obj) == raw


@given(st.binary(max_size=300))
def test_decoders_raise_only_decode_error(data: bytes) -> None:
    decoders = [
        decode_operator_pdu,
        decode_rov_pdu,
        decode_status,
        decode_frame,
        lambda d: decode_frame(d, Framing.PAPER),
        lambda d: inspect_frame(d, Framing.PAPER),
        lambda d: decode_frame(d, Framing.WAFRAME),
        inspect_dcmac,
        image_from_object,
        lambda d: [decode_order(t, d, 0) for t in range(16)],
    ]
    for decoder in decoders:
        message = "decoded"
        try:
            decoder(data)
        except DecodeError as exc:
            message = str(exc)
        assert message  # an error always says something


@given(st.binary(max_size=300), st.sampled_from(["auto", "umci", "paper", "waframe", "dcmac"]))
def test_frame_json_never_raises_anything_but_decode_error(data: bytes, framing: str) -> None:
    with contextlib.suppress(DecodeError):
        frame_to_json(data, framing=framing)


@given(st.integers(0, 63), st.binary(max_size=60), st.booleans())
def test_reassembly_rejects_only_with_decode_error(index: int, data: bytes, last: bool) -> None:
    r = Reassembly(40)
    try:
        r.add(index, data, last=last)
    except DecodeError:
        assert r.count == 0


@pytest.mark.parametrize(
    ("value", "field"),
    [
        (Move(x=128), "move.x"),
        (Move(r=-128), "move.r"),
        (KeepOrientation(361), "keep_orientation.heading_deg"),
        (HoldChannel(256), "hold_channel.seconds"),
        (GoTo(327.68, 0, 0, 0), "goto.x_m"),
        (GoTo(0, float("nan"), 0, 0), "goto.y_m"),
        (GoTo(0, 0, 0, -1), "goto.heading_deg"),
    ],
)
def test_out_of_range_is_rejected_not_wrapped(value: Order, field: str) -> None:
    with pytest.raises(EncodeError, match=field.replace(".", r"\.")):
        encode_order(value)


@pytest.mark.parametrize(
    ("status", "field"),
    [
        (RovStatus(heading_deg=361), "status.heading_deg"),
        (RovStatus(roll_deg=181), "status.roll_deg"),
        (RovStatus(pitch_deg=-181), "status.pitch_deg"),
        (RovStatus(z_m=-400.0), "status.z_m"),
        (RovStatus(eoid=2), "status.eoid"),
    ],
)
def test_status_out_of_range(status: RovStatus, field: str) -> None:
    with pytest.raises(EncodeError, match=field.replace(".", r"\.")):
        encode_status(status)


def test_13_bit_angles_sign_extend_over_the_whole_range() -> None:
    # The original's mask (0xFE00) decodes values below -512 wrongly; -180 and every
    # negative value must come back exactly.
    for roll in range(-180, 181):
        assert (
            decode_status(encode_status(RovStatus(roll_deg=roll, pitch_deg=-roll))).roll_deg == roll
        )


@pytest.mark.parametrize(
    ("data", "field", "offset"),
    [
        (b"\x00", "control", 1),
        (b"\x00\x07", "control.ot", 1),
        (b"\x00\x01\x00\x00", "move", 2),
        (b"\x00\x00\x00", "pdu", 2),
        (b"\x00\x02\x01\x69", "keep_orientation.heading_deg", 2),
    ],
    ids=["short", "reserved-ot", "short-move", "trailing", "heading-361"],
)
def test_decode_errors_name_field_and_offset(data: bytes, field: str, offset: int) -> None:
    with pytest.raises(DecodeError) as info:
        decode_operator_pdu(data)
    assert info.value.field == field
    assert info.value.offset == offset
    assert f"byte {offset}" in str(info.value)


def test_rov_pdu_with_wrong_status_length() -> None:
    data = bytearray(encode_rov_pdu(RovPdu()))
    data[0] = 13
    with pytest.raises(DecodeError, match="status length 13"):
        decode_rov_pdu(bytes(data))


# --- found by the fuzzers (tests/fuzz) ------------------------------------------------


@given(st.integers(MAX_TRUNK + 1, 253), st.integers(0, 255))
def test_a_trunk_longer_than_any_image_has_is_refused(size: int, fill: int) -> None:
    """A status-less PDU has room for 253 trunk bytes, but no image has trunks over 241:
    the decoder used to take them, and the frame then failed to re-encode."""
    payload = bytes((0xC0, 0x80)) + bytes((fill,)) * size
    with pytest.raises(DecodeError, match=f"trunk: byte 2: {size} bytes is more than 241"):
        decode_rov_pdu(payload)
    obj = frame_to_json(encode_frame(Frame(payload, src=3, dst=0)))
    assert obj["pdu"] is None
    assert "more than 241" in obj["error"]


@given(st.binary(min_size=2, max_size=253))
@example(bytes(253))
def test_every_status_less_rov_pdu_that_decodes_re_encodes(tail: bytes) -> None:
    payload = bytes((0x00,)) + tail
    try:
        pdu = decode_rov_pdu(payload)
    except DecodeError:
        return
    assert encode_rov_pdu(pdu) == payload
    frame = encode_frame(Frame(payload, src=3, dst=0))
    assert frame_from_json(frame_to_json(frame)) == frame


@pytest.mark.parametrize("metres", [1e307, -1e307, 1e300, 10**400, float("inf")])
def test_positions_far_beyond_int16_are_encode_errors(metres: float) -> None:
    """1e307 m times 100 is infinity, which round() cannot take (OverflowError before)."""
    with pytest.raises(EncodeError, match=r"goto\.x_m"):
        encode_order(GoTo(metres, 0, 0, 0))
    with pytest.raises(EncodeError, match=r"status\.z_m"):
        encode_status(RovStatus(z_m=metres))
