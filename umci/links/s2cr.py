"""``umci link s2cr``: an EvoLogics S2CR acoustic modem on a serial port, as a node's GPLI.

The plugin drives the modem in AT command mode (:mod:`umci.links.s2cr_at`): each
frame of the node's ``tx`` goes to the next hop's modem as an instant message (up to
64 bytes, acknowledged) or as burst data; the modem's reply (``OK``, ``BUSY``,
``ERROR``) is awaited before the next command, ``BUSY`` is retried a few times,
``ERROR`` drops the frame; delivery notifications and errors are counted on the
``state`` key; received data (``RECVIM``/``RECV``, read by its declared length) goes
up on ``rx``. The port's life (reopening it when it fails, dropping frames
meanwhile) is :class:`~umci.links.serial_plugin.SerialPlugin`'s.

Modem addresses are UMCI addresses plus one (EvoLogics addresses start at 1; 255 is
broadcast); the plugin sets its modem's with ``AT!AL`` when it opens the port.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import serial

from umci.config import Scenario
from umci.errors import DecodeError
from umci.links.attachment import Attachment
from umci.links.s2cr_at import BROADCAST, IM_MAX, Line, LineParser, Received, send_burst, send_im
from umci.links.serial_plugin import SerialPlugin
from umci.runtime.untrusted import max_transmission_bytes
from umci.stack.frame import BROADCAST_ADDRESS, Framing, inspect_frame
from umci.stack.routing import RoutingTable

log = logging.getLogger(__name__)

#: How long the modem may take to answer a command.
REPLY_TIMEOUT_S = 2.0
#: ``BUSY`` answers before a frame is given up, and the wait between tries.
BUSY_TRIES = 5
BUSY_WAIT_S = 0.3


def modem_address(umci_address: int) -> int:
    """The modem address of a UMCI node (broadcast stays broadcast)."""
    return BROADCAST if umci_address == BROADCAST_ADDRESS else umci_address + 1


class S2crLink(SerialPlugin):
    """One S2CR on one serial port, between the port and a node's GPLI keys."""

    DEVICE = "s2cr"

    def __init__(
        self,
        at: Attachment,
        scenario: Scenario,
        port: str,
        *,
        baud: int = 19200,
    ):
        """``scenario``: the one ``at`` is in, for the modem model and the routes."""
        max_bytes = max_transmission_bytes(scenario.modem_of(at.link))
        super().__init__(at, port, baud, max_bytes)
        self.address = modem_address(scenario.node(at.node).address)
        self.routing = RoutingTable.from_topology(scenario.topology(), at.node)
        self.last_error = ""

    def details(self) -> dict[str, Any]:
        return {"modem_address": self.address, "last_error": self.last_error}

    def _next_hop(self, packet: bytes) -> int:
        """The modem to send a frame to: its next hop on this link."""
        try:
            frame, _ = inspect_frame(packet, Framing.UMCI)
        except DecodeError:
            return BROADCAST
        if frame.dst is None or frame.dst == BROADCAST_ADDRESS:
            return BROADCAST
        hop = self.routing.next_hop(frame.dst)
        return BROADCAST if hop is None or hop.link != self.link else modem_address(hop.neighbour)

    # --- the port ------------------------------------------------------------------------

    def serve(self, port: serial.Serial, stop: threading.Event) -> None:
        port.write(f"AT!AL{self.address}\r".encode())
        self._set_state("up")
        parser = LineParser()
        sending: bytes | None = None  # the frame whose command awaits its reply
        tries, deadline = 0, 0.0
        while not stop.is_set():
            now = time.monotonic()
            if sending is None:
                sending = self._next_packet()
                if sending is not None:
                    tries = 0
                    deadline = self._command(port, sending)
            elif now > deadline:
                self._count("no_reply")
                sending = None
            for item in parser.feed(port.read(max(1, port.in_waiting))):
                if isinstance(item, Received):
                    self._rx.put(item.payload)
                    self._count("rx_frames")
                    continue
                reply = self._line(item)
                if sending is None or reply is None:
                    continue
                if reply == "ok":
                    self._count("tx_frames")
                    sending = None
                elif reply == "busy" and tries + 1 < BUSY_TRIES:
                    tries += 1
                    stop.wait(BUSY_WAIT_S)
                    deadline = self._command(port, sending)
                else:
                    self._count("tx_failed")
                    sending = None

    def _command(self, port: serial.Serial, packet: bytes) -> float:
        dst = self._next_hop(packet)
        command = send_im(packet, dst) if len(packet) <= IM_MAX else send_burst(packet, dst)
        port.write(command)
        return time.monotonic() + REPLY_TIMEOUT_S

    def _line(self, line: Line) -> str | None:
        """Count a line from the modem; "ok", "busy" or "error" for a command's reply."""
        text = line.text.lstrip("[*]")
        word = text.split(",", 1)[0].split(" ", 1)[0]
        if word == "OK":
            return "ok"
        if word in ("BUSY", "ERROR"):
            self._count(word.lower())
            self.last_error = text
            log.info("%s: modem says %s", self.port_name, text)
            return word.lower()
        if word in ("DELIVEREDIM", "FAILEDIM", "DELIVERED", "FAILED", "CANCELEDIM"):
            self._count(word.lower())
        else:
            self._count("other_lines")
        return None
