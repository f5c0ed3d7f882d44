"""A simulated camera: what a downward-looking camera on the vehicle sees of the seabed.

The seabed is a flat, wrapping texture at a fixed depth. By default it is generated
(seeded noise at several scales, so it has texture at every size the coder cares
about, in the blue-green cast of water), because the project may ship no
photographs it does not own; given a directory of photographs it is a mosaic of
them instead (tests and benchmarks use the shared underwater photos that way).

The view follows the vehicle's pose, so the images change as the ROV moves: it pans
with the position, zooms with the altitude (the camera's field of view is fixed, so
the ground it covers grows with the distance to the bottom) and turns with the
heading (the top of the image is straight ahead).
"""

from __future__ import annotations

import functools
import math
import threading
from pathlib import Path

import cv2
import numpy as np

from umci.errors import UmciError
from umci.stack.recovery import Position

#: The seabed texture's resolution: 1 cm a pixel, finer than the camera sees from 2 m.
PIXELS_PER_METRE = 100
#: The texture's side in pixels (20 m of seabed before it repeats).
FLOOR_PIXELS = 2048
#: Horizontal field of view of a BlueROV-class low-light camera behind a flat port.
FOV_DEG = 60.0
#: Closer than this the camera would be on the bottom; the view stops zooming.
MIN_ALTITUDE_M = 0.2
#: Where the seabed is when nobody says: a ROV at the surface sees it from 30 m.
SEABED_DEPTH_M = 30.0
#: Photographs the mosaic takes (what ``cv2.imread`` reads).
PHOTO_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff"})
#: Pyramid levels stop at this side: below it a view is only a few pixels of texture.
SMALLEST_LEVEL = 64


class SeabedError(UmciError, ValueError):
    """A seabed that cannot be built (no photographs in the directory given)."""


class SeabedCamera:
    """Views of a seabed from the vehicle's pose, grey or BGR, ``width`` x ``height``.

    Views are a function of the pose only (``deterministic``), which is what lets the
    image pipeline encode each pose once and reuse it.
    """

    deterministic = True

    def __init__(
        self,
        seed: int,
        width: int = 320,
        height: int = 240,
        size: int = FLOOR_PIXELS,
        *,
        seabed_depth_m: float = SEABED_DEPTH_M,
        photos: Path | None = None,
        fov_deg: float = FOV_DEG,
    ):
        self.width, self.height = width, height
        self.seabed_depth_m = seabed_depth_m
        self._tan_half_fov = math.tan(math.radians(fov_deg) / 2)
        self._levels = seabed_levels(seed, size, photos)

    @property
    def floor(self) -> np.ndarray:
        """The seabed texture (BGR, ``PIXELS_PER_METRE`` pixels a metre, wrapping)."""
        return self._levels[0]

    def metres_per_pixel(self, down_m: float) -> float:
        """Ground size of one image pixel with the camera at depth ``down_m``."""
        altitude = max(self.seabed_depth_m - down_m, MIN_ALTITUDE_M)
        return 2 * altitude * self._tan_half_fov / self.width

    def capture(
        self, position: Position, heading_deg: float = 0.0, *, colour: bool = False
    ) -> np.ndarray:
        """The view from ``position`` looking down, the image's top towards ``heading_deg``.

        North is up and east right at heading 0; a heading of 90 turns the image so
        that east is up (the heading-0 view rotated a quarter turn anticlockwise).
        """
        # Floor pixels per image pixel; past 1 the texture would alias, so sample a
        # pyramid level that is at most 2x coarser than the view.
        step = self.metres_per_pixel(position.down_m) * PIXELS_PER_METRE
        level = min(max(math.floor(math.log2(step)), 0), len(self._levels) - 1)
        floor = self._levels[level]
        side = floor.shape[0]
        scale = step / 2**level
        col = position.east_m * PIXELS_PER_METRE / 2**level % side
        row = -position.north_m * PIXELS_PER_METRE / 2**level % side
        yaw = math.radians(heading_deg)
        cos, sin = scale * math.cos(yaw), scale * math.sin(yaw)
        cx, cy = (self.width - 1) / 2, (self.height - 1) / 2
        # Image pixel (u, v) -> floor pixel: u runs to starboard, -v straight ahead.
        inverse = np.array(
            [
                [cos, -sin, col - cos * cx + sin * cy],
                [sin, cos, row - sin * cx - cos * cy],
            ]
        )
        view = cv2.warpAffine(
            floor,
            inverse,
            (self.width, self.height),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_WRAP,
        )
        return view if colour else cv2.cvtColor(view, cv2.COLOR_BGR2GRAY)

    def close(self) -> None:
        """Nothing to release (the camera protocol's; a real camera stops its reader)."""


#: Held while a seabed is built: see :func:`seabed_levels`.
_BUILDING = threading.Lock()


