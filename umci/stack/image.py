"""Image objects and their trunks.

An image object is the encoded image followed by its CRC-16/XMODEM (big endian), so
the operator can tell a whole, uncorrupted image from a mix of two images. The ROV
sends it in trunks of a fixed length (the last one shorter); the 6-bit trunk index
allows 64 trunks. :class:`Reassembly` collects trunks in any order with a real
64-bit bitmap (the original used 32-bit shifts and broke above 31 trunks) and hands
out the longest contiguous prefix, since a prefix of a progressive (DEBT) image
decodes to a coarser image.
"""

from __future__ import annotations

from umci.errors import DecodeError, EncodeError
from umci.stack.crc import CRC_SIZE, crc16_bytes, crc16_ok
from umci.stack.rov_pdu import MAX_TRUNK

MAX_TRUNKS = 64


def make_image_object(image: bytes) -> bytes:
    """``image`` followed by its CRC, as the ROV sends it."""
    return bytes(image) + crc16_bytes(image)


def image_from_object(obj: bytes) -> bytes:
    """The image inside a whole object; DecodeError when the CRC does not match."""
    if not crc16_ok(obj):
        raise DecodeError("image CRC does not match", field="image", offset=max(len(obj) - 2, 0))
    return bytes(obj[:-CRC_SIZE])


def check_trunk_length(trunk_len: int) -> int:
    """Return ``trunk_len`` if a trunk of that size fits a frame; EncodeError otherwise."""
    if isinstance(trunk_len, bool) or not isinstance(trunk_len, int):
        raise EncodeError(f"{trunk_len!r} is not an integer", field="trunk_len")
    if not 1 <= trunk_len <= MAX_TRUNK:
        raise EncodeError(f"{trunk_len} is not in 1..{MAX_TRUNK}", field="trunk_len")
    return trunk_len


def trunk_count(object_size: int, trunk_len: int) -> int:
    """How many trunks an object of ``object_size`` bytes takes."""
    return -(-object_size // check_trunk_length(trunk_len))


def split_trunks(obj: bytes, trunk_len: int) -> list[bytes]:
    """Cut an image object into trunks; EncodeError if it needs more than 64."""
    count = trunk_count(len(obj), trunk_len)
    if count > MAX_TRUNKS:
        raise EncodeError(
            f"{len(obj)} bytes in {trunk_len}-byte trunks is {count} trunks, more than "
            f"{MAX_TRUNKS} (at most {MAX_TRUNKS * trunk_len - CRC_SIZE} image bytes)",
            field="image",
        )
    if count == 0:
        raise EncodeError("an image object holds at least its CRC", field="image")
    return [bytes(obj[k * trunk_len : (k + 1) * trunk_len]) for k in range(count)]


class Reassembly:
    """The trunks of one image object received so far."""

    def __init__(self, trunk_len: int):
        self.trunk_len = check_trunk_length(trunk_len)
        self.bitmap = 0
        self._trunks: dict[int, bytes] = {}
        self._last: int | None = None

    @property
    def count(self) -> int:
        """Trunks received."""
        return len(self._trunks)

    @property
    def last_index(self) -> int | None:
        """Index of the last trunk, once a trunk flagged last has arrived."""
        return self._last

    @property
    def lowest_missing(self) -> int:
        """The lowest trunk index not received yet (the operator's RIT)."""
        return (~self.bitmap & (self.bitmap + 1)).bit_length() - 1

    @property
    def complete(self) -> bool:
        """All trunks up to and including the last have arrived."""
        return self._last is not None and self.bitmap == (1 << (self._last + 1)) - 1

    def add(self, index: int, data: bytes, *, last: bool) -> bool:
        """Store trunk ``index``; True if it was new. DecodeError if it contradicts the others.

        Every trunk but the last is exactly ``trunk_len`` bytes; the last is 1..trunk_len
        bytes and no trunk lies beyond it.
        """
        if not 0 <= index < MAX_TRUNKS:
            raise DecodeError(f"trunk index {index} is not in 0..63", field="itsn")
        size = len(data)
        if last:
            if not 1 <= size <= self.trunk_len:
                raise DecodeError(
                    f"last trunk of {size} bytes is not 1..{self.trunk_len}", field="trunk"
                )
            if self._last is not None and self._last != index:
                raise DecodeError(
                    f"trunk {index} flagged last, but trunk {self._last} was", field="lt"
                )
            if self.bitmap >> (index + 1):
                raise DecodeError(f"trunk {index} flagged last, but later ones arrived", field="lt")
        else:
            if size != self.trunk_len:
                raise DecodeError(
                    f"trunk {index} has {size} bytes, not {self.trunk_len}", field="trunk"
                )
            if self._last is not None and index >= self._last:
                raise DecodeError(
                    f"trunk {index} is not flagged last, but trunk {self._last} was", field="lt"
                )
        if self.bitmap >> index & 1:
            return False
        self.bitmap |= 1 << index
        self._trunks[index] = bytes(data)
        if last:
            self._last = index
        return True

    def prefix(self) -> bytes:
        """The longest run of object bytes from the start whose trunks have all arrived.

        Once the object is complete the CRC is left out, so the result is image bytes.
        """
        out = b"".join(self._trunks[k] for k in range(self.lowest_missing))
        return out[:-CRC_SIZE] if self.complete else out

    def image(self) -> bytes:
        """The whole image, CRC checked; DecodeError if incomplete or corrupted."""
        if not self.complete:
            raise DecodeError(
                f"{self.count} trunks of an incomplete image (first missing {self.lowest_missing})",
                field="image",
            )
        return image_from_object(b"".join(self._trunks[k] for k in range(self.count)))
