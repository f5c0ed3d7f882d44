"""Frames of the original multi-node MAC (``DcMac``), to read captures of the original system.

UMCI's own multi-hop TDMA does not use these frames; they are declared here so that
traffic recorded from the original UMCI-MAC can be decoded and compared
(``umci frame decode --framing dcmac``). Layout (reference §4.2)::

    0x55 | SRC:4 DST:4 | -:1 LEN_HI:3 -:1 TYPE:3 | variable area | CRC over bytes 1..

    SYNC  ack_mask:8                      (data from slave s received: bit s)
    RTS   ack_mask:5 | half_size:11       (request; size travels in 2-byte units)
    CTS   ack_mask:5 | half_size:11       (grant)
    DATA  LEN_LO:8 | payload              (LEN = LEN_HI:LEN_LO, up to 2047 bytes)
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from umci.errors import DecodeError, EncodeError
from umci.stack.bits import Field, Layout, reserved
from umci.stack.crc import CRC_SIZE, crc16_bytes, crc16_ok
from umci.stack.frame import PREAMBLE


class DcMacType(enum.IntEnum):
    """The 3-bit frame type."""

    SYNC = 0
    RTS = 1
    CTS = 2
    DATA = 3


HEADER = Layout(
    "dcmac",
    [
        Field("src", 4),
        Field("dst", 4),
        reserved(1, "7"),
        Field("length_hi", 3),
        reserved(1, "3"),
        Field("type", 3, hi=max(DcMacType)),
    ],
)
SYNC = Layout("dcmac_sync", [Field("ack_mask", 8)])
REQUEST = Layout("dcmac_rts_cts", [Field("ack_mask", 5), Field("half_size", 11)])
DATA_LENGTH = Layout("dcmac_data", [Field("length_lo", 8)])
MAX_DATA = (1 << 11) - 1
#: RTS and CTS sizes travel halved in 11 bits.
MAX_REQUEST_BYTES = 2 * ((1 << 11) - 1)


@dataclass(frozen=True)
class DcMacFrame:
    """One DcMac frame. ``size_bytes`` (RTS/CTS) is even: the wire holds it halved, rounded up."""

    type: DcMacType
    src: int
    dst: int
    ack_mask: int = 0
    size_bytes: int = 0
    payload: bytes = b""


def encode_dcmac(frame: DcMacFrame) -> bytes:
    """The bytes of ``frame``."""
    kind = DcMacType(frame.type)
    length = len(frame.payload) if kind is DcMacType.DATA else 0
    if length > MAX_DATA:
        raise EncodeError(f"{length} bytes is more than {MAX_DATA}", field="dcmac.payload")
    if kind is not DcMacType.DATA and frame.payload:
        raise EncodeError(f"a {kind.name} frame carries no payload", field="dcmac.payload")
    header = HEADER.pack(
        {"src": frame.src, "dst": frame.dst, "length_hi": length >> 8, "type": kind}
    )
    if kind is DcMacType.SYNC:
        area = SYNC.pack({"ack_mask": frame.ack_mask})
    elif kind is DcMacType.DATA:
        area = DATA_LENGTH.pack({"length_lo": length & 0xFF}) + bytes(frame.payload)
    else:
        if not 0 <= frame.size_bytes <= MAX_REQUEST_BYTES:
            raise EncodeError(
                f"{frame.size_bytes} is out of range 0..{MAX_REQUEST_BYTES}",
                field="dcmac.size_bytes",
            )
        half = -(-frame.size_bytes // 2)
        area = REQUEST.pack({"ack_mask": frame.ack_mask, "half_size": half})
    body = header + area
    return bytes((PREAMBLE,)) + body + crc16_bytes(body)


def inspect_dcmac(data: bytes) -> tuple[DcMacFrame, bool]:
    """Parse exactly one DcMac frame without enforcing its CRC: ``(frame, crc_ok)``."""
    data = bytes(data)
    if not data or data[0] != PREAMBLE:
        raise DecodeError("no 0x55 preamble", field="preamble", offset=0)
    head = HEADER.unpack(data, 1)
    kind = DcMacType(head["type"])
    area_at = 1 + HEADER.size
    if kind is DcMacType.SYNC:
        frame = DcMacFrame(kind, head["src"], head["dst"], SYNC.unpack(data, area_at)["ack_mask"])
        end = area_at + SYNC.size
    elif kind is DcMacType.DATA:
        length = head["length_hi"] << 8 | DATA_LENGTH.unpack(data, area_at)["length_lo"]
        start = area_at + DATA_LENGTH.size
        frame = DcMacFrame(kind, head["src"], head["dst"], payload=data[start : start + length])
        end = start + length
    else:
        req = REQUEST.unpack(data, area_at)
        frame = DcMacFrame(kind, head["src"], head["dst"], req["ack_mask"], 2 * req["half_size"])
        end = area_at + REQUEST.size
    if len(data) != end + CRC_SIZE:
        raise DecodeError(
            f"a {kind.name} frame of this length is {end + CRC_SIZE} bytes, {len(data)} given",
            field="dcmac",
            offset=0,
        )
    return frame, crc16_ok(data[1:])
