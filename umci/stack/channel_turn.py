"""Whose turn the channel is, as the operator sees it: its own, or the ROV's for a while.

The operator sends a PDU whenever it is asked to, except while the ROV has the
channel: during a hold-channel period (the ROV streams images on its own) and
during an image burst (bulk mode: the ROV sends the trunks the operator lacks back
to back). Each such turn lasts until a time the operator keeps moving; when it
passes, the operator speaks again. The turn follows :data:`TRANSITIONS` (the
``turn`` rows of the table in :mod:`umci.stack.operator_session`).

``burst heard`` from ``speaking`` is a late transmission of a burst whose wait ran
out: the ROV is still sending, so the operator keeps quiet again. Other pairs
cannot happen (no PDU goes out, so nothing is asked or accepted, while the ROV
has the channel) and raise KeyError.

:class:`BulkMode` is the bulk-image mode's own state: whether it is on, the bursts
so far, and how long to stay quiet for the transmissions still to come.
"""

from __future__ import annotations

import enum
import math

from umci.stack.image import MAX_TRUNKS


class Turn(str, enum.Enum):
    """Who may transmit."""

    SPEAKING = "speaking"
    HOLD = "hold"
    BURST = "burst"


class TurnEvent(str, enum.Enum):
    """What changes the turn (the events of :data:`TRANSITIONS`)."""

    HOLD_ACCEPTED = "hold accepted"
    BURST_ASKED = "burst asked"
    BURST_HEARD = "burst heard"
    BURST_OVER = "burst over"
    TIME_UP = "time up"


TRANSITIONS: dict[tuple[Turn, TurnEvent], Turn] = {
    (Turn.SPEAKING, TurnEvent.HOLD_ACCEPTED): Turn.HOLD,
    (Turn.SPEAKING, TurnEvent.BURST_ASKED): Turn.BURST,
    (Turn.SPEAKING, TurnEvent.BURST_HEARD): Turn.BURST,
    (Turn.SPEAKING, TurnEvent.BURST_OVER): Turn.SPEAKING,
    (Turn.BURST, TurnEvent.BURST_HEARD): Turn.BURST,
    (Turn.BURST, TurnEvent.BURST_OVER): Turn.SPEAKING,
    (Turn.BURST, TurnEvent.TIME_UP): Turn.SPEAKING,
    (Turn.HOLD, TurnEvent.TIME_UP): Turn.SPEAKING,
}
"""(state, event) -> next state."""


class ChannelTurn:
    """The turn and, while it is the ROV's, when the operator may speak again."""

    def __init__(self) -> None:
        self.mode = Turn.SPEAKING
        self.until = math.inf

    def take(self, event: TurnEvent, until: float = math.inf) -> Turn:
        """Move by the table; a turn of the ROV's lasts until ``until``. Returns the
        mode it left."""
        left = self.mode
        self.mode = TRANSITIONS[left, event]
        self.until = until if self.mode is not Turn.SPEAKING else math.inf
        return left

    def next_timer(self) -> float:
        """When the ROV's turn runs out (inf while the operator speaks)."""
        return self.until

    def expire(self, now: float) -> Turn | None:
        """End the ROV's turn if its time is up; the turn that ended, or None."""
        if self.mode is Turn.SPEAKING or now < self.until:
            return None
        return self.take(TurnEvent.TIME_UP)


class BulkMode:
    """Bulk-image mode: bursts asked for while no client order waits."""

    def __init__(self, burst_group: int, burst_gap_s: float):
        self.on = False
        #: Image bursts asked for and finished.
        self.bursts = 0
        self.burst_group = max(burst_group, 1)
        self.burst_gap_s = burst_gap_s
        # The highest trunk index the burst in progress has brought (-1: none yet).
        self._seen = -1

    def asked(self) -> None:
        """A burst order went out: none of its trunks has come yet."""
        self._seen = -1

    def heard(self, index: int, have: int, last_index: int | None) -> float:
        """Trunk ``index`` of the burst arrived: how long to keep quiet from now.

        The ROV sends the missing trunks in index order, so those above the highest
        one seen are still to come (up to trunk 63 while the image's length is
        unknown). The quiet lasts while any are, through one lost transmission but
        not longer: past the ROV's heartbeat timeout it would start link-loss
        recovery, which costs far more than a PDU that collides with a late
        transmission.
        """
        self._seen = max(self._seen, index)
        total = MAX_TRUNKS if last_index is None else last_index + 1
        to_come = sum(1 for k in range(self._seen + 1, total) if not have >> k & 1)
        transmissions = -(-to_come // self.burst_group)
        return min(transmissions, 2) * self.burst_gap_s

    def over(self) -> None:
        """A burst ended (its last transmission, a timeout, or it never came)."""
        self.bursts += 1
