"""Cameras, real or simulated, behind one protocol, and the image pipeline they feed.

A ROV's camera is what its scenario says (:class:`umci.config.Camera`): ``sim``, a
camera that renders the seabed from the vehicle's pose
(:class:`umci.models.seabed_camera.SeabedCamera`), or anything ``cv2.VideoCapture`` opens —
a device index, a video file, a stream URL (:class:`umci.camera.video.VideoCamera`).
The pipeline (:mod:`umci.camera.pipeline`) takes frames from either, codes them with
DEBT under the current image settings and hands them to the RCP session.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from umci import config
from umci.camera.video import VideoCamera
from umci.models.seabed_camera import SeabedCamera
from umci.stack.recovery import Position


class Camera(Protocol):
    """What the image pipeline needs of a camera."""

    #: The size of every frame ``capture`` returns.
    width: int
    height: int
    #: Frames are a function of the pose alone (a simulated camera): the pipeline may
    #: code a pose once and reuse it. A real camera's frames are never reused.
    deterministic: bool

    def capture(
        self, position: Position, heading_deg: float = 0.0, *, colour: bool = False
    ) -> np.ndarray | None:
        """The latest frame, ``height`` x ``width``, grey or BGR; None while there is none.

        A simulated camera renders the view from the pose; a real one ignores it.
        """
        ...

    def close(self) -> None:
        """Release the device (a no-op for a simulated camera)."""
        ...


def open_camera(
    camera: config.Camera | None,
    *,
    seed: int,
    seabed_depth_m: float,
    photos: Path | None = None,
) -> Camera:
    """The camera a scenario's ROV has (None: the default, a simulated 320x240 one).

    ``seed``, ``seabed_depth_m`` and ``photos`` shape a simulated camera's seabed
    (generated when ``photos`` is None); a real camera is opened lazily, on its
    first capture, so building it never blocks nor fails.
    """
    camera = camera or config.Camera()
    if camera.source == "sim":
        return SeabedCamera(
            seed, camera.width, camera.height, seabed_depth_m=seabed_depth_m, photos=photos
        )
    return VideoCamera(camera.source, camera.width, camera.height)
