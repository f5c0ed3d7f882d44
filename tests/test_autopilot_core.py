"""The autopilot adapter's sans-IO core, flown against the simulated ArduSub in virtual time.

Its pure parts first (stick and mode conventions, GPS conversion, controllers), then
:class:`AutopilotCore` and :class:`umci.vehicle.ardusub.ArduSub` on an in-memory link:
every message is packed by pymavlink as its sender's system and parsed back, as it
would cross a socket, and a virtual clock steps the vehicle model at the real-time
loop's 50 Hz. No sockets, no processes, no wall clock: a 30 s flight takes a second.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import datetime, timezone
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from umci.agents.arming import ArmingOutcome
from umci.agents.autopilot_core import AutopilotCore, manual_control, move_effort
from umci.agents.autopilot_params import AutopilotParams
from umci.agents.gps_input import GeoOrigin, gps_week, ned_to_geodetic
from umci.agents.guidance import (
    Effort,
    Kinematics,
    Pid,
    PidGains,
    PositionController,
    robot_frame,
    wrap_deg,
)
from umci.models.vehicle import Vehicle
from umci.stack.orders import STICK_LIMIT, Move, NavMode
from umci.stack.recovery import Position, Recovery, RecoveryParams
from umci.vehicle.ardusub import ArduSub
from umci.vehicle.ardusub_conventions import NAV_TO_SUB, NEUTRAL, ManualControl, Mode, nav_mode
from umci.vehicle.params import Params

# --- sticks and modes ------------------------------------------------------------------


def test_no_order_is_neutral_sticks() -> None:
    assert manual_control(move_effort(Move())) == NEUTRAL == ManualControl(0, 0, 500, 0)


@pytest.mark.parametrize(
    ("stick", "xyr", "z"),
    [
        # p = 200/256·v; x, y, r = ceil(10p); z = ceil((p + 100)/0.2)
        (127, 993, 997),  # p = 99.21875
        (-127, -992, 4),  # p = -99.21875
        (64, 500, 750),  # p = 50 exactly
        (1, 8, 504),  # p = 0.78125
        (-1, -7, 497),
    ],
)
def test_stick_mapping_is_the_originals(stick: int, xyr: int, z: int) -> None:
    axes = manual_control(move_effort(Move(x=stick, y=stick, z=stick, r=stick)))
    assert axes == ManualControl(xyr, xyr, z, xyr)


def test_stick_mapping_stays_in_manual_control_ranges() -> None:
    for stick in range(-STICK_LIMIT, STICK_LIMIT + 1):
        axes = manual_control(move_effort(Move(x=stick, z=stick)))
        assert -1000 <= axes.x <= 1000
        assert 0 <= axes.z <= 1000
    assert manual_control(Effort(x=250, z=-250)) == ManualControl(1000, 0, 0, 0)


def test_the_vehicle_reads_the_axes_the_adapter_writes() -> None:
    # Full forward, half climb, full counter-clockwise: ArduSub's fractions of each.
    axes = ManualControl.from_percent(100, 0, 50, -100)
    assert axes == ManualControl(1000, 0, 750, -1000)
    assert axes.fractions() == (1.0, 0.0, 0.5, -1.0)
    assert NEUTRAL.fractions() == (0.0, 0.0, 0.0, 0.0)


def test_mode_table_matches_ardusub() -> None:
    # pymavlink's own table of ArduSub's custom modes is the independent reference.
    for mode in Mode:
        assert mavutil.mode_mapping_sub[mode] == mode.name
    names = {
        NavMode.MANUAL: "MANUAL",
        NavMode.STABILIZE: "STABILIZE",
        NavMode.DEPTH_HOLD: "ALT_HOLD",
        NavMode.POS_HOLD: "POSHOLD",
        NavMode.GUIDED: "GUIDED",
    }
    for nav, name in names.items():
        assert mavutil.mode_mapping_sub[NAV_TO_SUB[nav]] == name
        assert nav_mode(NAV_TO_SUB[nav]) is nav
    assert nav_mode(Mode.ACRO) is NavMode.UNKNOWN


# --- external position ----------------------------------------------------------------


def test_origin_maps_to_itself() -> None:
    origin = GeoOrigin(39.993428, -0.068574, 5.0)
    assert ned_to_geodetic(Position(0, 0, 0), origin) == (39.993428, -0.068574, 5.0)
    assert ned_to_geodetic(Position(0, 0, 3), origin)[2] == 2.0


def test_north_offset_is_a_meridian_arc() -> None:
    """1 km north: the meridian arc to the new latitude, integrated independently, is 1 km."""
    origin = GeoOrigin(39.993428, -0.068574)
    lat, lon, _ = ned_to_geodetic(Position(1000.0, 0, 0), origin)
    a, e2 = 6378137.0, 6.69437999014e-3
    lo, hi, steps = math.radians(origin.lat_deg), math.radians(lat), 1000
    h = (hi - lo) / steps
    arc = sum(
        a * (1 - e2) / (1 - e2 * math.sin(lo + (k + 0.5) * h) ** 2) ** 1.5 * h for k in range(steps)
    )
    assert arc == pytest.approx(1000.0, abs=0.05)
    assert lon == origin.lon_deg


def test_east_offset_follows_the_parallel() -> None:
    # One degree of longitude is 111.32 km at the equator and 85.39 km at 40° (WGS84).
    lat, lon, _ = ned_to_geodetic(Position(0, 1000.0, 0), GeoOrigin(0.0, 0.0))
    assert (lat, lon * 111_319.49) == pytest.approx((0.0, 1000.0), abs=0.01)
    _, lon, _ = ned_to_geodetic(Position(0, 1000.0, 0), GeoOrigin(40.0, 0.0))
    assert lon * 85_394.0 == pytest.approx(1000.0, rel=1e-4)


def test_gps_week() -> None:
    # GPS week 2295 began on Sunday 2023-12-31; GPS time is 18 s ahead of UTC.
    new_year = datetime(2024, 1, 1, tzinfo=timezone.utc).timestamp()
    assert gps_week(new_year) == (2295, 86_400_000 + 18_000)


# --- controllers ---------------------------------------------------------------------------


def test_wrap_deg_gives_the_shortest_turn() -> None:
    assert wrap_deg(350 - 10) == -20
    assert wrap_deg(10 - 350) == 20
    assert wrap_deg(180) == -180
    assert wrap_deg(-90) == -90


def test_robot_frame() -> None:
    # Facing east, a point to the north is on the port side; facing south, behind.
    assert robot_frame(1.0, 0.0, 90) == pytest.approx((0.0, -1.0))
    assert robot_frame(1.0, 0.0, 180) == pytest.approx((-1.0, 0.0))
    assert robot_frame(0.0, 2.0, 90) == pytest.approx((2.0, 0.0))


def test_pid_integral_cannot_wind_up() -> None:
    pid = Pid(PidGains(kp=10.0, ki=1.0, integral_limit=20.0))
    for _ in range(100):
        assert pid.update(50.0, 0.0, 0.1) == 100.0
    # Saturated by the proportional term alone: nothing was integrated.
    assert pid.update(0.0, 0.0, 0.1) == 0.0
    for _ in range(1000):
        pid.update(5.0, 0.0, 0.1)
    # A long steady error leaves at most the integral's share behind.
    assert pid.update(0.0, 0.0, 0.1) == pytest.approx(20.0)
    pid.reset()
    assert pid.update(0.0, 0.0, 0.1) == 0.0


def test_controller_points_the_efforts_at_the_target() -> None:
    controller = PositionController()
    state = Kinematics(Position(0, 0, 2), heading_deg=90)
    effort = controller.update(Position(2, 0, 1), 90, state, 0.1)
    # North is to port when facing east; the target is shallower: up.
    assert effort.x == pytest.approx(0.0, abs=1e-9)
    assert effort.y < 0
    assert effort.z > 0
    assert effort.r == pytest.approx(0.0)


class Plant:
    """A BlueROV-like vehicle: each axis follows its stick with a one-second lag, up to
    1 m/s surge, 0.5 m/s sway and heave, 45 °/s yaw (the figures the gains assume)."""

    TOP = (1.0, 0.5, 0.5, 45.0)
    LAG_S = 1.0

    def __init__(self, position: Position, heading_deg: float):
        self.n, self.e, self.d = position.north_m, position.east_m, position.down_m
        self.heading = heading_deg
        self.v = [0.0, 0.0, 0.0, 0.0]  # forward, starboard, up (m/s), clockwise (°/s)

    def state(self) -> Kinematics:
        yaw = math.radians(self.heading)
        forward, starboard, up, turn = self.v
        north = forward * math.cos(yaw) - starboard * math.sin(yaw)
        east = forward * math.sin(yaw) + starboard * math.cos(yaw)
        return Kinematics(Position(self.n, self.e, self.d), (north, east, -up), self.heading, turn)

    def step(self, effort: Effort, dt: float) -> None:
        demand = (effort.x, effort.y, effort.z, effort.r)
        for k in range(4):
            self.v[k] += (demand[k] / 100 * self.TOP[k] - self.v[k]) * dt / self.LAG_S
        vn, ve, vd = self.state().velocity
        self.n, self.e, self.d = self.n + vn * dt, self.e + ve * dt, self.d + vd * dt
        self.heading = (self.heading + self.v[3] * dt) % 360


@pytest.mark.parametrize(
    ("target", "heading"), [(Position(4.0, -3.0, 5.0), 120.0), (Position(-3.0, 2.0, 1.0), 300.0)]
)
def test_controller_reaches_the_target_and_stays(target: Position, heading: float) -> None:
    """Closed loop on the plant: within 0.2 m and 2° of the goal after 30 s, and stays."""
    plant, controller, dt = Plant(Position(0, 0, 2), 0.0), PositionController(), 0.1
    for k in range(600):
        plant.step(controller.update(target, heading, plant.state(), dt), dt)
        if k >= 300:
            here = plant.state()
            assert here.position.distance_to(target) < 0.2
            assert abs(wrap_deg(here.heading_deg - heading)) < 2


# --- the core against the simulated ArduSub, in virtual time ------------------------------

#: The real-time vehicle loop's step (``umci.vehicle.sim``).
DT = 0.02
#: Any UTC time: it only stamps GPS_INPUT.
UNIX_S = datetime(2026, 1, 1, tzinfo=timezone.utc).timestamp()
START = Position(0.0, 0.0, 10.0)


def on_the_wire(message: Any, sender: Any) -> Any:
    """``message`` as the other end parses it: packed with ``sender``'s system in the header."""
    return sender.parse_char(message.pack(sender))


