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
payload by its declared length wherever the reads fall.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The largest instant message; longer payloads go as burst data.
IM_MAX = 64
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
    """Splits the modem's output into :class:`Line` and :class:`Received` items."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, chunk: bytes) -> list[Line | Received]:
        self._buf += chunk
        items: list[Line | Received] = []
        while True:
            item = self._next()
            if item is None:
                return items
            items.append(item)

    def _next(self) -> Line | Received | None:
        buf = self._buf
        head = bytes(buf[:8])
        if head.startswith((b"RECVIM,", b"RECV,")):
            return self._received()
        end = buf.find(b"\n")
        if end < 0:
            return None
        text = bytes(buf[:end]).rstrip(b"\r").decode(errors="replace")
        del buf[: end + 1]
        return Line(text) if text else self._next()

    def _received(self) -> Received | Line | None:
        buf = self._buf
        commas, pos = [], -1
        for _ in range(RECV_FIELDS + 1):
            pos = buf.find(b",", pos + 1)
            if pos < 0:
                newline = buf.find(b"\n")
                if newline >= 0:  # a RECV line too short to carry data: show it as it is
                    text = bytes(buf[:newline]).rstrip(b"\r").decode(errors="replace")
                    del buf[: newline + 1]
                    return Line(text)
                return None
            commas.append(pos)
        fields = bytes(buf[: commas[-1]]).decode(errors="replace").split(",")
        kind, values = fields[0], fields[1:]
        try:
            length, src, dst = int(values[0]), int(values[1]), int(values[2])
        except ValueError:
            newline = buf.find(b"\n")
            if newline < 0:
                return None
            text = bytes(buf[:newline]).rstrip(b"\r").decode(errors="replace")
            del buf[: newline + 1]
            return Line(text)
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
