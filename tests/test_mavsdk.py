"""MAVSDK, a widely used ground-station library, against ``umci vehicle-sim``.

The real ``mavsdk`` package (from 4.0 the native binding: MAVSDK's C++ core loaded into
this process, no ``mavsdk_server``), as a ground station of its default system id 245,
talks over real UDP on loopback to a real ``umci vehicle-sim`` process: it discovers an
ArduPilot submarine, reads its version, telemetry and parameters, arms it (no heartbeat
from ``SYSID_MYGCS`` 255 is needed, as on ArduSub), flies it forward with
``MANUAL_CONTROL`` and disarms it.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import pytest

from tests.helpers import ROOT
from tests.test_vehicle_sim import START_S, free_udp_port, stop
from umci.models.vehicle import VehicleParams
from umci.vehicle.ardusub import ARDUSUB_VERSION
from umci.vehicle.params import SPECS

mavsdk = pytest.importorskip(
    "mavsdk.plugins.telemetry",
    reason="mavsdk (the native MAVSDK binding, pip install 'mavsdk>=4') does not import",
)
from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.info import Info  # noqa: E402
from mavsdk.plugins.manual_control import ManualControl  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

T = TypeVar("T")
#: MAVSDK's own system id when it is a ground station.
MAVSDK_SYSTEM = 245
#: How long a reading may take to come (streams at 10 Hz, requests retried by MAVSDK).
WAIT_S = 10.0

pytestmark = pytest.mark.realtime


def until(read: Callable[[], T], good: Callable[[T], bool], what: str) -> T:
    """Read until ``good`` holds (MAVSDK's blocking getters return the latest value)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        value = read()
        if good(value):
            return value
        assert time.monotonic() < deadline, f"{what}: still {value!r} after {WAIT_S} s"
        time.sleep(0.1)


class Station:
    """MAVSDK as a ground station listening on a UDP port, the vehicle-sim sending there."""

    def __init__(self) -> None:
        self.port = free_udp_port()
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        assert config.system_id == MAVSDK_SYSTEM
        self.mavsdk = Mavsdk(config)
        self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")

    def close(self) -> None:
        self.mavsdk.destroy()


@pytest.fixture
def flight() -> Iterator[tuple[Any, subprocess.Popen[str]]]:
    """A discovered vehicle-sim (MAVSDK's ``System``) and its process."""
    station = Station()
    proc = subprocess.Popen(
        [sys.executable, "-m", "umci", "vehicle-sim",
         "--mavlink", f"udpout:127.0.0.1:{station.port}"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    output = ""
    try:
        system = station.mavsdk.first_autopilot(START_S)
        assert system is not None, "MAVSDK discovered no autopilot"
        yield system, proc
    finally:
        output = stop(proc)
        station.close()
        print(output)


def test_mavsdk_discovers_reads_arms_flies_and_disarms_the_vehicle_sim(
    flight: tuple[Any, subprocess.Popen[str]],
) -> None:
    system, proc = flight
    assert system.get_system_id() == 1
    assert system.autopilot_type() == Autopilot.ARDUPILOT
    assert system.vehicle_type() == Vehicle.SUBMARINE

    # AUTOPILOT_VERSION, which MAVSDK asks for with MAV_CMD_REQUEST_MESSAGE on connection.
    version = until(Info(system).get_version, lambda v: v.flight_sw_major > 0, "version")
    assert (version.flight_sw_major, version.flight_sw_minor, version.flight_sw_patch) == (
        ARDUSUB_VERSION
    )

    telemetry = Telemetry(system)
    # Before LOCAL_POSITION_NED arrives MAVSDK holds NaN; without --name the vehicle
    # starts at the origin, at the surface.
    here = until(
        telemetry.position_velocity_ned, lambda p: math.isfinite(p.position.north_m), "position"
    )
    assert (here.position.north_m, here.position.east_m, here.position.down_m) == (0, 0, 0)
    attitude = telemetry.attitude_euler()
    assert (attitude.roll_deg, attitude.pitch_deg) == (0.0, 0.0)
    assert not telemetry.armed()

    # Every parameter, with its type (integers as integers) and ArduSub's default.
    params = Param(system)
    everything = params.get_all_params()
    ints = {p.name: p.value for p in everything.int_params}
    floats = {p.name: p.value for p in everything.float_params}
    assert ints == {s.name: int(s.default) for s in SPECS if s.kind != "REAL32"}
    assert floats == pytest.approx({s.name: s.default for s in SPECS if s.kind == "REAL32"})
    params.set_param_float("FS_PILOT_TIMEOUT", 2.0)
    assert params.get_param_float("FS_PILOT_TIMEOUT") == 2.0

    # Arming: MAVSDK's heartbeats come from system 245, not SYSID_MYGCS (255).
    action, sticks = Action(system), ManualControl(system)
    sticks.set_manual_control_input(0.0, 0.0, 0.5, 0.0)  # neutral: z 500
    action.arm()
    until(telemetry.armed, bool, "armed")

    # Full forward in MANUAL for three seconds, sticks streamed at 10 Hz.
    seconds = 3.0
    start = telemetry.position_velocity_ned().position
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        sticks.set_manual_control_input(1.0, 0.0, 0.5, 0.0)
        time.sleep(0.1)
    sticks.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
    moved = telemetry.position_velocity_ned().position
    top = VehicleParams().max_surge_mps
    # a time constant (about a second) lost to accelerating, then top speed
    assert moved.north_m - start.north_m > top * (seconds - 1.5)
    assert abs(moved.east_m - start.east_m) < 0.1
    assert telemetry.armed()  # no GCS failsafe: the vehicle has never heard system 255

    action.disarm()
    until(telemetry.armed, lambda armed: not armed, "disarmed")
    assert proc.poll() is None
