"""Link frames: the bytes that travel through the water around each RCP PDU.

Three framings share the checksum, CRC-16/XMODEM sent high byte first:

``umci`` (the default profile, the paper's routing frame)::

    0x55 | SRC:4 DST:4 | LEN | payload (LEN bytes) | CRC over SRC/DST, LEN, payload

``paper`` (the original ``VariableLengthPacket``, kept to reproduce the paper)::

    0x55 | LEN | payload (LEN bytes) | CRC over the payload only

``waframe`` (the original's last frame, ``WAFrame``, 2021; read for captures)::

    0x55 0x55 0x55 | LEN | payload (LEN bytes) | CRC over preamble, LEN, payload

Only the ``umci`` framing has addresses on the wire; the paper framing also leaves
the length byte outside the CRC (a weakness the ``umci`` framing fixes). Address 0
is the operator, 1..14 are ROVs, 15 is broadcast.
"""

from __future__ import annotations

import binascii
import enum
import functools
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
    WAFRAME = "waframe"


@dataclass(frozen=True)
class FrameFormat:
    """A framing's preamble, whether addresses follow it, and what its CRC covers.

    The sizes derived from them are cached: every frame sent or parsed asks them.
    """

    preamble: bytes
    has_addresses: bool
    #: index of the first byte the CRC covers
    crc_from: int

    @functools.cached_property
    def length_index(self) -> int:
        """Index of the length byte."""
        return len(self.preamble) + self.has_addresses

    @functools.cached_property
    def header_size(self) -> int:
        """Bytes before the payload."""
        return self.length_index + 1

    @functools.cached_property
    def overhead(self) -> int:
        """Bytes a frame adds to its payload."""
        return self.header_size + CRC_SIZE

    def size(self, payload_len: int) -> int:
        """Length in bytes of a frame carrying ``payload_len`` bytes."""
        return self.overhead + payload_len


FORMATS = {
    Framing.UMCI: FrameFormat(bytes((PREAMBLE,)), has_addresses=True, crc_from=1),
    Framing.PAPER: FrameFormat(bytes((PREAMBLE,)), has_addresses=False, crc_from=2),
    Framing.WAFRAME: FrameFormat(bytes((PREAMBLE,)) * 3, has_addresses=False, crc_from=0),
}


@dataclass(frozen=True)
class Frame:
    """One frame: its payload and, in the ``umci`` framing, its 4-bit addresses."""

    payload: bytes
    src: int | None = None
    dst: int | None = None


def frame_format(framing: Framing | str) -> FrameFormat:
    """The layout of ``framing``."""
    return FORMATS[_framing(framing)]


def _framing(framing: Framing | str) -> Framing:
    """``framing`` as the enum, skipping the enum's lookup when it already is one (the
    stack passes the enum, for every frame)."""
    return framing if isinstance(framing, Framing) else Framing(framing)


def _check_address(name: str, value: int | None) -> int:
    if value is None:
        raise EncodeError("the umci framing needs an address", field=name)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 15:
        raise EncodeError(f"{value!r} is not a 4-bit address 0..15", field=name)
    return value


def encode_frame(frame: Frame, framing: Framing | str = Framing.UMCI) -> bytes:
    """The bytes of ``frame`` in ``framing``."""
    framing = _framing(framing)
    fmt = FORMATS[framing]
    payload = bytes(frame.payload)
    if len(payload) > MAX_PAYLOAD:
        raise EncodeError(f"{len(payload)} bytes is more than {MAX_PAYLOAD}", field="payload")
    if fmt.has_addresses:
        src = _check_address("src", frame.src)
        dst = _check_address("dst", frame.dst)
        addresses = bytes(((src << 4) | dst,))
    elif frame.src is not None or frame.dst is not None:
        raise EncodeError(f"the {framing.value} framing carries no addresses", field="src")
    else:
        addresses = b""
    body = fmt.preamble + addresses + bytes((len(payload),)) + payload
    return body + crc16_bytes(body[fmt.crc_from :])


def inspect_frame(data: bytes, framing: Framing | str = Framing.UMCI) -> tuple[Frame, bool]:
    """Parse exactly one frame without enforcing its CRC: ``(frame, crc_ok)``.

    For tools that show what arrived; the protocol uses :func:`decode_frame`.
    Anything but the CRC that is wrong (preamble, length) raises DecodeError.
    """
    framing = _framing(framing)
    fmt = FORMATS[framing]
    data = bytes(data)
    if len(data) < fmt.overhead:
        raise DecodeError(
            f"{len(data)} bytes is shorter than the {fmt.overhead}-byte {framing.value} frame "
            "overhead",
            field="frame",
            offset=0,
        )
    if not data.startswith(fmt.preamble):
        raise DecodeError(
            f"{data[: len(fmt.preamble)].hex()} is not the preamble {fmt.preamble.hex()}",
            field="preamble",
            offset=0,
        )
    length = data[fmt.length_index]
    if len(data) != fmt.size(length):
        raise DecodeError(
            f"says {length} payload bytes, so the frame is {fmt.size(length)} bytes, "
            f"but {len(data)} were given",
            field="length",
            offset=fmt.length_index,
        )
    return _parse(data, fmt)


