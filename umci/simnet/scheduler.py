"""A discrete-event scheduler with a virtual clock.

The virtual-time simulator runs a whole swarm in one process: nodes, channel and
vehicles schedule callbacks at virtual times and the scheduler runs them in time
order, jumping the clock from one event to the next, so an hour of a slow acoustic
link takes seconds. Events at the same time run in the order they were scheduled,
which (with seeded random numbers) makes a run reproducible byte for byte.

A fault (an exception a driver of the stack caught, :meth:`Scheduler.fault`, or one
that an event raised) is counted in :attr:`Scheduler.faults` and, by default
(``strict``), raised out of :meth:`Scheduler.run`: virtual time serves tests and
measurements, where a bug must fail what met it, not hide in a log. The drivers
reschedule their next cycle or slot before it leaves them, so a test that catches
it can run on and see that the link kept going. ``strict=False`` gives real time's
behaviour (count, log and go on: :class:`umci.runtime.clock.RealTimeClock`), for a
test of what a robot's process does when something raises.
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections.abc import Callable

from umci.stack.clock import Faults

log = logging.getLogger(__name__)


class Timer:
    """A scheduled callback that can be cancelled before it runs."""

    __slots__ = ("action", "cancelled", "time")

    def __init__(self, time: float, action: Callable[[], None]):
        self.time = time
        self.action = action
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class Scheduler:
    """Runs callbacks in virtual-time order."""

    def __init__(self, start: float = 0.0, *, strict: bool = True):
        self.now = start
        self.strict = strict
        self.faults = Faults(log)
        # (time, sequence number, timer): tuples compare in C, and the sequence number,
        # unique, keeps events of one time in the order they were scheduled and stops
        # the comparison before it reaches the timer. The heap is the hot loop of a run.
        self._heap: list[tuple[float, int, Timer]] = []
        self._seq = itertools.count()
        self.events_run = 0

    def at(self, time: float, action: Callable[[], None]) -> Timer:
        """Run ``action`` at virtual ``time`` (not before now)."""
        timer = Timer(max(time, self.now), action)
        heapq.heappush(self._heap, (timer.time, next(self._seq), timer))
        return timer

    def after(self, delay: float, action: Callable[[], None]) -> Timer:
        """Run ``action`` ``delay`` seconds from now."""
        return self.at(self.now + delay, action)

    def fault(self, where: str, exc: Exception) -> None:
        """A driver caught ``exc``: count it and raise it again if strict (the test sees
        its traceback then, so it is not logged too), else count and log it."""
        if self.strict:
            self.faults.count(where)
            raise exc
        self.faults.record(where, exc, self.now)

    def run(self, until: float) -> None:
        """Run every event up to and including ``until``; the clock ends at ``until``."""
        heap = self._heap
        while heap and heap[0][0] <= until:
            timer = heapq.heappop(heap)[2]
            if timer.cancelled:
                continue
            self.now = timer.time
            self.events_run += 1
            try:
                timer.action()
            except Exception as exc:
                if self.strict:
                    raise  # counted already if a driver reported it
                self.faults.record("event", exc, self.now)
        self.now = max(self.now, until)
