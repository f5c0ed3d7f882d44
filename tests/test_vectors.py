"""Every test vector of the reference (original-umci.md §1.6), through the Python API."""

from __future__ import annotations

import pytest

from umci.stack.crc import crc16, crc16_bytes, crc16_ok
from umci.stack.dcmac import DcMacFrame, DcMacType, encode_dcmac, inspect_dcmac
from umci.stack.frame import Frame, Framing, decode_frame, encode_frame
from umci.stack.image import make_image_object
from umci.stack.operator_pdu import OperatorPdu, decode_operator_pdu, encode_operator_pdu
from umci.stack.orders import GoTo, ImageSettings, Move, NavMode, decode_order, encode_order
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import RovStatus, decode_status, encode_status

MOVE_PDU = OperatorPdu(order=Move(10, -20, 0, 5, arm=True, mode=NavMode.STABILIZE), oid=1)
STATUS = RovStatus(
    ready=True,
    eoid=0,
    armed=True,
    mode=NavMode.STABILIZE,
    x_m=1.23,
    y_m=-0.45,
    z_m=2.50,
    heading_deg=270,
    roll_deg=-5,
    pitch_deg=12,
)
STATUS_HEX = "89 7B 00 D3 FF FA 00 87 7F EC 01 80"


def h(text: str) -> bytes:
    return bytes.fromhex(text)


def test_crc16_xmodem_check_value_and_residue() -> None:
    assert crc16(b"123456789") == 0x31C3
    assert crc16_bytes(b"123456789") == h("31 C3")
    assert crc16_ok(b"123456789" + h("31 C3"))
    assert not crc16_ok(b"123456789" + h("31 C4"))


def test_image_object() -> None:
    assert make_image_object(h("01 02 03")) == h("01 02 03 61 31")


def test_operator_move_pdu_and_paper_frame() -> None:
    payload = encode_operator_pdu(MOVE_PDU)
    assert payload == h("00 81 0A EC 00 05 81")
    frame = encode_frame(Frame(payload), Framing.PAPER)
    assert frame == h("55 07 00 81 0A EC 00 05 81 62 AA")
    assert decode_operator_pdu(decode_frame(frame, Framing.PAPER).payload) == MOVE_PDU


def test_goto_operator_message() -> None:
    # OperatorMessageV2 = control byte (OID=1, OT=6) + the 8-byte GoTo body.
    goto = GoTo(x_m=1.50, y_m=-2.25, z_m=3.00, heading_deg=90)
    assert encode_operator_pdu(OperatorPdu(order=goto, oid=1))[1:] == h(
        "86 96 00 1F FF 2C 01 5A 00"
    )
    assert decode_order(6, h("96 00 1F FF 2C 01 5A 00"), 0) == goto


def test_image_settings_body() -> None:
    settings = ImageSettings(roi=(10, 20, 300, 200), shift=3, mono=True, size_bytes=40 * 10 - 2)
    assert encode_order(settings) == h("02 81 44 B0 C8 31 01 8E")
    assert decode_order(4, h("02 81 44 B0 C8 31 01 8E"), 0) == settings


def test_rov_status() -> None:
    assert encode_status(STATUS) == h(STATUS_HEX)
    assert decode_status(h(STATUS_HEX)) == STATUS


def test_rov_reply_without_image() -> None:
    frame = h(f"55 0E 0C {STATUS_HEX} 00 17 05")
    assert encode_frame(Frame(encode_rov_pdu(RovPdu(STATUS))), Framing.PAPER) == frame
    assert decode_rov_pdu(decode_frame(frame, Framing.PAPER).payload) == RovPdu(STATUS)


def test_rov_reply_with_first_and_last_trunk() -> None:
    pdu = RovPdu(STATUS, ft=True, lt=True, isn=1, itsn=0, trunk=h("41 42 43 44"))
    frame = h(f"55 12 CC {STATUS_HEX} 80 41 42 43 44 A4 10")
    assert encode_frame(Frame(encode_rov_pdu(pdu)), Framing.PAPER) == frame
    assert decode_rov_pdu(decode_frame(frame, Framing.PAPER).payload) == pdu


@pytest.mark.parametrize(
    ("src", "dst"), [(0, 3), (3, 0), (0, 15), (14, 0)], ids=["op-rov3", "rov3-op", "bcast", "rov14"]
)
def test_umci_frame_covers_address_and_length(src: int, dst: int) -> None:
    payload = encode_operator_pdu(MOVE_PDU)
    frame = encode_frame(Frame(payload, src=src, dst=dst))
    assert frame[:3] == bytes((0x55, src << 4 | dst, len(payload)))
    assert frame[3:-2] == payload
    assert frame[-2:] == crc16_bytes(frame[1:-2])
    assert decode_frame(frame) == Frame(payload, src, dst)
    # A flipped address bit is caught by the CRC (the paper framing would not see it).
    with pytest.raises(ValueError, match="crc"):
        decode_frame(frame[:1] + bytes((frame[1] ^ 0x10,)) + frame[2:])


def test_waframe_move_vector() -> None:
    frame = h("55 55 55 07 00 81 0A EC 00 05 81 62 43")
    assert encode_frame(Frame(encode_operator_pdu(MOVE_PDU)), Framing.WAFRAME) == frame
    assert decode_operator_pdu(decode_frame(frame, Framing.WAFRAME).payload) == MOVE_PDU


def test_dcmac_sync_and_rts_vectors() -> None:
    sync = DcMacFrame(DcMacType.SYNC, src=0, dst=0xF, ack_mask=0x02)
    assert encode_dcmac(sync) == h("55 0F 00 02 0C 73")
    assert inspect_dcmac(h("55 0F 00 02 0C 73")) == (sync, True)
    rts = DcMacFrame(DcMacType.RTS, src=1, dst=0, size_bytes=58)
    assert encode_dcmac(rts) == h("55 10 01 00 1D EF 0B")
    assert inspect_dcmac(h("55 10 01 00 1D EF 0B")) == (rts, True)


def test_single_bit_errors_are_repaired_and_double_ones_are_not() -> None:
    import random

    from umci.stack.frame import repair_single_bit

    rng = random.Random(3)
    for _ in range(200):
        frame = encode_frame(Frame(rng.randbytes(rng.randint(0, 120)), src=0, dst=5))
        bit = rng.randrange(8 * len(frame))
        broken = bytearray(frame)
        broken[bit // 8] ^= 0x80 >> (bit % 8)
        assert repair_single_bit(bytes(broken)) == frame
        two = bytearray(frame)
        for b in rng.sample(range(8 * len(frame)), 2):
            two[b // 8] ^= 0x80 >> (b % 8)
        # CRC-16/XMODEM's Hamming distance 4: two errors are detected, never "repaired".
        assert repair_single_bit(bytes(two)) is None


def test_a_repaired_preamble_still_has_to_make_a_frame() -> None:
    """Found by fuzzing: one flipped preamble bit put back, a CRC that matches over
    zeros, but a length byte (outside the paper framing's CRC) saying 6 bytes where 1
    follows: that was returned as "repaired", and decoding it raised."""
    from umci.stack.frame import repair_single_bit

    assert repair_single_bit(bytes.fromhex("d506000000"), "paper") is None
    moved = bytearray.fromhex("55070081 0AEC0005 8162AA")
    moved[0] ^= 0x80
    assert repair_single_bit(bytes(moved), "paper") == bytes.fromhex("55070081 0AEC0005 8162AA")
