"""What the protocol stack needs of a clock: the time, and callbacks at a time.

The virtual-time simulator's :class:`umci.simnet.scheduler.Scheduler` provides it,
and so does :class:`umci.runtime.clock.RealTimeClock` on the wall clock, so the same
stack objects run in both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class Cancellable(Protocol):
    """A scheduled callback: when it is due, and a way to call it off."""

    @property
    def time(self) -> float: ...

    def cancel(self) -> None: ...


class Clock(Protocol):
    """Seconds, and callbacks at or after a number of them."""

    @property
    def now(self) -> float: ...

    def at(self, time: float, action: Callable[[], None]) -> Cancellable: ...

    def after(self, delay: float, action: Callable[[], None]) -> Cancellable: ...
