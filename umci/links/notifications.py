"""Modem notifications mixed into a serial byte stream, taken out of it.

Serial modems (the S100's firmware, the S2CR in data mode) write status lines into
the same stream as the data they receive: an escape header (``+++``), text, CR LF,
at most about 200 bytes (reference: the original's ``WFSStream``). The filter
passes data through and hands the lines over separately. A header split across two
reads is held back until the next one decides; a "notification" longer than the
limit was data after all (binary payloads can contain ``+++``) and is released as
such.
"""

from __future__ import annotations

ESCAPE = b"+++"
TERMINATOR = b"\r\n"
MAX_NOTIFICATION = 200


class NotificationFilter:
    """Splits a serial stream into data bytes and notification lines."""

    def __init__(
        self,
        escape: bytes = ESCAPE,
        terminator: bytes = TERMINATOR,
        max_length: int = MAX_NOTIFICATION,
    ):
        self.escape = escape
        self.terminator = terminator
        self.max_length = max_length
        self._held = b""

    def feed(self, chunk: bytes) -> tuple[bytes, list[bytes]]:
        """Data bytes and complete notifications (without header or terminator) in order
        of arrival; anything undecided is kept for the next call."""
        buf = self._held + chunk
        data = bytearray()
        notes: list[bytes] = []
        pos = 0
        while pos < len(buf):
            start = buf.find(self.escape, pos)
            if start < 0:
                keep = self._partial_escape(buf, pos)
                data += buf[pos : len(buf) - keep]
                pos = len(buf) - keep
                break
            data += buf[pos:start]
            # Look for the terminator only as far as a notification may reach: a long
            # run of escape bytes in the data must not cost a scan to the end each.
            window = start + self.max_length + len(self.terminator)
            end = buf.find(self.terminator, start + len(self.escape), window)
            if end < 0:
                if len(buf) - start > self.max_length:
                    data += buf[start : start + 1]  # too long to be one: it was data
                    pos = start + 1
                    continue
                pos = start  # wait for the rest of the line
                break
            notes.append(buf[start + len(self.escape) : end])
            pos = end + len(self.terminator)
        self._held = buf[pos:]
        return bytes(data), notes

    def flush(self) -> bytes:
        """The stream went quiet: whatever is held is data."""
        held, self._held = self._held, b""
        return held

    def _partial_escape(self, buf: bytes, pos: int) -> int:
        """Length of the longest tail of ``buf[pos:]`` that begins the escape header."""
        for n in range(min(len(self.escape) - 1, len(buf) - pos), 0, -1):
            if buf.endswith(self.escape[:n]):
                return n
        return 0
