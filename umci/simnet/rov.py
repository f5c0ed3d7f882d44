"""A simulated ROV: its protocol session, vehicle and camera, driven by virtual time.

The same object serves the one-link world (:mod:`umci.simnet.world`) and the
multi-hop one (:mod:`umci.simnet.swarm`): they differ only in how the PDUs it
sends travel (the ``send`` callback) and how received PDUs reach it
(:meth:`SimRov.receive`).
"""

from __future__ import annotations

import collections
import hashlib
from collections.abc import Callable
from typing import Any

from umci.codecs import debt
from umci.config import Node
from umci.simnet.camera import SeabedCamera
from umci.simnet.vehicle import Vehicle
from umci.stack.clock import Clock
from umci.stack.orders import GoTo, ImageSettings, Move, NavMode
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
#: The simulated camera's grid (m) and how many encoded views a ROV keeps.
CAMERA_GRID_M = 0.25
ENCODED_CACHE = 256
#: 10 trunks of 40 bytes: the MERBOTS GUI's packets setting converted to bytes.
DEFAULT_IMAGE_BYTES = 398

Send = Callable[[list[bytes]], None]
"""``send(pdus)``: hand PDUs to the link, together in one transmission."""
Log = Callable[[dict[str, Any]], None]


def node_position(node: Node) -> Position:
    """A node's configured position."""
    return Position(node.pose.north_m, node.pose.east_m, node.pose.down_m)


class SimRov:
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
    ):
        self.scheduler = scheduler
        self.node = node
        self.name = node.name
        self.send = send
        self.log = log
        self.session = RovSession(params, scheduler.now)
        self.vehicle = Vehicle(node_position(node), node.pose.yaw_deg)
        self.camera = SeabedCamera(seed=seed * 100 + node.address)
        self.settings = ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES)
        self.goto_running = False
        self.backtracking = False
        #: The images (digest, time) the session may still hold, oldest first: it holds
        #: at most two (in flight and queued), so older offers were delivered or
        #: dropped. The camera grid can make two images in a row the same bytes.
        self.offered: collections.deque[tuple[str, float]] = collections.deque(maxlen=2)
        self._encoded: dict[tuple[object, ...], bytes] = {}
        self._timer = scheduler.at(self.session.next_timer(), self._on_timer)
        scheduler.after(VEHICLE_STEP_S, self._step)

    def receive(self, payloads: list[bytes]) -> None:
        """Operator PDUs that reached this ROV; the replies go out through ``send``."""
        now = self.scheduler.now
        for payload in payloads:
            self.send(self.session.receive(payload, now))
        self._handle_events()
        self._reschedule()

    def _reschedule(self) -> None:
        due = self.session.next_timer()
        if due != self._timer.time:
            self._timer.cancel()
            self._timer = self.scheduler.at(due, self._on_timer)

    def _on_timer(self) -> None:
        self.send(self.session.handle_timer(self.scheduler.now))
        self._handle_events()
        self._timer = self.scheduler.at(
            max(self.session.next_timer(), self.scheduler.now + 1e-3), self._on_timer
        )

    def _step(self) -> None:
        now = self.scheduler.now
        self.vehicle.step(VEHICLE_STEP_S)
        if self.goto_running and self.vehicle.arrived():
            self.goto_running = False
            self.vehicle.go_to(None)
            self.session.order_finished()
        self.session.update_vehicle(
            now,
            position=self.vehicle.position,
            heading_deg=self.vehicle.heading_deg,
            armed=True,
            mode=NavMode.GUIDED if self.goto_running else NavMode.STABILIZE,
        )
        self._handle_events()
        if self.session.wants_image:
            self._offer_image()
        self.scheduler.after(VEHICLE_STEP_S, self._step)

    def _handle_events(self) -> None:
        for event in self.session.pop_events():
            if isinstance(event, Teleop) and not (self.goto_running or self.backtracking):
                self.vehicle.sticks = event.move
            elif isinstance(event, Execute):
                self._execute(event)
            elif isinstance(event, CancelRunning):
                self.goto_running = False
                self.vehicle.go_to(None)
            elif isinstance(event, LinkLost):
                self.backtracking = True
                self.vehicle.sticks = Move()
                self.log({"event": "link_lost", "rov": self.name})
            elif isinstance(event, Backtrack):
                self.vehicle.go_to(event.target or self.vehicle.position)
            elif isinstance(event, LinkRestored):
                self.backtracking = False
                if not self.goto_running:
                    self.vehicle.go_to(None)
                self.log({"event": "link_restored", "rov": self.name})

    def _execute(self, event: Execute) -> None:
        order = event.order
        if isinstance(order, GoTo):
            self.goto_running = True
            self.vehicle.go_to(Position(order.x_m, order.y_m, order.z_m))
        elif isinstance(order, ImageSettings):
            self.settings = order

    def _offer_image(self) -> None:
        settings = self.settings
        budget = self.session.image_budget(settings.size_bytes or DEFAULT_IMAGE_BYTES)
        where = self.vehicle.position
        # Views are taken on a grid of CAMERA_GRID_M: a vehicle swaying about one spot
        # sees the same few views again, and encoding them once keeps an hour of
        # simulation within seconds (DEBT takes ~10 ms an image).
        key = (
            round(where.north_m / CAMERA_GRID_M),
            round(where.east_m / CAMERA_GRID_M),
            round(where.down_m / CAMERA_GRID_M),
            settings,
            budget,
        )
        image = self._encoded.get(key)
        if image is None:
            x0, y0, x1, y1 = settings.roi
            roi = [(x0, y0, x1, y1)] if settings.shift and x1 > x0 and y1 > y0 else None
            grid = Position(*(k * CAMERA_GRID_M for k in key[:3]))
            view = self.camera.capture(grid)
            image = debt.encode(view, budget, roi=roi, roi_shift=settings.shift if roi else 0)
            if len(self._encoded) >= ENCODED_CACHE:
                self._encoded.pop(next(iter(self._encoded)))
            self._encoded[key] = image
        if self.session.offer_image(image):
            self.offered.append((hashlib.sha1(image).hexdigest(), self.scheduler.now))

    def delivered(self, image: bytes) -> float | None:
        """When the image the operator just received was offered (None if unknown)."""
        digest = hashlib.sha1(image).hexdigest()
        for entry in self.offered:
            if entry[0] == digest:
                self.offered.remove(entry)
                return entry[1]
        return None
