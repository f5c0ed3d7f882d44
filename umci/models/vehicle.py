"""A BlueROV2 model in four degrees of freedom: thrust, drag, buoyancy and ArduSub's holds.

Surge, sway, heave and yaw are independent axes, each with an inertia (hull and added
mass), linear and quadratic drag and a thrust limit; a small net buoyancy pushes the
vehicle up. What the thrusters do depends on which holds are on, the four-axis
reduction of ArduSub's modes (:class:`Hold`): with none (MANUAL) the sticks are
thrust and the vehicle slowly rises at neutral; holding the heading (STABILIZE) the
yaw stick asks a turn rate and neutral keeps the heading; holding the depth (ALT_HOLD)
the heave stick asks a climb rate and neutral keeps the depth, an integrator learning
the buoyancy; holding the position (POSHOLD) neutral surge and sway keep the spot.
:meth:`Vehicle.go_to` (GUIDED) drives a position controller to a target.

The virtual-time simulator and ``umci vehicle-sim`` share this one model; the
simulator flies it armed, holding heading and depth, as a ROV in depth hold.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import cached_property

from umci.stack.orders import Move
from umci.stack.recovery import Position

#: Stick values of :class:`~umci.stack.orders.Move` span -127..127.
STICK_FULL = 127
#: At top speed, the share of the drag that is linear (the rest is quadratic).
LINEAR_DRAG_SHARE = 0.5


@dataclass(frozen=True)
class Axis:
    """One degree of freedom: inertia with added mass (kg, or kg m² for yaw), linear drag
    (N per m/s), quadratic drag (N per (m/s)²) and the most the thrusters push (N, N m)."""

    inertia: float
    linear_drag: float
    quadratic_drag: float
    max_thrust: float

    @classmethod
    def tuned(cls, top_speed: float, response_s: float, inertia: float) -> Axis:
        """The axis whose full thrust holds ``top_speed`` against the drag and would reach
        it from rest in ``response_s`` without drag: the time constant of the response."""
        max_thrust = inertia * top_speed / response_s
        return cls(
            inertia=inertia,
            linear_drag=LINEAR_DRAG_SHARE * max_thrust / top_speed,
            quadratic_drag=(1 - LINEAR_DRAG_SHARE) * max_thrust / top_speed**2,
            max_thrust=max_thrust,
        )

    def drag(self, speed: float) -> float:
        """The drag force at ``speed``, opposing it (returned with the speed's sign)."""
        return self.linear_drag * speed + self.quadratic_drag * speed * abs(speed)

    def speed_under(self, force: float) -> float:
        """The steady speed a constant ``force`` holds against the drag."""
        a, b, f = self.quadratic_drag, self.linear_drag, abs(force)
        speed = (-b + math.sqrt(b * b + 4 * a * f)) / (2 * a) if a else f / b
        return math.copysign(speed, force)

    @cached_property
    def top_speed(self) -> float:
        """The steady speed at full thrust (cached: the holds ask it every step)."""
        return self.speed_under(self.max_thrust)

    def thrust_for(self, speed: float) -> float:
        """The thrust that holds ``speed``, within the thrusters' limit."""
        return _clamp(self.drag(speed), self.max_thrust)


BLUEROV_SURGE = Axis.tuned(top_speed=1.0, response_s=1.0, inertia=20.0)
BLUEROV_SWAY = Axis.tuned(top_speed=0.5, response_s=1.0, inertia=20.5)
BLUEROV_HEAVE = Axis.tuned(top_speed=0.5, response_s=1.0, inertia=32.0)
BLUEROV_YAW = Axis.tuned(top_speed=math.radians(45.0), response_s=1.0, inertia=0.6)


@dataclass(frozen=True)
class VehicleParams:
    """BlueROV2-like figures: top speeds 1 m/s surge, 0.5 m/s sway and heave, 45 °/s yaw,
    reached with a time constant of about a second; inertias of the order published for
    the BlueROV2 (13.5 kg, plus added mass); about 100 g of net buoyancy."""

    surge: Axis = BLUEROV_SURGE
    sway: Axis = BLUEROV_SWAY
    heave: Axis = BLUEROV_HEAVE
    yaw: Axis = BLUEROV_YAW
    #: Net upward force at neutral thrust (N): a ROV is trimmed slightly buoyant so that
    #: it surfaces on its own when it loses power.
    buoyancy_n: float = 1.0
    #: Proportional gain of the position controller (1/s) and when a target counts as reached.
    goto_gain: float = 0.5
    arrival_m: float = 0.3
    #: Depth and heading holds: proportional gains (1/s) from error to rate.
    depth_gain: float = 1.0
    heading_gain: float = 1.0
    #: Time constant of the velocity loops under the holds, and how long the depth loop's
    #: integrator takes to learn the buoyancy.
    velocity_loop_s: float = 0.25
    integrator_s: float = 2.0

    @cached_property
    def axes(self) -> tuple[Axis, Axis, Axis, Axis]:
        """Surge, sway, heave, yaw (cached: every step walks them)."""
        return (self.surge, self.sway, self.heave, self.yaw)

    @property
    def max_surge_mps(self) -> float:
        return self.surge.top_speed

    @property
    def max_sway_mps(self) -> float:
        return self.sway.top_speed

    @property
    def max_heave_mps(self) -> float:
        return self.heave.top_speed

    @property
    def max_yaw_dps(self) -> float:
        return math.degrees(self.yaw.top_speed)


class Hold(enum.Flag):
    """What the autopilot holds while the pilot's sticks for it are neutral."""

    NONE = 0
    HEADING = enum.auto()
    DEPTH = enum.auto()
    POSITION = enum.auto()


#: How the virtual-time simulator flies: heading and depth held (ArduSub's ALT_HOLD).
DEFAULT_HOLD = Hold.HEADING | Hold.DEPTH


@dataclass(frozen=True)
class Effort:
    """The pilot's sticks in -1..1: surge (forward), sway (right), heave (down), yaw
    (clockwise). An effort asks the thrust that holds that fraction of the top speed."""

    surge: float = 0.0
    sway: float = 0.0
    heave: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("surge", "sway", "heave", "yaw"):
            object.__setattr__(self, name, _clamp(getattr(self, name), 1.0))

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.surge, self.sway, self.heave, self.yaw)


