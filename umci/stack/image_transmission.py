"""Image transmission on the ROV: two image slots, the trunk each reply carries, the cancel.

The camera pipeline offers encoded images; the ROV holds the one in flight and the
next one ready behind it, so that the reply to the PDU that closes an image already
carries the next one's first trunk. The operator's EISN toggling says it closed the
image in flight (whole, or given up): the queued one takes its place and
:class:`ImageWanted` asks the camera for another. Each reply carries the trunk the
operator's RIT names; with a pipelined poll (the operator polls before it has seen
the previous reply) a request for the trunk just sent means "not seen yet", so a new
trunk goes instead, and once the whole image is out, the queued one's trunks go
ahead with the next ISN.

New image settings drop both slots (their images were coded with the old ones):
the mode goes from ``sending`` to ``cancelling``, the replies say CI, and no image
is taken until the operator's IC (which also toggles EISN, as part of the
handshake rather than as news of a delivered image) brings it back. The table is
in :mod:`umci.stack.rov_session`; the code reads :data:`TRANSITIONS`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

from umci.stack.image import make_image_object, split_trunks
from umci.stack.operator_pdu import OperatorPdu
from umci.stack.rov_pdu import RovPdu
from umci.stack.status import RovStatus


@dataclass(frozen=True)
class ImageWanted:
    """The transfer slot is free: hand the next encoded image to ``offer_image``."""


class Sending(str, enum.Enum):
    """Whether images flow, or the ROV waits for the operator to acknowledge a cancel."""

    SENDING = "sending"
    CANCELLING = "cancelling"


class SendEvent(str, enum.Enum):
    """What changes the mode (the events of :data:`TRANSITIONS`)."""

    CANCEL = "cancel"
    IC = "ic"


TRANSITIONS: dict[tuple[Sending, SendEvent], Sending] = {
    (Sending.SENDING, SendEvent.CANCEL): Sending.CANCELLING,
    (Sending.CANCELLING, SendEvent.CANCEL): Sending.CANCELLING,
    (Sending.CANCELLING, SendEvent.IC): Sending.SENDING,
}
"""(state, event) -> next state."""


class ImageTransmission:
    """The images in flight and queued, and which trunk goes next; events go to ``emit``."""

    def __init__(self, trunk_len: int, *, pipelined: bool, emit: Callable[[ImageWanted], None]):
        self.trunk_len = trunk_len
        self.pipelined = pipelined
        self.mode = Sending.SENDING
        self._emit = emit
        #: The trunks of the image in flight (None: no image).
        self.trunks: list[bytes] | None = None
        self._queued: list[bytes] | None = None
        self._last_eisn: int | None = None
        # Pipelined-poll bookkeeping, for the image in flight and for the queued one's
        # trunks sent ahead: the trunk the last reply carried (None: not one of this
        # image's) and the trunk after the highest one sent.
        self._last_sent: int | None = None
        self._fresh = 0
        self._queued_last: int | None = None
        self._queued_fresh = 0

    @property
    def cancelling(self) -> bool:
        """The replies say CI: the operator has not acknowledged the cancel yet."""
        return self.mode is Sending.CANCELLING

    @property
    def wants_image(self) -> bool:
        """A slot is free for :meth:`offer` (the one in flight or the one behind it)."""
        return not self.cancelling and (self.trunks is None or self._queued is None)

    def offer(self, image: bytes) -> bool:
        """Load an encoded image; False when both slots are full or cancelling."""
        if not self.wants_image:
            return False
        trunks = split_trunks(make_image_object(image), self.trunk_len)
        if self.trunks is None:
            self.trunks = trunks
        else:
            self._queued = trunks
        return True

    def cancel(self) -> None:
        """Drop the images in flight and queued; say CI if one was in flight."""
        if self.trunks is not None:
            self.mode = TRANSITIONS[self.mode, SendEvent.CANCEL]
        self.trunks = self._queued = None

    def next_image(self) -> None:
        """The image in flight is finished with: the queued one takes its place."""
        self.trunks, self._queued = self._queued, None
        self._last_sent, self._fresh = self._queued_last, self._queued_fresh
        self._queued_last, self._queued_fresh = None, 0
        self._emit(ImageWanted())

    def heard(self, pdu: OperatorPdu) -> None:
        """An operator PDU: its IC ends a cancel, its EISN toggling closes the image."""
        if self.cancelling and pdu.ic:
            # The acknowledgement of a cancel also toggles EISN: that toggle is part
            # of the handshake, not news of a delivered image (the original dropped an
            # image loaded in between here).
            self.mode = TRANSITIONS[self.mode, SendEvent.IC]
            self._last_eisn = pdu.eisn
            self._emit(ImageWanted())
            return
        if self._last_eisn is not None and pdu.eisn != self._last_eisn and not self.cancelling:
            # The operator finished (or gave up on) the image: on to the next one.
            self.next_image()
        self._last_eisn = pdu.eisn

    def reply(self, pdu: OperatorPdu, status: RovStatus, *, trunk: bool) -> RovPdu:
        """The reply to ``pdu``: the trunk it asks for (with ``trunk``), else the status."""
        trunks = self.trunks
        if trunks is None or not trunk:
            return RovPdu(status, ci=self.cancelling)
        k = min(pdu.rit, len(trunks) - 1)
        if self.pipelined and k == self._last_sent:
            # The operator asks for what the last reply carried: it has not seen it yet.
            if self._fresh < len(trunks):
                k = self._fresh
            elif self._queued is not None:
                return self._send_ahead(pdu, status, self._queued)
        self._last_sent = k
        self._fresh = max(self._fresh, k + 1)
        return trunk_pdu(status, trunks, k, pdu.eisn)

    def sent_in_burst(self, indices: list[int]) -> None:
        """Trunks ``indices`` of the image in flight went out in a burst."""
        self._fresh = max(self._fresh, max(indices) + 1)

    def forget_last(self) -> None:
        """After a burst the next request names exactly what is missing: none in flight."""
        self._last_sent = None

    def _send_ahead(self, pdu: OperatorPdu, status: RovStatus, queued: list[bytes]) -> RovPdu:
        """Every trunk of the image was sent: start the queued one, with the next ISN.

        The operator takes it once it has closed the current image (EISN toggled);
        if that image's last trunk was lost, the next request names it and it is sent
        again (the last reply no longer counts as its).
        """
        q = min(self._queued_fresh, len(queued) - 1)
        self._queued_last = q
        self._queued_fresh = max(self._queued_fresh, q + 1)
        self._last_sent = None
        return trunk_pdu(status, queued, q, 1 - pdu.eisn)


def trunk_pdu(status: RovStatus, trunks: list[bytes], k: int, isn: int) -> RovPdu:
    """Trunk ``k`` of an image, with ``status`` and the image's sequence bit ``isn``."""
    return RovPdu(
        status,
        ft=k == 0,
        lt=k == len(trunks) - 1,
        isn=isn,
        itsn=k,
        trunk=trunks[k],
    )
