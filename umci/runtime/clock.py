"""The simulator's scheduler interface on an asyncio loop's clock.

The channel models (:class:`umci.models.channel.Channel`) and the protocol sessions
only ask for ``now``, ``at`` and ``after``; in virtual time
:class:`umci.simnet.scheduler.Scheduler` answers, in real time this does, so the
same objects run in both. Everything it schedules runs on the loop's thread; other
threads (Zenoh's callbacks) hand work over with :meth:`RealTimeClock.call_soon`.

A timer runs at its time or a little after, never before, and while it runs
``now`` is at least that time, as in virtual time: code that schedules "when this
transmission ends" and then checks "has it ended?" gets the answer it expects. A
timer due in less than the loop's wait granularity (epoll sleeps whole
milliseconds) runs at once, with ``now`` set to its time, so a fast link's back to
back frames are not spaced a millisecond apart.

Faults (:meth:`RealTimeClock.fault`, see :mod:`umci.stack.clock`) are counted and
logged, and the process goes on: the drivers that reported them have already
scheduled their next cycle or slot. A timer callback that raises on its own is
caught here the same way, so a bug met on every cycle is one log line every
:data:`~umci.stack.tally.LOG_INTERVAL_S`, not asyncio's traceback per call.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from umci.stack.clock import Faults

log = logging.getLogger(__name__)

#: Timers due sooner than this run at once (the loop cannot sleep less than 1 ms).
IMMEDIATE_S = 0.001


class RealTimer:
    """A callback scheduled on the loop, cancellable until it runs."""

    def __init__(self, time: float, handle: asyncio.Handle):
        self.time = time
        self._handle = handle

    def cancel(self) -> None:
        self._handle.cancel()


class RealTimeClock:
    """Seconds since the clock was made, on ``loop``'s monotonic time."""

    def __init__(self, loop: asyncio.AbstractEventLoop):
        self.loop = loop
        self._start = loop.time()
        # The time of the timer running now: ``now`` does not go below it.
        self._floor = 0.0
        self.faults = Faults(log)

    @property
    def now(self) -> float:
        return max(self.loop.time() - self._start, self._floor)

    def at(self, time: float, action: Callable[[], None]) -> RealTimer:
        """Run ``action`` on the loop at clock ``time`` (at once if that has passed)."""
        if time - self.now < IMMEDIATE_S:
            return RealTimer(time, self.loop.call_soon(self._run, time, action))
        return RealTimer(time, self.loop.call_at(self._start + time, self._run, time, action))

    def _run(self, time: float, action: Callable[[], None]) -> None:
        self._floor = max(self._floor, time)
        try:
            action()
        except Exception as exc:  # a timer no driver guards: count it, keep the loop
            self.faults.record("timer", exc, self.now)

    def after(self, delay: float, action: Callable[[], None]) -> RealTimer:
        """Run ``action`` on the loop ``delay`` seconds from now."""
        return self.at(self.now + delay, action)

    def fault(self, where: str, exc: Exception) -> None:
        """A driver caught ``exc`` and carries on: count and log it."""
        self.faults.record(where, exc, self.now)

    def call_soon(self, action: Callable[..., None], *args: object) -> None:
        """Run ``action(*args)`` on the loop's thread; callable from any thread."""
        self.loop.call_soon_threadsafe(action, *args)