@dataclass
class _Latch:
    """What the holds keep: set when a hold starts or its stick returns to neutral."""

    depth: float | None = None
    heading: float | None = None
    north_east: tuple[float, float] | None = None
    #: The depth loop's learnt thrust offset (the buoyancy it compensates).
    heave_integral: float = 0.0


SURGE, SWAY, HEAVE, YAW = range(4)


class Vehicle:
    """Pose in the local NED frame, body velocities, and the pilot's and autopilot's demands."""

    def __init__(
        self,
        position: Position,
        yaw_deg: float,
        params: VehicleParams | None = None,
        *,
        hold: Hold = DEFAULT_HOLD,
        armed: bool = True,
    ):
        self.params = params or VehicleParams()
        self.north, self.east, self.down = position.north_m, position.east_m, position.down_m
        self.yaw = math.radians(yaw_deg) % (2 * math.pi)
        self._position: Position | None = None
        self.v = [0.0, 0.0, 0.0, 0.0]  # surge, sway, heave (m/s, heave down), yaw rate (rad/s)
        self.effort = Effort()
        self.hold = hold
        self.armed = armed
        self.target: Position | None = None
        #: The heading to turn to at the target (radians; None: keep the heading).
        self.target_yaw: float | None = None
        self._latch = _Latch()

    @property
    def effort(self) -> Effort:
        """The pilot's sticks."""
        return self._effort

    @effort.setter
    def effort(self, effort: Effort) -> None:
        self._effort = effort
        # The thrust the sticks ask of each axis (that share of its top speed), worked
        # out when they change: the model steps far more often than the pilot moves.
        self._stick_thrust = tuple(
            axis.thrust_for(k * axis.top_speed)
            for axis, k in zip(self.params.axes, effort.as_tuple(), strict=True)
        )

    @property
    def hold(self) -> Hold:
        """What the autopilot holds."""
        return self._hold

    @hold.setter
    def hold(self, hold: Hold) -> None:
        self._hold = hold
        # Kept as booleans: a Flag membership test is an enum call, and every step asks.
        self._holds_position = Hold.POSITION in hold
        self._holds_depth = Hold.DEPTH in hold
        self._holds_heading = Hold.HEADING in hold

    @property
    def position(self) -> Position:
        """Where it is: the same object while it stays there (the channel asks for every
        frame it carries, the simulator at every step, and a ROV at rest stays put)."""
        here, where = (self.north, self.east, self.down), self._position
        if where is None or (where.north_m, where.east_m, where.down_m) != here:
            where = self._position = Position(*here)
        return where

    @property
    def heading_deg(self) -> int:
        return round(math.degrees(self.yaw)) % 360

    @property
    def velocity_ned(self) -> tuple[float, float, float]:
        """North, east and down speeds (m/s)."""
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        surge, sway, heave, _ = self.v
        return (surge * cos - sway * sin, surge * sin + sway * cos, heave)

    @property
    def sticks(self) -> Move:
        """The pilot's effort as :class:`~umci.stack.orders.Move` sticks (-127..127).

        A positive ``z`` climbs, as ArduSub's throttle does (MANUAL_CONTROL z above
        500), while the model's heave axis points down.
        """
        e = self.effort
        x, y, z, r = (round(k * STICK_FULL) for k in (e.surge, e.sway, -e.heave, e.yaw))
        return Move(x=x, y=y, z=z, r=r)

    @sticks.setter
    def sticks(self, move: Move) -> None:
        self.effort = Effort(*(k / STICK_FULL for k in (move.x, move.y, -move.z, move.r)))

    def set_hold(self, hold: Hold) -> None:
        """Change what is held (a mode change): the holds restart from where the vehicle is."""
        self.hold = hold
        self._latch = _Latch(heave_integral=self._latch.heave_integral)

    def arm(self, armed: bool) -> None:
        """Arm (the thrusters obey) or disarm (they stop); holds restart on arming."""
        if armed and not self.armed:
            self._latch = _Latch()
        self.armed = armed

    def go_to(self, target: Position | None, yaw_deg: float | None = None) -> None:
        """Drive to ``target``, turning to ``yaw_deg`` if given (None: back to the sticks)."""
        self.target = target
        self.target_yaw = None if target is None or yaw_deg is None else math.radians(yaw_deg)
        self._latch = _Latch(heave_integral=self._latch.heave_integral)

    def arrived(self) -> bool:
        return self.target is not None and self.position.distance_to(self.target) <= (
            self.params.arrival_m
        )

    def step(self, dt: float) -> None:
        """Advance the model by ``dt`` seconds."""
        p = self.params
        thrust = self._thrust(dt) if self.armed else [0.0, 0.0, 0.0, 0.0]
        for k, axis in enumerate(p.axes):
            force = thrust[k] - axis.drag(self.v[k]) - (p.buoyancy_n if k == HEAVE else 0.0)
            self.v[k] += force / axis.inertia * dt
        north, east, down = self.velocity_ned
        self.north += north * dt
        self.east += east * dt
        self.down += down * dt
        if self.down < 0.0:  # at the surface: buoyancy holds it there
            self.down, self.v[HEAVE] = 0.0, max(0.0, self.v[HEAVE])
        self.yaw = (self.yaw + self.v[YAW] * dt) % (2 * math.pi)

    def _thrust(self, dt: float) -> list[float]:
        """The thrust of each axis: the pilot's, or the holds' and the position controller's."""
        e, latch = self.effort, self._latch
        thrust = list(self._stick_thrust)
        target = self.target
        holding_spot = self._holds_position and e.surge == 0 and e.sway == 0
        if target is not None or holding_spot:
            if target is None:
                if latch.north_east is None:
                    latch.north_east = (self.north, self.east)
                north, east = latch.north_east
            else:
                north, east = target.north_m, target.east_m
            surge, sway = self._toward(north, east)
            thrust[SURGE] = self._track(SURGE, surge)
            thrust[SWAY] = self._track(SWAY, sway)
        elif self._holds_position:
            latch.north_east = None
        if target is not None or self._holds_depth:
            thrust[HEAVE] = self._heave(dt, None if target is None else target.down_m)
        if target is not None or self._holds_heading:
            thrust[YAW] = self._yaw(None if target is None else self.target_yaw)
        return thrust

    def _toward(self, north: float, east: float) -> tuple[float, float]:
        """Surge and sway speeds toward a point, proportional to the distance, scaled
        together so that neither exceeds its top speed (the path stays straight)."""
        p = self.params
        dn, de = north - self.north, east - self.east
        cos, sin = math.cos(self.yaw), math.sin(self.yaw)
        surge = p.goto_gain * (dn * cos + de * sin)
        sway = p.goto_gain * (-dn * sin + de * cos)
        scale = max(1.0, abs(surge) / p.surge.top_speed, abs(sway) / p.sway.top_speed)
        return surge / scale, sway / scale

    def _track(self, k: int, speed: float) -> float:
        """Thrust that makes axis ``k`` follow ``speed``: what holds it plus a correction."""
        axis = self.params.axes[k]
        gain = axis.inertia / self.params.velocity_loop_s
        return _clamp(axis.drag(speed) + gain * (speed - self.v[k]), axis.max_thrust)

    def _heave(self, dt: float, target_down: float | None) -> float:
        """Depth: the stick's climb rate, else back to the held (or target) depth."""
        p, latch, axis = self.params, self._latch, self.params.heave
        if target_down is None and self.effort.heave != 0:
            latch.depth = None
            speed = self.effort.heave * axis.top_speed
        else:
            if target_down is None:
                if latch.depth is None:
                    latch.depth = self.down
                target_down = latch.depth
            speed = _clamp(p.depth_gain * (target_down - self.down), axis.top_speed)
        error = speed - self.v[HEAVE]
        gain = axis.inertia / p.velocity_loop_s
        latch.heave_integral = _clamp(
            latch.heave_integral + gain / p.integrator_s * error * dt, axis.max_thrust
        )
        return _clamp(axis.drag(speed) + gain * error + latch.heave_integral, axis.max_thrust)

    def _yaw(self, target_yaw: float | None) -> float:
        """Heading: the stick's turn rate, else back to the held (or target) heading."""
        p, latch = self.params, self._latch
        if target_yaw is None and self.effort.yaw != 0:
            latch.heading = None
            return self._track(YAW, self.effort.yaw * p.yaw.top_speed)
        if target_yaw is None:
            if latch.heading is None:
                latch.heading = self.yaw
            target_yaw = latch.heading
        error = math.remainder(target_yaw - self.yaw, 2 * math.pi)
        return self._track(YAW, _clamp(p.heading_gain * error, p.yaw.top_speed))


def _clamp(value: float, limit: float) -> float:
    """``value`` within -limit..limit, NaN to ``limit`` as ``max(-limit, min(limit, value))``
    would give; comparisons rather than ``min``/``max``, called a million times an hour."""
    if value < -limit:
        return -limit
    if value <= limit:
        return value
    return limit
