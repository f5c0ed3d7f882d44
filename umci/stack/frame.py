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
    already checked (by :func:`inspect_frame`, or by :func:`scan_frames`)."""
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


@dataclass(frozen=True)
class Scan:
    """What one :func:`scan_frames` found, and what it passed over."""

    frames: tuple[Frame, ...]
    #: bytes decided on; the rest (an unfinished candidate, a partial preamble) waits
    consumed: int
    #: bytes that were not part of any good frame (noise, false preambles)
    bytes_skipped: int = 0
    #: candidates (a preamble and a plausible length) whose CRC did not match
    crc_failures: int = 0
    #: candidates whose length byte exceeded the largest payload allowed
    length_errors: int = 0
    #: frames put back by :func:`repair_single_bit`
    repaired: int = 0


def scan_frames(
    data: bytes | bytearray,
    framing: Framing | str = Framing.UMCI,
    *,
    final: bool = True,
    repair: bool = False,
    max_payload: int = MAX_PAYLOAD,
) -> Scan:
    """The frames in ``data``: the one scanner of a modem packet and of a serial stream.

    For every preamble it reads the length and checks the CRC of the whole candidate;
    one that fails is a false start, and scanning resumes one byte after its
    preamble, so a good frame hidden inside a false one (after garbage, a corrupted
    length or a payload byte equal to the preamble) is still found. Where a frame is
    due (the start, the end of the frame before) a bad one may be repaired
    (``repair``); past one that cannot be, only frames whose CRC matches as they are
    count, since a single-bit syndrome matches a random false start one time in a
    hundred. Unless ``final``, a candidate cut short by the end of ``data`` (and a
    tail that may begin a preamble) is left unconsumed, to be scanned again with the
    bytes that follow.
    """
    framing = _framing(framing)
    fmt = FORMATS[framing]
    preamble, end = fmt.preamble, len(data)
    frames: list[Frame] = []
    skipped = crc_failures = length_errors = repaired = 0
    pos, due = 0, True
    while pos < end:
        if not (due and repair):
            start = data.find(preamble, pos)
            if start < 0:
                keep = 0 if final else _preamble_prefix(data, pos, preamble)
                skipped += end - keep - pos
                pos = end - keep
                break
            skipped += start - pos
            pos = start
        size = fmt.size(data[pos + fmt.length_index]) if end - pos >= fmt.header_size else 0
        if size and size - fmt.overhead > max_payload:
            length_errors += 1
        elif not size or end - pos < size:
            if not final:
                break
        else:
            candidate = bytes(data[pos : pos + size])
            if candidate.startswith(preamble):
                frame, crc_ok = _parse(candidate, fmt)
                if crc_ok:
                    frames.append(frame)
                    pos, due = pos + size, True
                    continue
                crc_failures += 1
            fixed = repair_single_bit(candidate, framing) if due and repair else None
            if fixed is not None:
                frames.append(_parse(fixed, fmt)[0])
                repaired += 1
                pos, due = pos + size, True
                continue
        due = False
        skipped += 1
        pos += 1
    return Scan(tuple(frames), pos, skipped, crc_failures, length_errors, repaired)


def _preamble_prefix(data: bytes | bytearray, pos: int, preamble: bytes) -> int:
    """Length of the longest tail of ``data[pos:]`` that begins the preamble."""
    end = len(data)
    for n in range(min(len(preamble) - 1, end - pos), 0, -1):
        if data[end - n : end] == preamble[:n]:
            return n
    return 0


def split_packet(
    data: bytes, framing: Framing | str = Framing.UMCI, *, repair: bool = False
) -> tuple[list[Frame], int]:
    """The frames of one modem packet (one transmission), and how many were repaired.

    A packet is frames back to back: one, or several when a ROV bursts image trunks
    (:func:`scan_frames` finds them, repairing a bad one where it is due).
    """
    scan = scan_frames(data, framing, repair=repair)
    return list(scan.frames), scan.repaired
