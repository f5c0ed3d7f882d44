"""Things that went wrong, counted by kind and logged without flooding the log.

Two kinds of process code need the same thing: a driver of the stack that caught an
exception and carries on (:class:`umci.stack.clock.Faults`), and a real-time process
that refused an input (:class:`umci.runtime.untrusted.Refusals`). Either may meet
the same problem every cycle, or thousands of times a second from a flood of
garbage, so the first of a kind is logged (with its traceback, when there is one:
the code did not expect it and it is worth a look), and the same kind again at most
once every ``interval_s``, saying how many came since. The caller gives the time, so
virtual time rate-limits in virtual seconds and the core stays free of clocks.

The kinds must be the code's own constants (a site, a configured link's name), never
text taken from received data, or whoever sends the data could grow the counters.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter

#: How often a kind that keeps coming is logged again, in the caller's seconds.
LOG_INTERVAL_S = 10.0


class Tally:
    """Counts by kind, and a log line for the first of a kind and then one per interval.

    Thread-safe: Zenoh calls back on threads of its own.
    """

    def __init__(
        self,
        log: logging.Logger,
        *,
        level: int = logging.WARNING,
        interval_s: float = LOG_INTERVAL_S,
        label: str = "",
    ):
        """``label`` heads each line, the kind in brackets after it (``refused
        (tx_too_large): ...``); without one the kind heads the line."""
        self.log = log
        self._head = f"{label} (%s): " if label else "%s: "
        self.level = level
        self.interval_s = interval_s
        self._counts: Counter[str] = Counter()
        #: Per kind: when it was last logged, and how many came since.
        self._logged: dict[str, float] = {}
        self._unlogged: Counter[str] = Counter()
        self._lock = threading.Lock()

    def add(
        self, kind: str, message: str, now: float, *, error: BaseException | None = None
    ) -> None:
        """Count one of ``kind`` at ``now``; log ``message`` unless this kind was logged
        less than ``interval_s`` ago (``error``'s traceback only the first time)."""
        with self._lock:
            self._counts[kind] += 1
            last = self._logged.get(kind)
            if last is not None and now - last < self.interval_s:
                self._unlogged[kind] += 1
                return
            self._logged[kind] = now
            more = self._unlogged.pop(kind, 0)
            total = self._counts[kind]
        if last is None:
            self.log.log(self.level, self._head + "%s", kind, message, exc_info=error)
        else:
            self.log.log(
                self.level, self._head + "%s (%d more since the last one logged, %d in all)",
                kind, message, more, total,
            )  # fmt: skip

    def count(self, kind: str) -> None:
        """Count one of ``kind`` without logging it (its caller reports it otherwise)."""
        with self._lock:
            self._counts[kind] += 1

    def counts(self) -> dict[str, int]:
        """How many of each kind so far."""
        with self._lock:
            return dict(self._counts)

    def __getitem__(self, kind: str) -> int:
        with self._lock:
            return self._counts[kind]

    @property
    def total(self) -> int:
        """Every one counted so far, of any kind."""
        with self._lock:
            return sum(self._counts.values())
