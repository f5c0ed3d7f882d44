"""A ROV: its protocol session, vehicle and camera, on a clock (virtual or real).

The same object serves the virtual-time world (:mod:`umci.simnet.world`) and the
real-time ROV agent (:mod:`umci.agents.rov`), both built by
:func:`umci.assembly.node.rov_node`: they differ in how the PDUs it sends travel (the
``send`` callback, its medium's), how received PDUs reach it (:meth:`RovCore.receive`), and what
flies: the built-in model (:class:`ModelPilot`, stepped here) or, in real time,
ArduSub or ``umci vehicle-sim`` over MAVLink (:class:`umci.agents.autopilot.Autopilot`).
Both are a :class:`Pilot`: the session's events become the same calls.
"""

from __future__ import annotations

import collections
import hashlib
from collections.abc import Callable
from typing import Any, Protocol

from umci.camera import Camera
from umci.camera.pipeline import ImagePipeline
from umci.config import Camera as CameraConfig
from umci.config import Node
from umci.models.seabed_camera import SeabedCamera
from umci.models.vehicle import Vehicle
from umci.stack.clock import Clock
from umci.stack.orders import (
    DEFAULT_IMAGE_BYTES,
    DisableKeepOrientation,
    GoTo,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)
from umci.stack.recovery import Position
from umci.stack.rov_session import (
    Backtrack,
    CancelRunning,
    Execute,
    LinkLost,
    LinkRestored,
    RovParams,
    RovSession,
    Teleop,
)

VEHICLE_STEP_S = 0.1
#: Where the simulated seabed is: this far below the ROV's start depth (a scenario
#: does not say where the bottom is; this is a BlueROV's usual survey altitude).
SEABED_BELOW_START_M = 2.5


class Pilot(Protocol):
    """What the ROV needs of whatever flies it."""

    @property
    def position(self) -> Position: ...

    @property
    def heading_deg(self) -> int: ...

    @property
    def position_known(self) -> bool: ...

    @property
    def armed(self) -> bool: ...

    @property
    def mode(self) -> NavMode: ...

    @property
    def roll_deg(self) -> float: ...

    @property
    def pitch_deg(self) -> float: ...

    def teleop(self, move: Move) -> None: ...

    def go_to(self, target: Position | None, heading_deg: float | None = None) -> None: ...

    def arrived(self) -> bool: ...

    def keep_heading(self, heading_deg: float | None) -> None: ...


class ModelPilot:
    """The built-in model flown as the simulator always has: armed, every Move in depth
    hold (the scripts' modes are not simulated, so no ROV sinks or floats away in an
    hour), reporting STABILIZE, or GUIDED while it flies to a target. Heading orders are
    not simulated either: the model holds whatever heading it has."""

    armed = True
    position_known = True
    #: The four-axis model does not roll or pitch.
    roll_deg = 0.0
    pitch_deg = 0.0

    def __init__(self, model: Vehicle):
        self.model = model

    @property
    def position(self) -> Position:
        return self.model.position

    @property
    def heading_deg(self) -> int:
        return self.model.heading_deg

    @property
    def mode(self) -> NavMode:
        return NavMode.GUIDED if self.model.target is not None else NavMode.STABILIZE

    def teleop(self, move: Move) -> None:
        self.model.sticks = move

    def go_to(self, target: Position | None, heading_deg: float | None = None) -> None:
        self.model.go_to(target, heading_deg)

    def arrived(self) -> bool:
        return self.model.arrived()

    def keep_heading(self, heading_deg: float | None) -> None:
        """Nothing to do: the model keeps its heading under neutral sticks anyway."""


Send = Callable[[list[bytes]], None]
"""``send(pdus)``: hand PDUs to the link, together in one transmission."""
Log = Callable[[dict[str, Any]], None]
OnOffer = Callable[[bytes], None]
"""``on_offer(image)``: an image went to the session, as it goes."""


