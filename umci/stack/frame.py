"""Link frames: the bytes that travel through the water around each RCP PDU.

Two framings share one preamble and checksum:

``umci`` (the default profile, the paper's routing frame)::

    0x55 | SRC:4 DST:4 | LEN | payload (LEN bytes) | CRC-16/XMODEM over SRC/DST, LEN, payload

``paper`` (the original ``VariableLengthPacket``, kept to reproduce the paper)::

    0x55 | LEN | payload (LEN bytes) | CRC-16/XMODEM over the payload only

The paper framing has no addresses on the wire and leaves the length byte outside
the CRC (a known weakness the ``umci`` framing fixes). Both put the CRC high byte
first. Address 0 is the operator, 1..14 are ROVs, 15 is broadcast.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from umci.errors import DecodeError, EncodeError
from umci.stack.crc import CRC_SIZE, crc16_bytes, crc16_ok

PREAMBLE = 0x55
OPERATOR_ADDRESS = 0
BROADCAST_ADDRESS = 15
MAX_PAYLOAD = 255


class Framing(str, enum.Enum):
    """Which frame layout a link uses."""

    UMCI = "umci"
    PAPER = "paper"


@dataclass(frozen=True)
class FrameFormat:
    """Where a framing keeps its length byte and what its CRC covers."""

    length_index: int
    crc_from: int

    @property
    def header_size(self) -> int:
        """Bytes before the payload."""
        return self.length_index + 1

    @property
    def overhead(self) -> int:
        """Bytes a frame adds to its payload."""
        return self.header_size + CRC_SIZE

    def size(self, payload_len: int) -> int:
        """Length in bytes of a frame carrying ``payload_len`` bytes."""
        return self.overhead + payload_len


FORMATS = {
    Framing.UMCI: FrameFormat(length_index=2, crc_from=1),
    Framing.PAPER: FrameFormat(length_index=1, crc_from=2),
}


@dataclass(frozen=True)
class Frame:
    """One frame: its payload and, in the ``umci`` framing, its 4-bit addresses."""

    payload: bytes
    src: int | None = None
    dst: int | None = None


def frame_format(framing: Framing | str) -> FrameFormat:
    """The layout of ``framing``."""
    return FORMATS[Framing(framing)]


def _check_address(name: str, value: int | None) -> int:
    if value is None:
        raise EncodeError("the umci framing needs an address", field=name)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 15:
        raise EncodeError(f"{value!r} is not a 4-bit address 0..15", field=name)
    return value


def encode_frame(frame: Frame, framing: Framing | str = Framing.UMCI) -> bytes:
    """The bytes of ``frame`` in ``framing``."""
    framing = Framing(framing)
    payload = bytes(frame.payload)
    if len(payload) > MAX_PAYLOAD:
        raise EncodeError(f"{len(payload)} bytes is more than {MAX_PAYLOAD}", field="payload")
    if framing is Framing.UMCI:
        src = _check_address("src", frame.src)
        dst = _check_address("dst", frame.dst)
        header = bytes((PREAMBLE, (src << 4) | dst, len(payload)))
    else:
        if frame.src is not None or frame.dst is not None:
            raise EncodeError("the paper framing carries no addresses", field="src")
        header = bytes((PREAMBLE, len(payload)))
    body = header + payload
    return body + crc16_bytes(body[FORMATS[framing].crc_from :])


def inspect_frame(data: bytes, framing: Framing | str = Framing.UMCI) -> tuple[Frame, bool]:
    """Parse exactly one frame without enforcing its CRC: ``(frame, crc_ok)``.

    For tools that show what arrived; the protocol uses :func:`decode_frame`.
    Anything but the CRC that is wrong (preamble, length) raises DecodeError.
    """
    framing = Framing(framing)
    fmt = FORMATS[framing]
    data = bytes(data)
    if len(data) < fmt.overhead:
        raise DecodeError(
            f"{len(data)} bytes is shorter than the {fmt.overhead}-byte {framing.value} frame "
            "overhead",
            field="frame",
            offset=0,
        )
    if data[0] != PREAMBLE:
        raise DecodeError(f"0x{data[0]:02X} is not the preamble 0x55", field="preamble", offset=0)
    length = data[fmt.length_index]
    if len(data) != fmt.size(length):
        raise DecodeError(
            f"says {length} payload bytes, so the frame is {fmt.size(length)} bytes, "
            f"but {len(data)} were given",
            field="length",
            offset=fmt.length_index,
        )
    payload = data[fmt.header_size : fmt.header_size + length]
    crc_ok = crc16_ok(data[fmt.crc_from :])
    if framing is Framing.PAPER:
        return Frame(payload), crc_ok
    return Frame(payload, src=data[1] >> 4, dst=data[1] & 0x0F), crc_ok


def decode_frame(data: bytes, framing: Framing | str = Framing.UMCI) -> Frame:
    """Parse exactly one frame and check its CRC; raise DecodeError otherwise."""
    frame, crc_ok = inspect_frame(data, framing)
    if not crc_ok:
        raise DecodeError("checksum does not match", field="crc", offset=len(data) - CRC_SIZE)
    return frame
