"""The ROV agent's autopilot adapter: its pure parts, then against ``umci vehicle-sim``.

The end-to-end tests run the adapter on a loopback UDP port (``udpin``) and a real
``umci vehicle-sim`` process sending to it (``udpout``), so every message crosses a
real socket and is parsed by pymavlink on both sides; what they assert is what the
vehicle reports back (heartbeat, LOCAL_POSITION_NED, ATTITUDE).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from umci.agents.autopilot import (
    NAV_TO_SUB,
    NEUTRAL,
    Autopilot,
    AutopilotError,
    AutopilotParams,
    GeoOrigin,
    ManualControl,
    gps_week,
    manual_control,
    move_effort,
    nav_mode,
    ned_to_geodetic,
    open_connection,
)
from umci.agents.guidance import (
    Effort,
    Kinematics,
    Pid,
    PidGains,
    PositionController,
    robot_frame,
    wrap_deg,
)
from umci.stack.orders import STICK_LIMIT, Move, NavMode
from umci.stack.recovery import Position, Recovery, RecoveryParams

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


def test_mode_table_matches_ardusub() -> None:
    # pymavlink's own table of ArduSub's custom modes is the independent reference.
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
    acro = next(k for k, v in mavutil.mode_mapping_sub.items() if v == "ACRO")
    assert nav_mode(acro) is NavMode.UNKNOWN


def test_a_bad_connection_is_reported_by_name() -> None:
    with pytest.raises(AutopilotError, match="/dev/no-such-autopilot"):
        open_connection("/dev/no-such-autopilot,57600", AutopilotParams())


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


# --- against umci vehicle-sim ------------------------------------------------------------

SAFETY_ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
#: Long enough for a loaded machine; the tests wait for events, never for a fixed time.
START_S = 15.0
FLIGHT_S = 15.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def until(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Wait for ``condition`` (polled every 50 ms); fail naming ``what`` if it never holds."""
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not condition():
        if asyncio.get_running_loop().time() > deadline:
            pytest.fail(f"not within {timeout_s:g} s: {what}")
        await asyncio.sleep(0.05)


Fly = Callable[..., contextlib.AbstractAsyncContextManager[Autopilot]]


@pytest.fixture
def fly(tmp_path: Path) -> Fly:
    """``async with fly(*vehicle_sim_args, params=...) as autopilot``: an adapter listening on
    a free loopback port and a ``umci vehicle-sim`` process sending to it, both stopped at
    the end (the simulator's log is in the test's temporary directory)."""

    @contextlib.asynccontextmanager
    async def flying(
        *sim_args: str, params: AutopilotParams | None = None
    ) -> AsyncIterator[Autopilot]:
        port = free_udp_port()
        autopilot = Autopilot(f"udpin:127.0.0.1:{port}", params)
        autopilot.start()
        command = [sys.executable, "-m", "umci", "vehicle-sim"]
        command += ["--mavlink", f"udpout:127.0.0.1:{port}", *sim_args]
        with (tmp_path / "vehicle-sim.log").open("w") as sim_log:
            process = subprocess.Popen(
                command, stdout=sim_log, stderr=subprocess.STDOUT, cwd=tmp_path
            )
            try:
                await autopilot.wait_ready(START_S)
                yield autopilot
            finally:
                autopilot.close()
                process.terminate()
                try:
                    process.wait(5)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()

    return flying


async def armed_in(autopilot: Autopilot, mode: NavMode) -> None:
    autopilot.set_mode(mode)
    await autopilot.arm(True)
    await until(lambda: autopilot.armed and autopilot.mode is mode, START_S, f"armed in {mode}")


async def test_mode_and_arming_round_trip(fly: Fly) -> None:
    async with fly() as autopilot:
        # The simulated ArduSub starts disarmed in MANUAL, as a BlueROV does.
        assert (autopilot.armed, autopilot.mode) == (False, NavMode.MANUAL)
        for mode in (NavMode.STABILIZE, NavMode.DEPTH_HOLD, NavMode.POS_HOLD, NavMode.MANUAL):
            autopilot.set_mode(mode)
            await until(lambda m=mode: autopilot.mode is m, START_S, f"heartbeat in {mode}")
            assert autopilot.custom_mode == NAV_TO_SUB[mode]
        await autopilot.arm(True)  # returns once the COMMAND_ACK accepts
        await until(lambda: autopilot.armed, START_S, "heartbeat armed")
        await autopilot.arm(False)
        await until(lambda: not autopilot.armed, START_S, "heartbeat disarmed")


