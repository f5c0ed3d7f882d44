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
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from pathlib import Path

import zenoh

from umci import keys

TERMINATOR = b"\r\n"
READY = b"+++S100 READY\r\n"
STATUS = b"+++S100 LINK OK\r\n"
#: How often the status notification is written.
NOTIFY_S = 2.0


class S100Emulator:
    """One emulated S100 on a pty, for one node on one link."""

    def __init__(self, session: zenoh.Session, swarm: str, node: str, link: str, pty: Path):
        self.pty = pty
        self.packets_out = 0
        self.packets_in = 0
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes as they are: no CR/LF translation, no echo
        device = os.ttyname(self._slave)
        if pty.is_symlink() or pty.exists():
            pty.unlink()
        pty.symlink_to(device)
        self._air = session.declare_publisher(keys.simnet_air(swarm, link, node))
        self._heard = session.declare_subscriber(
            keys.simnet_heard(swarm, link, node), self._on_heard
        )
        self._write_lock = threading.Lock()
        self._write(READY)

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            os.write(self._master, data)

    def _on_heard(self, sample: zenoh.Sample) -> None:
        self.packets_in += 1
        self._write(sample.payload.to_bytes() + TERMINATOR)

    def run(self, stop: threading.Event) -> None:
        """Carry what the host writes to the water until ``stop``."""
        pending = b""
        notify = time.monotonic() + NOTIFY_S
        try:
            while not stop.is_set():
                if time.monotonic() >= notify:
                    self._write(STATUS)
                    notify += NOTIFY_S
                ready, _, _ = select.select([self._master], [], [], 0.1)
                if not ready:
                    continue
                try:
                    pending += os.read(self._master, 4096)
                except OSError:
                    continue  # no host has the port open at the moment
                while TERMINATOR in pending:
                    # A frame holding CR LF goes as two packets; the far side writes
                    # each back with CR LF, so the host's byte stream is unchanged.
                    packet, pending = pending.split(TERMINATOR, 1)
                    self._air.put(packet)
                    self.packets_out += 1
        finally:
            self.close()

    def close(self) -> None:
        self._heard.undeclare()
        self._air.undeclare()
        if self.pty.is_symlink():
            self.pty.unlink()
        os.close(self._master)
        os.close(self._slave)


#: What an emulated S2CR puts on the water before the payload: its address, the
#: destination's, and the kind of packet (the modem's own physical header, in effect).
IM_NOACK, IM_ACK, BURST, IM_DELIVERED = range(4)
#: How long an emulated S2CR waits for the acknowledgement of an instant message.
ACK_TIMEOUT_S = 5.0


class S2crEmulator:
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
        session: zenoh.Session,
        swarm: str,
        node: str,
        link: str,
        pty: Path,
        *,
        address: int,
        bit_rate_bps: float,
    ):
        self.pty = pty
        self.address = address
        self.bit_rate_bps = bit_rate_bps
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        if pty.is_symlink() or pty.exists():
            pty.unlink()
        pty.symlink_to(os.ttyname(self._slave))
        self._air = session.declare_publisher(keys.simnet_air(swarm, link, node))
        self._heard = session.declare_subscriber(
            keys.simnet_heard(swarm, link, node), self._on_heard
        )
        self._lock = threading.Lock()
        self._busy_until = 0.0
        self._waiting_ack: dict[int, threading.Timer] = {}

    def _write(self, data: bytes) -> None:
        with self._lock:
            os.write(self._master, data)

    def _send(self, kind: int, dst: int, payload: bytes) -> None:
        self._air.put(bytes((self.address, dst, kind)) + payload)

    def _on_heard(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        if len(data) < 3:
            return
        src, dst, kind, payload = data[0], data[1], data[2], data[3:]
        if dst not in (self.address, 255):
            return
        if kind == IM_DELIVERED:
            timer = self._waiting_ack.pop(src, None)
            if timer is not None:
                timer.cancel()
                self._write(f"DELIVEREDIM,{src}\r\n".encode())
            return
        if kind == BURST:
            head = f"RECV,{len(payload)},{src},{dst},{self.bit_rate_bps:.0f},-60,100,0,0.0,"
        else:
            flag = "ack" if kind == IM_ACK else "noack"
            head = f"RECVIM,{len(payload)},{src},{dst},{flag},0,-60,100,0.0,"
        self._write(head.encode() + payload + b"\r\n")
        if kind == IM_ACK and dst == self.address:
            self._send(IM_DELIVERED, src, b"")

    def _command(self, line: bytes, payload: bytes | None) -> None:
        text = line.decode(errors="replace")
        if text.startswith(("AT*SENDIM,", "AT*SEND,")) and payload is not None:
            if time.monotonic() < self._busy_until:
                self._write(b"BUSY BACKOFF\r\n")
                return
            fields = text.split(",")
            dst = int(fields[2])
            kind = BURST
            if text.startswith("AT*SENDIM,"):
                kind = IM_ACK if fields[3] == "ack" and dst != 255 else IM_NOACK
            self._busy_until = time.monotonic() + (len(payload) + 3) * 8 / self.bit_rate_bps
            self._write(b"OK\r\n")
            self._send(kind, dst, payload)
            if kind == IM_ACK:
                timer = threading.Timer(ACK_TIMEOUT_S, self._failed, args=(dst,))
                timer.daemon = True
                self._waiting_ack[dst] = timer
                timer.start()
        elif text.startswith("AT!AL"):
            self.address = int(text[5:])
            self._write(b"OK\r\n")
        else:
            self._write(b"ERROR NOT SUPPORTED\r\n")

    def _failed(self, dst: int) -> None:
        if self._waiting_ack.pop(dst, None) is not None:
            self._write(f"FAILEDIM,{dst}\r\n".encode())

    def run(self, stop: threading.Event) -> None:
        """Answer the host's commands until ``stop``."""
        buf = b""
        try:
            while not stop.is_set():
                ready, _, _ = select.select([self._master], [], [], 0.1)
                if not ready:
                    continue
                try:
                    buf += os.read(self._master, 4096)
                except OSError:
                    continue
                buf = self._commands(buf)
        finally:
            self.close()

    def _commands(self, buf: bytes) -> bytes:
        """Carry out every whole command in ``buf``; what is left of it."""
        while True:
            if buf.startswith((b"AT*SENDIM,", b"AT*SEND,")):
                commas = 4 if buf.startswith(b"AT*SENDIM,") else 3
                parts = buf.split(b",", commas)
                if len(parts) <= commas:
                    return buf
                head = b",".join(parts[:commas]) + b","
                length = int(parts[1])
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

    def close(self) -> None:
        for timer in self._waiting_ack.values():
            timer.cancel()
        self._heard.undeclare()
        self._air.undeclare()
        if self.pty.is_symlink():
            self.pty.unlink()
        os.close(self._master)
        os.close(self._slave)
