"""A discrete-event scheduler with a virtual clock.

The virtual-time simulator runs a whole swarm in one process: nodes, channel and
vehicles schedule callbacks at virtual times and the scheduler runs them in time
order, jumping the clock from one event to the next, so an hour of a slow acoustic
link takes seconds. Events at the same time run in the order they were scheduled,
which (with seeded random numbers) makes a run reproducible byte for byte.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(order=True)
class _Entry:
    time: float
    seq: int
    action: Callable[[], None] = field(compare=False)
    cancelled: bool = field(default=False, compare=False)


class Timer:
    """A scheduled callback that can be cancelled before it runs."""

    def __init__(self, entry: _Entry):
        self._entry = entry

    @property
    def time(self) -> float:
        return self._entry.time

    def cancel(self) -> None:
        self._entry.cancelled = True


class Scheduler:
    """Runs callbacks in virtual-time order."""

    def __init__(self, start: float = 0.0):
        self.now = start
        self._heap: list[_Entry] = []
        self._seq = itertools.count()
        self.events_run = 0

    def at(self, time: float, action: Callable[[], None]) -> Timer:
        """Run ``action`` at virtual ``time`` (not before now)."""
        entry = _Entry(max(time, self.now), next(self._seq), action)
        heapq.heappush(self._heap, entry)
        return Timer(entry)

    def after(self, delay: float, action: Callable[[], None]) -> Timer:
        """Run ``action`` ``delay`` seconds from now."""
        return self.at(self.now + delay, action)

    def run(self, until: float) -> None:
        """Run every event up to and including ``until``; the clock ends at ``until``."""
        heap = self._heap
        while heap and heap[0].time <= until:
            entry = heapq.heappop(heap)
            if entry.cancelled:
                continue
            self.now = entry.time
            self.events_run += 1
            entry.action()
        self.now = max(self.now, until)
