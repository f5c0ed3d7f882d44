"""What the autopilot's telemetry says of the vehicle: pose, velocity, attitude.

The autopilot adapter's core (:mod:`umci.agents.autopilot_core`) keeps one
:class:`VehicleState` and hands it the telemetry of the autopilot it follows; the
controllers read :meth:`VehicleState.kinematics`. Pure: messages and the time in.
"""

from __future__ import annotations

import math
from typing import Any

from umci.agents.guidance import Kinematics
from umci.stack.recovery import Position


class VehicleState:
    """The latest ``ATTITUDE``, ``LOCAL_POSITION_NED`` and ``VFR_HUD``, as one state."""

    def __init__(self) -> None:
        self.roll_deg = 0.0
        self.pitch_deg = 0.0
        #: Heading (degrees, 0..360, clockwise from north) and its rate (degrees/s).
        self.yaw_deg = 0.0
        self.yaw_rate_dps = 0.0
        #: Whether an ATTITUDE came: the heading loops need its turn rate.
        self.attitude_seen = False
        self._ned = (0.0, 0.0, 0.0)
        self._velocity = (0.0, 0.0, 0.0)
        #: When the latest LOCAL_POSITION_NED came (None: never).
        self.position_at: float | None = None

    @property
    def position(self) -> Position:
        """NED position (m) from LOCAL_POSITION_NED; before one, the origin at VFR_HUD's depth."""
        return Position(*self._ned)

    @property
    def position_known(self) -> bool:
        """Whether the autopilot has reported a local position at all."""
        return self.position_at is not None

    def position_fresh(self, now: float, stale_s: float) -> bool:
        """Whether a local position came within ``stale_s`` of ``now``."""
        return self.position_at is not None and now - self.position_at <= stale_s

    def kinematics(self) -> Kinematics:
        return Kinematics(self.position, self._velocity, self.yaw_deg, self.yaw_rate_dps)

    def on_attitude(self, message: Any, now: float) -> None:
        self.attitude_seen = True
        self.roll_deg = math.degrees(message.roll)
        self.pitch_deg = math.degrees(message.pitch)
        self.yaw_deg = math.degrees(message.yaw) % 360
        self.yaw_rate_dps = math.degrees(message.yawspeed)

    def on_local_position(self, message: Any, now: float) -> None:
        self._ned = (message.x, message.y, message.z)
        self._velocity = (message.vx, message.vy, message.vz)
        self.position_at = now

    def on_vfr_hud(self, message: Any, now: float) -> None:
        # Without a position estimate ArduSub still knows its depth (the pressure sensor)
        # and its compass heading: keep those in the status.
        if self.position_at is None:
            self._ned = (self._ned[0], self._ned[1], -message.alt)
        if not self.attitude_seen:
            self.yaw_deg = float(message.heading % 360)