def seabed_levels(seed: int, size: int, photos: Path | None) -> tuple[np.ndarray, ...]:
    """The seabed's pyramid (read-only), built once per process and shared.

    The ROVs of one world see one seabed: the cameras share its ~16 MB. ``lru_cache``
    alone lets threads that ask at once each build it (a pack's seven ROV agents start
    together, and seven builds of 0.25 s of CPU each delayed their first statuses), so
    one thread builds while the others wait for it.
    """
    with _BUILDING:
        return _levels(seed, size, photos)


@functools.lru_cache(maxsize=4)
def _levels(seed: int, size: int, photos: Path | None) -> tuple[np.ndarray, ...]:
    floor = generated_seabed(seed, size) if photos is None else photo_seabed(photos, seed, size)
    levels = _pyramid(floor)
    for level in levels:
        level.flags.writeable = False
    return tuple(levels)


def generated_seabed(seed: int, size: int = FLOOR_PIXELS) -> np.ndarray:
    """A seeded texture of relief at four scales that wraps seamlessly, BGR, blue-green."""
    rng = np.random.default_rng(seed)
    relief = np.zeros((size, size), np.float32)
    for cells, weight in ((8, 60.0), (32, 25.0), (128, 12.0), (size, 6.0)):
        relief += weight * _periodic_noise(rng, cells, size)
    light = np.clip(110 + relief, 0, 255)
    # Water takes red first, then green: a sand bottom a few metres down reads blue-green.
    # One channel at a time, in place: a node restart waits for this texture.
    floor = np.empty((size, size, 3), np.uint8)
    channel = np.empty_like(light)
    for c, (gain, offset) in enumerate(((0.95, 40.0), (0.9, 25.0), (0.6, 0.0))):
        np.multiply(light, np.float32(gain), out=channel)
        channel += np.float32(offset)
        np.clip(channel, 0, 255, out=channel)
        floor[..., c] = channel
    return floor


def _periodic_noise(rng: np.random.Generator, cells: int, size: int) -> np.ndarray:
    """Unit noise on a ``cells`` grid, smoothly upsampled to ``size`` and wrapping."""
    grid = rng.normal(0, 1, (cells, cells)).astype(np.float32)
    if cells >= size:
        return grid
    factor = size // cells
    # Interpolate across the wrap too: pad with the opposite edges, crop the margin.
    padded = cv2.copyMakeBorder(grid, 2, 2, 2, 2, cv2.BORDER_WRAP)
    up = cv2.resize(padded, ((cells + 4) * factor,) * 2, interpolation=cv2.INTER_CUBIC)
    return up[2 * factor : 2 * factor + size, 2 * factor : 2 * factor + size]


def photo_seabed(directory: Path, seed: int, size: int = FLOOR_PIXELS) -> np.ndarray:
    """A mosaic of the photographs in ``directory``: a square grid of square tiles.

    The grid has a power-of-two side with at least as many cells as photographs, so
    every photograph appears and some repeat; the seed shuffles them and turns or
    mirrors each tile, so a repeat does not read as a copy next to its twin.
    """
    photos = []
    for path in sorted(Path(directory).iterdir()):
        if path.suffix.lower() in PHOTO_SUFFIXES:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is not None:
                photos.append(image)
    if not photos:
        raise SeabedError(f"{directory}: no photographs ({', '.join(sorted(PHOTO_SUFFIXES))})")
    side = 2 ** math.ceil(math.log2(math.sqrt(len(photos))))
    tile = size // side
    rng = np.random.default_rng(seed)
    order = rng.permutation(side * side) % len(photos)
    floor = np.empty((tile * side, tile * side, 3), np.uint8)
    for cell, index in enumerate(order):
        square = _centre_square(photos[index])
        square = cv2.resize(square, (tile, tile), interpolation=cv2.INTER_AREA)
        square = np.rot90(square, int(rng.integers(4)))
        if rng.integers(2):
            square = square[:, ::-1]
        r, c = divmod(cell, side)
        floor[r * tile : (r + 1) * tile, c * tile : (c + 1) * tile] = square
    return floor


def _centre_square(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    s = min(h, w)
    return image[(h - s) // 2 : (h - s) // 2 + s, (w - s) // 2 : (w - s) // 2 + s]


def _pyramid(floor: np.ndarray) -> list[np.ndarray]:
    """The texture halved while it stays even and above SMALLEST_LEVEL, wrapping at the edges."""
    levels = [np.ascontiguousarray(floor)]
    while levels[-1].shape[0] % 2 == 0 and levels[-1].shape[0] // 2 >= SMALLEST_LEVEL:
        padded = cv2.copyMakeBorder(levels[-1], 4, 4, 4, 4, cv2.BORDER_WRAP)
        half = levels[-1].shape[0] // 2
        levels.append(np.ascontiguousarray(cv2.pyrDown(padded)[2 : 2 + half, 2 : 2 + half]))
    return levels