class Bench:
    """An :class:`AutopilotCore` and a simulated ArduSub on an in-memory link, in virtual time.

    Each step runs the real-time vehicle loop's order: the vehicle takes what the core
    sent last step, the model moves, the vehicle's telemetry reaches the core (while
    ``downlink``), and the core's answers and timers go out (unless ``drop`` says so).
    """

    def __init__(
        self,
        params: AutopilotParams | None = None,
        *,
        position_estimate: bool = True,
        **vehicle_params: float,
    ):
        self.steps = 0
        self.vehicle = Vehicle(START, 0)
        self.ardusub = ArduSub(
            self.vehicle, 0.0, params=Params(vehicle_params), position_estimate=position_estimate
        )
        self.core = AutopilotCore(params, name="bench")
        self.core.start(0.0)
        self.gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=0)
        self.sub = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.downlink = True
        self.drop: Callable[[Any], bool] = lambda message: False
        #: Everything the core sent, as parsed (dropped messages included).
        self.sent: list[Any] = []
        self.outcomes: list[ArmingOutcome] = []
        self._uplink: list[Any] = []

    @property
    def now(self) -> float:
        return self.steps * DT

    def step(self) -> None:
        self.steps += 1
        now = self.now
        replies = [r for m in self._uplink for r in self.ardusub.receive(m, now)]
        self.vehicle.step(DT)
        replies += self.ardusub.tick(now)
        out = []
        if self.downlink:
            for reply in replies:
                out += self.core.receive(on_the_wire(reply, self.sub), now)
        out += self.core.tick(now, UNIX_S + now)
        self.outcomes += self.core.arming_outcomes()
        parsed = [on_the_wire(m, self.gcs) for m in out]
        self.sent += parsed
        self._uplink = [m for m in parsed if not self.drop(m)]

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Step for ``seconds``, or until ``until()`` holds (then True)."""
        for _ in range(round(seconds / DT)):
            self.step()
            if until is not None and until():
                return True
        return False

    def sent_of(self, kind: str, since: int = 0) -> list[Any]:
        return [m for m in self.sent[since:] if m.get_type() == kind]

    def armed_in(self, mode: NavMode) -> None:
        self.core.set_mode(mode)
        self.core.arm(True, self.now)
        assert self.run(3.0, lambda: self.core.armed and self.core.mode is mode)


def test_the_autopilot_is_found_and_its_streams_asked() -> None:
    bench = Bench()
    assert bench.run(2.0, lambda: bench.core.system == 1)
    asked = [m.param1 for m in bench.sent_of("COMMAND_LONG") if m.param2 == 1e5]
    assert asked == [
        mavlink.MAVLINK_MSG_ID_ATTITUDE,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink.MAVLINK_MSG_ID_VFR_HUD,
    ]
    bench.run(1.0)
    assert bench.ardusub.intervals["ATTITUDE"] == pytest.approx(0.1)
    assert bench.core.connected(bench.now)
    # Disarmed, the slightly buoyant vehicle rises a little; LOCAL_POSITION_NED is float32.
    assert bench.core.state.position.distance_to(START) < 0.05
    # The simulated ArduSub starts disarmed in MANUAL, as a BlueROV does.
    assert (bench.core.armed, bench.core.mode) == (False, NavMode.MANUAL)


def in_mode(core: AutopilotCore, mode: NavMode) -> Callable[[], bool]:
    return lambda: core.mode is mode


def test_mode_and_arming_round_trip() -> None:
    bench = Bench()
    for mode in (NavMode.STABILIZE, NavMode.DEPTH_HOLD, NavMode.POS_HOLD, NavMode.MANUAL):
        bench.core.set_mode(mode)
        assert bench.run(2.0, in_mode(bench.core, mode)), mode
        assert bench.ardusub.mode == NAV_TO_SUB[mode]
    ticket = bench.core.arm(True, bench.now)
    assert bench.run(1.0, lambda: bool(bench.outcomes))
    assert bench.outcomes == [ArmingOutcome(ticket, True, False)]
    assert bench.core.armed
    assert bench.ardusub.armed
    bench.core.arm(False, bench.now)
    assert bench.run(1.0, lambda: not bench.ardusub.armed)
    assert bench.run(2.0, lambda: not bench.core.armed)


def test_a_refused_mode_is_asked_again_on_every_heartbeat() -> None:
    bench = Bench(position_estimate=False)  # POSHOLD needs a position: denied
    bench.run(1.0)
    bench.core.set_mode(NavMode.POS_HOLD)
    mark = len(bench.sent)
    bench.run(5.0)
    assert len(bench.sent_of("SET_MODE", mark)) >= 5
    assert bench.ardusub.mode == Mode.MANUAL
    bench.core.set_mode(NavMode.STABILIZE)
    assert bench.run(2.0, lambda: bench.core.mode is NavMode.STABILIZE)


def test_a_refused_arming_says_why_and_is_not_asked_again_at_once() -> None:
    bench = Bench(SIM_BARO_DISABLE=1)
    bench.run(1.0)
    bench.core.teleop(Move(arm=True), bench.now)
    assert bench.run(1.0, lambda: bench.core.last_error is not None)
    error = str(bench.core.last_error)
    assert error.startswith("arming refused by the autopilot: MAV_RESULT_DENIED")
    assert 'the autopilot said: "PreArm: Barometer not healthy"' in error
    assert not bench.core.armed
    # Moves repeat: the request is not repeated before command_retry_s.
    for _ in range(20):
        bench.core.teleop(Move(arm=True), bench.now)
        bench.run(0.1)
    assert len(arming_commands(bench)) == 1
    bench.run(1.0)  # past command_retry_s since the request: a Move may ask again
    bench.core.teleop(Move(arm=True), bench.now)
    bench.step()
    assert len(arming_commands(bench)) == 2


def arming_commands(bench: Bench) -> list[Any]:
    return [
        m
        for m in bench.sent_of("COMMAND_LONG")
        if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    ]


def test_an_unanswered_arming_is_retried_then_given_up() -> None:
    bench = Bench()
    bench.drop = lambda m: m.get_type() == "COMMAND_LONG"
    bench.run(1.0)
    ticket = bench.core.arm(True, bench.now)
    assert bench.run(4.0, lambda: bool(bench.outcomes))
    (outcome,) = bench.outcomes
    assert outcome.ticket == ticket
    assert outcome.error == "arming: no COMMAND_ACK from the autopilot on 'bench' after 3 attempts"
    sent = arming_commands(bench)
    assert [m.confirmation for m in sent] == [0, 1, 2]
    assert not bench.ardusub.armed


def test_teleop_sticks_reach_the_vehicle() -> None:
    bench = Bench()
    assert bench.core.last_manual_control == NEUTRAL  # no order yet
    bench.core.teleop(Move(mode=NavMode.STABILIZE, arm=True), bench.now)
    assert bench.run(2.0, lambda: bench.core.armed and bench.core.mode is NavMode.STABILIZE)

    # Forward at heading 0 is north; x = 100 is p = 78.125 %, 782 on the wire.
    bench.core.teleop(Move(x=100, mode=NavMode.STABILIZE), bench.now)
    bench.run(0.2)
    assert bench.vehicle.effort.surge == pytest.approx(0.782)
    bench.run(3.0)
    assert bench.vehicle.north > 1.0
    assert abs(bench.vehicle.east) < 0.01

    # A positive z climbs (MANUAL_CONTROL z above 500), as ArduSub's throttle does.
    bench.core.teleop(Move(z=64, mode=NavMode.STABILIZE), bench.now)
    bench.run(0.2)
    assert bench.vehicle.effort.heave == pytest.approx(-0.5)

    # A positive r turns clockwise.
    bench.core.teleop(Move(r=100, mode=NavMode.STABILIZE), bench.now)
    assert bench.run(5.0, lambda: 30 <= bench.core.heading_deg <= 180)

    bench.core.teleop(Move(mode=NavMode.STABILIZE), bench.now)
    bench.run(0.2)
    assert bench.core.last_manual_control == NEUTRAL
    assert bench.vehicle.effort.as_tuple() == (0.0, 0.0, 0.0, 0.0)


def test_the_sticks_stream_until_the_adapter_closes_then_the_failsafe_disarms() -> None:
    bench = Bench(FS_PILOT_TIMEOUT=1, FS_GCS_ENABLE=0)
    bench.armed_in(NavMode.STABILIZE)
    mark = len(bench.sent)
    bench.run(10.0)  # no orders for ten pilot-input timeouts
    assert len(bench.sent_of("MANUAL_CONTROL", mark)) == pytest.approx(100, abs=1)
    assert bench.ardusub.armed
    assert not bench.ardusub.pilot_failsafe
    last = [on_the_wire(m, bench.gcs) for m in bench.core.close()]
    assert [m.get_type() for m in last] == ["MANUAL_CONTROL"]
    assert bench.core.next_timer() == math.inf
    assert bench.core.tick(bench.now + 5, UNIX_S) == []
    # The vehicle alone: no more sticks, and it disarms itself.
    for message in last:
        bench.ardusub.receive(message, bench.now)
    later = bench.now + 1.1
    texts = [m.text for m in bench.ardusub.tick(later) if m.get_type() == "STATUSTEXT"]
    assert texts == ["Lost manual control"]
    assert not bench.ardusub.armed


def test_goto_in_guided_arrives_and_hands_back_the_pilots_mode() -> None:
    bench = Bench()
    bench.armed_in(NavMode.STABILIZE)
    target = Position(3.0, -2.0, 11.5)
    bench.core.go_to(target, 270, bench.now)
    modes: list[NavMode] = []

    def arrived() -> bool:
        if not modes or modes[-1] is not bench.core.mode:
            modes.append(bench.core.mode)
        # ArduSub flies the target: the adapter's sticks stay neutral.
        assert bench.core.last_manual_control == NEUTRAL
        return bench.core.arrived()

    assert bench.run(30.0, arrived)
    assert modes == [NavMode.STABILIZE, NavMode.GUIDED]
    assert bench.vehicle.target == target
    assert bench.run(10.0, lambda: abs(wrap_deg(bench.core.heading_deg - 270)) <= 2)
    # Passing the same target again (the recovery's way) sends nothing new at once.
    mark = len(bench.sent)
    bench.core.go_to(target, 270, bench.now)
    bench.step()
    assert not bench.sent_of("SET_POSITION_TARGET_LOCAL_NED", mark)
    bench.core.go_to(None, None, bench.now)
    assert bench.run(2.0, lambda: bench.core.mode is NavMode.STABILIZE)
    assert bench.core.target is None


def test_the_position_controller_arrives_and_holds_without_guided() -> None:
    bench = Bench(AutopilotParams(use_guided=False))
    bench.armed_in(NavMode.MANUAL)
    target = Position(-2.0, 3.0, 11.5)
    bench.core.go_to(target, 90, bench.now)
    modes: list[NavMode] = []

    def arrived() -> bool:
        if not modes or modes[-1] is not bench.core.mode:
            modes.append(bench.core.mode)
        return bench.core.arrived()

    assert bench.run(30.0, arrived)
    assert modes == [NavMode.MANUAL, NavMode.DEPTH_HOLD]
    assert not bench.sent_of("SET_POSITION_TARGET_LOCAL_NED")
    for _ in range(100):  # it stays
        bench.step()
        assert bench.core.state.position.distance_to(target) <= 0.5
    bench.core.go_to(None, None, bench.now)
    assert bench.run(2.0, lambda: bench.core.mode is NavMode.MANUAL)


def test_a_refused_guided_falls_back_to_the_controller() -> None:
    # No position estimate: ArduSub refuses GUIDED and sends no LOCAL_POSITION_NED.
    bench = Bench(position_estimate=False)
    bench.armed_in(NavMode.STABILIZE)
    bench.core.go_to(Position(2.0, 0.0, 11.0), 0, bench.now)
    assert bench.run(1.0, lambda: not bench.core.guided_available)
    assert bench.run(2.0, lambda: bench.core.mode is NavMode.DEPTH_HOLD)
    # With no position to steer by, the controller holds neutral sticks; VFR_HUD's depth
    # and heading are still reported.
    bench.run(1.0)
    assert not bench.core.state.position_known
    assert bench.core.last_manual_control == NEUTRAL
    assert bench.core.state.position.down_m == pytest.approx(bench.vehicle.down, abs=0.01)


def test_guided_missing_from_the_heartbeats_falls_back_after_the_timeout() -> None:
    """The SET_MODE to GUIDED is lost every time: the heartbeats never show GUIDED, and
    after ``guided_timeout_s`` the controller flies the target in DEPTH_HOLD instead."""
    bench = Bench()
    bench.drop = lambda m: m.get_type() == "SET_MODE" and m.custom_mode == Mode.GUIDED
    bench.armed_in(NavMode.STABILIZE)
    target = Position(2.0, 1.0, 10.0)
    asked = bench.now
    bench.core.go_to(target, 0, asked)
    assert bench.run(8.0, lambda: not bench.core.guided_available)
    assert 5.0 < bench.now - asked <= 6.1
    assert bench.run(30.0, bench.core.arrived)
    assert bench.core.mode is NavMode.DEPTH_HOLD


def test_telemetry_loss_stops_the_controller_and_disconnects() -> None:
    bench = Bench(AutopilotParams(use_guided=False))
    bench.armed_in(NavMode.MANUAL)
    target = Position(8.0, 0.0, 10.0)
    bench.core.go_to(target, 0, bench.now)
    bench.run(2.0)
    assert bench.core.last_manual_control.x > 0
    bench.downlink = False
    lost = bench.now
    assert bench.run(2.0, lambda: bench.core.last_manual_control == NEUTRAL)
    # state_stale_s after the last position (they come at 10 Hz): no flying blind.
    assert 0.9 <= bench.now - lost <= 1.2
    assert bench.core.connected(bench.now)
    assert bench.run(3.0, lambda: not bench.core.connected(bench.now))
    assert 2.0 <= bench.now - lost <= 3.1  # three heartbeat periods after the last one
    # The sticks kept streaming meanwhile: ArduSub's failsafes stayed quiet.
    assert bench.ardusub.armed
    assert not bench.ardusub.pilot_failsafe
    bench.downlink = True
    assert bench.run(30.0, bench.core.arrived)
    assert bench.core.connected(bench.now)


def test_keep_heading_replaces_the_yaw_stick() -> None:
    bench = Bench()
    bench.armed_in(NavMode.STABILIZE)
    bench.core.keep_heading(90)
    # The operator's yaw stick is overridden: the heading settles at 90 regardless.
    bench.core.teleop(Move(r=-100, mode=NavMode.STABILIZE), bench.now)
    assert bench.run(15.0, lambda: abs(wrap_deg(bench.core.heading_deg - 90)) <= 2)
    bench.run(5.0)
    assert abs(wrap_deg(bench.core.heading_deg - 90)) <= 2
    bench.core.keep_heading(None)
    assert bench.run(5.0, lambda: bench.core.heading_deg < 80)


def test_backtracking_retraces_the_breadcrumbs() -> None:
    """The protocol core's recovery, executed through go_to, brings the vehicle back."""
    bench = Bench()
    bench.armed_in(NavMode.STABILIZE)
    params = RecoveryParams(timeout_s=1.0, crumb_interval_s=1.0)
    recovery = Recovery(params, bench.now)
    start = bench.core.state.position
    bench.core.teleop(Move(x=127, mode=NavMode.STABILIZE), bench.now)
    while bench.core.state.position.distance_to(start) < 3.0:
        recovery.heard_operator(bench.now)
        recovery.update(bench.now, bench.core.state.position)
        bench.run(0.1)
    # The operator falls silent: the link is lost, and the crumbs lead back.
    assert bench.run(2.0, lambda: recovery.check(bench.now))
    bench.core.teleop(Move(mode=NavMode.STABILIZE), bench.now)
    assert recovery.crumbs >= 3

    def retraced() -> bool:
        target = recovery.update(bench.now, bench.core.state.position)
        assert target is not None  # the oldest crumb stays the goal while lost
        bench.core.go_to(target, None, bench.now)
        return recovery.crumbs == 1 and bench.core.state.position.near(target, params.tolerance_m)

    assert bench.run(60.0, retraced)
    assert bench.core.state.position.near(start, params.tolerance_m)


def test_an_external_fix_goes_out_as_gps_input_while_fresh() -> None:
    origin = GeoOrigin(39.99, -0.07, 2.0)
    bench = Bench(AutopilotParams(origin=origin, gps_stale_s=0.5))
    fix = Position(120.0, -45.0, 3.0)
    bench.run(1.0)
    mark = len(bench.sent)
    for _ in range(50):  # a live source: a fix every step for a second
        bench.core.set_external_position(fix, bench.now)
        bench.step()
    received = bench.sent_of("GPS_INPUT", mark)
    assert len(received) == 4
    lat, lon, alt = ned_to_geodetic(fix, origin)
    for message in received:
        assert (message.lat, message.lon) == (round(lat * 1e7), round(lon * 1e7))
        assert message.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
        assert message.alt == pytest.approx(alt)
        assert message.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_ALT
    week, _ = gps_week(UNIX_S)
    assert {m.time_week for m in received} == {week}
    # A source that falls silent is not repeated forever: a stale fix is not sent.
    bench.run(0.5)
    mark = len(bench.sent)
    bench.run(2.0)
    assert not bench.sent_of("GPS_INPUT", mark)
