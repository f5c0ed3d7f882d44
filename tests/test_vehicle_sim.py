"""``umci vehicle-sim``: the BlueROV model, the ArduSub rules without sockets, and the
command as a real process on loopback UDP, driven with pymavlink directly and through
MAVProxy."""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.helpers import ROOT, run_umci
from umci import config, keys
from umci.models.vehicle import Effort, Hold, Vehicle, VehicleParams
from umci.runtime import messages
from umci.stack.recovery import Position
from umci.vehicle.ardusub import ARDUSUB_VERSION, ArduSub
from umci.vehicle.ardusub_conventions import Mode
from umci.vehicle.params import BY_NAME, DEFAULT_RATES, SPECS, Params

PARAMS = VehicleParams()
GCS_SYSTEM = 255
#: MAVSDK's default system id as a ground station: not SYSID_MYGCS.
OTHER_GCS = 245
PILOT_TIMEOUT = BY_NAME["FS_PILOT_TIMEOUT"]
#: The step of the real-time loop, used for the model's unit tests too.
DT = 0.02
#: The GOTO order's type_mask: x, y, z and yaw used; velocity, acceleration, yaw rate not.
POSITION_AND_YAW = (1 << 11) | (7 << 6) | (7 << 3)
#: Time to give a process to start (an interpreter, the dialect) before failing a test.
START_S = 15.0


def fly(vehicle: Vehicle, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        vehicle.step(DT)


# -- the model ---------------------------------------------------------------------------


def test_full_sticks_reach_the_top_speeds_in_about_the_response_time() -> None:
    for k, name in enumerate(("surge", "sway", "heave", "yaw")):
        vehicle = Vehicle(Position(0, 0, 20), 0, hold=Hold.NONE)
        top = PARAMS.axes[k].top_speed
        vehicle.effort = Effort(**{name: 1.0})
        fly(vehicle, PARAMS.axes[k].inertia * top / PARAMS.axes[k].max_thrust)
        assert vehicle.v[k] > (1 - 1 / math.e) * top, name  # one time constant
        fly(vehicle, 10)
        assert vehicle.v[k] <= top + 1e-9, name
        # heave rises against the buoyancy; the others reach top speed
        assert vehicle.v[k] == pytest.approx(top, rel=0.1 if name == "heave" else 1e-3), name


def test_the_figures_the_simulator_scripts_use_are_the_top_speeds() -> None:
    assert PARAMS.max_surge_mps == pytest.approx(PARAMS.surge.top_speed)
    assert PARAMS.max_sway_mps == pytest.approx(PARAMS.sway.top_speed)
    assert math.radians(PARAMS.max_yaw_dps) == pytest.approx(PARAMS.yaw.top_speed)


def test_in_manual_with_neutral_sticks_the_vehicle_slowly_rises() -> None:
    vehicle = Vehicle(Position(0, 0, 10), 0, hold=Hold.NONE)
    fly(vehicle, 30)
    rise = PARAMS.heave.speed_under(PARAMS.buoyancy_n)
    assert -vehicle.v[2] == pytest.approx(rise, rel=0.01)
    assert 0 < rise < PARAMS.heave.top_speed / 4
    assert vehicle.down < 10 - rise * 20


def test_depth_hold_compensates_the_buoyancy_and_the_heave_stick_changes_depth() -> None:
    vehicle = Vehicle(Position(0, 0, 10), 0)  # the default: heading and depth held
    fly(vehicle, 30)
    assert vehicle.down == pytest.approx(10, abs=0.02)
    vehicle.effort = Effort(heave=1.0)
    fly(vehicle, 4)
    vehicle.effort = Effort()
    fly(vehicle, 2)
    held = vehicle.down
    assert held > 10 + PARAMS.heave.top_speed * 2
    fly(vehicle, 20)
    assert vehicle.down == pytest.approx(held, abs=0.05)


def test_stabilize_keeps_the_heading_but_not_the_depth() -> None:
    vehicle = Vehicle(Position(0, 0, 10), 90, hold=Hold.HEADING)
    vehicle.effort = Effort(yaw=1.0)
    fly(vehicle, 2)
    vehicle.effort = Effort()
    fly(vehicle, 10)
    heading = vehicle.heading_deg
    fly(vehicle, 20)
    assert vehicle.heading_deg == heading
    assert heading != 90
    assert vehicle.down < 10


def test_go_to_reaches_the_target_and_its_heading() -> None:
    vehicle = Vehicle(Position(0, 0, 5), 0)
    target = Position(4, -3, 7)
    vehicle.go_to(target, yaw_deg=270)
    fly(vehicle, 30)
    assert vehicle.arrived()
    assert vehicle.position.distance_to(target) < PARAMS.arrival_m / 10
    assert vehicle.heading_deg == 270


def test_disarmed_the_thrusters_do_nothing() -> None:
    vehicle = Vehicle(Position(0, 0, 10), 0, armed=False)
    vehicle.effort = Effort(surge=1.0)
    fly(vehicle, 5)
    assert (vehicle.north, vehicle.east) == (0, 0)
    assert vehicle.down < 10


# -- the ArduSub rules, without sockets --------------------------------------------------


def from_gcs(message: Any, system: int = GCS_SYSTEM) -> Any:
    """A message as it arrives from a GCS (its header says who sent it)."""
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=190)
    return mav.parse_char(message.pack(mav))


