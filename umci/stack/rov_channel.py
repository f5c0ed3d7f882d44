"""What the ROV sends on its own, between replies: a hold-channel stream or an image burst.

Most of the time the ROV only replies, one PDU per operator PDU. Two orders give it
the channel for a while, and the operator keeps quiet meanwhile:

- hold channel (the original's): for the order's seconds the ROV streams the
  trunks of its images one PDU every ``hold_interval_s`` (the link's air time per
  frame), each image once, numbered with its own ISN bit;
- image burst (UMCI's bulk mode): the trunks of the image in flight that the
  operator lacks, ``burst_group`` PDUs per transmission, one transmission every
  ``burst_interval_s``; the first goes out as the reply to the order, the last
  says ready again, and any operator PDU stops the burst (the operator speaks
  again, so it no longer listens).

The mode is ``replying``, ``holding`` or ``bursting``; the table is in
:mod:`umci.stack.rov_session` and the code reads :data:`TRANSITIONS`. A pair not in
the table cannot happen (an operator PDU ends a burst before its order is read, and
the operator is silent while the ROV holds the channel) and raises KeyError.
"""

from __future__ import annotations

import enum

from umci.stack.orders import ImageBurst


class Channel(str, enum.Enum):
    """What the ROV transmits besides its replies."""

    REPLYING = "replying"
    HOLDING = "holding"
    BURSTING = "bursting"


class ChannelEvent(str, enum.Enum):
    """What changes the mode (the events of :data:`TRANSITIONS`)."""

    HOLD_ORDER = "hold order"
    HOLD_OVER = "hold over"
    BURST_ORDER = "burst order"
    LAST_SENT = "last sent"
    OPERATOR_HEARD = "operator heard"


TRANSITIONS: dict[tuple[Channel, ChannelEvent], Channel] = {
    (Channel.REPLYING, ChannelEvent.HOLD_ORDER): Channel.HOLDING,
    (Channel.HOLDING, ChannelEvent.HOLD_OVER): Channel.REPLYING,
    (Channel.REPLYING, ChannelEvent.BURST_ORDER): Channel.BURSTING,
    (Channel.BURSTING, ChannelEvent.LAST_SENT): Channel.REPLYING,
    (Channel.BURSTING, ChannelEvent.OPERATOR_HEARD): Channel.REPLYING,
}
"""(state, event) -> next state."""


class RovChannel:
    """The ROV's own transmissions: the mode, and the hold stream's or the burst's state."""

    def __init__(self, *, hold_interval_s: float, burst_group: int, burst_interval_s: float):
        self.hold_interval_s = hold_interval_s
        self.burst_group = max(burst_group, 1)
        self.burst_interval_s = burst_interval_s
        self.mode = Channel.REPLYING
        # The hold stream: its end, its next PDU, the trunk that PDU carries, and the
        # stream's own image bit (kept from one hold to the next).
        self.hold_until = 0.0
        self.hold_next = 0.0
        self._hold_trunk = 0
        self._hold_isn = 0
        # The burst: its image, the trunks still to send, its ISN, the next transmission.
        self.burst_trunks: list[bytes] = []
        self.burst_isn = 0
        self.burst_next = 0.0
        self._to_send: list[int] = []

    def take(self, event: ChannelEvent) -> None:
        """Move by the table."""
        self.mode = TRANSITIONS[self.mode, event]

    def next_timer(self) -> float | None:
        """The next hold PDU (or the hold's end) or burst transmission; None while the
        ROV only replies."""
        if self.mode is Channel.HOLDING:
            return min(self.hold_next, self.hold_until)
        if self.mode is Channel.BURSTING:
            return self.burst_next
        return None

    # --- hold channel -----------------------------------------------------------------

    def start_hold(self, now: float, seconds: float) -> None:
        """Stream for ``seconds``; the reply to the order (with the flipped EOID) goes first."""
        self.take(ChannelEvent.HOLD_ORDER)
        self.hold_until = now + seconds
        self.hold_next = now + self.hold_interval_s
        self._hold_trunk = 0

    def hold_trunk(self, count: int) -> tuple[int, int, bool]:
        """The trunk the next hold PDU carries of an image of ``count`` trunks: its index,
        the stream's ISN for it, and whether it is the image's last (the stream moves on
        to the next image: nothing is repeated)."""
        self.hold_next += self.hold_interval_s
        k, isn = self._hold_trunk, self._hold_isn
        self._hold_trunk += 1
        last = self._hold_trunk == count
        if last:
            self._hold_trunk = 0
            self._hold_isn ^= 1
        return k, isn, last

    def skip_hold_pdu(self) -> None:
        """No image to stream: the slot passes."""
        self.hold_next += self.hold_interval_s

    def end_hold(self) -> None:
        """The hold's time is up."""
        self.take(ChannelEvent.HOLD_OVER)
        self._hold_trunk = 0

    # --- image burst ------------------------------------------------------------------

    def start_burst(self, order: ImageBurst, trunks: list[bytes], isn: int) -> bool:
        """Queue every trunk of ``trunks`` that ``order`` says is missing; False (and no
        burst) when none is."""
        to_send = [k for k in range(len(trunks)) if not order.have >> k & 1]
        self.burst_trunks, self.burst_isn = trunks, isn
        self._to_send = to_send
        if to_send:
            self.take(ChannelEvent.BURST_ORDER)
        return bool(to_send)

    def next_group(self, now: float) -> tuple[list[int], bool]:
        """The trunks of the next transmission, and whether it is the burst's last
        (the burst is then over)."""
        group = self._to_send[: self.burst_group]
        del self._to_send[: len(group)]
        last = not self._to_send
        if last:
            self.take(ChannelEvent.LAST_SENT)
        self.burst_next = now + self.burst_interval_s
        return group, last

    def stop_burst(self) -> None:
        """The operator spoke: the burst stops where it is."""
        self.take(ChannelEvent.OPERATOR_HEARD)
        self._to_send = []
