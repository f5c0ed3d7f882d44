"""The ROV's image pipeline: capture → DEBT with the current settings → the RCP transfer.

The operator's ImageSettings order (byte size, region of interest, ROI shift, grey
or colour) decides how every later frame is coded. A change also makes the images
already handed to the session — in flight and queued, coded with the old settings —
worthless, so they are dropped and the operator told (CI/IC): once per change. The
original compared each new frame's size with the setting and cancelled on a
mismatch, so an encoder that came out under the budget cancelled the image in
flight on every frame (``reference/original-umci.md`` §8.2); here only a settings
order that changes the coding cancels, and frames never do.

A simulated camera's frame is a function of the pose, so poses are snapped to a grid
and each (pose, coding) is encoded once: a vehicle holding station sees the same few
views again, and DEBT's ~20 ms an image would otherwise dominate an hour of
virtual time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from umci.camera import Camera
from umci.codecs import debt
from umci.stack.orders import ImageSettings
from umci.stack.recovery import Position
from umci.stack.rov_session import RovSession

#: The grid a simulated camera's poses are snapped to: position (m) and heading (deg).
GRID_M = 0.25
HEADING_GRID_DEG = 5
#: Encoded views kept per ROV (a few KB each).
ENCODED_CACHE = 256


@dataclass(frozen=True)
class Coding:
    """What the settings mean for DEBT, for this camera and this session's trunks."""

    #: Bytes to code into: the requested size filled up to whole trunks.
    budget: int
    #: The region of interest clipped to the frame; empty when it has no effect.
    roi: tuple[debt.Rect, ...]
    shift: int
    colour: bool


class ImagePipeline:
    """Frames from ``camera``, coded under the current settings, offered to ``session``."""

    def __init__(
        self,
        camera: Camera,
        session: RovSession,
        settings: ImageSettings,
        *,
        fps: float,
        cache_size: int = ENCODED_CACHE,
    ):
        """``settings`` are the ones in force before any order; their size is also the
        default an order with size 0 gets. ``fps`` caps how often a frame is taken."""
        self.camera = camera
        self.session = session
        self.settings = settings
        self._default_bytes = settings.size_bytes
        self._interval_s = 1 / fps
        self._next_capture = -math.inf
        self._cache_size = cache_size
        self._encoded: dict[tuple[object, ...], bytes] = {}

    def coding(self, settings: ImageSettings) -> Coding:
        """DEBT's arguments for ``settings``."""
        budget = self.session.image_budget(settings.size_bytes or self._default_bytes)
        x0, y0, x1, y1 = settings.roi
        w, h = self.camera.width, self.camera.height
        rect = (min(x0, w), min(y0, h), min(x1, w), min(y1, h))
        useful = settings.shift > 0 and rect[2] > rect[0] and rect[3] > rect[1]
        return Coding(
            budget=budget,
            roi=(rect,) if useful else (),
            shift=settings.shift if useful else 0,
            colour=not settings.mono,
        )

    def apply(self, order: ImageSettings) -> None:
        """An ImageSettings order was executed: code later frames by it, and drop the
        images coded the old way — once, and only if the coding changes.

        The session cancels by itself when an order differs from its previous one,
        but before the first order it has none to compare with: cancelling for that
        one (it may differ from the settings the pipeline started with) is left to
        this pipeline. Cancelling twice is harmless: once the session has dropped its
        images there is nothing left to cancel, and the operator sees one cancel.
        """
        if self.coding(order) != self.coding(self.settings):
            self.session.cancel_image()
        self.settings = order

    def offer(self, now: float, position: Position, heading_deg: float) -> bytes | None:
        """If the session has a free slot and a frame is due, code one and hand it over.

        Returns the image offered, or None (no slot, not due, no frame yet).
        """
        if not self.session.wants_image or now < self._next_capture:
            return None
        coding = self.coding(self.settings)
        if self.camera.deterministic:
            image = self._cached(coding, position, heading_deg)
        else:
            frame = self.camera.capture(position, heading_deg, colour=coding.colour)
            image = None if frame is None else encode(frame, coding)
        if image is None or not self.session.offer_image(image):
            return None
        self._next_capture = now + self._interval_s
        return image

    def _cached(self, coding: Coding, position: Position, heading_deg: float) -> bytes | None:
        key = (
            round(position.north_m / GRID_M),
            round(position.east_m / GRID_M),
            round(position.down_m / GRID_M),
            round(heading_deg / HEADING_GRID_DEG) % (360 // HEADING_GRID_DEG),
            coding,
        )
        image = self._encoded.get(key)
        if image is None:
            snapped = Position(key[0] * GRID_M, key[1] * GRID_M, key[2] * GRID_M)
            frame = self.camera.capture(snapped, key[3] * HEADING_GRID_DEG, colour=coding.colour)
            if frame is None:
                return None
            image = encode(frame, coding)
            if len(self._encoded) >= self._cache_size:
                self._encoded.pop(next(iter(self._encoded)))
            self._encoded[key] = image
        return image


def encode(frame: np.ndarray, coding: Coding) -> bytes:
    """``frame`` coded with DEBT as ``coding`` says."""
    return debt.encode(
        frame, coding.budget, roi=list(coding.roi), roi_shift=coding.shift, mono=not coding.colour
    )