def command(number: int, *params: float, system: int = GCS_SYSTEM) -> Any:
    values = [*params, *[0.0] * (7 - len(params))]
    return from_gcs(mavlink.MAVLink_command_long_message(1, 1, number, 0, *values), system)


def heartbeat(system: int = GCS_SYSTEM) -> Any:
    return from_gcs(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        ),
        system,
    )


def texts(messages: list[Any]) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def sticks(x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> Any:
    return from_gcs(mavlink.MAVLink_manual_control_message(1, x, y, z, r, 0))


def armed_autopilot(now: float = 0.0, **params: float) -> ArduSub:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), now, params=Params(params))
    autopilot.receive(heartbeat(), now)
    (ack,) = autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), now)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    return autopilot


def test_any_ground_station_arms_without_a_heartbeat_from_sysid_mygcs() -> None:
    """Regression (issue 13): ArduSub has no pre-arm check on the GCS heartbeat, so MAVSDK
    (system 245, never SYSID_MYGCS) arms it; the simulation answered DENIED."""
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0)
    autopilot.receive(heartbeat(OTHER_GCS), 0.0)
    arm = command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, system=OTHER_GCS)
    (ack,) = autopilot.receive(arm, 0.0)
    assert (ack.result, ack.target_system) == (mavlink.MAV_RESULT_ACCEPTED, OTHER_GCS)
    assert autopilot.armed
    assert autopilot.heartbeat().base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    disarm = command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, system=OTHER_GCS)
    (ack,) = autopilot.receive(disarm, 0.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert not autopilot.armed


def test_a_failed_depth_sensor_refuses_arming_unless_forced_or_unchecked() -> None:
    """SITL's SIM_BARO_DISABLE: the one pre-arm failure the simulation has."""
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0, params=Params({"SIM_BARO_DISABLE": 1}))
    ack, text = autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    assert (ack.result, text.text) == (mavlink.MAV_RESULT_DENIED, "PreArm: Barometer not healthy")
    assert not autopilot.armed
    (status,) = [m for m in autopilot.tick(0.0) if m.get_type() == "SYS_STATUS"]
    assert (
        not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    )
    forced = command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    assert autopilot.receive(forced, 0.0)[0].result == mavlink.MAV_RESULT_ACCEPTED
    autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0), 0.0)
    autopilot.params.set("ARMING_CHECK", 0)
    (ack,) = autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED


