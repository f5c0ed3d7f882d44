"""A simulated camera: views of a synthetic seabed from where the vehicle is.

The seabed is generated (seeded noise at several scales, so it has texture at every
size the coder cares about) rather than taken from photographs the project may not
ship. The view pans with the vehicle's position, so consecutive images differ as
the ROV moves; a later issue adds zoom with altitude and rotation with heading.
"""

from __future__ import annotations

import cv2
import numpy as np

from umci.stack.recovery import Position

PIXELS_PER_METRE = 40


class SeabedCamera:
    """Grey 320x240 views of a seeded synthetic seabed."""

    def __init__(self, seed: int, width: int = 320, height: int = 240, size: int = 1024):
        rng = np.random.default_rng(seed)
        floor = np.zeros((size, size))
        for scale, weight in ((8, 60.0), (32, 25.0), (128, 12.0), (size, 6.0)):
            layer = rng.normal(0, 1, (scale, scale)).astype(np.float32)
            floor += weight * cv2.resize(layer, (size, size), interpolation=cv2.INTER_CUBIC)
        self.floor = np.clip(110 + floor, 0, 255).astype(np.uint8)
        self.width, self.height = width, height

    def capture(self, position: Position) -> np.ndarray:
        """The view from ``position`` (the seabed wraps around)."""
        size = self.floor.shape[0]
        x0 = int(position.east_m * PIXELS_PER_METRE) % size
        y0 = int(-position.north_m * PIXELS_PER_METRE) % size
        ys = (np.arange(self.height) + y0) % size
        xs = (np.arange(self.width) + x0) % size
        return np.ascontiguousarray(self.floor[np.ix_(ys, xs)])
