"""``umci modem-emu s100|s2cr``: pseudo-terminals that behave like modems on their serial side.

The emulator opens a pty and links ``--pty PATH`` to its device, so the real
``umci link s100`` plugin opens it as it would ``/dev/ttyUSB0``. What the plugin
writes is cut into packets at the modem's terminator (CR LF) and put on the
simulated water (``simnet/<link>/<node>/air``); what the channel service delivers is
written back with the terminator, as the modem hands a received packet to its host.
It also writes notification lines (``+++…`` CR LF) into the stream, one when it
starts and then every few seconds (a host that opens the port flushes what came
before), so the plugin's filter has something to take out: the HIL swap of the
paper, with a simulated water path behind a real serial driver.

Like a modem, an emulator drops what it cannot take rather than wait or grow: a
``heard`` sample or a packet from the host larger than the modem's largest
transmission, a command it cannot parse (``ERROR``), bytes the host does not read
(the pty's buffer full: a UART overrun). Each is counted in ``dropped`` and logged
once per kind every few seconds.
"""

from __future__ import annotations

import abc
import logging
import os
import select
import threading
import time
import tty
from pathlib import Path

import zenoh

from umci.links.attachment import Attachment
from umci.runtime.untrusted import DEVICE_HEADER_BYTES, Refusals
from umci.stack.topology import LinkModel, airtime_s

log = logging.getLogger(__name__)

TERMINATOR = b"\r\n"
READY = b"+++S100 READY\r\n"
STATUS = b"+++S100 LINK OK\r\n"
#: How often the status notification is written.
NOTIFY_S = 2.0


class PtyModem(abc.ABC):
    """A modem's serial side on a pty, its radio side on the simulated water.

    Opens a pty in raw mode (bytes as they are: no CR/LF translation, no echo), links
    the given path to it so a plugin opens it as it would a device, and feeds what
    the host writes to :meth:`from_host`; what reaches the modem through the water
    arrives at :meth:`heard`. Closing it removes the link, as unplugging a modem
    removes its device.
    """

    def __init__(self, at: Attachment, pty: Path, max_bytes: int):
        """``at``: the node and link whose water the modem is on; ``max_bytes``: the
        largest transmission the modem takes."""
        self.pty = pty
        self.max_bytes = max_bytes
        self.dropped = Refusals(log)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        # Writes to a host that does not read must not block the emulator (it would
        # stop answering anything): what does not fit in the pty is lost, as bytes are
        # on a UART nobody reads.
        os.set_blocking(self._master, False)
        if pty.is_symlink() or pty.exists():
            pty.unlink()
        pty.symlink_to(os.ttyname(self._slave))
        self._air = at.air()
        self._heard = at.heard(self._on_heard)
        self._lock = threading.Lock()

    def _on_heard(self, sample: zenoh.Sample) -> None:
        if len(sample.payload) > self.max_bytes + DEVICE_HEADER_BYTES:
            self.dropped.refuse("heard_too_large", f"a {len(sample.payload)}-byte reception")
            return
        self.heard(sample.payload.to_bytes())

    @abc.abstractmethod
    def from_host(self, data: bytes) -> None:
        """Bytes the host wrote to the port."""

    @abc.abstractmethod
    def heard(self, data: bytes) -> None:
        """A transmission that reached this modem through the water."""

    @abc.abstractmethod
    def tick(self) -> None:
        """Called about ten times a second, for what the modem does on its own."""

    def write(self, data: bytes) -> None:
        """Bytes to the host, whole (a notification never lands inside a packet)."""
        with self._lock:
            try:
                written = os.write(self._master, data)
            except BlockingIOError:
                written = 0
        if written < len(data):
            self.dropped.refuse(
                "host_overrun", f"{len(data) - written} bytes the host did not read"
            )

    def run(self, stop: threading.Event) -> None:
        """Serve the host until ``stop``, then close."""
        try:
            while not stop.is_set():
                self.tick()
                ready, _, _ = select.select([self._master], [], [], 0.1)
                if not ready:
                    continue
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    continue  # no host has the port open at the moment
                self.from_host(data)
        finally:
            self.close()

    def close(self) -> None:
        self._heard.undeclare()
        self._air.undeclare()
        if self.pty.is_symlink():
            self.pty.unlink()
        os.close(self._master)
        os.close(self._slave)