def test_the_gcs_failsafe_starts_only_after_the_first_sysid_mygcs_heartbeat() -> None:
    """Regression (issue 13): ArduSub's ``failsafe_gcs_check`` never fails safe for a GCS
    it has never seen; heartbeats of other systems do not count."""
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0, params=Params({"FS_PILOT_INPUT": 0}))
    (ack,) = autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    timeout = autopilot.params["FS_GCS_TIMEOUT"]
    later = 0.0
    for k in range(round(4 * timeout / DT)):  # four timeouts, MAVSDK's heartbeats only
        later = k * DT
        autopilot.receive(heartbeat(OTHER_GCS), later)
        assert not texts(autopilot.tick(later))
    assert autopilot.armed
    autopilot.receive(heartbeat(), later)  # the first heartbeat of SYSID_MYGCS
    assert not texts(autopilot.tick(later + timeout))
    assert texts(autopilot.tick(later + timeout + DT)) == ["Lost GCS heartbeat"]
    assert not autopilot.armed


def test_unknown_modes_are_unsupported_and_position_modes_need_a_position() -> None:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0, position_estimate=False)
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    (ack,) = autopilot.receive(command(mavlink.MAV_CMD_DO_SET_MODE, custom, 3), 0.0)  # AUTO
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    (ack,) = autopilot.receive(command(mavlink.MAV_CMD_DO_SET_MODE, custom, Mode.GUIDED), 0.0)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    assert autopilot.mode == Mode.MANUAL
    ticks = autopilot.tick(0.0)
    assert "LOCAL_POSITION_NED" not in {m.get_type() for m in ticks}


def test_sticks_and_position_targets_act_only_in_their_modes() -> None:
    autopilot = armed_autopilot()
    autopilot.receive(sticks(x=1000), 0.0)
    assert autopilot.vehicle.effort.surge == 1.0
    guided = from_gcs(mavlink.MAVLink_set_mode_message(1, 1, Mode.GUIDED))
    (ack,) = autopilot.receive(guided, 0.0)
    assert (ack.command, ack.result) == (mavlink.MAVLINK_MSG_ID_SET_MODE, 0)
    assert autopilot.vehicle.effort == Effort()
    autopilot.receive(sticks(x=1000), 0.0)
    assert autopilot.vehicle.effort == Effort()
    target = from_gcs(
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_AND_YAW,
            3, 4, 5, 0, 0, 0, 0, 0, 0, math.pi, 0,
        )
    )  # fmt: skip
    autopilot.receive(target, 0.0)
    assert autopilot.vehicle.target == Position(3, 4, 5)
    assert autopilot.vehicle.target_yaw == pytest.approx(math.pi)
    manual = from_gcs(mavlink.MAVLink_set_mode_message(1, 1, Mode.MANUAL))
    autopilot.receive(manual, 0.0)
    assert autopilot.vehicle.target is None
    autopilot.receive(target, 0.0)
    assert autopilot.vehicle.target is None


def test_the_pilot_input_failsafe_warns_or_disarms_once() -> None:
    timeout = PILOT_TIMEOUT.default
    for action, stays_armed in ((1, True), (2, False)):
        autopilot = armed_autopilot(FS_PILOT_INPUT=action, FS_GCS_ENABLE=0)
        autopilot.receive(sticks(x=500), 0.0)
        assert not [m for m in autopilot.tick(timeout) if m.get_type() == "STATUSTEXT"]
        texts = [m for m in autopilot.tick(timeout + DT) if m.get_type() == "STATUSTEXT"]
        assert [t.text for t in texts] == ["Lost manual control"]
        assert autopilot.vehicle.effort == Effort()
        assert autopilot.armed is stays_armed
        later = autopilot.tick(timeout + 1)
        assert not [m for m in later if m.get_type() == "STATUSTEXT"]


def test_the_gcs_failsafe_disarms_when_heartbeats_stop() -> None:
    autopilot = armed_autopilot(FS_PILOT_INPUT=0)
    timeout = autopilot.params["FS_GCS_TIMEOUT"]
    autopilot.tick(timeout)
    assert autopilot.armed
    texts = [m.text for m in autopilot.tick(timeout + DT) if m.get_type() == "STATUSTEXT"]
    assert texts == ["Lost GCS heartbeat"]
    assert not autopilot.armed


