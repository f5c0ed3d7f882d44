"""``umci modem-emu s100``: a pseudo-terminal that behaves like an S100 on its serial side.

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