async def test_a_refused_arming_says_why(fly: Fly) -> None:
    # The vehicle's depth sensor fails its pre-arm check: our arming must be refused.
    async with fly("--param", "SIM_BARO_DISABLE=1") as autopilot:
        with pytest.raises(AutopilotError, match=r"arming refused.*DENIED.*PreArm") as refused:
            await autopilot.arm(True)
        assert "the autopilot said" in str(refused.value)
        autopilot.teleop(Move(arm=True))
        await until(lambda: autopilot.last_error is not None, START_S, "teleop arming failed")
        assert "arming refused" in str(autopilot.last_error)
        assert not autopilot.armed


async def test_teleoperation_moves_the_vehicle_the_commanded_way(fly: Fly) -> None:
    async with fly() as autopilot:
        assert autopilot.last_manual_control == NEUTRAL  # no order yet
        autopilot.teleop(Move(mode=NavMode.STABILIZE, arm=True))
        await until(lambda: autopilot.armed, START_S, "armed by a Move")
        start, heading = autopilot.position, autopilot.heading_deg
        assert heading == 0

        # Forward at heading 0 is north.
        autopilot.teleop(Move(x=100, mode=NavMode.STABILIZE))
        await until(lambda: autopilot.position.north_m - start.north_m > 1.0, FLIGHT_S, "north")
        moved = autopilot.position
        assert abs(moved.east_m - start.east_m) < 0.1 * (moved.north_m - start.north_m)

        # Down stick dives (MANUAL_CONTROL z below 500).
        autopilot.teleop(Move(z=-100, mode=NavMode.STABILIZE))
        await until(lambda: autopilot.position.down_m - moved.down_m > 0.5, FLIGHT_S, "dive")

        # Yaw stick turns clockwise.
        autopilot.teleop(Move(r=100, mode=NavMode.STABILIZE))
        await until(lambda: 30 <= autopilot.heading_deg <= 180, FLIGHT_S, "turn clockwise")

        autopilot.teleop(Move(mode=NavMode.STABILIZE))
        await until(lambda: autopilot.last_manual_control == NEUTRAL, 1.0, "neutral sticks")


async def test_keep_heading_replaces_the_yaw_stick(fly: Fly) -> None:
    async with fly() as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        autopilot.keep_heading(90)
        # The operator's yaw stick is overridden: the heading settles at 90 regardless.
        autopilot.teleop(Move(r=-100, mode=NavMode.STABILIZE))
        await until(lambda: abs(wrap_deg(autopilot.heading_deg - 90)) <= 2, FLIGHT_S, "at 90°")
        autopilot.keep_heading(None)
        await until(lambda: autopilot.heading_deg < 80, FLIGHT_S, "the yaw stick turns again")


async def fly_to(autopilot: Autopilot, target: Position, heading: float) -> list[NavMode]:
    """Go to ``target``; return the modes the vehicle reported on the way."""
    modes: list[NavMode] = []
    autopilot.go_to(target, heading)

    def arrived() -> bool:
        if not modes or modes[-1] is not autopilot.mode:
            modes.append(autopilot.mode)
        return autopilot.arrived()

    await until(arrived, FLIGHT_S, f"arrived at {target}")
    distance = autopilot.position.distance_to(target)
    assert distance <= 0.5, distance
    return modes


async def test_goto_in_guided_reaches_the_target(fly: Fly) -> None:
    async with fly() as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        here = autopilot.position
        target = Position(here.north_m + 3.0, here.east_m - 2.0, here.down_m + 1.5)
        modes = await fly_to(autopilot, target, 270)
        assert NavMode.GUIDED in modes
        await until(lambda: abs(wrap_deg(autopilot.heading_deg - 270)) <= 5, 5.0, "heading")
        autopilot.go_to(None)
        await until(lambda: autopilot.mode is NavMode.STABILIZE, START_S, "the pilot's mode")


async def test_position_controller_reaches_the_target(fly: Fly) -> None:
    async with fly(params=AutopilotParams(use_guided=False)) as autopilot:
        await armed_in(autopilot, NavMode.MANUAL)
        here = autopilot.position
        target = Position(here.north_m - 2.0, here.east_m + 3.0, here.down_m + 1.5)
        modes = await fly_to(autopilot, target, 90)
        assert NavMode.GUIDED not in modes
        assert NavMode.DEPTH_HOLD in modes
        # The controller keeps it there.
        for _ in range(20):
            await asyncio.sleep(0.1)
            assert autopilot.position.distance_to(target) <= 0.5
        autopilot.go_to(None)
        await until(lambda: autopilot.mode is NavMode.MANUAL, START_S, "the pilot's mode")


