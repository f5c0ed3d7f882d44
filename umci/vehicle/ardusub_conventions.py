"""What ArduSub means by its MAVLink numbers: its flight modes (and UMCI's names for
them) and its stick axes.

Both ends of UMCI's MAVLink link read these: the simulated vehicle
(:mod:`umci.vehicle.ardusub`) decodes them as ArduSub does, the ROV agent's
autopilot adapter (:mod:`umci.agents.autopilot_core`) encodes them for a real
ArduSub or for that simulation. Declaring them once is what keeps the two in step:
a mode number or a stick scale changed here changes on both sides.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from umci.stack.orders import NavMode


class Mode(enum.IntEnum):
    """ArduSub's custom modes (``custom_mode`` of HEARTBEAT and SET_MODE) that UMCI knows.

    The numbers are ArduSub's (``mavutil.mode_mapping_sub``); AUTO, SURFACE and the
    others exist in ArduSub but neither the simulation nor UMCI flies them.
    """

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    GUIDED = 4
    POSHOLD = 16
    MANUAL = 19


#: The ArduSub mode of each flight mode of UMCI's orders and status.
NAV_TO_SUB: dict[NavMode, Mode] = {
    NavMode.MANUAL: Mode.MANUAL,
    NavMode.STABILIZE: Mode.STABILIZE,
    NavMode.DEPTH_HOLD: Mode.ALT_HOLD,
    NavMode.POS_HOLD: Mode.POSHOLD,
    NavMode.GUIDED: Mode.GUIDED,
}
SUB_TO_NAV: dict[int, NavMode] = {int(sub): nav for nav, sub in NAV_TO_SUB.items()}


def nav_mode(custom_mode: int) -> NavMode:
    """The status mode for ArduSub's ``custom_mode`` (UNKNOWN for ACRO, AUTO, SURFACE, ...)."""
    return SUB_TO_NAV.get(custom_mode, NavMode.UNKNOWN)


#: ArduPilot acknowledges SET_MODE, which is a message and not a command, with a
#: COMMAND_ACK whose ``command`` is SET_MODE's message id.
SET_MODE_ACK: int = mavlink.MAVLINK_MSG_ID_SET_MODE

#: SET_POSITION_TARGET_LOCAL_NED ``type_mask`` bits: x, y and z ignored; yaw ignored.
IGNORE_POSITION = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
IGNORE_YAW: int = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
#: A position and a yaw, nothing else: velocities, accelerations and yaw rate ignored.
POSITION_AND_YAW = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)

#: MANUAL_CONTROL: x, y and r span -STICK_RANGE..STICK_RANGE; z spans 0..2·Z_NEUTRAL,
#: Z_NEUTRAL the neutral throttle, above it climbs (ArduSub's throttle convention).
STICK_RANGE = 1000
Z_NEUTRAL = 500
#: Stick efforts in percent of full deflection.
FULL_PERCENT = 100.0


@dataclass(frozen=True)
class ManualControl:
    """The axes of one ``MANUAL_CONTROL``: x, y, r in -1000..1000, z in 0..1000 (500 neutral).

    x surges forward, y sways to starboard, r yaws clockwise, z above 500 climbs.
    """

    x: int
    y: int
    z: int
    r: int

    @classmethod
    def from_percent(cls, x: float, y: float, up: float, r: float) -> ManualControl:
        """The axes for efforts in percent (``up``: heave, positive climbs), each clamped to
        ±100: the original system's ⌈10p⌉ and ⌈(p+100)/0.2⌉.

        ``5·(p+100)`` is the original's ``(p+100)/0.2`` without the rounding error of
        dividing by 0.2, so that a neutral stick gives exactly 500.
        """
        x, y, up, r = (max(-FULL_PERCENT, min(FULL_PERCENT, v)) for v in (x, y, up, r))
        return cls(
            math.ceil(10 * x), math.ceil(10 * y), math.ceil(5 * (up + 100)), math.ceil(10 * r)
        )

    def fractions(self) -> tuple[float, float, float, float]:
        """Surge, sway, climb and yaw as fractions of full deflection (-1..1), as ArduSub
        reads the axes: a climb above z = 500, a dive below."""
        return (
            self.x / STICK_RANGE,
            self.y / STICK_RANGE,
            (self.z - Z_NEUTRAL) / Z_NEUTRAL,
            self.r / STICK_RANGE,
        )


NEUTRAL = ManualControl(0, 0, Z_NEUTRAL, 0)
