"""Finding frames in a byte stream (a serial port, a modem's data mode).

A serial line gives bytes in chunks of any size, with noise, half frames after a
reconnection, modem chatter and payload bytes that happen to equal the preamble.
:class:`Deframer` keeps what it has not decided on yet and, for every preamble
(``0x55``; three of them in the ``waframe`` framing), reads the length, waits for the
whole frame and checks the CRC. A frame that fails is a false start: scanning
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

from umci.stack.crc import crc16_ok
from umci.stack.frame import MAX_PAYLOAD, Frame, Framing, frame_format, inspect_frame


@dataclass
class DeframerStats:
    """What the deframer has seen so far."""

    frames: int = 0
    #: bytes that were not part of any good frame (noise, false preambles)
    bytes_skipped: int = 0
    #: candidates (a preamble and a plausible length) whose CRC did not match
    crc_failures: int = 0
    #: candidates whose length byte exceeded the largest payload allowed
    length_errors: int = 0


class Deframer:
    """Turns a byte stream into frames of one framing."""

    def __init__(self, framing: Framing | str = Framing.UMCI, *, max_payload: int = MAX_PAYLOAD):
        if not 0 <= max_payload <= MAX_PAYLOAD:
            raise ValueError(f"max_payload {max_payload} is not in 0..{MAX_PAYLOAD}")
        self.framing = Framing(framing)
        self.max_payload = max_payload
        self.stats = DeframerStats()
        self._fmt = frame_format(self.framing)
        self._buf = bytearray()

    @property
    def pending(self) -> int:
        """Bytes held, waiting for more to decide on them."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        """Add bytes from the stream; return the frames they complete, in order."""
        self._buf += chunk
        return self._scan(flush=False)

    def idle(self) -> list[Frame]:
        """The stream went quiet: drop unfinished candidates, return frames found behind them."""
        return self._scan(flush=True)

    def _scan(self, *, flush: bool) -> list[Frame]:
        buf, fmt, stats = self._buf, self._fmt, self.stats
        frames: list[Frame] = []
        pos, end = 0, len(buf)
        while pos < end:
            start = buf.find(fmt.preamble, pos)
            if start < 0:
                # Keep a tail that may be the start of a multi-byte preamble.
                keep = 0 if flush else self._preamble_prefix(buf, pos, end)
                stats.bytes_skipped += end - keep - pos
                pos = end - keep
                break
            stats.bytes_skipped += start - pos
            pos = start
            if end - pos < fmt.header_size:
                if not flush:
                    break
                stats.bytes_skipped += 1
                pos += 1
                continue
            length = buf[pos + fmt.length_index]
            if length > self.max_payload:
                stats.length_errors += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            size = fmt.size(length)
            if end - pos < size:
                if not flush:
                    break
                stats.bytes_skipped += 1
                pos += 1
                continue
            if not crc16_ok(memoryview(buf)[pos + fmt.crc_from : pos + size]):
                stats.crc_failures += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            frames.append(inspect_frame(bytes(buf[pos : pos + size]), self.framing)[0])
            stats.frames += 1
            pos += size
        del buf[:pos]
        return frames

    def _preamble_prefix(self, buf: bytearray, pos: int, end: int) -> int:
        """Length of the longest tail of ``buf[pos:end]`` that begins the preamble."""
        preamble = self._fmt.preamble
        for n in range(min(len(preamble) - 1, end - pos), 0, -1):
            if buf[end - n : end] == preamble[:n]:
                return n
        return 0
