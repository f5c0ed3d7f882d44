"""What every serial modem plugin does, whatever the modem: the port's life and the state key.

A plugin owns one port (a device, or a pyserial URL such as ``socket://host:port``)
between it and a node's GPLI keys of one link. The node's ``tx`` frames wait in a
small outbox while the port is up and are dropped and counted while it is not (a
modem with its cable pulled loses them; queueing them for later would deliver stale
orders). A port that cannot be opened, or fails, is reported on ``state`` and
reopened after 0.2 s, then a doubling delay up to 5 s, without restarting anything.
Subclasses say how to talk to their modem (:meth:`SerialPlugin.serve`).

A ``tx`` sample is anyone's on the site's Zenoh network: one that is empty or
larger than the modem takes in one transmission is refused and counted under
``refused`` on the state key (``tx_empty``, ``tx_too_large``), so that no client can
hold the medium longer than one legitimate transmission; a full outbox refuses
the newest (``tx_overflow``), which bounds what a flood of them can queue.
"""

from __future__ import annotations

import abc
import contextlib
import logging
import queue
import threading
from collections import Counter
from typing import Any

import serial
import zenoh

from umci.links.attachment import Attachment
from umci.runtime import messages
from umci.runtime.untrusted import Refusals

log = logging.getLogger(__name__)

#: Reopening a lost port: after 0.2 s, then doubling up to this.
MAX_RETRY_S = 5.0
STATE_INTERVAL_S = 1.0
#: Frames the node may have waiting for the modem before the newest are refused.
OUTBOX = 16


class SerialPlugin(abc.ABC):
    """One modem on one serial port, as a node's GPLI on one link."""

    #: The ``device`` the state key names.
    DEVICE = "serial"

    def __init__(
        self,
        at: Attachment,
        port: str,
        baud: int,
        max_bytes: int,
    ):
        """``at``: the node and link whose GPLI keys the plugin serves; ``max_bytes``: the
        largest transmission the modem takes (a larger ``tx`` is refused)."""
        self.port_name, self.baud, self.link = port, baud, at.link
        self.max_bytes = max_bytes
        self.counts: Counter[str] = Counter()
        self.refused = Refusals(log)
        self.state = "opening"
        self._outbox: queue.Queue[bytes] = queue.Queue(OUTBOX)
        self._lock = threading.Lock()
        #: The open port, while it is served.
        self._port: serial.Serial | None = None
        self._rx = at.rx()
        self._state_pub = at.state()
        self._tx = at.tx(self._on_tx)

    # --- to be given by each modem ------------------------------------------------------

    def open(self) -> serial.Serial:
        """Open the port as this modem needs it."""
        return serial.serial_for_url(self.port_name, baudrate=self.baud, timeout=0.05)

    @abc.abstractmethod
    def serve(self, port: serial.Serial, stop: threading.Event) -> None:
        """Talk to the modem until ``stop``; raise SerialException or OSError if it fails."""

    def details(self) -> dict[str, Any]:
        """What this modem adds to the state key."""
        return {}

    # --- shared -------------------------------------------------------------------------

    def _on_tx(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if not self.refused.within("tx", size, self.max_bytes, f"a {size}-byte tx"):
            return
        if self.state != "up":
            self._count("tx_dropped")
            return
        try:
            self._outbox.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            self._count("tx_overflow")
            return
        self._wake()

    def _wake(self) -> None:
        """Cut the serve loop's read short, so that it writes the new frame now: it
        reads with a 50 ms timeout, and a frame waiting that long would overrun what
        the TDMA slots allow the I/O path (25 ms each way). Ports without
        ``cancel_read`` (some URL schemes) write at the next timeout."""
        cancel = getattr(self._port, "cancel_read", None)
        if cancel is not None:
            with contextlib.suppress(OSError):  # the port closed meanwhile: nothing to wake
                cancel()

    def _count(self, what: str, n: int = 1) -> None:
        with self._lock:
            self.counts[what] += n

    def _next_packet(self) -> bytes | None:
        """The node's next frame for the modem, if one waits."""
        try:
            return self._outbox.get_nowait()
        except queue.Empty:
            return None

    def run(self, stop: threading.Event) -> None:
        """Own the port until ``stop``: open, serve, and reopen when it fails."""
        threading.Thread(target=self._publish_state, args=(stop,), daemon=True).start()
        retry = 0.2
        while not stop.is_set():
            try:
                port = self.open()
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                stop.wait(retry)
                retry = min(retry * 2, MAX_RETRY_S)
                continue
            retry = 0.2
            self._port = port
            try:
                self.serve(port, stop)
            except (serial.SerialException, OSError) as exc:
                self._set_state(f"device lost: {exc}")
                self._count("device_lost")
            finally:
                self._port = None
                port.close()
        self._tx.undeclare()

    def _set_state(self, state: str) -> None:
        if state != self.state:
            log.info("%s: %s", self.port_name, state)
        self.state = state
        self._state_pub.put(messages.pack(self.snapshot()))

    def snapshot(self) -> dict[str, Any]:
        """What the ``state`` key says."""
        with self._lock:
            counts = dict(self.counts)
        return {
            "device": self.DEVICE,
            "port": self.port_name,
            "link": self.link,
            "state": self.state,
            **self.details(),
            **counts,
            "refused": self.refused.counts(),
        }

    def _publish_state(self, stop: threading.Event) -> None:
        while not stop.wait(STATE_INTERVAL_S):
            self._state_pub.put(messages.pack(self.snapshot()))
