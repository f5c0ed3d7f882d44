"""Cameras and the image pipeline: the simulated view follows the pose, a real OpenCV
source gives frames of the configured size and survives failing, and a settings
change cancels the image in flight exactly once."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.test_debt import PHOTOS, needs_photos
from tests.test_rcp import CYCLE, Pair
from umci import config
from umci.camera import open_camera
from umci.camera.pipeline import GRID_M, ImagePipeline
from umci.camera.video import VideoCamera
from umci.codecs import debt
from umci.models import seabed_camera as simcam
from umci.models.seabed_camera import SeabedCamera
from umci.stack.operator_session import ImageDelivered, ImageDropped
from umci.stack.orders import ImageSettings
from umci.stack.recovery import Position
from umci.stack.rov_pdu import decode_rov_pdu
from umci.stack.rov_session import Execute

#: How long a test waits for a camera's reader thread to do something.
PATIENCE_S = 10.0


def wait_for(condition: Callable[[], object]) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def above(camera: SeabedCamera, altitude_m: float, north_m: float = 0.0, east_m: float = 0.0):
    return Position(north_m, east_m, camera.seabed_depth_m - altitude_m)


def mean_abs(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


# --- the simulated camera ---------------------------------------------------------


def test_the_view_pans_with_the_position() -> None:
    camera = SeabedCamera(seed=1)
    here = above(camera, 2.0)
    pixels = camera.width // 8
    step_m = pixels * camera.metres_per_pixel(here.down_m)
    view = camera.capture(here)
    east = camera.capture(Position(here.north_m, here.east_m + step_m, here.down_m))
    north = camera.capture(Position(here.north_m + step_m, here.east_m, here.down_m))
    # Going east moves the ground left in the image; going north moves it down.
    assert mean_abs(east[:, :-pixels], view[:, pixels:]) < 1
    assert mean_abs(north[pixels:], view[:-pixels]) < 1
    assert mean_abs(east, view) > 10 * mean_abs(east[:, :-pixels], view[:, pixels:]) + 1


def test_the_same_ground_feature_gets_smaller_when_higher(tmp_path: Path) -> None:
    # A seabed of one photograph: a bright disc on a dark bottom.
    size = simcam.FLOOR_PIXELS
    photo = np.zeros((size, size, 3), np.uint8)
    cv2.circle(photo, (size // 2, size // 2), size // 32, (255, 255, 255), -1)
    cv2.imwrite(str(tmp_path / "disc.png"), photo)
    camera = SeabedCamera(seed=1, photos=tmp_path)
    centre_m = size / 2 / simcam.PIXELS_PER_METRE
    low, high = 3.0, 6.0

    def disc_area(altitude_m: float) -> int:
        view = camera.capture(above(camera, altitude_m, north_m=-centre_m, east_m=centre_m))
        assert view[0, 0] < 128
        assert view[-1, -1] < 128
        return int((view > 128).sum())

    assert disc_area(high) / disc_area(low) == pytest.approx((low / high) ** 2, rel=0.05)


def test_at_heading_90_the_view_is_the_heading_0_view_turned_a_quarter() -> None:
    camera = SeabedCamera(seed=2)
    here = above(camera, 2.5, north_m=3.0, east_m=-7.0)
    side = min(camera.width, camera.height)
    x0, y0 = (camera.width - side) // 2, (camera.height - side) // 2

    def square(heading_deg: float) -> np.ndarray:
        return camera.capture(here, heading_deg)[y0 : y0 + side, x0 : x0 + side]

    north, east = square(0), square(90)
    turned = mean_abs(east, np.rot90(north))  # anticlockwise: what was east is up
    assert turned < 1
    assert mean_abs(east, north) > 10 * turned + 1


def test_colour_views_and_their_grey() -> None:
    camera = SeabedCamera(seed=3, width=160, height=120)
    here = above(camera, 2.0)
    colour = camera.capture(here, 30, colour=True)
    assert colour.shape == (camera.height, camera.width, 3)
    np.testing.assert_array_equal(
        camera.capture(here, 30), cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    )


@needs_photos
def test_a_seabed_mosaicked_from_the_underwater_photos() -> None:
    camera = SeabedCamera(seed=1, photos=PHOTOS)
    files = [p for p in PHOTOS.iterdir() if p.suffix.lower() in simcam.PHOTO_SUFFIXES]
    side = 2 ** math.ceil(math.log2(math.sqrt(len(files))))
    tile = camera.floor.shape[0] // side
    # Every cell of the mosaic is one of the photos, centre square, turned or mirrored.
    tiles = []
    for path in files:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        s = min(image.shape[:2])
        y, x = (image.shape[0] - s) // 2, (image.shape[1] - s) // 2
        square = cv2.resize(image[y : y + s, x : x + s], (tile, tile), interpolation=cv2.INTER_AREA)
        tiles += [np.rot90(t, k) for t in (square, square[:, ::-1]) for k in range(4)]
    for r in range(side):
        for c in range(side):
            cell = camera.floor[r * tile : (r + 1) * tile, c * tile : (c + 1) * tile]
            assert any(np.array_equal(cell, t) for t in tiles), (r, c)
    # And the ROV sees it change as it moves.
    views = [camera.capture(above(camera, 2.0, east_m=k * 1.5), colour=True) for k in range(3)]
    assert mean_abs(views[0], views[1]) > 0
    assert mean_abs(views[1], views[2]) > 0


# --- real cameras -----------------------------------------------------------------


def write_video(path: Path, frames: int, width: int, height: int) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (width, height))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG in AVI")
    for k in range(frames):
        frame = np.zeros((height, width, 3), np.uint8)
        cv2.circle(
            frame, (width * (k + 1) // (frames + 1), height // 2), height // 4, (0, 200, 255), -1
        )
        writer.write(frame)
    writer.release()


@pytest.mark.realtime
def test_a_video_file_gives_frames_of_the_configured_size(tmp_path: Path) -> None:
    path = tmp_path / "dive.avi"
    write_video(path, frames=20, width=640, height=360)  # 16:9 into a 4:3 camera
    camera = open_camera(
        config.Camera(source=str(path), width=160, height=120), seed=1, seabed_depth_m=0
    )
    assert isinstance(camera, VideoCamera)
    try:
        wait_for(lambda: camera.capture() is not None)
        grey, colour = camera.capture(), camera.capture(colour=True)
        assert grey is not None
        assert grey.shape == (camera.height, camera.width)
        assert colour is not None
        assert colour.shape == (camera.height, camera.width, 3)
        first = camera.frames_read
        wait_for(lambda: camera.frames_read > first)  # it plays on: the latest frame moves
    finally:
        camera.close()


@pytest.mark.realtime
def test_a_missing_source_is_reported_and_opened_once_it_appears(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "later.avi"
    camera = VideoCamera(str(path), 160, 120, retry_s=0.05, max_retry_s=0.2)
    try:
        with caplog.at_level(logging.WARNING, logger="umci.camera.video"):
            assert camera.capture() is None
            wait_for(lambda: camera.error is not None)
            assert str(path) in (camera.error or "")
            assert "no such file" in (camera.error or "")
            wait_for(lambda: len(caplog.records) >= 2)  # tried again, and said so again
        assert all(str(path) in r.getMessage() for r in caplog.records)
        # It appears whole (written aside, then renamed), as a copied file would.
        write_video(tmp_path / "partial.avi", frames=50, width=160, height=120)
        (tmp_path / "partial.avi").replace(path)
        wait_for(lambda: camera.capture() is not None)
        assert camera.error is None
    finally:
        camera.close()


def test_the_scenario_chooses_the_camera() -> None:
    sim = open_camera(config.Camera(width=160, height=120), seed=1, seabed_depth_m=30)
    assert isinstance(sim, SeabedCamera)
    assert (sim.width, sim.height) == (160, 120)
    assert isinstance(open_camera(None, seed=1, seabed_depth_m=30), SeabedCamera)
    device = open_camera(config.Camera(source=0), seed=1, seabed_depth_m=30)
    assert isinstance(device, VideoCamera)
    assert device.source == 0


# --- the pipeline -----------------------------------------------------------------


class Rig:
    """A simulated camera on a ROV session talking to an operator session.

    A cancel is what the operator sees: the ROV's replies raising CI.
    """

    def __init__(self, start: ImageSettings):
        self.pair = Pair()
        self.camera = SeabedCamera(seed=4)
        self.pipeline = ImagePipeline(self.camera, self.pair.rov, start, fps=1 / CYCLE)
        self.east_m = 0.0
        self._seen = 0
        #: When each reply raised CI (a cancel began).
        self.cancel_times: list[float] = []
        self._ci = False
        receive = self.pair.op.receive

        def spy(data: bytes, now: float) -> None:
            ci = decode_rov_pdu(data).ci
            if ci and not self._ci:
                self.cancel_times.append(now)
            self._ci = ci
            receive(data, now)

        self.pair.op.receive = spy  # type: ignore[method-assign]

    def run(self, cycles: int) -> None:
        """Cycles of the link; the ROV drifts east, so every image is a new frame."""
        for _ in range(cycles):
            self.pair.cycle()
            for event in self.pair.rov_events[self._seen :]:
                if isinstance(event, Execute) and isinstance(event.order, ImageSettings):
                    self.pipeline.apply(event.order)
            self._seen = len(self.pair.rov_events)
            self.east_m += GRID_M
            self.pipeline.offer(self.pair.now, above(self.camera, 2.0, east_m=self.east_m), 0)

    def delivered(self, since: float = -math.inf) -> list[bytes]:
        events = self.pair.op_events
        return [e.image for e in events if isinstance(e, ImageDelivered) and e.time > since]

    def cancels(self) -> int:
        drops = [e.reason for e in self.pair.op_events if isinstance(e, ImageDropped)]
        assert set(drops) <= {"cancelled by the ROV"}  # nothing else goes wrong
        return len(self.cancel_times)

    def settle(self, settings: ImageSettings) -> list[debt.StreamInfo]:
        """Submit ``settings`` and run until three more images arrived (the last ones its)."""
        self.pair.op.submit(settings, self.pair.now)
        before = len(self.delivered())
        for _ in range(400):
            self.run(1)
            if len(self.delivered()) >= before + 3:
                break
        return [debt.read_header(image) for image in self.delivered()[before:]]


def test_a_settings_change_cancels_the_image_in_flight_once() -> None:
    start = ImageSettings(size_bytes=398)
    rig = Rig(start)
    rig.run(60)
    assert rig.delivered()
    assert rig.cancels() == 0  # new frames never cancel

    # The first order: the session has no settings to compare with, the pipeline has.
    roi = ImageSettings(roi=(40, 30, 200, 150), shift=3, mono=True, size_bytes=798)
    after = rig.settle(roi)
    assert rig.cancels() == 1
    assert after[-1].roi == (roi.roi,)
    assert after[-1].roi_shift == roi.shift

    again = rig.settle(roi)  # the same settings again: nothing to cancel
    assert rig.cancels() == 1
    assert all(i.roi == (roi.roi,) for i in again)

    # A region past the frame's edge is clipped to it; colour is asked for.
    wide = ImageSettings(roi=(160, 120, 1023, 1023), shift=2, mono=False, size_bytes=1198)
    after = rig.settle(wide)
    assert rig.cancels() == 2
    clipped = (160, 120, rig.camera.width, rig.camera.height)
    assert after[-1].roi == (clipped,)
    assert after[-1].colour


def test_only_images_made_with_the_new_settings_follow_the_cancel() -> None:
    rig = Rig(ImageSettings(size_bytes=398))
    rig.run(30)
    new = ImageSettings(roi=(0, 0, 80, 60), shift=4, size_bytes=598)
    rig.settle(new)
    assert rig.cancels() == 1
    later = rig.delivered(since=rig.cancel_times[0])
    assert later
    for image in later:
        assert debt.read_header(image).roi == (new.roi,)
        assert len(image) <= rig.pair.rov.image_budget(new.size_bytes)


class Counting:
    """A camera that counts its captures."""

    def __init__(self, inner: SeabedCamera, deterministic: bool):
        self.inner, self.deterministic = inner, deterministic
        self.width, self.height = inner.width, inner.height
        self.captures = 0

    def capture(self, position: Position, heading_deg: float = 0.0, *, colour: bool = False):
        self.captures += 1
        return self.inner.capture(position, heading_deg, colour=colour)

    def close(self) -> None:
        self.inner.close()


@pytest.mark.parametrize("deterministic", [True, False])
def test_a_simulated_pose_is_coded_once_a_real_frame_every_time(deterministic: bool) -> None:
    pair = Pair()
    camera = Counting(SeabedCamera(seed=5, width=64, height=48), deterministic)
    pipeline = ImagePipeline(camera, pair.rov, ImageSettings(size_bytes=98), fps=1 / CYCLE)
    here = above(camera.inner, 2.0)
    offered = []
    for _ in range(40):
        pair.cycle()
        image = pipeline.offer(pair.now, here, 0)
        if image is not None:
            offered.append(image)
    assert len(offered) > 2
    assert camera.captures == (1 if deterministic else len(offered))
