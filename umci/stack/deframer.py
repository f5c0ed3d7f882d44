"""Finding frames in a byte stream (a serial port, a modem's data mode).

A serial line gives bytes in chunks of any size, with noise, half frames after a
reconnection, modem chatter and payload bytes that happen to equal the preamble.
:class:`Deframer` keeps what it has not decided on yet and scans it with the
scanner of modem packets (:func:`umci.stack.frame.scan_frames`): for every preamble
(``0x55``; three of them in the ``waframe`` framing) it reads the length, waits for
the whole frame and checks the CRC. A frame that fails is a false start: scanning
resumes one byte after its preamble, so a good frame hidden inside the bytes of a
false one (after garbage, a corrupted length byte or a stray ``0x55``) is still found.

A corrupted length can make the deframer wait for bytes that belong to the next
frames; they are not lost, only held until enough bytes arrive to reject the false
start. When the line goes quiet for longer than a frame takes to arrive, the link
plugin calls :meth:`Deframer.idle`, which gives up on the unfinished candidate and
releases what it was holding (as Modbus RTU uses a silence to end a frame).
"""

from __future__ import annotations

from dataclasses import dataclass

from umci.stack.frame import MAX_PAYLOAD, Frame, Framing, scan_frames


@dataclass
class DeframerStats:
    """What the deframer has seen so far: the sums of its scans' counts (``Scan``)."""

    frames: int = 0
    bytes_skipped: int = 0
    crc_failures: int = 0
    length_errors: int = 0


class Deframer:
    """Turns a byte stream into frames of one framing (with :func:`scan_frames`)."""

    def __init__(self, framing: Framing | str = Framing.UMCI, *, max_payload: int = MAX_PAYLOAD):
        if not 0 <= max_payload <= MAX_PAYLOAD:
            raise ValueError(f"max_payload {max_payload} is not in 0..{MAX_PAYLOAD}")
        self.framing = Framing(framing)
        self.max_payload = max_payload
        self.stats = DeframerStats()
        self._buf = bytearray()

    @property
    def pending(self) -> int:
        """Bytes held, waiting for more to decide on them."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        """Add bytes from the stream; return the frames they complete, in order."""
        self._buf += chunk
        return self._scan(final=False)

    def idle(self) -> list[Frame]:
        """The stream went quiet: drop unfinished candidates, return frames found behind them."""
        return self._scan(final=True)

    def _scan(self, *, final: bool) -> list[Frame]:
        scan = scan_frames(self._buf, self.framing, final=final, max_payload=self.max_payload)
        stats = self.stats
        stats.frames += len(scan.frames)
        stats.bytes_skipped += scan.bytes_skipped
        stats.crc_failures += scan.crc_failures
        stats.length_errors += scan.length_errors
        del self._buf[: scan.consumed]
        return list(scan.frames)
