"""An ArduSub-like MAVLink endpoint with no I/O: messages and the time in, messages out.

:class:`ArduSub` answers what a ground station or companion computer sends a BlueROV
(heartbeats, modes, arming, MANUAL_CONTROL, GUIDED position targets, stream rates and
message requests, AUTOPILOT_VERSION, parameters) the way ArduSub does, to a ground
station of any system id, drives the shared vehicle model
(:class:`umci.models.vehicle.Vehicle`) and, from :meth:`ArduSub.tick`, emits the
heartbeat, the telemetry streams and the failsafes' STATUSTEXTs. Because nothing here
touches a socket, every rule can be tested by handing it pymavlink message objects;
:mod:`umci.vehicle.sim` puts it on a connection.

Where the simulation differs from ArduSub (it always knows its position, ACRO flies as
MANUAL in four axes, joystick buttons are not mapped) ``docs/vehicle.md`` says so.

About 500 lines in one module on purpose: one machine whose message handlers share
its mode, arming and failsafe state; its tables and conventions are elsewhere
(:mod:`umci.vehicle.params`, :mod:`umci.vehicle.ardusub_conventions`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from umci.models.vehicle import Effort, Hold, Vehicle
from umci.stack.recovery import Position
from umci.vehicle.ardusub_conventions import (
    IGNORE_POSITION,
    IGNORE_YAW,
    SET_MODE_ACK,
    ManualControl,
    Mode,
)
from umci.vehicle.params import (
    ARMING_CHECK_ALL,
    ARMING_CHECK_BARO,
    DEFAULT_RATES,
    FS_DISABLED,
    FS_DISARM,
    Params,
)

log = logging.getLogger("umci.vehicle")

Message = Any
"""A pymavlink message object (``mavlink.MAVLink_*_message``)."""

#: COMMAND_LONG param2 that skips the pre-arm checks (ArduPilot's "force").
FORCE_ARM_MAGIC = 21196
#: What ArduPilot says when its barometer (ArduSub's depth sensor) fails the pre-arm check.
BARO_PREARM = "PreArm: Barometer not healthy"
#: COMMAND_ACK results.
ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
DENIED: int = mavlink.MAV_RESULT_DENIED
UNSUPPORTED: int = mavlink.MAV_RESULT_UNSUPPORTED


#: What each mode holds in the four-axis model.
HOLDS = {
    Mode.MANUAL: Hold.NONE,
    Mode.ACRO: Hold.NONE,
    Mode.STABILIZE: Hold.HEADING,
    Mode.ALT_HOLD: Hold.HEADING | Hold.DEPTH,
    Mode.POSHOLD: Hold.HEADING | Hold.DEPTH | Hold.POSITION,
    Mode.GUIDED: Hold.HEADING | Hold.DEPTH | Hold.POSITION,
}
#: Modes the pilot flies with MANUAL_CONTROL (GUIDED ignores it).
PILOT_MODES = frozenset({Mode.MANUAL, Mode.ACRO, Mode.STABILIZE, Mode.ALT_HOLD, Mode.POSHOLD})
#: Modes that need a position estimate (ArduSub's ``requires_GPS``).
POSITION_MODES = frozenset({Mode.GUIDED, Mode.POSHOLD})

#: The REQUEST_DATA_STREAM group of each telemetry stream.
STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "SYS_STATUS",
    mavlink.MAV_DATA_STREAM_POSITION: "LOCAL_POSITION_NED",
    mavlink.MAV_DATA_STREAM_EXTRA1: "ATTITUDE",
    mavlink.MAV_DATA_STREAM_EXTRA2: "VFR_HUD",
}
HEARTBEAT_S = 1.0

#: AUTOPILOT_VERSION: the ArduSub release whose parameters and rules the vehicle follows,
#: as ArduPilot encodes it (major, minor, patch, then FIRMWARE_VERSION_TYPE_OFFICIAL).
ARDUSUB_VERSION = (4, 5, 0)
FLIGHT_SW_VERSION = (
    (ARDUSUB_VERSION[0] << 24)
    | (ARDUSUB_VERSION[1] << 16)
    | (ARDUSUB_VERSION[2] << 8)
    | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
)
#: Where ArduPilot puts the first 8 characters of its git hash: who built this one.
FLIGHT_CUSTOM_VERSION = b"umci-sim"
#: What it can do, as a ground station reads it: MAVLink 2, floats for parameters with
#: integers cast (C cast, ArduPilot's encoding), COMMAND_INT, local position targets.
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
)

#: SYS_STATUS: the sensors a BlueROV has (IMU, compass, depth sensor, battery, motors).
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
#: Health also carries the geofence bit: there is no fence, so it is never breached
#: (ground stations such as MAVProxy read a missing bit as a breach).
HEALTH = SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE
BATTERY_MV = 16000


class ArduSub:
    """The autopilot of one simulated BlueROV: mode, arming, failsafes, streams, parameters.

    ``receive(message, now)`` and ``tick(now)`` return the messages to send; the vehicle
    model is stepped by the caller. ``now`` is any monotonic clock in seconds.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        now: float,
        *,
        params: Params | None = None,
        rates: dict[str, float] | None = None,
        position_estimate: bool = True,
    ):
        self.vehicle = vehicle
        self.params = params or Params()
        #: As ArduSub reads SYSID_THISMAV at boot: a later PARAM_SET takes effect at
        #: the next start.
        self.system = int(self.params["SYSID_THISMAV"])
        self.position_estimate = position_estimate
        self.mode = Mode.MANUAL
        self.boot = now
        self.intervals = {
            name: 1.0 / rate if rate > 0 else 0.0
            for name, rate in {**DEFAULT_RATES, **(rates or {})}.items()
        }
        self._due = dict.fromkeys(self.intervals, now)
        self._heartbeat_due = now
        self.last_pilot_input: float | None = None
        self.last_gcs_heartbeat: float | None = None
        #: Ground stations heard (system ids), for the log.
        self.ground_stations: set[int] = set()
        self.pilot_failsafe = False
        self.gcs_failsafe = False
        vehicle.arm(False)
        vehicle.set_hold(HOLDS[self.mode])
        self._handlers: dict[str, Callable[[Message, float], list[Message]]] = {
            "HEARTBEAT": self._on_heartbeat,
            "SET_MODE": self._on_set_mode,
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "MANUAL_CONTROL": self._on_manual_control,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_position_target,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
        }

    @property
    def armed(self) -> bool:
        return self.vehicle.armed

    # -- what comes in ---------------------------------------------------------------

    def receive(self, message: Message, now: float) -> list[Message]:
        """Handle one message from a peer; return the replies."""
        handler = self._handlers.get(message.get_type())
        if handler is None or message.get_srcSystem() == self.system:
            return []
        if getattr(message, "target_system", 0) not in (0, self.system):
            return []
        return handler(message, now)

    def _on_heartbeat(self, message: Message, now: float) -> list[Message]:
        """Remember the heartbeats of SYSID_MYGCS: the first one starts the GCS failsafe
        (ArduSub's ``failsafe_gcs_check``: a GCS never seen is never lost). Other ground
        stations are answered all the same; their heartbeats only go to the log."""
        system, mygcs = message.get_srcSystem(), int(self.params["SYSID_MYGCS"])
        if message.type == mavlink.MAV_TYPE_GCS and system not in self.ground_stations:
            self.ground_stations.add(system)
            if system != mygcs:
                log.info(
                    "ground station system %d heard (not SYSID_MYGCS %d: the GCS failsafe "
                    "does not watch it)", system, mygcs,
                )  # fmt: skip
        if system != mygcs:
            return []
        if self.last_gcs_heartbeat is None:
            log.info("GCS heartbeat from system %d: the GCS failsafe watches it now", system)
        self.last_gcs_heartbeat = now
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            log.info("GCS heartbeat back")
        return []

    def _on_set_mode(self, message: Message, now: float) -> list[Message]:
        result = self._change_mode(message.base_mode, message.custom_mode)
        # ArduPilot acknowledges SET_MODE (not a command) with the message's id.
        return [_ack(message, SET_MODE_ACK, result)]

    def _change_mode(self, base_mode: int, custom_mode: int) -> int:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            log.warning("mode change refused: only custom (ArduSub) modes are supported")
            return UNSUPPORTED
        try:
            mode = Mode(custom_mode)
        except ValueError:
            log.warning("mode change refused: %d is not a mode this vehicle has", custom_mode)
            return UNSUPPORTED
        if mode in POSITION_MODES and not self.position_estimate:
            log.warning("mode change to %s refused: no position estimate", mode.name)
            return DENIED
        if mode != self.mode:
            log.info("mode %s -> %s", self.mode.name, mode.name)
            self.mode = mode
            self.vehicle.go_to(None)
            self.vehicle.set_hold(HOLDS[mode])
            if mode not in PILOT_MODES:
                self.vehicle.effort = Effort()
        return ACCEPTED

    def _on_command(self, message: Message, now: float) -> list[Message]:
        """COMMAND_LONG or COMMAND_INT (the same first two parameters): the acknowledgement,
        then what the command asked for."""
        command, param1, param2 = message.command, message.param1, message.param2
        replies: list[Message] = []
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result, replies = self._arm(message, now)
        elif command == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._change_mode(int(param1), int(param2))
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(param1), param2, now)
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            replies = self._one_message(int(param1), now)
            result = ACCEPTED if replies else UNSUPPORTED
        elif command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            # The older request for the same message; MAVSDK falls back to it.
            replies, result = [self.autopilot_version()], ACCEPTED
        else:
            log.debug("command %d from system %d unsupported", command, message.get_srcSystem())
            result = UNSUPPORTED
        return [_ack(message, command, result), *replies]

    def _arm(self, message: Message, now: float) -> tuple[int, list[Message]]:
        """Arm or disarm for any ground station (also when already so). ArduSub's pre-arm
        checks are about its sensors, not about a GCS heartbeat; the one sensor the
        simulation can fail is the depth sensor (SIM_BARO_DISABLE)."""
        arm = message.param1 == 1
        if arm == self.armed:
            return ACCEPTED, []
        if arm and message.param2 != FORCE_ARM_MAGIC and not self._baro_passes():
            log.warning("arming refused: %s", BARO_PREARM)
            return DENIED, [_text(mavlink.MAV_SEVERITY_CRITICAL, BARO_PREARM)]
        self._set_armed(arm, now, f"by system {message.get_srcSystem()}")
        return ACCEPTED, []

    def _baro_passes(self) -> bool:
        """The barometer's pre-arm check, if ARMING_CHECK asks for it."""
        checks = int(self.params["ARMING_CHECK"])
        if not checks & (ARMING_CHECK_ALL | ARMING_CHECK_BARO):
            return True
        return not self.params["SIM_BARO_DISABLE"]

    def _set_armed(self, arm: bool, now: float, why: str) -> None:
        log.info("%s %s (mode %s)", "armed" if arm else "disarmed", why, self.mode.name)
        self.vehicle.arm(arm)
        self.vehicle.effort = Effort()
        if arm:
            self.last_pilot_input = now
            self.pilot_failsafe = self.gcs_failsafe = False

    def _on_manual_control(self, message: Message, now: float) -> list[Message]:
        if message.target != self.system:  # ArduSub ignores sticks meant for another vehicle
            return []
        self.last_pilot_input = now
        if self.pilot_failsafe:
            self.pilot_failsafe = False
            log.info("pilot input back")
        if self.armed and self.mode in PILOT_MODES:
            axes = ManualControl(message.x, message.y, message.z, message.r)
            surge, sway, climb, yaw = axes.fractions()
            self.vehicle.effort = Effort(surge, sway, self._heave(-climb), yaw)
        return []

    def _heave(self, stick: float) -> float:
        """The heave effort of a stick (-1 climb .. 1 dive). In the depth-hold modes it asks
        a rate, a full stick the lesser of the model's top heave speed and PILOT_SPEED_UP
        (climbing) or PILOT_SPEED_DN (diving; 0: as up), as ArduSub caps it; elsewhere it
        is thrust."""
        if not HOLDS[self.mode] & Hold.DEPTH:
            return stick
        up = self.params["PILOT_SPEED_UP"]
        cm_s = up if stick < 0 else (self.params["PILOT_SPEED_DN"] or up)
        top_cm_s = self.vehicle.params.heave.top_speed * 100
        return stick * min(1.0, cm_s / top_cm_s)

    def _on_position_target(self, message: Message, now: float) -> list[Message]:
        if self.mode != Mode.GUIDED:
            log.debug("position target ignored in %s (GUIDED only)", self.mode.name)
            return []
        if message.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or (
            message.type_mask & IGNORE_POSITION
        ):
            log.warning(
                "position target ignored: only MAV_FRAME_LOCAL_NED positions are supported "
                "(frame %d, type_mask %#x)", message.coordinate_frame, message.type_mask,
            )  # fmt: skip
            return []
        yaw = None if message.type_mask & IGNORE_YAW else math.degrees(message.yaw)
        target = Position(message.x, message.y, message.z)
        if self.vehicle.target != target or yaw != self._target_yaw_deg():
            log.info(
                "GUIDED target N %.2f E %.2f D %.2f%s", target.north_m, target.east_m,
                target.down_m, "" if yaw is None else f", yaw {yaw:.0f} deg",
            )  # fmt: skip
        self.vehicle.go_to(target, yaw)
        return []

    def _target_yaw_deg(self) -> float | None:
        yaw = self.vehicle.target_yaw
        return None if yaw is None else math.degrees(yaw)

    def _on_request_data_stream(self, message: Message, now: float) -> list[Message]:
        rate = message.req_message_rate if message.start_stop else 0
        for group, name in STREAM_GROUPS.items():
            if message.req_stream_id in (group, mavlink.MAV_DATA_STREAM_ALL):
                self._set_rate(name, float(rate), now)
        return []

    def _set_interval(self, message_id: int, interval_us: float, now: float) -> int:
        name = _message_name(message_id)
        if name not in self.intervals:
            return UNSUPPORTED
        if interval_us < 0:
            rate = 0.0
        elif interval_us == 0:
            rate = DEFAULT_RATES[name]
        else:
            rate = 1e6 / interval_us
        self._set_rate(name, rate, now)
        return ACCEPTED

    def _set_rate(self, name: str, rate_hz: float, now: float) -> None:
        interval = 1.0 / rate_hz if rate_hz > 0 else 0.0
        if interval != self.intervals[name]:
            log.info("%s at %s", name, f"{rate_hz:g} Hz" if rate_hz > 0 else "off")
        self.intervals[name] = interval
        self._due[name] = now

    def _one_message(self, message_id: int, now: float) -> list[Message]:
        if message_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return [self.heartbeat()]
        if message_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [self.autopilot_version()]
        name = _message_name(message_id)
        return [self._telemetry(name, now)] if name in self.intervals else []

    def _on_param_request_list(self, message: Message, now: float) -> list[Message]:
        return [self.params.value_message(name) for name in self.params.names()]

    def _on_param_request_read(self, message: Message, now: float) -> list[Message]:
        names = self.params.names()
        if 0 <= message.param_index < len(names):
            return [self.params.value_message(names[message.param_index])]
        if message.param_index < 0 and message.param_id in names:
            return [self.params.value_message(message.param_id)]
        return []

    def _on_param_set(self, message: Message, now: float) -> list[Message]:
        name, value = message.param_id, message.param_value
        if name not in self.params.values:
            log.warning("PARAM_SET ignored: %s", self.params.explain(name, value))
            return []
        replies = []
        if self.params.set(name, value):
            log.info("%s = %g", name, self.params[name])
        else:
            log.warning("PARAM_SET refused: %s", self.params.explain(name, value))
            if self.params.specs[name].read_only:
                replies.append(_text(mavlink.MAV_SEVERITY_WARNING, f"Param write denied ({name})"))
        # The reply carries the value now held: a refused set shows the old one.
        return [self.params.value_message(name), *replies]

    # -- what goes out on its own ----------------------------------------------------

    def tick(self, now: float) -> list[Message]:
        """The failsafes, the heartbeat and the telemetry due at ``now``."""
        out = self._failsafes(now)
        if now >= self._heartbeat_due:
            self._heartbeat_due = max(self._heartbeat_due + HEARTBEAT_S, now)
            out.append(self.heartbeat())
        for name, interval in self.intervals.items():
            if interval and now >= self._due[name]:
                self._due[name] = max(self._due[name] + interval, now)
                message = self._telemetry(name, now)
                if message is not None:
                    out.append(message)
        return out

    def _failsafes(self, now: float) -> list[Message]:
        if not self.armed:
            return []
        out: list[Message] = []
        action = int(self.params["FS_PILOT_INPUT"])
        silent = self._silence(
            action, self.pilot_failsafe, self.last_pilot_input, "FS_PILOT_TIMEOUT", now
        )
        if silent is not None:
            self.pilot_failsafe = True
            log.warning("pilot-input failsafe: no MANUAL_CONTROL for %.1f s", silent)
            out.append(_text(mavlink.MAV_SEVERITY_CRITICAL, "Lost manual control"))
            self.vehicle.effort = Effort()
            if action == FS_DISARM:
                self._set_armed(False, now, "by the pilot-input failsafe")
        action = int(self.params["FS_GCS_ENABLE"])
        silent = self._silence(
            action, self.gcs_failsafe, self.last_gcs_heartbeat, "FS_GCS_TIMEOUT", now
        )
        if self.armed and silent is not None:
            self.gcs_failsafe = True
            log.warning("GCS failsafe: no GCS heartbeat for %.1f s", silent)
            out.append(_text(mavlink.MAV_SEVERITY_CRITICAL, "Lost GCS heartbeat"))
            if action == FS_DISARM:
                self._set_armed(False, now, "by the GCS failsafe")
        return out

    def _silence(
        self, action: int, tripped: bool, last: float | None, timeout: str, now: float
    ) -> float | None:
        """How long a failsafe's input has been silent, when that trips it: the failsafe
        enabled (``action``), not ``tripped`` yet, its input heard once (``last``) and
        silent for longer than the parameter ``timeout``; None otherwise. Both
        failsafes (pilot input, GCS heartbeat) trip by this one rule."""
        if action == FS_DISABLED or tripped or last is None:
            return None
        silent = now - last
        return silent if silent > self.params[timeout] else None

    def heartbeat(self) -> Message:
        """HEARTBEAT: a submarine on ArduPilot, its mode and whether it is armed."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode in PILOT_MODES:
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if HOLDS[self.mode] != Hold.NONE:
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == Mode.GUIDED:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.pilot_failsafe or self.gcs_failsafe:
            state = mavlink.MAV_STATE_CRITICAL
        else:
            state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
            int(self.mode), state, 3,
        )  # fmt: skip

    def autopilot_version(self) -> Message:
        """AUTOPILOT_VERSION, which ground stations ask for on connection: what the vehicle
        can do (:data:`CAPABILITIES`) and which ArduSub it behaves as."""
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, FLIGHT_CUSTOM_VERSION,
            b"\0" * 8, b"\0" * 8, 0, 0, self.system,
        )  # fmt: skip

    def _telemetry(self, name: str, now: float) -> Message | None:
        v = self.vehicle
        ms = int((now - self.boot) * 1000) & 0xFFFFFFFF
        north, east, down = v.velocity_ned
        if name == "ATTITUDE":
            yaw = math.remainder(v.yaw, 2 * math.pi)
            return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, v.v[3])
        if name == "LOCAL_POSITION_NED":
            if not self.position_estimate:
                return None
            return mavlink.MAVLink_local_position_ned_message(
                ms, v.north, v.east, v.down, north, east, down
            )
        if name == "VFR_HUD":
            speed = math.hypot(north, east)
            throttle = round(50 - 50 * v.effort.heave)  # 50 % is neutral, as ArduSub shows it
            return mavlink.MAVLink_vfr_hud_message(
                speed, speed, v.heading_deg, throttle, -v.down, -down
            )
        health = HEALTH
        if self.params["SIM_BARO_DISABLE"]:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        return mavlink.MAVLink_sys_status_message(
            SENSORS, SENSORS, health, 0, BATTERY_MV, -1, -1, 0, 0, 0, 0, 0, 0
        )


def _ack(request: Message, command: int, result: int) -> Message:
    """COMMAND_ACK addressed to whoever sent ``request``."""
    return mavlink.MAVLink_command_ack_message(
        command, result, target_system=request.get_srcSystem(),
        target_component=request.get_srcComponent(),
    )  # fmt: skip


def _text(severity: int, text: str) -> Message:
    return mavlink.MAVLink_statustext_message(severity, text.encode())


def _message_name(message_id: int) -> str | None:
    cls = mavlink.mavlink_map.get(message_id)
    return None if cls is None else str(cls.msgname)
