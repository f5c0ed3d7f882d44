"""``umci link s100``: a WFS Seatooth S100 RF modem on a serial port, as a node's GPLI.

The S100, as the original system drove it, is a transparent serial pipe (reference,
middleware anchors §8.2): bytes written go on the air, a packet ends with CR LF, and
the modem writes notification lines (``+++…`` CR LF) into the data it hands back.
The original driver paced every write at the air rate (40-byte chunks) so that the
modem's buffer would not overrun; since the modem sends at the CR LF, that delayed
every packet by its own airtime. This plugin keeps account of the modem's TX FIFO
instead: a packet that fits the room left goes in one write, and only what does not
fit is chunked and paced. It reads the port through a notification filter and the
stream deframer, and publishes on ``rx`` the frames of each packet together, as one
sample: the frames found until the line has been quiet for a few characters' time
(the modem writes a packet it received in one go). A TDMA slave answers once per
sample, so a poll carrying frames for several ROVs must reach it whole. The port's
life (reopening it when it fails, dropping frames meanwhile) is
:class:`~umci.links.serial_plugin.SerialPlugin`'s.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import serial

from umci.links.attachment import Attachment
from umci.links.notifications import NotificationFilter
from umci.links.serial_plugin import SerialPlugin
from umci.stack.deframer import Deframer
from umci.stack.frame import MAX_PAYLOAD, Frame, Framing, encode_frame, frame_format
from umci.stack.topology import LinkModel, airtime_s

log = logging.getLogger(__name__)

TERMINATOR = b"\r\n"
CHUNK_BYTES = 40
#: How long the line may stay quiet before a half-read candidate frame is given up.
IDLE_S = 0.5
#: Characters of quiet after a frame that end a packet (and never under 2 ms).
QUIET_CHARACTERS = 4


class S100Link(SerialPlugin):
    """One S100 on one serial port, between the port and a node's GPLI keys."""

    DEVICE = "s100"

    def __init__(
        self,
        at: Attachment,
        port: str,
        *,
        model: LinkModel,
        baud: int = 9600,
        rtscts: bool = False,
    ):
        """``model``: the modem's air rate and TX FIFO, which the plugin paces writes by."""
        # One transmission is what the TX FIFO takes with its terminator (and always
        # one largest frame): the node's stack sizes every exchange to fit it.
        largest_frame = frame_format(Framing.UMCI).size(MAX_PAYLOAD)
        max_bytes = max(model.tx_fifo_bytes - len(TERMINATOR), largest_frame)
        super().__init__(at, port, baud, max_bytes)
        self.model, self.rtscts = model, rtscts
        #: When the modem will have sent everything written so far (monotonic seconds).
        self._airing_until = 0.0
        self.last_notification = ""

    def open(self) -> serial.Serial:
        return serial.serial_for_url(
            self.port_name, baudrate=self.baud, timeout=0.05, rtscts=self.rtscts
        )

    def details(self) -> dict[str, Any]:
        return {"last_notification": self.last_notification}

    def serve(self, port: serial.Serial, stop: threading.Event) -> None:
        self._set_state("up")
        filt, deframer = NotificationFilter(), Deframer()
        quiet_s = max(0.002, QUIET_CHARACTERS * 10 / self.baud)
        packet: list[Frame] = []
        quiet_since = time.monotonic()
        while not stop.is_set():
            self._write_pending(port)
            chunk = port.read(max(1, port.in_waiting))
            if not chunk:
                if time.monotonic() - quiet_since > IDLE_S:
                    packet += deframer.feed(filt.flush()) + deframer.idle()
                    self._hand_up(packet)
                    quiet_since = time.monotonic()
                continue
            quiet_since = time.monotonic()
            data, notes = filt.feed(chunk)
            for note in notes:
                self.last_notification = note.decode(errors="replace")
                self._count("notifications")
                log.debug("%s: modem says %s", self.port_name, self.last_notification)
            packet += deframer.feed(data)
            if self._packet_bytes(packet) >= self.max_bytes:
                # More than the far modem can send at once: the line never went quiet
                # (two packets back to back, or a babbling device). Hand up what came,
                # so that a stream of frames cannot pile up here.
                self._hand_up(packet)
            if packet and not port.in_waiting:
                time.sleep(quiet_s)  # the rest of the packet may still be on the line
                if not port.in_waiting:
                    self._hand_up(packet)

    @staticmethod
    def _packet_bytes(packet: list[Frame]) -> int:
        return sum(frame_format(Framing.UMCI).size(len(frame.payload)) for frame in packet)

    def _hand_up(self, packet: list[Frame]) -> None:
        """Publish the frames of one packet as one sample, and forget them."""
        if packet:
            self._rx.put(b"".join(encode_frame(frame) for frame in packet))
            self._count("rx_frames", len(packet))
            packet.clear()

    def _write_pending(self, port: serial.Serial) -> None:
        """Write the node's frames, each with the terminator: at once what the modem's
        FIFO has room for, the rest in chunks paced at the air rate (with RTS/CTS the
        modem's flow control paces it all)."""
        while (packet := self._next_packet()) is not None:
            data = packet + TERMINATOR
            now = time.monotonic()
            queued = max(0.0, self._airing_until - now) * self.model.bit_rate_bps / 8
            room = len(data) if self.rtscts else max(0, int(self.model.tx_fifo_bytes - queued))
            port.write(data[:room])
            for k in range(room, len(data), CHUNK_BYTES):
                chunk = data[k : k + CHUNK_BYTES]
                # The modem sent as much meanwhile (bytes as written: no terminator to add).
                time.sleep(airtime_s(self.model, len(chunk), packets=0))
                port.write(chunk)
            airtime = airtime_s(self.model, len(data), packets=0)
            self._airing_until = max(now, self._airing_until) + airtime
            self._count("tx_frames")
