"""The EvoLogics S2C (S2CR) AT interface in command mode: commands out, lines in.

What the plugin and the emulator share (reference: middleware anchors §8.1):

* commands end with CR; an instant message is ``AT*SENDIM,<len>,<dst>,<ack|noack>,``
  then exactly ``len`` bytes (at most 64), a burst ``AT*SEND,<len>,<dst>,`` then the
  bytes; the modem answers ``OK``, ``BUSY <reason>`` or ``ERROR <reason>``;
* the modem's lines end with CR LF: ``DELIVEREDIM,<dst>`` / ``FAILEDIM,<dst>`` and
  the like, and received data as ``RECVIM,<len>,<src>,<dst>,<ack>,<duration>,
  <rssi>,<integrity>,<velocity>,`` or ``RECV,<len>,<src>,<dst>,<bitrate>,<rssi>,
  <integrity>,<propagation>,<velocity>,`` followed by exactly ``len`` bytes that may
  hold CR or LF, then CR LF.

:class:`LineParser` cuts a byte stream into lines and received payloads, reading a
payload by its declared length wherever the reads fall. What it holds is bounded
(:data:`LINE_MAX`, :data:`BURST_MAX`): a declared length that is not a plain decimal
within its kind's limit, or a line that never ends, is shown as a :class:`Line`.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The largest instant message; longer payloads go as burst data.
IM_MAX = 64
#: The largest burst the parser reads: the modem's TX FIFO (2048 bytes in the S2CR
#: models), so no transmission is longer. A larger declared length is a garbled line.
BURST_MAX = 2048
#: A line with no LF after this many bytes is cut and shown as it is: the modem's
#: own lines are short, and line noise must not make the parser hold bytes forever.
LINE_MAX = 512
#: Fields after ``RECVIM``/``RECV`` and before the payload.
RECV_FIELDS = 8
BROADCAST = 255


def send_im(payload: bytes, dst: int, *, ack: bool = True) -> bytes:
    """The command that sends ``payload`` as an instant message to modem ``dst``."""
    if len(payload) > IM_MAX:
        raise ValueError(f"an instant message holds at most {IM_MAX} bytes, not {len(payload)}")
    flag = "ack" if ack and dst != BROADCAST else "noack"
    return f"AT*SENDIM,{len(payload)},{dst},{flag},".encode() + payload + b"\r"


def send_burst(payload: bytes, dst: int) -> bytes:
    """The command that sends ``payload`` as burst data to modem ``dst``."""
    return f"AT*SEND,{len(payload)},{dst},".encode() + payload + b"\r"


@dataclass(frozen=True)
class Received:
    """Data the modem received: instant message (``RECVIM``) or burst (``RECV``)."""

    kind: str
    src: int
    dst: int
    payload: bytes
    fields: tuple[str, ...]


@dataclass(frozen=True)
class Line:
    """Any other line from the modem (a reply or a notification), without CR LF."""

    text: str


class LineParser:
    """Splits the modem's output into :class:`Line` and :class:`Received` items.

    Every decision depends only on the bytes at the start of the buffer (a line's
    first :data:`LINE_MAX` + 1, a payload's declared length), never on where the
    reads fell, so the items are the same whatever the chunks.
    """

    def __init__(self) -> None:
        self._buf = bytearray()

    @property
    def pending(self) -> int:
        """Bytes held, waiting for more to decide on them."""
        return len(self._buf)

    def feed(self, chunk: bytes) -> list[Line | Received]:
        self._buf += chunk
        items: list[Line | Received] = []
        while True:
            item = self._next()
            if item is None:
                return items
            if not (isinstance(item, Line) and not item.text):  # blank lines are skipped
                items.append(item)

    def _next(self) -> Line | Received | None:
        """The next item at the start of the buffer (a blank Line for an empty one)."""
        if bytes(self._buf[:8]).startswith((b"RECVIM,", b"RECV,")):
            return self._received()
        return self._line()

    def _line(self) -> Line | None:
        """The line at the start of the buffer, cut at LINE_MAX bytes if it has no LF."""
        buf = self._buf
        end = buf.find(b"\n", 0, LINE_MAX + 1)
        if end < 0:
            if len(buf) <= LINE_MAX:
                return None
            text = bytes(buf[:LINE_MAX]).decode(errors="replace")
            del buf[:LINE_MAX]
            return Line(text)
        text = bytes(buf[:end]).rstrip(b"\r").decode(errors="replace")
        del buf[: end + 1]
        return Line(text)

    def _received(self) -> Received | Line | None:
        buf = self._buf
        # The header is one line: its commas come before any LF.
        newline = buf.find(b"\n", 0, LINE_MAX + 1)
        stop = newline if newline >= 0 else LINE_MAX
        commas, pos = [], -1
        for _ in range(RECV_FIELDS + 1):
            pos = buf.find(b",", pos + 1, stop)
            if pos < 0:  # too short a line to carry data: show it as it is
                return self._line() if newline >= 0 or len(buf) > LINE_MAX else None
            commas.append(pos)
        fields = bytes(buf[: commas[-1]]).decode(errors="replace").split(",")
        kind, values = fields[0], fields[1:]
        length, src, dst = (_decimal(v) for v in values[:3])
        limit = IM_MAX if kind == "RECVIM" else BURST_MAX
        if length is None or src is None or dst is None or length > limit:
            return self._line() if newline >= 0 or len(buf) > LINE_MAX else None
        start = commas[-1] + 1
        if len(buf) < start + length:
            return None
        payload = bytes(buf[start : start + length])
        rest = start + length
        if bytes(buf[rest : rest + 2]) == b"\r\n":
            rest += 2
        elif len(buf) < rest + 2:
            return None  # the terminator has not arrived yet
        del buf[:rest]
        return Received(kind, src, dst, payload, tuple(values[3:]))


def _decimal(text: str) -> int | None:
    """A plain ASCII decimal of at most 5 digits, else None.

    ``int()`` would also take ``" 7"``, ``"1_0"``, ``"-5"`` and other scripts' digits,
    none of which the modem writes: a field like that means a garbled line.
    """
    if not (0 < len(text) <= 5 and text.isascii() and text.isdigit()):
        return None
    return int(text)
