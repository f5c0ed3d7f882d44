"""Link-loss recovery on the ROV: retrace the way back until the operator is heard again.

Acoustic and RF links drop when a ROV goes out of range or behind an obstacle. The
original system's answer, kept here: while the link is up the ROV drops a
breadcrumb (its position) every couple of seconds; when no operator PDU has
arrived for a few seconds the link is declared lost and the ROV goes back
breadcrumb by breadcrumb, to where it last heard the operator, until a PDU
arrives. Then it stops retracing and the operator is in control again.

Pure: positions and times in, the breadcrumb to head for out. The vehicle layer
executes it (a GoTo) through the same path as the operator's GoTo orders.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class Position:
    """A NED position in metres."""

    north_m: float
    east_m: float
    down_m: float

    def distance_to(self, other: Position) -> float:
        """Straight-line distance in metres."""
        return math.dist(
            (self.north_m, self.east_m, self.down_m), (other.north_m, other.east_m, other.down_m)
        )

    def near(self, other: Position, tolerance_m: float) -> bool:
        """Within ``tolerance_m`` of ``other`` on every axis (the original's test)."""
        return (
            abs(self.north_m - other.north_m) <= tolerance_m
            and abs(self.east_m - other.east_m) <= tolerance_m
            and abs(self.down_m - other.down_m) <= tolerance_m
        )


class LinkState(str, enum.Enum):
    """Whether the ROV hears its operator."""

    UP = "up"
    LOST = "lost"


class LinkEvent(str, enum.Enum):
    """What changes the link state (the events of :data:`TRANSITIONS`)."""

    TIMEOUT = "timeout"
    OPERATOR_HEARD = "operator heard"


TRANSITIONS: dict[tuple[LinkState, LinkEvent], LinkState] = {
    (LinkState.UP, LinkEvent.TIMEOUT): LinkState.LOST,
    (LinkState.LOST, LinkEvent.OPERATOR_HEARD): LinkState.UP,
}
"""(state, event) -> next state (the table is in :mod:`umci.stack.rov_session`)."""


@dataclass(frozen=True)
class RecoveryParams:
    """The original's values: 5 s without a PDU, a crumb every 2 s, 0.5 m per axis."""

    timeout_s: float = 5.0
    crumb_interval_s: float = 2.0
    tolerance_m: float = 0.5
    max_crumbs: int = 4096


class Recovery:
    """Breadcrumbs and backtracking for one ROV."""

    def __init__(self, params: RecoveryParams, now: float):
        self.params = params
        self.state = LinkState.UP
        self.last_heard = now
        self.losses = 0
        self.recovered = 0
        self.lost_since: float | None = None
        self.time_lost_s = 0.0
        self._crumbs: deque[Position] = deque(maxlen=params.max_crumbs)
        self._last_crumb: float | None = None
        self._suspended_until = now

    @property
    def crumbs(self) -> int:
        """Breadcrumbs left on the way back."""
        return len(self._crumbs)

    def heard_operator(self, now: float) -> bool:
        """An operator PDU arrived; True when this ends a loss."""
        self.last_heard = now
        if self.state is LinkState.LOST:
            self.state = TRANSITIONS[self.state, LinkEvent.OPERATOR_HEARD]
            self.recovered += 1
            if self.lost_since is not None:
                self.time_lost_s += now - self.lost_since
            self.lost_since = None
            return True
        return False

    def suspend(self, until: float) -> None:
        """The operator is silent on purpose (hold channel): no loss before ``until``."""
        self._suspended_until = max(self._suspended_until, until)

    def next_timer(self) -> float:
        """When the link will count as lost if nothing is heard (never, once it is lost)."""
        if self.state is LinkState.LOST:
            return math.inf
        return max(self.last_heard, self._suspended_until) + self.params.timeout_s

    def check(self, now: float) -> bool:
        """Declare the link lost if the operator has been silent too long; True on a new loss."""
        if self.state is LinkState.UP and now >= self.next_timer():
            self.state = TRANSITIONS[self.state, LinkEvent.TIMEOUT]
            self.losses += 1
            self.lost_since = now
            return True
        return False

    def update(self, now: float, position: Position) -> Position | None:
        """Record the ROV's position; while lost, return the breadcrumb to head for.

        While the link is up, a breadcrumb is dropped every ``crumb_interval_s``, but
        only where the operator has been heard since the last one: between the last PDU
        and the heartbeat timeout the ROV may already be out of range, and a crumb laid
        there would lead it back to a place the link does not reach (with a status
        every few seconds, as through a relay, that is most of the timeout). While lost,
        reached breadcrumbs are popped (within ``tolerance_m`` per axis) and the newest
        one left is the goal. The oldest is never popped: it stays the goal until the
        operator is heard, since stopping anywhere within the tolerance of the last place
        the link reached may be just outside the range. None when the link is up or no
        crumb was ever laid.
        """
        if self.state is LinkState.UP:
            last = self._last_crumb
            due = last is None or (
                now - last >= self.params.crumb_interval_s and self.last_heard > last
            )
            if due:
                self._crumbs.append(position)
                self._last_crumb = now
            return None
        while len(self._crumbs) > 1 and position.near(self._crumbs[-1], self.params.tolerance_m):
            self._crumbs.pop()
        return self._crumbs[-1] if self._crumbs else None
