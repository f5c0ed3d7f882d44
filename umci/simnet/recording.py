"""A virtual-time run as an MCAP record: the keys a swarm's recorder would have written.

``umci sim --record FILE.mcap`` writes, through the recorder's own
:class:`~umci.record.mcap_file.RecordWriter` (so the file reads with
:func:`umci.record.mcap_file.read`, replays with ``umci replay`` and carries the
Foxglove channels its tap derives), what the real-time processes publish:

* the operator agent's keys (``rov/<addr>/status``, ``image``, ``orders``, ``events``),
  built by :mod:`umci.runtime.operator_feed` as the agent builds them, the link watch
  run every :data:`~umci.runtime.operator_feed.LINK_WATCH_S` on the virtual clock and
  every image prefix rendered to PNG (the agent's worker may skip a prefix it is too
  busy for; here none is skipped);
* the channel's events on ``simnet/events``, the dicts the channel service publishes;
* each vehicle's true pose on ``<node>/nav/pose`` every :data:`POSE_INTERVAL_S`;
* each image a ROV offers to its session, as its camera saw it before DEBT coded it,
  on ``<node>/camera/offered`` (:class:`GroundTruth`): what ``umci report`` measures
  the PSNR of the operator's prefixes against. Only a simulated record holds it: the
  real-time ROV agent does not publish it (see ``docs/record.md``);
* every node's liveliness token, up from the start to the end.

Log time is virtual time in nanoseconds from the run's start. The record's metadata
(``umci``) says it is a simulated run and holds what ``umci report`` needs to rebuild
the report of ``umci sim --json``: the resolved scenario, seed, profile, script,
bit-error override and duration.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci import __version__, keys
from umci.agents.image_worker import largest_camera
from umci.camera import Camera
from umci.camera.pipeline import ENCODED_CACHE
from umci.config import Scenario, dump_scenario
from umci.errors import DecodeError, UmciError
from umci.models.channel import Trace
from umci.record.mcap_file import RecordWriter, Sample
from umci.runtime import messages
from umci.runtime.operator_feed import LINK_WATCH_S, OperatorFeed, Publication, image_payload
from umci.simnet.scheduler import Scheduler
from umci.stack.operator_session import ImageDelivered, ImageProgress, OperatorEvent
from umci.stack.recovery import Position

if TYPE_CHECKING:
    import numpy as np

    from umci.assembly.rov_core import RovCore

"""``collect(rov, events)``: what the operator's session with a ROV reported."""
#: How often a vehicle's pose is recorded: as often as the ROV agent publishes a
#: simulated vehicle's (``umci.agents.rov.POSE_INTERVAL_S``).
POSE_INTERVAL_S = 0.5
#: The metadata record's name in the file, and its ``runtime`` for a simulated run.
METADATA = "umci"
SIMULATED = "sim"


def log_time_ns(seconds: float) -> int:
    """A virtual time as an MCAP log time."""
    return round(seconds * 1_000_000_000)


class _Witness:
    """A camera that passes every call to ``camera`` and keeps the last frame it gave.

    The ROV's image pipeline captures a frame only when it codes a view it has not
    coded yet (a simulated camera's views are cached by pose), so the frame an offered
    image was coded from is either the one just captured or one captured earlier for
    the same bytes: :class:`GroundTruth` keeps those by the image's digest.
    """

    def __init__(self, camera: Camera):
        self.camera = camera
        self.width, self.height = camera.width, camera.height
        self.deterministic = camera.deterministic
        #: The frame captured since the last image offered (None: none).
        self.frame: np.ndarray | None = None

    def capture(
        self, position: Position, heading_deg: float = 0.0, *, colour: bool = False
    ) -> np.ndarray | None:
        frame = self.camera.capture(position, heading_deg, colour=colour)
        self.frame = frame
        return frame

    def close(self) -> None:
        self.camera.close()


class GroundTruth:
    """Writes, for each image ``rov`` offers, the frame it was coded from on
    ``<node>/camera/offered``: ``addr``, ``sequence`` (the ROV's count of images
    offered; the operator numbers its transfers its own way), ``t``, ``png`` (lossless)
    and ``debt`` (the coded bytes, by which a report finds the image a prefix is of).

    The frames are PNG-coded once per view and kept, by the coded image's digest, for
    as many views as the pipeline caches (:data:`~umci.camera.pipeline.ENCODED_CACHE`,
    the same first-in first-out rule): a view the pipeline still reuses is here too.
    """

    def __init__(
        self,
        camera: Camera,
        addr: int,
        key: str,
        put: Callable[[str, bytes], None],
        clock: Scheduler,
    ):
        """``camera``: the ROV's; it films through :attr:`witness` (the camera to give
        the ROV), and :meth:`offered` is to be told each image it offers.
        ``put(key, payload)`` writes a sample at ``clock``'s time."""
        self.addr = addr
        self.clock = clock
        self.put = put
        self.key = key
        self.sequence = 0
        self.witness = _Witness(camera)
        self._png: OrderedDict[str, bytes] = OrderedDict()

    def offered(self, image: bytes) -> None:
        """``image`` was offered: write its frame (the run does not change: nothing here
        draws a random number or touches the ROV's state)."""
        import cv2  # here, as in _render: umci report reads this module and needs no codec

        digest = hashlib.sha1(image).hexdigest()
        frame, self.witness.frame = self.witness.frame, None
        if frame is not None:
            ok, png = cv2.imencode(".png", frame)
            if not ok:
                return
            self._png.pop(digest, None)
            self._png[digest] = bytes(png)
            while len(self._png) > ENCODED_CACHE:
                self._png.popitem(last=False)
        png_bytes = self._png.get(digest)
        if png_bytes is None:
            return
        payload = {
            "addr": self.addr,
            "sequence": self.sequence,
            "t": self.clock.now,
            "png": png_bytes,
            "debt": image,
        }
        self.sequence += 1
        self.put(self.key, messages.pack(payload))