async def test_refused_guided_falls_back_to_the_controller(fly: Fly) -> None:
    # No position estimate: ArduSub refuses GUIDED (and sends no LOCAL_POSITION_NED).
    async with fly("--no-position") as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        autopilot.go_to(Position(2.0, 0.0, 1.0), 0)
        await until(lambda: not autopilot.guided_available, START_S, "GUIDED refused")
        await until(lambda: autopilot.mode is NavMode.DEPTH_HOLD, START_S, "controller's mode")
        # With no position to steer by, the controller holds neutral sticks.
        assert not autopilot.position_known
        assert autopilot.last_manual_control == NEUTRAL


async def test_backtracking_retraces_the_breadcrumbs(fly: Fly) -> None:
    """The protocol core's recovery, executed through go_to, brings the vehicle back."""
    async with fly() as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        loop = asyncio.get_running_loop()
        params = RecoveryParams(timeout_s=1.0, crumb_interval_s=1.0)
        recovery = Recovery(params, loop.time())
        start = autopilot.position
        autopilot.teleop(Move(x=127, mode=NavMode.STABILIZE))
        while autopilot.position.distance_to(start) < 2.0:
            recovery.heard_operator(loop.time())
            recovery.update(loop.time(), autopilot.position)
            await asyncio.sleep(0.1)
        # The operator falls silent: the link is lost, and the crumbs lead back.
        await until(lambda: recovery.check(loop.time()), 5.0, "link lost")
        autopilot.teleop(Move(mode=NavMode.STABILIZE))
        assert recovery.crumbs >= 3

        def retraced() -> bool:
            target = recovery.update(loop.time(), autopilot.position)
            assert target is not None  # the oldest crumb stays the goal while lost
            autopilot.go_to(target)
            return recovery.crumbs == 1 and autopilot.position.near(target, params.tolerance_m)

        await until(retraced, FLIGHT_S, "every breadcrumb reached")
        assert autopilot.position.near(start, params.tolerance_m)


async def test_pilot_input_failsafe_fires_only_when_the_adapter_is_gone(fly: Fly) -> None:
    # Only the pilot-input failsafe, quickly: the GCS-heartbeat one is off.
    args = ("--param", "FS_PILOT_TIMEOUT=1", "--param", "FS_GCS_ENABLE=0")
    async with fly(*args) as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        port = int(autopilot.connection.rsplit(":", 1)[1])
        # No orders for several failsafe timeouts: neutral sticks keep streaming.
        await asyncio.sleep(3.0)
        assert autopilot.armed
        autopilot.close()
        # A bare listener on the same port hears the vehicle disarm itself.
        listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        try:
            deadline = time.monotonic() + FLIGHT_S
            while time.monotonic() < deadline:
                beat = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if beat is not None and not beat.base_mode & SAFETY_ARMED:
                    break
            else:
                pytest.fail("the vehicle stayed armed after MANUAL_CONTROL stopped")
        finally:
            listener.close()


async def test_external_position_goes_out_as_gps_input() -> None:
    """``umci vehicle-sim`` reads no GPS_INPUT (it knows its position), so a bare pymavlink
    peer, speaking as the autopilot, decodes what the adapter puts on the wire."""
    port = free_udp_port()
    origin = GeoOrigin(39.99, -0.07, 2.0)
    params = AutopilotParams(origin=origin, gps_stale_s=0.5)
    autopilot = Autopilot(f"udpin:127.0.0.1:{port}", params)
    autopilot.start()
    peer = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
    )
    m = mavutil.mavlink
    try:
        peer.mav.heartbeat_send(
            m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, m.MAV_STATE_STANDBY
        )
        await autopilot.wait_ready(START_S)
        fix = Position(120.0, -45.0, 3.0)
        received: list[Any] = []

        def heard() -> bool:
            while (msg := peer.recv_match(type="GPS_INPUT", blocking=False)) is not None:
                received.append(msg)
            return len(received) >= 3

        def fed_and_heard() -> bool:
            autopilot.set_external_position(fix)  # a live source: a fix every 50 ms
            return heard()

        await until(fed_and_heard, START_S, "three GPS_INPUT")
        lat, lon, alt = ned_to_geodetic(fix, origin)
        for msg in received:
            assert (msg.lat, msg.lon) == (round(lat * 1e7), round(lon * 1e7))
            assert msg.fix_type == m.GPS_FIX_TYPE_3D_FIX
            assert msg.alt == pytest.approx(alt)
            assert msg.ignore_flags & m.GPS_INPUT_IGNORE_FLAG_ALT
        # A source that falls silent is not repeated forever: a stale fix is not sent.
        await asyncio.sleep(params.gps_stale_s + 2 * params.gps_interval_s)
        heard()
        received.clear()
        await asyncio.sleep(3 * params.gps_interval_s)
        heard()
        assert received == []
    finally:
        autopilot.close()
        peer.close()
