"""The ROV agent's autopilot driver on real sockets: against ``umci vehicle-sim`` and a
bare pymavlink peer.

The adapter's rules are tested in virtual time in ``test_autopilot_core.py``; these
tests check what only the driver does (open the connection, read it, send what the
core returns on the wire, time its timers, close), on a loopback UDP port
(``udpin``) with a real ``umci vehicle-sim`` process sending to it (``udpout``), so
every message crosses a real socket and is parsed by pymavlink on both sides; what
they assert is what the vehicle reports back (heartbeat, LOCAL_POSITION_NED,
ATTITUDE).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from umci.agents.autopilot import Autopilot, AutopilotError, open_connection
from umci.agents.autopilot_params import AutopilotParams
from umci.agents.gps_input import GeoOrigin, gps_week, ned_to_geodetic
from umci.stack.orders import Move, NavMode
from umci.stack.recovery import Position
from umci.vehicle.ardusub_conventions import NAV_TO_SUB, NEUTRAL


def test_a_bad_connection_is_reported_by_name() -> None:
    with pytest.raises(AutopilotError, match="/dev/no-such-autopilot"):
        open_connection("/dev/no-such-autopilot,57600", AutopilotParams())


async def test_arming_needs_a_started_adapter() -> None:
    with pytest.raises(AutopilotError, match="not started"):
        await Autopilot("udpin:127.0.0.1:0").arm(True)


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


def in_mode(autopilot: Autopilot, mode: NavMode) -> Callable[[], bool]:
    return lambda: autopilot.mode is mode


async def armed_in(autopilot: Autopilot, mode: NavMode) -> None:
    autopilot.set_mode(mode)
    await autopilot.arm(True)
    await until(lambda: autopilot.armed and autopilot.mode is mode, START_S, f"armed in {mode}")


@pytest.mark.realtime
async def test_mode_and_arming_round_trip(fly: Fly) -> None:
    async with fly() as autopilot:
        # The simulated ArduSub starts disarmed in MANUAL, as a BlueROV does.
        assert (autopilot.armed, autopilot.mode) == (False, NavMode.MANUAL)
        for mode in (NavMode.STABILIZE, NavMode.DEPTH_HOLD, NavMode.POS_HOLD, NavMode.MANUAL):
            autopilot.set_mode(mode)
            await until(in_mode(autopilot, mode), START_S, f"heartbeat in {mode}")
            assert autopilot.custom_mode == NAV_TO_SUB[mode]
        await autopilot.arm(True)  # returns once the COMMAND_ACK accepts
        await until(lambda: autopilot.armed, START_S, "heartbeat armed")
        await autopilot.arm(False)
        await until(lambda: not autopilot.armed, START_S, "heartbeat disarmed")


@pytest.mark.realtime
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


@pytest.mark.realtime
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


@pytest.mark.realtime
async def test_goto_in_guided_reaches_the_target(fly: Fly) -> None:
    async with fly() as autopilot:
        await armed_in(autopilot, NavMode.STABILIZE)
        here = autopilot.position
        target = Position(here.north_m + 3.0, here.east_m - 2.0, here.down_m + 1.5)
        autopilot.go_to(target, 270)
        modes: list[NavMode] = []

        def arrived() -> bool:
            if not modes or modes[-1] is not autopilot.mode:
                modes.append(autopilot.mode)
            return autopilot.arrived()

        await until(arrived, FLIGHT_S, f"arrived at {target}")
        assert NavMode.GUIDED in modes
        autopilot.go_to(None)
        await until(lambda: autopilot.mode is NavMode.STABILIZE, START_S, "the pilot's mode")


@pytest.mark.realtime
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


Peer = tuple[Autopilot, Any]


@contextlib.asynccontextmanager
async def with_a_bare_peer(params: AutopilotParams | None = None) -> AsyncIterator[Peer]:
    """An adapter listening on a free loopback port and a bare pymavlink peer speaking to
    it as the autopilot (system 1, component 1), which has sent one heartbeat."""
    port = free_udp_port()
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
        yield autopilot, peer
    finally:
        autopilot.close()
        peer.close()


@pytest.mark.realtime
async def test_external_position_goes_out_as_gps_input() -> None:
    """``umci vehicle-sim`` reads no GPS_INPUT (it knows its position), so a bare pymavlink
    peer, speaking as the autopilot, decodes what the adapter puts on the wire."""
    origin = GeoOrigin(39.99, -0.07, 2.0)
    params = AutopilotParams(origin=origin, gps_stale_s=0.5)
    m = mavutil.mavlink
    async with with_a_bare_peer(params) as (autopilot, peer):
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
        week, _ = gps_week(time.time())
        for msg in received:
            assert (msg.lat, msg.lon) == (round(lat * 1e7), round(lon * 1e7))
            assert msg.fix_type == m.GPS_FIX_TYPE_3D_FIX
            assert msg.alt == pytest.approx(alt)
            assert msg.ignore_flags & m.GPS_INPUT_IGNORE_FLAG_ALT
            assert msg.time_week in (week - 1, week)  # stamped with the UTC time
        # A source that falls silent is not repeated forever: a stale fix is not sent.
        await asyncio.sleep(params.gps_stale_s + 2 * params.gps_interval_s)
        heard()
        received.clear()
        await asyncio.sleep(3 * params.gps_interval_s)
        heard()
        assert received == []


@pytest.mark.realtime
async def test_closing_ends_an_arming_that_waits_for_its_ack() -> None:
    """The peer never answers: the arming's retries are on the wire, then closing the
    adapter ends the wait with an error rather than leaving it hanging."""
    async with with_a_bare_peer() as (autopilot, peer):
        arming = asyncio.ensure_future(autopilot.arm(True))

        def commanded() -> bool:
            msg = peer.recv_match(type="COMMAND_LONG", blocking=False)
            return msg is not None and msg.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM

        await until(commanded, START_S, "COMMAND_LONG 400")
        assert not arming.done()
        autopilot.close()
        with pytest.raises(AutopilotError, match="closed"):
            await arming
