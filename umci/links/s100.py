"""``umci link s100``: a WFS Seatooth S100 RF modem on a serial port, as a node's GPLI.

The S100, as the original system drove it, is a transparent serial pipe (reference,
middleware anchors §8.2): bytes written go on the air, a packet ends with CR LF,
writes are chunked (40 bytes) and paced at the air rate so the modem's buffer is
not overrun, and the modem writes notification lines (``+++…`` CR LF) into the data
it hands back. So the plugin writes each frame of the node's ``tx`` with the
terminator, paced; reads the port through a notification filter and the stream
deframer; and publishes each frame found on ``rx``. If the port fails (cable
pulled, device gone) it says so on ``state`` and reopens it with a growing delay;
frames the node sends meanwhile are dropped and counted, not queued for later.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter
from typing import Any

import serial
import zenoh

from umci import keys
from umci.links.notifications import NotificationFilter
from umci.runtime import messages
from umci.stack.deframer import Deframer
from umci.stack.frame import encode_frame

log = logging.getLogger(__name__)

TERMINATOR = b"\r\n"
CHUNK_BYTES = 40
#: How long the line may stay quiet before a half-read candidate frame is given up.
IDLE_S = 0.5
#: Reopening a lost port: after 0.2 s, then doubling up to this.
MAX_RETRY_S = 5.0
STATE_INTERVAL_S = 1.0
#: Frames the node may have waiting for the modem before the oldest are dropped.
OUTBOX = 16


class S100Link:
    """One S100 on one serial port, between the port and a node's GPLI keys."""

    def __init__(
        self,
        session: zenoh.Session,
        swarm: str,
        node: str,
        link: str,
        port: str,
        *,
        baud: int = 9600,
        air_bps: float = 1900.0,
        rtscts: bool = False,
    ):
        self.port_name, self.baud, self.air_bps, self.rtscts = port, baud, air_bps, rtscts
        self.link = link
        self.counts: Counter[str] = Counter()
        self.state = "opening"
        self.last_notification = ""
        self._port: serial.Serial | None = None
        self._outbox: queue.Queue[bytes] = queue.Queue(OUTBOX)
        self._lock = threading.Lock()
        self._rx = session.declare_publisher(keys.gpli_rx(swarm, node, link))
        self._state_pub = session.declare_publisher(
            keys.gpli_state(swarm, node, link), encoding=zenoh.Encoding(messages.MSGPACK)
        )
        self._tx = session.declare_subscriber(keys.gpli_tx(swarm, node, link), self._on_tx)

    # --- the node's frames ---------------------------------------------------------------

    def _on_tx(self, sample: zenoh.Sample) -> None:
        if self.state != "up":
            self._count("tx_dropped")
            return
        try:
            self._outbox.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            self._count("tx_overflow")

    def _count(self, what: str, n: int = 1) -> None:
        with self._lock:
            self.counts[what] += n

    # --- the port ------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Own the port until ``stop``: open, read, write, and reopen when it fails."""
        publisher = threading.Thread(target=self._publish_state, args=(stop,), daemon=True)
        publisher.start()
        retry = 0.2
        while not stop.is_set():
            try:
                self._port = serial.serial_for_url(
                    self.port_name, baudrate=self.baud, timeout=0.05, rtscts=self.rtscts
                )
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                stop.wait(retry)
                retry = min(retry * 2, MAX_RETRY_S)
                continue
            retry = 0.2
            self._set_state("up")
            try:
                self._serve(self._port, stop)
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                self._count("device_lost")
            finally:
                self._port.close()
                self._port = None
        self._tx.undeclare()

    def _serve(self, port: serial.Serial, stop: threading.Event) -> None:
        filt, deframer = NotificationFilter(), Deframer()
        quiet_since = time.monotonic()
        while not stop.is_set():
            self._write_pending(port)
            chunk = port.read(max(1, port.in_waiting))
            if not chunk:
                if time.monotonic() - quiet_since > IDLE_S:
                    self._frames(deframer.feed(filt.flush()) + deframer.idle())
                    quiet_since = time.monotonic()
                continue
            quiet_since = time.monotonic()
            data, notes = filt.feed(chunk)
            for note in notes:
                self.last_notification = note.decode(errors="replace")
                self._count("notifications")
                log.debug("%s: modem says %s", self.port_name, self.last_notification)
            self._frames(deframer.feed(data))

    def _frames(self, frames: list[Any]) -> None:
        for frame in frames:
            self._rx.put(encode_frame(frame))
        if frames:
            self._count("rx_frames", len(frames))

    def _write_pending(self, port: serial.Serial) -> None:
        """Write the node's frames, each with the terminator, in paced chunks."""
        while True:
            try:
                packet = self._outbox.get_nowait()
            except queue.Empty:
                return
            data = packet + TERMINATOR
            for k in range(0, len(data), CHUNK_BYTES):
                chunk = data[k : k + CHUNK_BYTES]
                port.write(chunk)
                if not self.rtscts:  # without flow control, do not outrun the air
                    time.sleep(len(chunk) * 8 / self.air_bps)
            self._count("tx_frames")

    # --- state ---------------------------------------------------------------------------

    def _set_state(self, state: str) -> None:
        if state != self.state:
            log.info("%s: %s", self.port_name, state)
        self.state = state
        self._state_pub.put(messages.pack(self.snapshot()))

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            counts = dict(self.counts)
        return {
            "device": "s100",
            "port": self.port_name,
            "link": self.link,
            "state": self.state,
            "last_notification": self.last_notification,
            **counts,
        }

    def _publish_state(self, stop: threading.Event) -> None:
        while not stop.wait(STATE_INTERVAL_S):
            self._state_pub.put(messages.pack(self.snapshot()))