class S100Emulator(PtyModem):
    """One emulated S100 on a pty, for one node on one link."""

    def __init__(self, at: Attachment, pty: Path, max_bytes: int):
        super().__init__(at, pty, max_bytes)
        self.packets_out = 0
        self.packets_in = 0
        self._pending = b""
        self._notify = time.monotonic() + NOTIFY_S
        self.write(READY)

    def heard(self, data: bytes) -> None:
        self.packets_in += 1
        self.write(data + TERMINATOR)

    def tick(self) -> None:
        if time.monotonic() >= self._notify:
            self.write(STATUS)
            self._notify += NOTIFY_S

    def from_host(self, data: bytes) -> None:
        """Carry each packet the host ends with the terminator to the water."""
        self._pending += data
        while TERMINATOR in self._pending:
            # A frame holding CR LF goes as two packets; the far side writes each back
            # with CR LF, so the host's byte stream is unchanged.
            packet, self._pending = self._pending.split(TERMINATOR, 1)
            self._air.put(packet)
            self.packets_out += 1
        if len(self._pending) > self.max_bytes + len(TERMINATOR):
            # More than the TX FIFO holds and still no terminator: the modem would send
            # it as it is; nothing the plugin writes looks like that, so drop it.
            self.dropped.refuse("host_too_large", f"{len(self._pending)} bytes without CR LF")
            self._pending = b""


#: What an emulated S2CR puts on the water before the payload: its address, the
#: destination's, and the kind of packet (the modem's own physical header, in effect).
AIR_HEADER_BYTES = 3
#: The kinds of packet.
IM_NOACK, IM_ACK, BURST, IM_DELIVERED = range(4)
#: The longest command before its payload (``AT*SENDIM,<len>,<dst>,noack,``), with room.
COMMAND_HEAD_BYTES = 64
#: How long an emulated S2CR waits for the acknowledgement of an instant message.
ACK_TIMEOUT_S = 5.0