def test_streams_follow_their_rates_and_stream_requests() -> None:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0)
    counts: dict[str, int] = {}
    for k in range(round(10 / DT)):
        for message in autopilot.tick(k * DT):
            counts[message.get_type()] = counts.get(message.get_type(), 0) + 1
    for name, rate in DEFAULT_RATES.items():
        assert counts[name] == pytest.approx(10 * rate, abs=1), name
    assert counts["HEARTBEAT"] == pytest.approx(10, abs=1)
    request = from_gcs(
        mavlink.MAVLink_request_data_stream_message(1, 1, mavlink.MAV_DATA_STREAM_ALL, 2, 1)
    )
    autopilot.receive(request, 10.0)
    assert set(autopilot.intervals.values()) == {0.5}
    interval = command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    (ack,) = autopilot.receive(interval, 10.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert autopilot.intervals["ATTITUDE"] == 0


def test_parameters_list_read_and_set() -> None:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0)
    request = mavlink.MAVLink_param_request_list_message(1, 1)
    listed = autopilot.receive(from_gcs(request, OTHER_GCS), 0)
    assert [m.param_id for m in listed] == [spec.name for spec in SPECS]
    assert [m.param_index for m in listed] == list(range(len(SPECS)))
    assert {m.param_count for m in listed} == {len(SPECS)}
    # ArduPilot's types: an AP_Int8 is INT8 on the wire, its value the integer as a float.
    types = {m.param_id: m.param_type for m in listed}
    assert types["FS_GCS_ENABLE"] == mavlink.MAV_PARAM_TYPE_INT8
    assert types["SYSID_MYGCS"] == mavlink.MAV_PARAM_TYPE_INT16
    assert types["ARMING_CHECK"] == mavlink.MAV_PARAM_TYPE_INT32
    assert types["FS_PILOT_TIMEOUT"] == mavlink.MAV_PARAM_TYPE_REAL32
    for name in ("SYSID_THISMAV", "SYSID_MYGCS", "FS_GCS_ENABLE", "FS_PILOT_INPUT",
                 "ARMING_CHECK", "FRAME_CONFIG", "PILOT_SPEED_UP", "WPNAV_SPEED"):  # fmt: skip
        assert name in types, name
    read = mavlink.MAVLink_param_request_read_message(1, 1, b"FS_PILOT_TIMEOUT", -1)
    (value,) = autopilot.receive(from_gcs(read), 0.0)
    assert value.param_value == PILOT_TIMEOUT.default
    by_index = mavlink.MAVLink_param_request_read_message(1, 1, b"", value.param_index)
    (again,) = autopilot.receive(from_gcs(by_index), 0.0)
    assert again.param_id == "FS_PILOT_TIMEOUT"
    too_long = PILOT_TIMEOUT.maximum + 1
    for wanted, held in ((too_long, PILOT_TIMEOUT.default), (1.5, 1.5)):
        set_ = mavlink.MAVLink_param_set_message(
            1, 1, b"FS_PILOT_TIMEOUT", wanted, mavlink.MAV_PARAM_TYPE_REAL32
        )
        (value,) = autopilot.receive(from_gcs(set_), 0.0)
        assert value.param_value == held


def test_the_model_s_figures_are_read_only_parameters() -> None:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0)
    assert autopilot.params["WPNAV_SPEED"] == PARAMS.max_surge_mps * 100
    set_ = mavlink.MAVLink_param_set_message(1, 1, b"FRAME_CONFIG", 2, mavlink.MAV_PARAM_TYPE_INT8)
    value, text = autopilot.receive(from_gcs(set_), 0.0)
    assert (value.param_id, value.param_value) == ("FRAME_CONFIG", 1)
    assert text.text == "Param write denied (FRAME_CONFIG)"


def test_pilot_speed_up_and_dn_cap_the_heave_stick_in_depth_hold_only() -> None:
    autopilot = armed_autopilot(PILOT_SPEED_UP=20, PILOT_SPEED_DN=0)
    top_cm_s = PARAMS.max_heave_mps * 100
    autopilot.receive(sticks(z=1000), 0.0)  # full climb in MANUAL: thrust, uncapped
    assert autopilot.vehicle.effort.heave == -1.0
    autopilot.receive(from_gcs(mavlink.MAVLink_set_mode_message(1, 1, Mode.ALT_HOLD)), 0.0)
    autopilot.receive(sticks(z=1000), 0.0)
    assert autopilot.vehicle.effort.heave == pytest.approx(-20 / top_cm_s)
    autopilot.receive(sticks(z=0), 0.0)  # PILOT_SPEED_DN 0: as PILOT_SPEED_UP
    assert autopilot.vehicle.effort.heave == pytest.approx(20 / top_cm_s)


