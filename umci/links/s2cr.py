"""``umci link s2cr``: an EvoLogics S2CR acoustic modem on a serial port, as a node's GPLI.

The plugin drives the modem in AT command mode (:mod:`umci.links.s2cr_at`): each
frame of the node's ``tx`` goes to the next hop's modem as an instant message (up to
64 bytes, acknowledged) or as burst data; the modem's reply (``OK``, ``BUSY``,
``ERROR``) is awaited before the next command, ``BUSY`` is retried a few times,
``ERROR`` drops the frame; delivery notifications and errors are counted on the
``state`` key; received data (``RECVIM``/``RECV``, read by its declared length) goes
up on ``rx``. A lost port is reopened with a growing delay, as in the S100 plugin.

Modem addresses are UMCI addresses plus one (EvoLogics addresses start at 1; 255 is
broadcast); the plugin sets its modem's with ``AT!AL`` when it opens the port.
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
from umci.config import Scenario
from umci.errors import DecodeError
from umci.links.s2cr_at import BROADCAST, IM_MAX, Line, LineParser, Received, send_burst, send_im
from umci.runtime import messages
from umci.stack.frame import BROADCAST_ADDRESS, Framing, inspect_frame
from umci.stack.routing import RoutingTable

log = logging.getLogger(__name__)

#: How long the modem may take to answer a command.
REPLY_TIMEOUT_S = 2.0
#: ``BUSY`` answers before a frame is given up, and the wait between tries.
BUSY_TRIES = 5
BUSY_WAIT_S = 0.3
MAX_RETRY_S = 5.0
STATE_INTERVAL_S = 1.0
OUTBOX = 16


def modem_address(umci_address: int) -> int:
    """The modem address of a UMCI node (broadcast stays broadcast)."""
    return BROADCAST if umci_address == BROADCAST_ADDRESS else umci_address + 1


class S2crLink:
    """One S2CR on one serial port, between the port and a node's GPLI keys."""

    def __init__(
        self,
        session: zenoh.Session,
        scenario: Scenario,
        node: str,
        link: str,
        port: str,
        *,
        baud: int = 19200,
    ):
        self.port_name, self.baud, self.link = port, baud, link
        self.address = modem_address(scenario.node(node).address)
        self.routing = RoutingTable.from_scenario(scenario, node)
        self.counts: Counter[str] = Counter()
        self.state = "opening"
        self.last_error = ""
        self._outbox: queue.Queue[bytes] = queue.Queue(OUTBOX)
        self._lock = threading.Lock()
        swarm = scenario.swarm
        self._rx = session.declare_publisher(keys.gpli_rx(swarm, node, link))
        self._state_pub = session.declare_publisher(
            keys.gpli_state(swarm, node, link), encoding=zenoh.Encoding(messages.MSGPACK)
        )
        self._tx = session.declare_subscriber(keys.gpli_tx(swarm, node, link), self._on_tx)

    def _on_tx(self, sample: zenoh.Sample) -> None:
        if self.state != "up":
            self._count("tx_dropped")
            return
        try:
            self._outbox.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            self._count("tx_overflow")

    def _count(self, what: str) -> None:
        with self._lock:
            self.counts[what] += 1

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

    def run(self, stop: threading.Event) -> None:
        """Own the port until ``stop``: open, configure, serve, reopen when it fails."""
        threading.Thread(target=self._publish_state, args=(stop,), daemon=True).start()
        retry = 0.2
        while not stop.is_set():
            try:
                port = serial.serial_for_url(self.port_name, baudrate=self.baud, timeout=0.05)
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                stop.wait(retry)
                retry = min(retry * 2, MAX_RETRY_S)
                continue
            retry = 0.2
            try:
                port.write(f"AT!AL{self.address}\r".encode())
                self._set_state("up")
                self._serve(port, stop)
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                self._count("device_lost")
            finally:
                port.close()
        self._tx.undeclare()

    def _serve(self, port: serial.Serial, stop: threading.Event) -> None:
        parser = LineParser()
        sending: bytes | None = None  # the frame whose command awaits its reply
        tries, deadline = 0, 0.0
        while not stop.is_set():
            now = time.monotonic()
            if sending is None:
                try:
                    sending = self._outbox.get_nowait()
                    tries = 0
                except queue.Empty:
                    pass
                else:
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
            "device": "s2cr",
            "port": self.port_name,
            "link": self.link,
            "modem_address": self.address,
            "state": self.state,
            "last_error": self.last_error,
            **counts,
        }

    def _publish_state(self, stop: threading.Event) -> None:
        while not stop.wait(STATE_INTERVAL_S):
            self._state_pub.put(messages.pack(self.snapshot()))
