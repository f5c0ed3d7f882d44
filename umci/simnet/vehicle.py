"""A simple BlueROV model: four degrees of freedom, speed limits, first-order response.

Enough for the link to follow what the operator commands: sticks set a velocity
the vehicle reaches with a time constant, a GoTo drives a proportional controller to
the target within the same limits, and the pose is what the channel model measures
distances from. (The MAVLink-speaking vehicle of a later issue uses the same model.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from umci.stack.orders import Move
from umci.stack.recovery import Position


@dataclass(frozen=True)
class VehicleParams:
    """BlueROV2-like limits."""

    max_surge_mps: float = 1.0
    max_sway_mps: float = 0.5
    max_heave_mps: float = 0.5
    max_yaw_dps: float = 45.0
    time_constant_s: float = 1.0
    #: Proportional gain of the position controller (1/s) and when a target counts as reached.
    goto_gain: float = 0.5
    arrival_m: float = 0.3


class Vehicle:
    """Pose and velocities in the local NED frame."""

    def __init__(self, position: Position, yaw_deg: float, params: VehicleParams | None = None):
        self.params = params or VehicleParams()
        self.north, self.east, self.down = position.north_m, position.east_m, position.down_m
        self.yaw = math.radians(yaw_deg)
        self.v = [0.0, 0.0, 0.0, 0.0]  # surge, sway, heave (m/s), yaw rate (rad/s)
        self.sticks = Move()
        self.target: Position | None = None

    @property
    def position(self) -> Position:
        return Position(self.north, self.east, self.down)

    @property
    def heading_deg(self) -> int:
        return round(math.degrees(self.yaw)) % 360

    def go_to(self, target: Position | None) -> None:
        """Drive to ``target`` (None: back to the sticks)."""
        self.target = target

    def arrived(self) -> bool:
        return self.target is not None and self.position.distance_to(self.target) <= (
            self.params.arrival_m
        )

    def step(self, dt: float) -> None:
        """Advance the model by ``dt`` seconds."""
        p = self.params
        if self.target is not None:
            dn, de = self.target.north_m - self.north, self.target.east_m - self.east
            dd = self.target.down_m - self.down
            cos, sin = math.cos(self.yaw), math.sin(self.yaw)
            wanted = [
                p.goto_gain * (dn * cos + de * sin),
                p.goto_gain * (-dn * sin + de * cos),
                p.goto_gain * dd,
                0.0,
            ]
        else:
            s = self.sticks
            wanted = [
                p.max_surge_mps * s.x / 127,
                p.max_sway_mps * s.y / 127,
                p.max_heave_mps * s.z / 127,
                math.radians(p.max_yaw_dps) * s.r / 127,
            ]
        limits = (p.max_surge_mps, p.max_sway_mps, p.max_heave_mps, math.radians(p.max_yaw_dps))
        alpha = 1 - math.exp(-dt / p.time_constant_s)
        for k in range(4):
            target = max(-limits[k], min(limits[k], wanted[k]))
            self.v[k] += alpha * (target - self.v[k])
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        self.north += (self.v[0] * cos - self.v[1] * sin) * dt
        self.east += (self.v[0] * sin + self.v[1] * cos) * dt
        self.down = max(0.0, self.down + self.v[2] * dt)
        self.yaw = (self.yaw + self.v[3] * dt) % (2 * math.pi)