def test_autopilot_version_on_request_and_unsupported_commands() -> None:
    """What MAVSDK and QGroundControl ask on connection."""
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0)
    request = command(
        mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, system=OTHER_GCS
    )
    ack, version = autopilot.receive(request, 0.0)
    assert (ack.command, ack.result) == (mavlink.MAV_CMD_REQUEST_MESSAGE, 0)
    assert version.get_type() == "AUTOPILOT_VERSION"
    major, minor, patch = ARDUSUB_VERSION
    assert version.flight_sw_version >> 8 == (major << 16) | (minor << 8) | patch
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    old = command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, system=OTHER_GCS)
    ack, again = autopilot.receive(old, 0.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert again.get_type() == "AUTOPILOT_VERSION"
    # COMMAND_INT takes the same commands
    as_int = from_gcs(
        mavlink.MAVLink_command_int_message(
            1, 1, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0,
        )
    )  # fmt: skip
    ack, beat = autopilot.receive(as_int, 0.0)
    assert (ack.result, beat.get_type()) == (mavlink.MAV_RESULT_ACCEPTED, "HEARTBEAT")
    for unsupported in (
        command(mavlink.MAV_CMD_NAV_TAKEOFF),
        command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION),
        command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1e6
        ),
    ):
        (ack,) = autopilot.receive(unsupported, 0.0)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_sysid_thismav_is_the_system_id_it_answers_as() -> None:
    autopilot = ArduSub(Vehicle(Position(0, 0, 10), 0), 0.0, params=Params({"SYSID_THISMAV": 2}))
    assert autopilot.system == 2
    assert autopilot.receive(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0) == []
    assert autopilot.autopilot_version().uid == 2


# -- the command, as a process -----------------------------------------------------------


class Gcs:
    """A ground station on a pymavlink udpin socket: heartbeats at 1 Hz and, while
    ``sticks`` is set, MANUAL_CONTROL at 10 Hz, as the ROV agent does."""

    def __init__(self, *, heartbeats: bool = True, system: int = GCS_SYSTEM):
        self.link = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=system, source_component=190,
            dialect="ardupilotmega",
        )  # fmt: skip
        self.port = int(self.link.port.getsockname()[1])
        self.heartbeats = heartbeats
        self.sticks: tuple[int, int, int, int] | None = None
        self.latest: dict[str, Any] = {}
        self.received: list[Any] = []
        self._heartbeat_due = self._sticks_due = 0.0
        #: When the last MANUAL_CONTROL went out.
        self.sticks_sent = 0.0

    def close(self) -> None:
        self.link.close()

    def pump(self, until: Callable[[], bool], timeout: float) -> bool:
        """Keep sending what is due and reading until ``until()`` or the timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            now = time.monotonic()
            if self.heartbeats and now >= self._heartbeat_due and self.latest:
                self._heartbeat_due = now + 1.0
                self.link.mav.heartbeat_send(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                )
            if self.sticks is not None and now >= self._sticks_due:
                self._sticks_due = now + 0.1
                self.link.mav.manual_control_send(1, *self.sticks, 0)
                self.sticks_sent = now
            message = self.link.recv_match(blocking=True, timeout=0.02)
            if message is not None and message.get_type() != "BAD_DATA":
                self.latest[message.get_type()] = message
                self.received.append(message)
            if until():
                return True
        return False

    def wait(self, kind: str, timeout: float = 5.0, where: Callable[[Any], bool] = bool) -> Any:
        """The next ``kind`` message (after those already seen) for which ``where`` holds."""
        start = len(self.received)

        def found() -> bool:
            return any(m.get_type() == kind and where(m) for m in self.received[start:])

        assert self.pump(found, timeout), f"no {kind} in {timeout} s"
        return next(m for m in self.received[start:] if m.get_type() == kind and where(m))

    def ack(self, command: int, send: Callable[[], None]) -> Any:
        send()
        return self.wait("COMMAND_ACK", where=lambda m: m.command == command)

    def set_mode(self, mode: int) -> Any:
        custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return self.ack(
            mavlink.MAVLINK_MSG_ID_SET_MODE, lambda: self.link.mav.set_mode_send(1, custom, mode)
        )

    def arm(self, arm: bool) -> Any:
        return self.ack(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            lambda: self.link.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, int(arm), 0, 0, 0, 0, 0, 0
            ),
        )

    def heartbeat_shows(self, mode: Mode, armed: bool) -> Any:
        def matches(m: Any) -> bool:
            is_armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            return bool(m.custom_mode == mode and is_armed == armed)

        return self.wait("HEARTBEAT", timeout=3.0, where=matches)

    def position(self) -> Position:
        m = self.wait("LOCAL_POSITION_NED")
        return Position(m.x, m.y, m.z)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop(proc: subprocess.Popen[str]) -> str:
    """Stop a child with SIGTERM (SIGKILL if it lingers); return its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