def seabed_camera(node: Node, seed: int) -> SeabedCamera:
    """The simulated camera ``node`` films with unless given one: ``node.camera``'s size
    over a seabed :data:`SEABED_BELOW_START_M` below its start, one seabed per seed
    (the ROVs of a world look at the same bottom)."""
    view = node.camera or CameraConfig()
    return SeabedCamera(
        seed, view.width, view.height, seabed_depth_m=node.pose.down_m + SEABED_BELOW_START_M
    )


class RovCore:
    """One ROV: its session, vehicle and camera."""

    def __init__(
        self,
        scheduler: Clock,
        node: Node,
        params: RovParams,
        *,
        seed: int,
        send: Send,
        log: Log,
        camera: Camera | None = None,
        pilot: Pilot | None = None,
        sequence: Callable[[int], None] | None = None,
        on_offer: OnOffer | None = None,
    ):
        """``camera``: :func:`seabed_camera` unless given one (the ROV agent brings a
        real camera when the scenario names one). ``pilot``: the
        built-in model, stepped here, unless given one that flies by itself.
        ``sequence(eoid)``: told the OID the session expects next whenever an order
        changes it, before the reply goes out and the order is carried out (the ROV
        agent stores it, so that a restarted process resumes the sequence).
        ``on_offer(image)``: told each image offered to the session, as it is offered
        (``umci sim --record`` writes the camera's frame of it as the report's ground
        truth)."""
        self.scheduler = scheduler
        self.node = node
        self.name = node.name
        self.send = send
        self.log = log
        self.session = RovSession(params, scheduler.now)
        self.sequence = sequence
        self._eoid = self.session.status.eoid
        #: The built-in model when it flies this ROV (None: an autopilot does).
        self.model: Vehicle | None = None
        self.vehicle: Pilot
        if pilot is None:
            self.model = Vehicle(node.pose.position(), node.pose.yaw_deg)
            self.vehicle = ModelPilot(self.model)
        else:
            self.vehicle = pilot
        view = node.camera or CameraConfig()
        self.camera: Camera = camera or seabed_camera(node, seed)
        self.images = ImagePipeline(
            self.camera, self.session, ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES), fps=view.fps
        )
        #: Where the running GoTo goes (None: none running).
        self.goto: GoTo | None = None
        self.backtracking = False
        #: The operator's latest sticks and mode.
        self.last_move = Move()
        #: The images (digest, time) the session may still hold, oldest first: it holds
        #: at most two (in flight and queued), so older offers were delivered or
        #: dropped. The camera grid can make two images in a row the same bytes.
        self.offered: collections.deque[tuple[str, float]] = collections.deque(maxlen=2)
        self._on_offer = on_offer
        self._timer = scheduler.at(self.session.next_timer(), self._on_timer)
        scheduler.after(VEHICLE_STEP_S, self._step)

    def resume(self, eoid: int) -> None:
        """Continue the order sequence of an earlier process of this ROV."""
        self.session.resume(eoid)
        self._eoid = self.session.status.eoid

    def receive(self, payloads: list[bytes]) -> None:
        """Operator PDUs that reached this ROV; the replies go out through ``send``."""
        now = self.scheduler.now
        for payload in payloads:
            replies = self.session.receive(payload, now)
            if self.sequence is not None and self.session.status.eoid != self._eoid:
                self._eoid = self.session.status.eoid
                self.sequence(self._eoid)
            self.send(replies)
        self._handle_events()
        if self.session.wants_image:
            # Right after a reply, the longest before the next PDU is due: coding takes
            # ~20 ms, which in real time would otherwise delay a reply into a collision.
            self._offer_image()
        self._reschedule()

    def _reschedule(self) -> None:
        due = self.session.next_timer()
        if due != self._timer.time:
            self._timer.cancel()
            self._timer = self.scheduler.at(due, self._on_timer)

    def _on_timer(self) -> None:
        # The next timer is set whatever this one raises: a lost timer would silence
        # the ROV's heartbeat, hold and bursts for good.
        try:
            self.send(self.session.handle_timer(self.scheduler.now))
            self._handle_events()
        except Exception as exc:
            self.scheduler.fault("rov timer", exc)
        finally:
            self._timer = self.scheduler.at(
                max(self.session.next_timer(), self.scheduler.now + 1e-3), self._on_timer
            )

    @property
    def goto_running(self) -> bool:
        return self.goto is not None

    def _step(self) -> None:
        """One vehicle step; the next one is due whatever this one raises."""
        try:
            self._advance()
        except Exception as exc:
            self.scheduler.fault("rov step", exc)
        finally:
            self.scheduler.after(VEHICLE_STEP_S, self._step)

    def _advance(self) -> None:
        now = self.scheduler.now
        if self.model is not None:
            self.model.step(VEHICLE_STEP_S)
        if self.goto is not None and not self.backtracking and self.vehicle.arrived():
            self.goto = None
            self.vehicle.go_to(None)
            self.session.order_finished()
        if not self.vehicle.position_known:
            # No position from the autopilot yet: a breadcrumb laid now would mark the
            # origin as a place the link reached. The camera needs none: code the image
            # anyway, so that a poll arriving before the autopilot's first position (as
            # the first poll often does) is answered with a trunk, as in virtual time.
            if self.session.wants_image:
                self._offer_image()
            return
        self.session.update_vehicle(
            now,
            position=self.vehicle.position,
            heading_deg=self.vehicle.heading_deg,
            roll_deg=round(self.vehicle.roll_deg),
            pitch_deg=round(self.vehicle.pitch_deg),
            armed=self.vehicle.armed,
            mode=self.vehicle.mode,
        )
        self._handle_events()
        if self.session.wants_image:
            self._offer_image()

    def _handle_events(self) -> None:
        for event in self.session.pop_events():
            if isinstance(event, Teleop):
                self.last_move = event.move
                if not (self.goto_running or self.backtracking):
                    self.vehicle.teleop(event.move)
            elif isinstance(event, Execute):
                self._execute(event)
            elif isinstance(event, CancelRunning):
                self.goto = None
                self.vehicle.go_to(None)
            elif isinstance(event, LinkLost):
                self.backtracking = True
                # Neutral sticks in the mode it was in (a drop to MANUAL would let it float).
                self.vehicle.teleop(Move(mode=self.last_move.mode))
                self.log({"event": "link_lost", "rov": self.name})
            elif isinstance(event, Backtrack):
                if event.target is not None:
                    self.vehicle.go_to(event.target)
                elif self.vehicle.position_known:  # no crumb: hold where it is
                    self.vehicle.go_to(self.vehicle.position)
            elif isinstance(event, LinkRestored):
                self.backtracking = False
                # Back to the running GoTo's target, not the last breadcrumb's.
                goto = self.goto
                self.vehicle.go_to(_target(goto), None if goto is None else goto.heading_deg)
                self.log({"event": "link_restored", "rov": self.name})

    def _execute(self, event: Execute) -> None:
        order = event.order
        if isinstance(order, GoTo):
            self.goto = order
            if not self.backtracking:
                self.vehicle.go_to(_target(order), order.heading_deg)
        elif isinstance(order, KeepOrientation):
            self.vehicle.keep_heading(order.heading_deg)
        elif isinstance(order, DisableKeepOrientation):
            self.vehicle.keep_heading(None)
        elif isinstance(order, ImageSettings):
            self.images.apply(order)

    def _offer_image(self) -> None:
        now, vehicle = self.scheduler.now, self.vehicle
        image = self.images.offer(now, vehicle.position, vehicle.heading_deg)
        if image is not None:
            self.offered.append((hashlib.sha1(image).hexdigest(), now))
            if self._on_offer is not None:
                self._on_offer(image)

    def delivered(self, image: bytes) -> float | None:
        """When the image the operator just received was offered (None if unknown)."""
        digest = hashlib.sha1(image).hexdigest()
        for entry in self.offered:
            if entry[0] == digest:
                self.offered.remove(entry)
                return entry[1]
        return None


def _target(goto: GoTo | None) -> Position | None:
    return None if goto is None else Position(goto.x_m, goto.y_m, goto.z_m)
