"""A real camera: whatever ``cv2.VideoCapture`` opens — a device index, a file, a URL.

Opening a device or a stream can take seconds and reading one blocks until the next
frame, so a reader thread does both, off the agent's event loop, and keeps only the
latest frame: the pipeline wants what the camera sees now, not the backlog OpenCV
buffers. When the source cannot be opened or stops giving frames (a camera
unplugged, a stream down, a file at its end) the reader says why — in the log and in
:attr:`VideoCamera.error` — and opens it again after a delay that doubles up to a
ceiling, so a camera that comes back is picked up without restarting the agent. A
file therefore plays in a loop, at its own frame rate.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

import cv2
import numpy as np

from umci.stack.recovery import Position

log = logging.getLogger(__name__)

#: First delay before opening a failed source again, and the ceiling it doubles to.
RETRY_S = 1.0
MAX_RETRY_S = 30.0
#: Playback rate of a file that does not say its own.
FILE_FPS = 25.0
#: How long ``close`` waits for the reader (a blocked read returns within a frame).
CLOSE_TIMEOUT_S = 5.0


class VideoCamera:
    """An OpenCV source as a :class:`umci.camera.Camera`: frames ``width`` x ``height``."""

    deterministic = False

    def __init__(
        self,
        source: int | str,
        width: int = 320,
        height: int = 240,
        *,
        retry_s: float = RETRY_S,
        max_retry_s: float = MAX_RETRY_S,
    ):
        self.source = source
        self.width, self.height = width, height
        self.retry_s, self.max_retry_s = retry_s, max_retry_s
        #: Frames read from the source since the camera was built.
        self.frames_read = 0
        self._lock = threading.Lock()
        self._latest: np.ndarray | None = None
        self._error: str | None = None
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None

    @property
    def error(self) -> str | None:
        """Why there is no frame now (the source failed); None while frames come."""
        with self._lock:
            return self._error

    def capture(
        self, position: Position | None = None, heading_deg: float = 0.0, *, colour: bool = False
    ) -> np.ndarray | None:
        """The latest frame, cropped to the configured aspect and resized; None if none.

        The first call opens the source (in the reader thread), so it returns None;
        so does every call while the source is failing. The pose is not used.
        """
        if self._reader is None:
            self._reader = threading.Thread(
                target=self._read, name=f"camera {self.source!r}", daemon=True
            )
            self._reader.start()
        with self._lock:
            frame = self._latest
        return None if frame is None else _fit(frame, self.width, self.height, colour)

    def close(self) -> None:
        """Stop the reader and release the source."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join(CLOSE_TIMEOUT_S)

    def _read(self) -> None:
        delay = self.retry_s
        while not self._stop.is_set():
            capture = cv2.VideoCapture(self.source)
            try:
                if capture.isOpened():
                    before = self.frames_read
                    problem = self._stream(capture)
                    if self.frames_read > before:
                        delay = self.retry_s  # it worked for a while: start the backoff afresh
                else:
                    problem = f"cannot open it{_hint(self.source)}"
            finally:
                capture.release()
            if self._stop.is_set():
                return
            message = f"camera {self.source!r}: {problem}"
            with self._lock:
                self._latest, self._error = None, message
            log.warning("%s; trying again in %.1f s", message, delay)
            self._stop.wait(delay)
            delay = min(2 * delay, self.max_retry_s)

    def _stream(self, capture: cv2.VideoCapture) -> str:
        """Read frames until the source fails (returns why) or the camera is closed."""
        # A device or a stream paces itself (a read waits for the next frame); a file
        # would be read as fast as it decodes, so it is played at its frame rate.
        pace = 0.0
        if isinstance(self.source, str) and Path(self.source).is_file():
            pace = 1 / (capture.get(cv2.CAP_PROP_FPS) or FILE_FPS)
        while not self._stop.is_set():
            ok, frame = capture.read()
            if not ok or frame is None:
                return "no frame (unplugged, stream down or end of file)"
            with self._lock:
                self._latest, self._error = frame, None
            self.frames_read += 1
            if pace:
                self._stop.wait(pace)
        return ""


def _hint(source: int | str) -> str:
    """What is most likely wrong with a source that does not open."""
    if isinstance(source, int):
        return f": no camera device {source} (or it is busy)"
    if "://" not in source and not Path(source).exists():
        return ": no such file"
    return ""


def _fit(frame: np.ndarray, width: int, height: int, colour: bool) -> np.ndarray:
    """``frame`` centre-cropped to ``width``:``height`` (no distortion), resized, grey or BGR."""
    h, w = frame.shape[:2]
    if w * height > h * width:
        keep = round(h * width / height)
        frame = frame[:, (w - keep) // 2 : (w - keep) // 2 + keep]
    elif w * height < h * width:
        keep = round(w * height / width)
        frame = frame[(h - keep) // 2 : (h - keep) // 2 + keep]
    shrink = frame.shape[1] > width
    frame = cv2.resize(
        frame, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    )
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if colour else frame
    return frame if colour else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
