"""What the protocol stack needs of a clock: the time, callbacks at a time, and a place
to report a fault.

The virtual-time simulator's :class:`umci.simnet.scheduler.Scheduler` provides it,
and so does :class:`umci.runtime.clock.RealTimeClock` on the wall clock, so the same
stack objects run in both.

**Faults.** A driver of the stack (the operator's cycle, a node's TDMA slots, the
multi-hop poller) must not lose its timer to an exception: one order the encoder
refuses, one callback of the process around it that raises, and a link would go
silent for good. So every driver catches what its work raises, reports it with
:meth:`Clock.fault`, and schedules its next cycle or slot in a ``finally``, whatever
happened. The clock decides what a fault means, because that is a property of the
runtime, not of the protocol: in real time it is counted and logged (the process
serves a robot and goes on); in virtual time, by default, it is counted and raised
again out of :meth:`~umci.simnet.scheduler.Scheduler.run`, so that a bug fails the
test or the measurement that met it instead of hiding in a log. The drivers' timers
survive either way. Both clocks keep their faults in a :class:`Faults`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Protocol

from umci.stack.tally import LOG_INTERVAL_S, Tally


class Cancellable(Protocol):
    """A scheduled callback: when it is due, and a way to call it off."""

    @property
    def time(self) -> float: ...

    def cancel(self) -> None: ...


class Clock(Protocol):
    """Seconds, callbacks at or after a number of them, and where faults go."""

    @property
    def now(self) -> float: ...

    def at(self, time: float, action: Callable[[], None]) -> Cancellable: ...

    def after(self, delay: float, action: Callable[[], None]) -> Cancellable: ...

    def fault(self, where: str, exc: Exception) -> None:
        """A driver caught ``exc`` in ``where`` and carries on: count it and log it. A
        clock may raise ``exc`` again (virtual time does, unless told not to)."""
        ...


class Faults(Tally):
    """Exceptions that drivers caught and carried on from, counted per site
    (:class:`~umci.stack.tally.Tally`: the first of a site logged with its traceback, a
    site that keeps faulting at most every ``interval_s`` of the clock's time, so that a
    broken cycle cannot flood the log)."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S):
        super().__init__(log, level=logging.ERROR, interval_s=interval_s)

    def record(self, where: str, exc: BaseException, now: float) -> None:
        """Count ``exc`` at ``where`` and log it unless this site was logged lately."""
        self.add(where, f"{type(exc).__name__}: {exc}", now, error=exc)