class SimRecording:
    """Writes one virtual-time run's record (see the module)."""

    def __init__(
        self,
        path: Path,
        scenario: Scenario,
        scheduler: Scheduler,
        *,
        typical_s: Mapping[str, float],
        bound_s: Mapping[str, float],
        run: Mapping[str, object],
    ):
        """``run``: what ran (seed, profile, script, ber, duration_s), for the metadata.
        The record exists before the world's nodes (their channels trace into it,
        their cameras film through :meth:`ground_truth`'s witness) and is written from
        :meth:`start` on."""
        self.swarm = scenario.swarm
        self.scheduler = scheduler
        self.rovs: Mapping[str, RovCore] = {}
        metadata = {
            "swarm": self.swarm,
            "keys": keys.everything(self.swarm),
            "umci": __version__,
            "runtime": SIMULATED,
            **{k: "" if v is None else str(v) for k, v in run.items()},
            "scenario": dump_scenario(scenario),
        }
        try:
            self.writer = RecordWriter(path, metadata=metadata)
        except OSError as exc:
            raise UmciError(f"cannot write {path}: {exc.strerror or exc}") from None
        self.address = {rov.name: rov.address for rov in scenario.rovs}
        self.feed = OperatorFeed(self.swarm, self.address, typical_s, bound_s)
        self.max_size = largest_camera(scenario)
        self._tokens = [keys.alive(self.swarm, n.name) for n in scenario.nodes]
        self._tokens.append(keys.simnet_alive(self.swarm))

    def ground_truth(self, rov: str, camera: Camera) -> GroundTruth:
        """What records the frames ``rov``'s images are coded from: build the ROV with
        its ``witness`` as the camera and its ``offered`` as the core's ``on_offer``."""
        key = keys.camera_offered(self.swarm, rov)
        return GroundTruth(camera, self.address[rov], key, self._put, self.scheduler)

    def start(self, rovs: Mapping[str, RovCore]) -> None:
        """Start the record (the tokens, the link watch, the poses of ``rovs``) once the
        world's nodes are built and before its script starts: the scheduler runs the
        timers of one instant in the order they were set, and the record's follow the
        nodes' ones (a pose is the vehicle's after that instant's step)."""
        self.rovs = rovs
        scheduler = self.scheduler
        for token in self._tokens:
            self._put(token, b"put", "text/plain", "liveliness")
        self.feed.start(scheduler.now)
        scheduler.after(LINK_WATCH_S, self._watch)
        scheduler.at(scheduler.now, self._poses)

    # --- what is written ----------------------------------------------------------------

    def _put(self, key: str, payload: bytes, encoding: str = messages.MSGPACK,
             kind: str = "put") -> None:  # fmt: skip
        now = log_time_ns(self.scheduler.now)
        self.writer.write(Sample(key, payload, encoding, kind, None, now))

    def _publish(self, publication: Publication) -> None:
        self._put(publication.key, messages.pack(publication.payload))

    def _watch(self) -> None:
        for publication in self.feed.overdue(self.scheduler.now):
            self._publish(publication)
        self.scheduler.after(LINK_WATCH_S, self._watch)

    def _poses(self) -> None:
        for name, rov in self.rovs.items():
            vehicle = rov.vehicle
            self._put(keys.nav_pose(self.swarm, name),
                      messages.encode_pose(vehicle.position, vehicle.heading_deg))  # fmt: skip
        self.scheduler.after(POSE_INTERVAL_S, self._poses)

    def operator(self, name: str, events: list[OperatorEvent]) -> None:
        """What the operator's session with ``name`` reported, as the agent says it."""
        for publication in self.feed.received(name, events, self.scheduler.now):
            self._publish(publication)
        for event in events:
            if isinstance(event, ImageProgress | ImageDelivered):
                data = event.prefix if isinstance(event, ImageProgress) else event.image
                complete = isinstance(event, ImageDelivered)
                payload = image_payload(event.sequence, complete, data, self._render(data))
                self._put(keys.rov_image(self.swarm, self.address[name]), messages.pack(payload))

    def _render(self, data: bytes) -> bytes | None:
        """The PNG the agent's image worker would make of ``data`` (None if it does not
        decode, as the worker answers)."""
        import cv2  # here: umci report reads this module's names and needs no codec

        from umci.codecs import debt

        try:
            ok, png = cv2.imencode(".png", debt.decode(data, max_size=self.max_size))
        except DecodeError:
            return None
        return bytes(png) if ok else None

    def channel_trace(self, also: Trace | None) -> Trace:
        """The trace to give the channel: each event to ``also`` (``umci sim --trace``)
        and to ``simnet/events``, as the channel service publishes them."""
        key = keys.simnet_events(self.swarm)

        def trace(event: dict[str, Any]) -> None:
            if also is not None:
                also(event)
            self._put(key, messages.pack(event))

        return trace

    def close(self) -> None:
        """Take the tokens down and finish the file."""
        for token in self._tokens:
            self._put(token, b"delete", "text/plain", "liveliness")
        self.writer.close()