class Started:
    """A running ``umci vehicle-sim`` and the ground station it sends to."""

    def __init__(self, gcs: Gcs, proc: subprocess.Popen[str]):
        self.gcs, self.proc = gcs, proc
        self.output = ""


@pytest.fixture
def start() -> Iterator[Callable[..., Started]]:
    """Start ``umci vehicle-sim ARGS`` sending to a fresh :class:`Gcs`; wait for its heartbeat."""
    started: list[Started] = []

    def run(*args: str, heartbeats: bool = True, system: int = GCS_SYSTEM) -> Started:
        gcs = Gcs(heartbeats=heartbeats, system=system)
        proc = subprocess.Popen(
            [sys.executable, "-m", "umci", "vehicle-sim",
             "--mavlink", f"udpout:127.0.0.1:{gcs.port}", *args],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        started.append(Started(gcs, proc))
        gcs.wait("HEARTBEAT", timeout=START_S)
        return started[-1]

    yield run
    for s in started:
        if s.proc.returncode is None:  # a test may have stopped it to read its log
            s.output = stop(s.proc)
        s.gcs.close()


def test_the_heartbeat_is_a_disarmed_submarine_on_ardupilot_in_manual(
    start: Callable[..., Started],
) -> None:
    beat = start().gcs.wait("HEARTBEAT")
    assert beat.type == mavlink.MAV_TYPE_SUBMARINE
    assert beat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert beat.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert beat.custom_mode == Mode.MANUAL
    assert beat.get_srcSystem() == 1


@pytest.mark.realtime
def test_modes_round_trip_with_acks(start: Callable[..., Started]) -> None:
    gcs = start().gcs
    for mode in (Mode.ALT_HOLD, Mode.STABILIZE, Mode.POSHOLD):
        assert gcs.set_mode(mode).result == mavlink.MAV_RESULT_ACCEPTED
        gcs.heartbeat_shows(mode, armed=False)
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = gcs.ack(
        mavlink.MAV_CMD_DO_SET_MODE,
        lambda: gcs.link.mav.command_long_send(
            1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, custom, Mode.GUIDED, 0, 0, 0, 0, 0
        ),
    )
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    gcs.heartbeat_shows(Mode.GUIDED, armed=False)
    assert gcs.set_mode(3).result == mavlink.MAV_RESULT_UNSUPPORTED  # AUTO: not simulated
    gcs.heartbeat_shows(Mode.GUIDED, armed=False)


@pytest.mark.realtime
def test_another_ground_station_arms_and_disarms_and_no_gcs_failsafe_fires(
    start: Callable[..., Started],
) -> None:
    timeout = 0.5
    vehicle = start("--param", f"FS_GCS_TIMEOUT={timeout}", system=OTHER_GCS)
    gcs = vehicle.gcs
    gcs.sticks = (0, 0, 500, 0)
    assert gcs.arm(True).result == mavlink.MAV_RESULT_ACCEPTED
    gcs.pump(lambda: False, 3 * timeout)  # heartbeats of system 245 only
    gcs.heartbeat_shows(Mode.MANUAL, armed=True)
    assert gcs.arm(False).result == mavlink.MAV_RESULT_ACCEPTED
    gcs.heartbeat_shows(Mode.MANUAL, armed=False)
    vehicle.output = stop(vehicle.proc)
    assert "ground station system 245 heard" in vehicle.output
    assert "armed by system 245" in vehicle.output
    assert "GCS failsafe:" not in vehicle.output


def drive(gcs: Gcs, sticks: tuple[int, int, int, int], seconds: float) -> None:
    gcs.sticks = sticks
    gcs.pump(lambda: False, seconds)


@pytest.mark.realtime
def test_manual_control_drives_forward_and_turns(start: Callable[..., Started]) -> None:
    gcs = start().gcs
    gcs.sticks = (0, 0, 500, 0)
    assert gcs.set_mode(Mode.ALT_HOLD).result == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.arm(True).result == mavlink.MAV_RESULT_ACCEPTED
    before = gcs.position()
    seconds = 3.0
    drive(gcs, (1000, 0, 500, 0), seconds)
    after = gcs.position()
    # a time constant (about a second) lost to accelerating, then top speed
    assert after.north_m - before.north_m > PARAMS.max_surge_mps * (seconds - 1.5)
    assert abs(after.east_m - before.east_m) < 0.1
    assert abs(after.down_m - before.down_m) < 0.1  # depth held
    heading = gcs.wait("VFR_HUD").heading
    drive(gcs, (0, 0, 500, 1000), seconds)
    turned = (gcs.wait("VFR_HUD").heading - heading) % 360
    assert turned > PARAMS.max_yaw_dps * (seconds - 1.5)
    attitude = gcs.wait("ATTITUDE")
    assert attitude.yawspeed > 0


@pytest.mark.realtime
def test_guided_reaches_the_position_target(start: Callable[..., Started]) -> None:
    gcs = start().gcs
    gcs.sticks = (0, 0, 500, 0)  # the agent keeps streaming neutral sticks in GUIDED
    assert gcs.set_mode(Mode.GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.arm(True).result == mavlink.MAV_RESULT_ACCEPTED
    here = gcs.position()
    target = Position(here.north_m + 3, here.east_m - 2, here.down_m + 1)
    gcs.link.mav.set_position_target_local_ned_send(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_AND_YAW,
        target.north_m, target.east_m, target.down_m, 0, 0, 0, 0, 0, 0, math.pi / 2, 0,
    )  # fmt: skip

    def there(m: Any) -> bool:
        return Position(m.x, m.y, m.z).distance_to(target) <= PARAMS.arrival_m

    gcs.wait("LOCAL_POSITION_NED", timeout=15.0, where=there)
    gcs.wait("VFR_HUD", timeout=5.0, where=lambda m: m.heading == 90)


@pytest.mark.realtime
def test_the_pilot_input_failsafe_disarms_when_manual_control_stops(
    start: Callable[..., Started],
) -> None:
    vehicle = start()
    gcs = vehicle.gcs
    timeout = PILOT_TIMEOUT.minimum * 5
    gcs.link.mav.param_set_send(1, 1, b"FS_PILOT_TIMEOUT", timeout, mavlink.MAV_PARAM_TYPE_REAL32)
    echo = gcs.wait("PARAM_VALUE", where=lambda m: m.param_id == "FS_PILOT_TIMEOUT")
    assert echo.param_value == pytest.approx(timeout)
    gcs.sticks = (0, 0, 500, 0)
    assert gcs.arm(True).result == mavlink.MAV_RESULT_ACCEPTED
    drive(gcs, (500, 0, 500, 0), 3 * timeout)
    gcs.heartbeat_shows(Mode.MANUAL, armed=True)  # still armed while sticks stream
    gcs.sticks = None
    text = gcs.wait("STATUSTEXT", timeout=timeout + 3)
    assert text.text == "Lost manual control"
    assert time.monotonic() - gcs.sticks_sent >= timeout
    gcs.heartbeat_shows(Mode.MANUAL, armed=False)


def test_a_malformed_connection_string_is_one_clear_error() -> None:
    result = run_umci("vehicle-sim", "--mavlink", "udpout:localhost")
    assert result.returncode == 2
    assert result.stderr.startswith("umci vehicle-sim: error: --mavlink 'udpout:localhost'")
    assert "udpin:HOST:PORT" in result.stderr
    result = run_umci("vehicle-sim", "--param", "FS_PILOT_TIMEOUT=99")
    assert result.returncode == 2
    assert "out of range" in result.stderr


@pytest.mark.realtime
def test_with_a_name_it_publishes_its_true_pose_on_zenoh(
    start: Callable[..., Started], zenoh_router: str, zenoh_client: Any
) -> None:
    scenario = config.load_default()
    rov = next(n for n in scenario.nodes if n.vehicle is not None)
    poses: list[dict[str, float]] = []
    key = keys.nav_pose(scenario.swarm, rov.name)
    sub = zenoh_client.declare_subscriber(
        key, lambda sample: poses.append(messages.unpack(sample.payload.to_bytes()))
    )
    try:
        vehicle = start("--name", rov.name, "--connect", zenoh_router)
        vehicle.gcs.pump(lambda: len(poses) >= 2, 10.0)
    finally:
        sub.undeclare()
    assert len(poses) >= 2
    first = poses[0]
    assert first["north_m"] == pytest.approx(rov.pose.north_m)
    assert first["east_m"] == pytest.approx(rov.pose.east_m)
    assert first["down_m"] == pytest.approx(rov.pose.down_m, abs=0.5)  # disarmed: floats up
    assert first["yaw_deg"] == round(rov.pose.yaw_deg) % 360
    here = vehicle.gcs.position()
    assert here.north_m == pytest.approx(rov.pose.north_m)


# -- through MAVProxy --------------------------------------------------------------------


def mavproxy() -> str | None:
    beside = Path(sys.executable).parent / "mavproxy.py"
    return str(beside) if beside.exists() else shutil.which("mavproxy.py")


@pytest.mark.realtime
@pytest.mark.skipif(mavproxy() is None, reason="MAVProxy is not installed (pip install MAVProxy)")
def test_through_mavproxy_a_gcs_sees_the_submarine_changes_mode_arms_and_drives(
    tmp_path: Path,
) -> None:
    master = free_udp_port()
    gcs = Gcs()
    proxy = subprocess.Popen(
        [sys.executable, str(mavproxy()), f"--master=udpin:127.0.0.1:{master}",
         f"--out=udpout:127.0.0.1:{gcs.port}", "--daemon", "--non-interactive",
         f"--state-basedir={tmp_path}"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "umci", "vehicle-sim", "--mavlink", f"udpout:127.0.0.1:{master}"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    proxy_output = vehicle_output = ""
    try:
        beat = gcs.wait("HEARTBEAT", timeout=START_S, where=lambda m: m.get_srcSystem() == 1)
        assert beat.type == mavlink.MAV_TYPE_SUBMARINE
        gcs.sticks = (0, 0, 500, 0)
        assert gcs.set_mode(Mode.ALT_HOLD).result == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.arm(True).result == mavlink.MAV_RESULT_ACCEPTED
        gcs.heartbeat_shows(Mode.ALT_HOLD, armed=True)
        before = gcs.position()
        seconds = 3.0
        drive(gcs, (1000, 0, 500, 0), seconds)
        after = gcs.position()
        assert after.north_m - before.north_m > PARAMS.max_surge_mps * (seconds - 1.5)
        assert gcs.arm(False).result == mavlink.MAV_RESULT_ACCEPTED
        gcs.heartbeat_shows(Mode.ALT_HOLD, armed=False)
    finally:
        vehicle_output = stop(vehicle)
        proxy_output = stop(proxy)
        gcs.close()
    # MAVProxy's own view of the vehicle: it named the mode and saw arming and disarming.
    shown = [line.rpartition("> ")[2] for line in proxy_output.splitlines()]
    assert "Mode ALT_HOLD" in shown, proxy_output
    assert shown.index("ARMED") < shown.index("DISARMED"), proxy_output
    assert "mode MANUAL -> ALT_HOLD" in vehicle_output
    assert "armed by system 255" in vehicle_output
