"""What every real-time process does with the Zenoh samples it receives: distrust them.

Anyone on a site's Zenoh network can put anything on any key, so a process takes a
sample only when it has the size its key allows and decodes, and refuses it
otherwise: counted by kind (what was wrong, on which key), logged once per kind
and then at most every :data:`LOG_INTERVAL_S` (a flood of garbage must not become
a flood of log lines), and dropped. Work that a Zenoh callback hands to the
asyncio loop goes through a :class:`Handoff`, which holds at most
:data:`BACKLOG` items and drops (and counts) the rest, so that no rate of samples
can grow a process's memory or delay its own timers without bound.

The kinds are the code's own constants, never text taken from a sample (a key's
node chunk, say): an attacker who could mint kinds could grow the counters.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from umci.config import ModemModel
from umci.stack.frame import Framing, frame_format
from umci.stack.tally import LOG_INTERVAL_S, Tally

#: Items a process's Zenoh callbacks may have waiting for its loop. A legitimate
#: backlog is a few samples (a packet's frames, a pose or two); a thousand is a flood.
BACKLOG = 1000
#: The largest ``<node>/nav/pose`` payload: four float64 under their names take 62
#: bytes in msgpack; a quarter of a kilobyte leaves room for a field or two more.
POSE_MAX_BYTES = 256
#: What a simulated modem may put on the air before its packet: the emulated S2CR's
#: three-byte header (source, destination, kind), with room to spare.
DEVICE_HEADER_BYTES = 8


def max_transmission_bytes(model: ModemModel) -> int:
    """The largest transmission a node may hand a modem of this model.

    One transmission is what the modem's TX FIFO takes at once, less its terminator:
    the node's stack sizes every exchange and burst to fit it (``Plan``,
    ``Profile.burst_group``), so nothing legitimate is larger, and one largest frame
    always fits. A client that puts more on a GPLI ``tx`` key is refused rather than
    allowed to hold the medium (a megabyte is over an hour of an S100's air time).
    """
    largest_frame = frame_format(Framing.UMCI).size(model.mtu_bytes)
    return max(model.tx_fifo_bytes - model.terminator_bytes, largest_frame)


def max_air_bytes(model: ModemModel) -> int:
    """The largest packet on the air of a link of this model, and so the largest a
    modem there can hear: one transmission behind a simulated modem's own header
    (:data:`DEVICE_HEADER_BYTES`)."""
    return max_transmission_bytes(model) + DEVICE_HEADER_BYTES


class Refusals(Tally):
    """The inputs one process refused, by kind (:class:`~umci.stack.tally.Tally` on the
    monotonic clock: the first of a kind logged, then at most every ``interval_s``)."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S):
        super().__init__(log, level=logging.WARNING, interval_s=interval_s, label="refused")

    def refuse(self, kind: str, why: str, *, error: BaseException | None = None) -> None:
        """Count one refused input of ``kind`` (a constant of the caller's) and log
        ``why`` unless this kind was logged lately (with ``error``'s traceback)."""
        self.add(kind, why, time.monotonic(), error=error)

    def within(
        self, kind: str, size: int, most: int, what: str, *, bound: str = "the modem takes"
    ) -> bool:
        """Whether an input of ``size`` bytes is within ``1..most``; if not, refuse it
        as ``<kind>_empty`` or ``<kind>_too_large``, the log saying ``what`` it was and
        whose ``bound`` it broke. Every transmission a process relays (``tx``, ``air``,
        ``rx``) is checked by this one rule."""
        if 0 < size <= most:
            return True
        too = "empty" if size == 0 else "too_large"
        self.refuse(f"{kind}_{too}", f"{what} ({bound} 1..{most})")
        return False


class Handoff:
    """Hands work from Zenoh's threads to one loop's thread, with a bounded backlog.

    ``call_soon(action, *args)`` must run ``action(*args)`` on the loop's thread
    (:meth:`umci.runtime.clock.RealTimeClock.call_soon`). An action that raises is
    refused as ``failed`` (the loop goes on; the sample that made it fail is gone).
    """

    def __init__(
        self,
        call_soon: Callable[..., None],
        refusals: Refusals,
        *,
        bound: int = BACKLOG,
    ):
        self._call_soon = call_soon
        self.refusals = refusals
        self.bound = bound
        self._pending = 0
        self._lock = threading.Lock()

    def submit(self, what: str, action: Callable[..., None], *args: object) -> bool:
        """Queue ``action(*args)`` for the loop; False (refused as ``backlog``) when the
        backlog is full. ``what`` names the input in the log."""
        with self._lock:
            full = self._pending >= self.bound
            if not full:
                self._pending += 1
        if full:
            self.refusals.refuse("backlog", f"{what}: {self.bound} samples already wait")
            return False
        self._call_soon(self._run, what, action, args)
        return True

    def _run(self, what: str, action: Callable[..., None], args: tuple[object, ...]) -> None:
        with self._lock:
            self._pending -= 1
        try:
            action(*args)
        except Exception as exc:  # an input the code below did not expect: drop it, go on
            self.refusals.refuse("failed", f"{what}: {type(exc).__name__}: {exc}", error=exc)
