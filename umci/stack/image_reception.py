"""Image reception on the operator: trunks in, progressive prefixes and whole images out.

Two ways an image arrives. Asked for (the operator's PDUs carry EISN, the image it
expects, and RIT, the lowest trunk it lacks; the ROV answers with that trunk), the
image is closed when whole or broken and EISN toggles, which is the ROV's cue to
send the next. Streamed (hold channel), the ROV numbers its images with its own ISN
and repeats nothing; an image is closed when the next one begins.

The ROV may drop the image it was sending (new settings): it says CI until the
operator acknowledges with IC, which toggles EISN too. The mode follows the ROV's
CI by :data:`TRANSITIONS` (the ``reception`` rows of the table in
:mod:`umci.stack.operator_session`).

Entering ``acknowledging`` drops the transfer in progress and toggles EISN; PDUs
say IC while in it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

from umci.errors import DecodeError
from umci.stack.image import Reassembly
from umci.stack.rov_pdu import RovPdu


@dataclass(frozen=True)
class ImageProgress:
    """More of the image in transfer is contiguous: ``prefix`` decodes to a coarser image."""

    sequence: int
    prefix: bytes
    time: float


@dataclass(frozen=True)
class ImageDelivered:
    """An image arrived whole, CRC checked."""

    sequence: int
    image: bytes
    time: float


@dataclass(frozen=True)
class ImageDropped:
    """An image transfer ended without a whole image (CRC failure, cancel, gaps)."""

    sequence: int
    reason: str
    time: float


ImageEvent = ImageProgress | ImageDelivered | ImageDropped


class Reception(str, enum.Enum):
    """Whether the operator asks for trunks or acknowledges the ROV's cancel."""

    REQUESTING = "requesting"
    ACKNOWLEDGING = "acknowledging"


class Ci(str, enum.Enum):
    """What a ROV PDU says about the image (the events of :data:`TRANSITIONS`)."""

    CI = "ci"
    NO_CI = "no ci"


TRANSITIONS: dict[tuple[Reception, Ci], Reception] = {
    (Reception.REQUESTING, Ci.CI): Reception.ACKNOWLEDGING,
    (Reception.REQUESTING, Ci.NO_CI): Reception.REQUESTING,
    (Reception.ACKNOWLEDGING, Ci.CI): Reception.ACKNOWLEDGING,
    (Reception.ACKNOWLEDGING, Ci.NO_CI): Reception.REQUESTING,
}
"""(state, event) -> next state."""


class ImageReception:
    """The image the operator is receiving from one ROV; events go to ``emit``."""

    def __init__(self, trunk_len: int, emit: Callable[[ImageEvent], None]):
        self.trunk_len = trunk_len
        self.mode = Reception.REQUESTING
        #: The image the operator expects (toggles when one is closed).
        self.eisn = 0
        self._emit = emit
        self._image = Reassembly(trunk_len)
        self._sequence = 0
        self._shown = 0
        # The ROV's ISN in the hold stream (None until the stream's first trunk).
        self._stream_isn: int | None = None

    @property
    def ic(self) -> bool:
        """The PDUs acknowledge the ROV's cancel."""
        return self.mode is Reception.ACKNOWLEDGING

    @property
    def rit(self) -> int:
        """The trunk to ask for: the lowest missing one (63 at most, the field's range)."""
        return min(self._image.lowest_missing, 63)

    @property
    def bitmap(self) -> int:
        """Bit k set for each trunk k of the image in transfer already received."""
        return self._image.bitmap

    @property
    def last_index(self) -> int | None:
        """The index of the image's last trunk, once known."""
        return self._image.last_index

    def receive(self, pdu: RovPdu, now: float) -> None:
        """A PDU in answer to a request: its trunk, or the ROV's cancel."""
        before = self.mode
        self.mode = TRANSITIONS[before, Ci.CI if pdu.ci else Ci.NO_CI]
        if self.mode is Reception.ACKNOWLEDGING:
            if before is Reception.REQUESTING:
                self._next_image(now, "cancelled by the ROV")
            return
        if pdu.trunk and pdu.isn == self.eisn:
            self._store(pdu, now, self._next_image)

    def start_stream(self, now: float) -> None:
        """The ROV takes the channel (hold channel): what was asked for is dropped."""
        self._stream_isn = None
        self._reset(now, "the ROV took the channel")

    def stream(self, pdu: RovPdu, now: float) -> None:
        """A PDU of the hold stream: the ROV's own ISN, nothing repeated."""
        if not pdu.trunk:
            return
        if self._stream_isn is not None and pdu.isn != self._stream_isn:
            self._reset(now, "incomplete when the next image began")
        self._stream_isn = pdu.isn
        self._store(pdu, now, self._reset)

    def end_stream(self, now: float) -> None:
        """The hold channel ended: the ROV dropped what it streamed, the next image
        starts from trunk 0."""
        self._stream_isn = None
        self._reset(now, "incomplete when the hold channel ended")

    def _store(self, pdu: RovPdu, now: float, close: Callable[[float, str | None], None]) -> None:
        """Add a trunk; ``close`` ends the transfer when it is whole or broken."""
        try:
            if not self._image.add(pdu.itsn, pdu.trunk, last=pdu.lt):
                return
        except DecodeError as exc:
            close(now, f"inconsistent trunk: {exc}")
            return
        if self._image.complete:
            try:
                image = self._image.image()
            except DecodeError as exc:
                close(now, str(exc))
                return
            self._emit(ImageDelivered(self._sequence, image, now))
            close(now, None)
            return
        prefix = self._image.prefix()
        if len(prefix) > self._shown:
            self._shown = len(prefix)
            self._emit(ImageProgress(self._sequence, prefix, now))

    def _next_image(self, now: float, dropped: str | None) -> None:
        """Close the transfer and ask for the next image: EISN toggles (the ROV's cue)."""
        self._reset(now, dropped)
        self.eisn ^= 1

    def _reset(self, now: float, dropped: str | None) -> None:
        """Forget the transfer in progress; report it if it ended without a whole image."""
        if dropped is not None and self._image.count:
            self._emit(ImageDropped(self._sequence, dropped, now))
        self._image = Reassembly(self.trunk_len)
        self._sequence += 1
        self._shown = 0