class S2crEmulator(PtyModem):
    """One emulated EvoLogics S2CR on a pty (AT command mode), for one node on one link.

    It answers ``AT*SENDIM`` and ``AT*SEND`` with ``OK`` and puts the message on the
    water with a small header (source, destination, kind); writes ``RECVIM`` or
    ``RECV`` lines for what reaches it addressed to it (or to 255); acknowledges
    instant messages that asked for it over the water, and reports ``DELIVEREDIM`` or,
    after a timeout, ``FAILEDIM``; answers ``AT!AL<n>`` (its address) with ``OK``, and
    anything else with ``ERROR NOT SUPPORTED``. While it is still sending, a new
    message gets ``BUSY BACKOFF``.
    """

    def __init__(
        self,
        at: Attachment,
        pty: Path,
        max_bytes: int,
        *,
        address: int,
        model: LinkModel,
    ):
        """``model``: the modem's, whose bit rate keeps it busy while it sends."""
        super().__init__(at, pty, max_bytes)
        self.address = address
        self.model = model
        self._busy_until = 0.0
        # The modems whose acknowledgement is awaited, and until when.
        self._waiting_ack: dict[int, float] = {}
        self._buf = b""

    def _send(self, kind: int, dst: int, payload: bytes) -> None:
        self._air.put(bytes((self.address, dst, kind)) + payload)

    def heard(self, data: bytes) -> None:
        if len(data) < 3:
            return
        src, dst, kind, payload = data[0], data[1], data[2], data[3:]
        if dst not in (self.address, 255):
            return
        if kind == IM_DELIVERED:
            if self._waiting_ack.pop(src, None) is not None:
                self.write(f"DELIVEREDIM,{src}\r\n".encode())
            return
        if kind == BURST:
            rate = f"{self.model.bit_rate_bps:.0f}"
            head = f"RECV,{len(payload)},{src},{dst},{rate},-60,100,0,0.0,"
        else:
            flag = "ack" if kind == IM_ACK else "noack"
            head = f"RECVIM,{len(payload)},{src},{dst},{flag},0,-60,100,0.0,"
        self.write(head.encode() + payload + b"\r\n")
        if kind == IM_ACK and dst == self.address:
            self._send(IM_DELIVERED, src, b"")

    def _command(self, line: bytes, payload: bytes | None) -> None:
        try:
            self._carry_out(line.decode(errors="replace"), payload)
        except (ValueError, IndexError):  # a field that is not a number, or is missing
            self.dropped.refuse("bad_command", f"{line[:40]!r}")
            self.write(b"ERROR WRONG FORMAT\r\n")

    def _carry_out(self, text: str, payload: bytes | None) -> None:
        if text.startswith(("AT*SENDIM,", "AT*SEND,")) and payload is not None:
            if time.monotonic() < self._busy_until:
                self.write(b"BUSY BACKOFF\r\n")
                return
            fields = text.split(",")
            dst = int(fields[2])
            kind = BURST
            if text.startswith("AT*SENDIM,"):
                kind = IM_ACK if fields[3] == "ack" and dst != 255 else IM_NOACK
            airtime = airtime_s(self.model, AIR_HEADER_BYTES + len(payload))
            self._busy_until = time.monotonic() + airtime
            self.write(b"OK\r\n")
            self._send(kind, dst, payload)
            if kind == IM_ACK:
                self._waiting_ack[dst] = time.monotonic() + ACK_TIMEOUT_S
        elif text.startswith("AT!AL"):
            self.address = int(text[5:])
            self.write(b"OK\r\n")
        else:
            self.write(b"ERROR NOT SUPPORTED\r\n")

    def tick(self) -> None:
        """Report the instant messages whose acknowledgement did not come in time."""
        now = time.monotonic()
        for dst, deadline in list(self._waiting_ack.items()):
            if now >= deadline and self._waiting_ack.pop(dst, None) is not None:
                self.write(f"FAILEDIM,{dst}\r\n".encode())

    def from_host(self, data: bytes) -> None:
        self._buf = self._commands(self._buf + data)
        if len(self._buf) > self.max_bytes + COMMAND_HEAD_BYTES:  # no command is that long
            self.dropped.refuse("bad_command", f"{len(self._buf)} bytes and no whole command")
            self._buf = b""

    def _commands(self, buf: bytes) -> bytes:
        """Carry out every whole command in ``buf``; what is left of it."""
        while True:
            if buf.startswith((b"AT*SENDIM,", b"AT*SEND,")):
                commas = 4 if buf.startswith(b"AT*SENDIM,") else 3
                parts = buf.split(b",", commas)
                if len(parts) <= commas:
                    return buf
                head = b",".join(parts[:commas]) + b","
                length = int(parts[1]) if parts[1].isdigit() else -1
                if not 0 < length <= self.max_bytes:  # no payload can follow: skip the line
                    self.dropped.refuse("bad_command", f"{head[:40]!r}")
                    self.write(b"ERROR WRONG FORMAT\r\n")
                    end = buf.find(b"\r")
                    buf = buf[end + 1 :] if end >= 0 else b""
                    continue
                body = buf[len(head) :]
                if len(body) < length:
                    return buf
                self._command(head, body[:length])
                buf = body[length:].lstrip(b"\r\n")
                continue
            end = buf.find(b"\r")
            if end < 0:
                return buf
            line, buf = buf[:end], buf[end + 1 :].lstrip(b"\n")
            if line:
                self._command(line, None)
