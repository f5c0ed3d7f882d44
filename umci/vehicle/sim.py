"""The simulated vehicle in real time: an :class:`~umci.vehicle.ardusub.ArduSub` on a
pymavlink connection, the vehicle model stepped at 50 Hz.

One thread does everything in turn (read what arrived, step the model, send what is
due), so the model and the autopilot need no locks; at 50 Hz a stick takes at most
20 ms to act, far less than the vehicle's one-second response.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from umci.errors import UmciError
from umci.models.vehicle import Vehicle
from umci.vehicle.ardusub import ArduSub

log = logging.getLogger("umci.vehicle")

STEP_HZ = 50.0
#: A late step (a loaded machine) advances the model at most this much, so that a
#: stall does not become one huge, unstable integration step.
MAX_STEP_S = 0.1


def open_link(connection: str, system: int = 1) -> Any:
    """A pymavlink connection speaking MAVLink 2 as the vehicle (ArduSub's default).

    pymavlink picks the wire protocol from the ``MAVLINK20`` environment variable when
    it loads the dialect, hence setting it here, in the vehicle's own process.
    """
    from pymavlink import mavutil

    os.environ["MAVLINK20"] = "1"
    try:
        return mavutil.mavlink_connection(
            connection, source_system=system, source_component=1, dialect="ardupilotmega"
        )
    except OSError as exc:
        raise UmciError(f"cannot open MAVLink connection {connection}: {exc}") from None


class VehicleSim:
    """Runs ``autopilot`` on ``link`` until stopped; ``each_step(vehicle)`` after each step
    (the Zenoh pose, for instance)."""

    def __init__(
        self,
        link: Any,
        autopilot: ArduSub,
        *,
        each_step: Callable[[Vehicle, float], None] | None = None,
    ):
        self.link = link
        self.autopilot = autopilot
        self.each_step = each_step

    def run(self, stop: threading.Event) -> None:
        link, autopilot, vehicle = self.link, self.autopilot, self.autopilot.vehicle
        period = 1.0 / STEP_HZ
        last = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            out = []
            while (message := link.recv_match(blocking=False)) is not None:
                if message.get_type() != "BAD_DATA":
                    out += autopilot.receive(message, now)
            vehicle.step(min(now - last, MAX_STEP_S))
            last = now
            out += autopilot.tick(now)
            for reply in out:
                link.mav.send(reply)
            if self.each_step is not None:
                self.each_step(vehicle, now)
            stop.wait(max(0.0, now + period - time.monotonic()))
