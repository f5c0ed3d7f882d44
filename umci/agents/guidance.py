"""Position and heading controllers that fly a ROV through its pilot sticks.

When the autopilot cannot take a position target itself (ArduSub refuses GUIDED
without a position estimate, or the scenario says not to use it), the ROV agent
flies to the target the way a pilot would: stick efforts in percent, surge and sway
in the robot's frame, heave and yaw, computed every control period from the
vehicle's estimated position, velocity and heading. This is the 2019 "custom
guided" of the original system (one PID per axis in the robot frame), simplified:
the damping term uses the velocity the autopilot measures rather than differences of
successive positions, because ArduSub streams its position a few times a second and
differencing those samples at the control rate would give a derivative that is zero
most ticks and a spike on the others. The same heading loop keeps a commanded
heading under teleoperation (the KeepOrientation order).

Pure: states and times in, efforts out. Signs follow MAVLink's ``MANUAL_CONTROL``:
surge forward, sway to starboard, heave *up* and yaw clockwise are positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from umci.stack.recovery import Position

#: Stick efforts are percentages of full deflection.
FULL_EFFORT = 100.0


def wrap_deg(angle: float) -> float:
    """The same angle in [-180, 180): the shortest signed turn."""
    return (angle + 180.0) % 360.0 - 180.0


def clamp(value: float, bound: float) -> float:
    """``value`` limited to [-bound, bound]."""
    return max(-bound, min(bound, value))


@dataclass(frozen=True)
class Effort:
    """Stick efforts in percent (-100..100): surge, sway, heave (up), yaw (clockwise)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    r: float = 0.0


@dataclass(frozen=True)
class PidGains:
    """Gains of one axis, in percent of effort per unit of error (m or degrees).

    ``integral_limit`` bounds what the integral term may add: it is there to cancel
    a steady current or buoyancy, which takes little effort, and must not grow into
    an overshoot.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 20.0


class Pid:
    """One axis: ``kp·e + ki·∫e dt + kd·de/dt``, clamped to full effort."""

    def __init__(self, gains: PidGains):
        self.gains = gains
        self._integral = 0.0

    def reset(self) -> None:
        """Forget the accumulated error (a new target)."""
        self._integral = 0.0

    def update(self, error: float, rate: float, dt: float) -> float:
        """The effort for ``error`` changing at ``rate`` per second, ``dt`` after the last call.

        The error is integrated only while the proportional and damping terms leave
        the output unsaturated: far from the goal the integral would only wind up.
        """
        g = self.gains
        effort = g.kp * error + g.kd * rate
        if g.ki and abs(effort) < FULL_EFFORT:
            bound = g.integral_limit / g.ki
            self._integral = clamp(self._integral + error * max(dt, 0.0), bound)
        return clamp(effort + g.ki * self._integral, FULL_EFFORT)


@dataclass(frozen=True)
class Kinematics:
    """What the controllers need of the vehicle's state, in the local NED frame."""

    position: Position
    #: North, east, down velocity (m/s).
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading_deg: float = 0.0
    #: Clockwise turn rate (degrees per second).
    yaw_rate_dps: float = 0.0


@dataclass(frozen=True)
class GuidanceGains:
    """Gains tuned on a BlueROV2-like vehicle: about 1 m/s surge and 45 °/s yaw at full stick.

    Position axes reach full effort 1.7 m from the target and are about critically
    damped for a thruster response of a second; heading reaches full effort 50° off.
    No integral by default: a 0.1 m/s current, a tenth of full effort, leaves 0.17 m
    of error, inside the arrival and recovery tolerances, and integrating through
    the approach only leaves an overshoot that takes many seconds to decay.
    """

    surge: PidGains = field(default_factory=lambda: PidGains(kp=60.0, kd=40.0))
    sway: PidGains = field(default_factory=lambda: PidGains(kp=60.0, kd=40.0))
    heave: PidGains = field(default_factory=lambda: PidGains(kp=60.0, kd=30.0))
    yaw: PidGains = field(default_factory=lambda: PidGains(kp=2.0, kd=1.0))


class HeadingHold:
    """Turn to and keep a heading: the yaw effort that replaces the pilot's yaw stick."""

    def __init__(self, gains: PidGains):
        self._pid = Pid(gains)

    def reset(self) -> None:
        self._pid.reset()

    def update(self, target_deg: float, state: Kinematics, dt: float) -> float:
        """Yaw effort (percent) toward ``target_deg`` from ``state``."""
        error = wrap_deg(target_deg - state.heading_deg)
        return self._pid.update(error, -state.yaw_rate_dps, dt)


def robot_frame(dn: float, de: float, heading_deg: float) -> tuple[float, float]:
    """A north/east vector as (forward, starboard) for a vehicle facing ``heading_deg``."""
    yaw = math.radians(heading_deg)
    cos, sin = math.cos(yaw), math.sin(yaw)
    return dn * cos + de * sin, -dn * sin + de * cos


class PositionController:
    """Fly to a NED position and heading with one PID per axis in the robot frame."""

    def __init__(self, gains: GuidanceGains | None = None):
        gains = gains or GuidanceGains()
        self._surge = Pid(gains.surge)
        self._sway = Pid(gains.sway)
        self._heave = Pid(gains.heave)
        self._heading = HeadingHold(gains.yaw)

    def reset(self) -> None:
        """Start afresh (a new target): no integral carried over from the last one."""
        for pid in (self._surge, self._sway, self._heave):
            pid.reset()
        self._heading.reset()

    def update(self, target: Position, heading_deg: float, state: Kinematics, dt: float) -> Effort:
        """The efforts that bring ``state`` toward ``target`` facing ``heading_deg``."""
        here = state.position
        ex, ey = robot_frame(
            target.north_m - here.north_m, target.east_m - here.east_m, state.heading_deg
        )
        # The target does not move, so each error changes at minus the vehicle's velocity.
        vn, ve, vd = state.velocity
        vx, vy = robot_frame(vn, ve, state.heading_deg)
        down = self._heave.update(target.down_m - here.down_m, -vd, dt)
        return Effort(
            x=self._surge.update(ex, -vx, dt),
            y=self._sway.update(ey, -vy, dt),
            z=-down,
            r=self._heading.update(heading_deg, state, dt),
        )
