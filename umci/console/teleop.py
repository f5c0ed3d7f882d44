"""When a browser's sticks go to a ROV (no I/O).

A gamepad reports 60 times a second, and Cockpit sends MANUAL_CONTROL 25 times a
second; a 1.9 kbit/s link carries one velocity order per poll of the ROV. So the
console sends at most one ``velocity`` command per ROV per poll interval, the latest
sticks winning, and neutral sticks at once whatever the pace: stopping must never
wait for a slot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from umci.agents.commands import velocity

#: Sticks closer to zero than this on every axis are neutral.
NEUTRAL_EPS = 1e-3
#: The pace when the ROV's poll interval is not known yet (no status so far).
DEFAULT_INTERVAL_S = 2.0


@dataclass(frozen=True)
class Sticks:
    """Forward, sideways, vertical (up positive) and turn, each -1..1."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    r: float = 0.0

    @property
    def neutral(self) -> bool:
        return all(abs(v) < NEUTRAL_EPS for v in (self.x, self.y, self.z, self.r))

    def to_json(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "z": self.z, "r": self.r}

    @classmethod
    def from_message(cls, message: dict[str, Any]) -> Sticks:
        """The sticks of a browser's message, checked as the ``velocity`` command is
        (:func:`~umci.agents.commands.velocity`: CommandError says which axis is wrong);
        to the thousandth, so that a gamepad's noise does not make new sticks."""
        values = velocity({axis: message[axis] for axis in "xyzr" if axis in message})
        return cls(*(round(v, 3) for v in values))


NEUTRAL = Sticks()


@dataclass
class Pacer:
    """The sticks of one ROV: what was sent, when, and what waits for the next slot."""

    sent: Sticks = NEUTRAL
    sent_at: float = -math.inf
    pending: Sticks | None = None

    def offer(self, sticks: Sticks, now: float, interval_s: float) -> Sticks | None:
        """The browser's latest sticks: what to send now (None: nothing, or wait for
        :meth:`due`). Neutral goes at once; the same sticks again go nowhere."""
        if sticks == self.sent:
            self.pending = None
            return None
        if sticks.neutral or now - self.sent_at >= interval_s:
            return self._send(sticks, now)
        self.pending = sticks
        return None

    def due_at(self, interval_s: float) -> float | None:
        """When the waiting sticks may go (None: nothing waits)."""
        return None if self.pending is None else self.sent_at + interval_s

    def due(self, now: float, interval_s: float) -> Sticks | None:
        """The waiting sticks if their slot has come."""
        due_at = self.due_at(interval_s)
        if due_at is None or self.pending is None or now < due_at:
            return None
        return self._send(self.pending, now)

    def _send(self, sticks: Sticks, now: float) -> Sticks:
        self.sent, self.sent_at, self.pending = sticks, now, None
        return sticks