def _parse(data: bytes, fmt: FrameFormat) -> tuple[Frame, bool]:
    """The frame in ``data`` and whether its CRC matches, the preamble and the length
    already checked (by :func:`inspect_frame`, or by :func:`split_packet`'s scan)."""
    payload = data[fmt.header_size : len(data) - CRC_SIZE]
    crc_ok = crc16_ok(data[fmt.crc_from :])
    if not fmt.has_addresses:
        return Frame(payload), crc_ok
    address = data[fmt.length_index - 1]
    return Frame(payload, src=address >> 4, dst=address & 0x0F), crc_ok


def decode_frame(data: bytes, framing: Framing | str = Framing.UMCI) -> Frame:
    """Parse exactly one frame and check its CRC; raise DecodeError otherwise."""
    frame, crc_ok = inspect_frame(data, framing)
    if not crc_ok:
        raise DecodeError("checksum does not match", field="crc", offset=len(data) - CRC_SIZE)
    return frame


@functools.lru_cache(maxsize=64)
def _single_bit_syndromes(size: int) -> dict[int, int]:
    """CRC residue of a one-bit error at each bit of a ``size``-byte CRC-covered block."""
    table: dict[int, int] = {}
    block = bytearray(size)
    for bit in range(8 * size):
        block[bit // 8] = 0x80 >> (bit % 8)
        table.setdefault(binascii.crc_hqx(block, 0), bit)
        block[bit // 8] = 0
    return table


def repair_single_bit(data: bytes, framing: Framing | str = Framing.UMCI) -> bytes | None:
    """The frame with one flipped bit put back, or None when no single flip explains it.

    CRC-16/XMODEM keeps a Hamming distance of 4 up to 4 KB, so any single-bit error
    in a frame of UMCI's size has its own syndrome: the receiver can correct it
    instead of dropping the frame (at a BER of 7e-4 that turns a 56 % chance of a
    100-byte frame arriving into 89 %). Two errors are still detected; three can be
    miscorrected with probability about (bits / 65536), which the image CRC and the
    status's bounds checks backstop. The default profile uses it; the paper's did not.
    """
    fmt = FORMATS[_framing(framing)]
    data = bytes(data)
    if len(data) < fmt.overhead:
        return None
    if not data.startswith(fmt.preamble):
        repaired = fmt.preamble + data[len(fmt.preamble) :]
        flipped = sum(bin(a ^ b).count("1") for a, b in zip(data, repaired, strict=False))
        if flipped != 1 or not crc16_ok(repaired[fmt.crc_from :]):
            return None
    else:
        covered = data[fmt.crc_from :]
        bit = _single_bit_syndromes(len(covered)).get(binascii.crc_hqx(covered, 0))
        if bit is None:
            return None
        block = bytearray(covered)
        block[bit // 8] ^= 0x80 >> (bit % 8)
        repaired = data[: fmt.crc_from] + bytes(block)
    # Either way the result must be a frame: a CRC that matches says nothing of a
    # length byte outside it (the paper framing's) that disagrees with the bytes.
    try:
        inspect_frame(repaired, framing)
    except DecodeError:
        return None
    return repaired


def split_packet(
    data: bytes, framing: Framing | str = Framing.UMCI, *, repair: bool = False
) -> tuple[list[Frame], int]:
    """The frames of one modem packet (one transmission), and how many were repaired.

    A packet is frames back to back: one, or several when a ROV bursts image trunks.
    Where a frame is due (the packet's start, the end of the frame before) a bad one
    may be repaired (``repair``); past a frame that cannot be, scanning hunts for the
    next preamble and accepts only frames whose CRC matches as they are, since a
    single-bit syndrome matches a random false start one time in a hundred.
    """
    fmt = FORMATS[_framing(framing)]
    data = bytes(data)
    frames: list[Frame] = []
    repaired = 0
    pos, due = 0, True
    while pos + fmt.overhead <= len(data):
        size = fmt.size(data[pos + fmt.length_index])
        candidate = data[pos : pos + size]
        whole = len(candidate) == size
        if whole and candidate.startswith(fmt.preamble):
            frame, crc_ok = _parse(candidate, fmt)
            if crc_ok:
                frames.append(frame)
                pos, due = pos + size, True
                continue
        if due and repair and whole:
            fixed = repair_single_bit(candidate, framing)
            if fixed is not None:
                frames.append(inspect_frame(fixed, framing)[0])
                repaired += 1
                pos, due = pos + size, True
                continue
        due = False
        pos = data.find(fmt.preamble, pos + 1)
        if pos < 0:
            break
    return frames, repaired
