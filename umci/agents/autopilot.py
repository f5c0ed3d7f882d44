"""The ROV agent's autopilot adapter: ArduSub over MAVLink, through pymavlink.

The agent's built-in vehicle model (:class:`umci.models.vehicle.Vehicle`) is flown
by setting sticks and go-to targets and reading a pose back; this adapter offers the
same shape (``sticks``, ``go_to``, ``arrived``, ``position``, ``heading_deg``) for a
real BlueROV, or ``umci vehicle-sim``, behind a pymavlink connection string. It
speaks as a ground station (system 255), as the original system's GCS did
(``reference/original-umci.md`` §7):

* a ``HEARTBEAT`` every second, so ArduSub's GCS failsafe stays quiet;
* ``MANUAL_CONTROL`` at 10 Hz, always: the operator's sticks mapped as in the
  original (percent ``p = 200/256·v``; x, y, r = ⌈10p⌉; z = ⌈(p+100)/0.2⌉, 500 the
  neutral), neutral sticks when there is no order, or the position controller's
  efforts. The stream never stops while the agent runs, even while the UMCI link is
  lost, so ArduSub's pilot-input failsafe fires only when the agent itself is gone
  (``docs/vehicle.md``);
* ``SET_MODE`` with ArduSub's custom modes, re-sent whenever a heartbeat shows
  another mode than the one wanted;
* arming and disarming with ``COMMAND_LONG`` 400, waiting for its ``COMMAND_ACK``;
* go-to targets as ``SET_POSITION_TARGET_LOCAL_NED`` in ArduSub's GUIDED mode, or,
  where GUIDED is refused (or the scenario says not to use it), flown through
  ``MANUAL_CONTROL`` by :class:`umci.agents.guidance.PositionController`; the
  protocol core's link-loss backtracking is just more go-to targets;
* ``GPS_INPUT`` at 4 Hz from an external position (an acoustic or visual fix in
  the local frame), converted to latitude and longitude around a configured origin.

The vehicle's state comes from ``HEARTBEAT`` (armed, mode), ``ATTITUDE``,
``LOCAL_POSITION_NED`` and ``VFR_HUD``. Everything runs on the agent's asyncio
loop: the connection is polled without blocking every 20 ms (a ``recvfrom`` that
returns at once when nothing is there; the same for UDP, TCP and serial ports, and
robust to pymavlink replacing its socket on a TCP reconnect), and each periodic
duty is a task.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from pymavlink import mavutil

from umci.agents.guidance import (
    FULL_EFFORT,
    Effort,
    GuidanceGains,
    HeadingHold,
    Kinematics,
    PositionController,
    clamp,
    wrap_deg,
)
from umci.errors import UmciError
from umci.stack.orders import Move, NavMode
from umci.stack.recovery import Position

log = logging.getLogger(__name__)


class AutopilotError(UmciError):
    """The autopilot cannot be reached, or refused or ignored a command."""


# --- modes --------------------------------------------------------------------------


class SubMode(enum.IntEnum):
    """ArduSub's custom modes (``HEARTBEAT.custom_mode``, ``SET_MODE``) that UMCI flies in."""

    STABILIZE = 0
    ALT_HOLD = 2
    GUIDED = 4
    POSHOLD = 16
    MANUAL = 19


NAV_TO_SUB: dict[NavMode, SubMode] = {
    NavMode.MANUAL: SubMode.MANUAL,
    NavMode.STABILIZE: SubMode.STABILIZE,
    NavMode.DEPTH_HOLD: SubMode.ALT_HOLD,
    NavMode.POS_HOLD: SubMode.POSHOLD,
    NavMode.GUIDED: SubMode.GUIDED,
}
SUB_TO_NAV: dict[int, NavMode] = {int(sub): nav for nav, sub in NAV_TO_SUB.items()}


def nav_mode(custom_mode: int) -> NavMode:
    """The status mode for ArduSub's ``custom_mode`` (UNKNOWN for ACRO, AUTO, SURFACE, ...)."""
    return SUB_TO_NAV.get(custom_mode, NavMode.UNKNOWN)


# --- sticks -------------------------------------------------------------------------


@dataclass(frozen=True)
class ManualControl:
    """The axes of one ``MANUAL_CONTROL``: x, y, r in -1000..1000, z in 0..1000 (500 neutral)."""

    x: int
    y: int
    z: int
    r: int


NEUTRAL = ManualControl(0, 0, 500, 0)


def stick_percent(value: int) -> float:
    """A Move stick (-127..127) as percent of full deflection, as the original scaled it."""
    return value * 200 / 256


def move_effort(move: Move) -> Effort:
    """The efforts the operator's sticks ask for."""
    return Effort(
        stick_percent(move.x), stick_percent(move.y), stick_percent(move.z), stick_percent(move.r)
    )


def manual_control(effort: Effort) -> ManualControl:
    """``MANUAL_CONTROL`` axes for efforts in percent: the original's ⌈10p⌉ and ⌈(p+100)/0.2⌉.

    ``5·(p+100)`` is the original's ``(p+100)/0.2`` without the rounding error of
    dividing by 0.2, so that a neutral stick gives exactly 500.
    """
    x, y, z, r = (clamp(v, FULL_EFFORT) for v in (effort.x, effort.y, effort.z, effort.r))
    return ManualControl(
        math.ceil(10 * x), math.ceil(10 * y), math.ceil(5 * (z + 100)), math.ceil(10 * r)
    )


# --- external position ----------------------------------------------------------------

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
#: The origin of the original system's fake GPS fixes (the CIRTESU tank, Castellón).
ORIGINAL_ORIGIN = (39.993428, -0.068574)
#: GPS time started on 1980-01-06, and runs 18 s ahead of UTC since 2017.
GPS_EPOCH_UNIX_S = 315964800
GPS_LEAP_S = 18
WEEK_S = 7 * 24 * 3600


@dataclass(frozen=True)
class GeoOrigin:
    """Where the local NED frame's origin is on the WGS84 ellipsoid."""

    lat_deg: float = ORIGINAL_ORIGIN[0]
    lon_deg: float = ORIGINAL_ORIGIN[1]
    alt_m: float = 0.0


def ned_to_geodetic(position: Position, origin: GeoOrigin) -> tuple[float, float, float]:
    """Latitude, longitude (degrees) and altitude (m) of a local NED position.

    The tangent-plane approximation with the ellipsoid's radii of curvature at the
    origin: its error grows as the square of the distance, about a centimetre at
    one kilometre, far below any underwater fix.
    """
    lat0 = math.radians(origin.lat_deg)
    w = math.sqrt(1 - WGS84_E2 * math.sin(lat0) ** 2)
    meridian = WGS84_A_M * (1 - WGS84_E2) / w**3 + origin.alt_m
    prime = (WGS84_A_M / w + origin.alt_m) * math.cos(lat0)
    return (
        origin.lat_deg + math.degrees(position.north_m / meridian),
        origin.lon_deg + math.degrees(position.east_m / prime),
        origin.alt_m - position.down_m,
    )


def gps_week(unix_s: float) -> tuple[int, int]:
    """GPS week number and milliseconds into the week at ``unix_s``."""
    gps_s = unix_s - GPS_EPOCH_UNIX_S + GPS_LEAP_S
    week, into = divmod(gps_s, WEEK_S)
    return int(week), int(into * 1000)


# --- the adapter --------------------------------------------------------------------


@dataclass(frozen=True)
class AutopilotParams:
    """How the adapter talks to the autopilot and flies it."""

    #: Fly go-to targets in ArduSub's GUIDED mode; False flies them with the position
    #: controller over MANUAL_CONTROL (also what happens once GUIDED is refused).
    use_guided: bool = True
    #: The mode the position controller flies in: one that obeys MANUAL_CONTROL, and
    #: holds depth when the heave effort is zero, so buoyancy needs no integral.
    controller_mode: NavMode = NavMode.DEPTH_HOLD
    source_system: int = 255
    source_component: int = 0
    heartbeat_interval_s: float = 1.0
    control_interval_s: float = 0.1
    poll_interval_s: float = 0.02
    gps_interval_s: float = 0.25
    #: An external fix older than this is not sent: better no GPS than a frozen one.
    gps_stale_s: float = 1.0
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    #: A go-to target counts as reached this close (the recovery tolerance is 0.5 m).
    arrival_m: float = 0.3
    #: COMMAND_LONG: wait this long for the ACK, this many times.
    command_timeout_s: float = 1.0
    command_attempts: int = 3
    #: After a failed arm/disarm, Move orders asking again are ignored this long.
    command_retry_s: float = 3.0
    #: A go-to falls back to the controller if GUIDED is not (back) in the heartbeat by then.
    guided_timeout_s: float = 5.0
    #: No position for this long: the position controller stops (neutral sticks).
    state_stale_s: float = 1.0
    #: Rate asked of ATTITUDE, LOCAL_POSITION_NED and VFR_HUD (0: leave the autopilot's).
    stream_hz: float = 10.0
    gains: GuidanceGains = field(default_factory=GuidanceGains)


#: Messages read in one poll at most, so that a flood cannot starve the loop.
MAX_MESSAGES_PER_POLL = 200
#: A STATUSTEXT this recent is quoted when a command is refused (ArduPilot says why),
#: and a refusal waits this long for it.
REASON_WINDOW_S = 3.0
REASON_WAIT_S = 0.3
TYPE_MASK_POSITION_YAW = (
    mavutil.mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavutil.mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
#: GPS_INPUT fields the fix does not carry: altitude (the depth sensor has it),
#: velocities and accuracies, as the original's fake fixes.
GPS_IGNORE = (
    mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_ALT
    | mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
    | mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
    | mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
    | mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
    | mavutil.mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
)
STREAMED = (
    mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavutil.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavutil.mavlink.MAVLINK_MSG_ID_VFR_HUD,
)


def result_name(result: int) -> str:
    """``MAV_RESULT_DENIED`` for 2, and so on."""
    entry = mavutil.mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def open_connection(connection: str, params: AutopilotParams) -> Any:
    """A pymavlink connection; ``DEVICE,BAUD`` (the scenario's serial form) is split here."""
    device, baud = connection, 115200
    if "," in connection and not connection.startswith(("udp", "tcp")):
        device, rate = connection.rsplit(",", 1)
        baud = int(rate)
    try:
        return mavutil.mavlink_connection(
            device,
            baud=baud,
            source_system=params.source_system,
            source_component=params.source_component,
        )
    except (OSError, ValueError) as exc:
        raise AutopilotError(f"cannot open the MAVLink connection {connection!r}: {exc}") from exc


class Autopilot:
    """An ArduSub vehicle behind a MAVLink connection, flown like the built-in model.

    Drive it from the agent's asyncio loop: :meth:`start` inside the running loop,
    :meth:`teleop` for every Move, :meth:`go_to` for GoTo orders and breadcrumbs,
    :meth:`keep_heading` for the heading orders, :meth:`close` at the end. State
    attributes are what the latest messages said.
    """

    def __init__(self, connection: str, params: AutopilotParams | None = None):
        self.connection = connection
        self.params = p = params or AutopilotParams()
        #: The operator's latest sticks (neutral until the first Move).
        self.sticks = Move()
        #: Reported by the autopilot's heartbeat.
        self.armed = False
        self.mode = NavMode.UNKNOWN
        self.custom_mode: int | None = None
        self.roll_deg = 0.0
        self.pitch_deg = 0.0
        #: Whether go-to targets still go to ArduSub's GUIDED mode.
        self.guided_available = p.use_guided
        #: What the latest MANUAL_CONTROL carried.
        self.last_manual_control = NEUTRAL
        #: The latest failure of a command started by :meth:`teleop` (None: none yet).
        self.last_error: str | None = None
        self._yaw_deg = 0.0
        self._yaw_rate_dps = 0.0
        self._attitude_seen = False
        self._ned = (0.0, 0.0, 0.0)
        self._velocity = (0.0, 0.0, 0.0)
        self._position_at: float | None = None
        self._heartbeat_at: float | None = None
        self._system: int | None = None
        self._component = 1
        self._pilot_custom: int | None = None
        self._mode_sent: int | None = None
        self._refused_modes: set[int] = set()
        self._target: Position | None = None
        self._target_heading = 0.0
        self._guidance_since = 0.0
        self._controller = PositionController(p.gains)
        self._keep_heading: float | None = None
        self._heading_hold = HeadingHold(p.gains.yaw)
        self._fix: tuple[Position, float] | None = None
        self._statustext: tuple[str, float] | None = None
        self._waiting: dict[int, list[asyncio.Future[int]]] = {}
        self._arming: asyncio.Task[None] | None = None
        self._arming_retry_at = 0.0
        self._stale_logged = False
        self._link_error: str | None = None
        self._conn: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._found: asyncio.Event | None = None
        self._started_at = 0.0
        self._last_control = 0.0

    # --- lifetime ---------------------------------------------------------------

    def start(self) -> None:
        """Open the connection and start the periodic duties on the running loop."""
        self._loop = loop = asyncio.get_running_loop()
        self._conn = open_connection(self.connection, self.params)
        self._found = asyncio.Event()
        self._started_at = self._last_control = loop.time()
        p = self.params
        duties: list[tuple[float, Callable[[], None]]] = [
            (p.poll_interval_s, self._poll),
            (p.heartbeat_interval_s, self._heartbeat),
            (p.control_interval_s, self._control),
            (p.gps_interval_s, self._gps),
        ]
        for interval, duty in duties:
            task = loop.create_task(self._every(interval, duty))
            task.add_done_callback(self._duty_ended)
            self._tasks.append(task)

    async def wait_ready(self, timeout_s: float = 10.0) -> None:
        """Return once the autopilot's heartbeat has been heard; AutopilotError if it is not."""
        if self._found is None:
            raise AutopilotError("the autopilot adapter is not started")
        try:
            await asyncio.wait_for(self._found.wait(), timeout_s)
        except asyncio.TimeoutError:
            raise AutopilotError(
                f"no autopilot heartbeat on {self.connection!r} within {timeout_s:g} s"
            ) from None

    def close(self) -> None:
        """Stop the duties and close the connection, leaving neutral sticks as the last word.

        The vehicle then hears no more MANUAL_CONTROL: its pilot-input failsafe acts
        after FS_PILOT_TIMEOUT, which is what should happen when the agent goes away.
        """
        for task in self._tasks:
            task.cancel()
        self._tasks.clear()
        if self._arming is not None:
            self._arming.cancel()
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._send_manual(NEUTRAL)
            self._conn.close()
            self._conn = None

    async def _every(self, interval: float, duty: Callable[[], None]) -> None:
        """Run ``duty`` every ``interval`` seconds; link errors are logged, not fatal.

        Any other exception is a bug: :meth:`_duty_ended` logs it and closes the whole
        adapter, because a broken adapter must stop streaming MANUAL_CONTROL (rather
        than stream sticks nothing updates) so that ArduSub's failsafe takes over.
        """
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            try:
                duty()
            except OSError as exc:
                if str(exc) != self._link_error:
                    log.error("MAVLink connection %s: %s", self.connection, exc)
                    self._link_error = str(exc)
            due = max(due + interval, loop.time())
            await asyncio.sleep(due - loop.time())

    def _duty_ended(self, task: asyncio.Task[None]) -> None:
        if not task.cancelled() and task.exception() is not None:
            log.error("autopilot adapter stopped by an error", exc_info=task.exception())
            self.close()

    # --- state --------------------------------------------------------------------

    @property
    def position(self) -> Position:
        """NED position (m) from LOCAL_POSITION_NED; before one, the origin at VFR_HUD's depth."""
        return Position(*self._ned)

    @property
    def position_known(self) -> bool:
        """Whether the autopilot has reported a local position at all."""
        return self._position_at is not None

    @property
    def heading_deg(self) -> int:
        """Heading in whole degrees, 0..359 (0 north, clockwise), as the status carries it."""
        return round(self._yaw_deg) % 360

    @property
    def connected(self) -> bool:
        """Whether the autopilot's heartbeat was heard in the last three seconds."""
        return (
            self._heartbeat_at is not None
            and self._loop is not None
            and self._loop.time() - self._heartbeat_at < 3 * self.params.heartbeat_interval_s
        )

    @property
    def target(self) -> Position | None:
        """The go-to target being flown to (None: under the operator's sticks)."""
        return self._target

    def arrived(self) -> bool:
        """Whether the go-to target is reached (within ``arrival_m``)."""
        return (
            self._target is not None
            and self.position_known
            and self.position.distance_to(self._target) <= self.params.arrival_m
        )

    def _kinematics(self) -> Kinematics:
        return Kinematics(self.position, self._velocity, self._yaw_deg, self._yaw_rate_dps)

    # --- orders ---------------------------------------------------------------------

    def teleop(self, move: Move) -> None:
        """Apply an operator Move: its sticks, its flight mode, and an arm or disarm request.

        Moves repeat every few hundred milliseconds, so arming is asked only when the
        heartbeat's state differs, one request at a time, and not again for
        ``command_retry_s`` after a failure (which :attr:`last_error` and the log tell).
        While a go-to target is being flown the sticks wait; the mode becomes the one
        restored when it ends.
        """
        self.sticks = move
        self.set_mode(move.mode)
        wanted = True if move.arm else False if move.disarm else None
        if wanted is not None and wanted != self.armed:
            self._request_arming(wanted)

    def set_mode(self, mode: NavMode) -> None:
        """Fly in ``mode`` (UNKNOWN: leave the mode alone); re-sent until the heartbeat agrees."""
        if mode is NavMode.UNKNOWN:
            return
        custom = self._sub_mode(mode)
        if custom != self._pilot_custom:
            self._pilot_custom = custom
            self._enforce_mode()

    async def arm(self, armed: bool) -> None:
        """Arm (or disarm) with MAV_CMD_COMPONENT_ARM_DISARM; AutopilotError unless accepted."""
        conn = self._require_connection()
        loop = asyncio.get_running_loop()
        what = "arming" if armed else "disarming"
        command = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        for attempt in range(self.params.command_attempts):
            future: asyncio.Future[int] = loop.create_future()
            waiting = self._waiting.setdefault(command, [])
            waiting.append(future)
            conn.mav.command_long_send(
                self._system or 1, self._component, command, attempt, float(armed), 0, 0, 0, 0, 0, 0
            )
            try:
                result = await asyncio.wait_for(future, self.params.command_timeout_s)
            except asyncio.TimeoutError:
                continue
            finally:
                if future in waiting:
                    waiting.remove(future)
            if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
                # ArduPilot queues the STATUSTEXT saying why and may send it after the ACK.
                await asyncio.sleep(REASON_WAIT_S)
                raise AutopilotError(
                    f"{what} refused by the autopilot: {result_name(result)}{self._reason()}"
                )
            self.armed = armed
            log.info("autopilot %s", "armed" if armed else "disarmed")
            return
        raise AutopilotError(
            f"{what}: no COMMAND_ACK from the autopilot on {self.connection!r} "
            f"after {self.params.command_attempts} attempts"
        )

    def go_to(self, target: Position | None, heading_deg: float | None = None) -> None:
        """Fly to ``target`` (NED m) facing ``heading_deg`` (None: the current heading);
        ``target=None`` hands the vehicle back to the sticks and the operator's mode.

        Called again with the same target it changes nothing, so the recovery's
        Backtrack events (one every control step) can be passed on as they come.
        """
        if target is None:
            if self._target is not None:
                self._target = None
                log.info("go-to ended: back to the sticks")
                self._enforce_mode()
            return
        if heading_deg is None:
            heading_deg = self._target_heading if self._target is not None else self._yaw_deg
        if target == self._target and heading_deg == self._target_heading:
            return
        if self._target is None:
            self._guidance_since = self._now()
            if self._pilot_custom is None:
                self._pilot_custom = self.custom_mode
        self._target, self._target_heading = target, heading_deg
        self._controller.reset()
        self._enforce_mode()
        if self.guided_available:
            # Right behind the SET_MODE: the autopilot takes them in order, and ignores
            # the target if it refuses the mode. Heartbeats repeat it.
            self._send_target()

    def keep_heading(self, heading_deg: float | None) -> None:
        """Hold ``heading_deg`` under teleoperation, replacing the yaw stick (None: stop)."""
        if heading_deg is not None and self._keep_heading is None:
            self._heading_hold.reset()
        self._keep_heading = heading_deg

    def set_external_position(self, position: Position | None) -> None:
        """A fix of the vehicle in the local frame, sent as GPS_INPUT at 4 Hz while fresh."""
        self._fix = None if position is None else (position, self._now())

    # --- mode logic -------------------------------------------------------------------

    def _sub_mode(self, mode: NavMode) -> int:
        if mode is NavMode.GUIDED and not self.guided_available:
            mode = self.params.controller_mode
        return int(NAV_TO_SUB[mode])

    def _desired_custom(self) -> int | None:
        if self._target is not None:
            return self._sub_mode(NavMode.GUIDED)
        return self._pilot_custom

    def _enforce_mode(self) -> None:
        wanted = self._desired_custom()
        if wanted is None or wanted == self.custom_mode or self._conn is None:
            return
        self._mode_sent = wanted
        self._conn.mav.set_mode_send(
            self._system or 1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, wanted
        )

    def _fall_back(self, reason: str) -> None:
        """GUIDED will not do: fly go-to targets with the position controller from now on."""
        self.guided_available = False
        log.warning(
            "%s: go-to targets are flown with the MANUAL_CONTROL position controller in %s",
            reason,
            self.params.controller_mode.label,
        )
        if self._pilot_custom == SubMode.GUIDED:
            self._pilot_custom = self._sub_mode(NavMode.GUIDED)
        self._controller.reset()
        self._enforce_mode()

    def _request_arming(self, armed: bool) -> None:
        now = self._now()
        if (self._arming is not None and not self._arming.done()) or now < self._arming_retry_at:
            return
        self._arming_retry_at = now + self.params.command_retry_s
        self._arming = asyncio.get_running_loop().create_task(self._arm_reporting(armed))

    async def _arm_reporting(self, armed: bool) -> None:
        try:
            await self.arm(armed)
        except AutopilotError as exc:
            self.last_error = str(exc)
            log.error("%s", exc)

    def _reason(self) -> str:
        if self._statustext is not None and self._now() - self._statustext[1] < REASON_WINDOW_S:
            return f' (the autopilot said: "{self._statustext[0]}")'
        return ""

    # --- periodic duties -----------------------------------------------------------------

    def _poll(self) -> None:
        for _ in range(MAX_MESSAGES_PER_POLL):
            msg = self._conn.recv_msg()
            if msg is None:
                return
            self._handle(msg)

    def _heartbeat(self) -> None:
        self._send_heartbeat()
        if self._target is None or not self.guided_available:
            return
        if self.custom_mode == SubMode.GUIDED:
            # Position targets persist in ArduSub, but one may be lost on UDP.
            self._send_target()
            self._guidance_since = self._now()
        elif self._now() - self._guidance_since > self.params.guided_timeout_s:
            self._fall_back(f"GUIDED not entered within {self.params.guided_timeout_s:g} s")

    def _control(self) -> None:
        now = self._now()
        dt, self._last_control = now - self._last_control, now
        self._send_manual(manual_control(self._effort(now, dt)))

    def _effort(self, now: float, dt: float) -> Effort:
        """What the sticks say now: the operator's, the heading loop's or the controller's."""
        fresh = self._position_at is not None and now - self._position_at <= (
            self.params.state_stale_s
        )
        if self._target is not None:
            if self.guided_available:
                # ArduSub flies the target; neutral sticks keep its pilot-input failsafe quiet
                # and cannot fight its controller.
                return Effort()
            if not fresh:
                if not self._stale_logged:
                    log.warning("no LOCAL_POSITION_NED: the position controller stops")
                    self._stale_logged = True
                return Effort()
            self._stale_logged = False
            return self._controller.update(
                self._target, self._target_heading, self._kinematics(), dt
            )
        effort = move_effort(self.sticks)
        if self._keep_heading is not None and self._attitude_seen:
            r = self._heading_hold.update(self._keep_heading, self._kinematics(), dt)
            effort = Effort(effort.x, effort.y, effort.z, r)
        return effort

    def _gps(self) -> None:
        if self._fix is None:
            return
        position, at = self._fix
        if self._now() - at > self.params.gps_stale_s:
            return
        lat, lon, alt = ned_to_geodetic(position, self.params.origin)
        unix_s = time.time()
        week, week_ms = gps_week(unix_s)
        self._conn.mav.gps_input_send(
            int(unix_s * 1e6),
            0,
            GPS_IGNORE,
            week_ms,
            week,
            mavutil.mavlink.GPS_FIX_TYPE_3D_FIX,
            round(lat * 1e7),
            round(lon * 1e7),
            alt,
            1.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            10,
        )

    # --- sending ------------------------------------------------------------------------

    def _require_connection(self) -> Any:
        if self._conn is None:
            raise AutopilotError("the autopilot adapter is not started")
        return self._conn

    def _now(self) -> float:
        return self._loop.time() if self._loop is not None else 0.0

    def _send_heartbeat(self) -> None:
        self._conn.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_GCS,
            mavutil.mavlink.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavutil.mavlink.MAV_STATE_ACTIVE,
        )

    def _send_manual(self, axes: ManualControl) -> None:
        self._conn.mav.manual_control_send(self._system or 1, axes.x, axes.y, axes.z, axes.r, 0)
        self.last_manual_control = axes

    def _send_target(self) -> None:
        target = self._target
        if target is None or self._conn is None:
            return
        boot_ms = int((self._now() - self._started_at) * 1000) & 0xFFFFFFFF
        self._conn.mav.set_position_target_local_ned_send(
            boot_ms,
            self._system or 1,
            self._component,
            mavutil.mavlink.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_POSITION_YAW,
            target.north_m,
            target.east_m,
            target.down_m,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            math.radians(wrap_deg(self._target_heading)),
            0.0,
        )

    def _request_streams(self) -> None:
        if self.params.stream_hz <= 0:
            return
        interval_us = 1e6 / self.params.stream_hz
        for message_id in STREAMED:
            self._conn.mav.command_long_send(
                self._system,
                self._component,
                mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                message_id,
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )

    # --- receiving ----------------------------------------------------------------------

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg)
            return
        if self._system is None or msg.get_srcSystem() != self._system:
            return
        if kind == "STATUSTEXT":
            text = msg.text.rstrip("\x00")
            self._statustext = (text, self._now())
            log.info("autopilot says: %s", text)
        if msg.get_srcComponent() != self._component:
            return
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg)

    def _on_heartbeat(self, msg: Any) -> None:
        # Other ground stations, companion computers and cameras send heartbeats too.
        if (
            msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID
            or msg.type == mavutil.mavlink.MAV_TYPE_GCS
        ):
            return
        if self._system is None:
            self._system, self._component = msg.get_srcSystem(), msg.get_srcComponent()
            log.info(
                "autopilot found on %s: system %d component %d",
                self.connection,
                self._system,
                self._component,
            )
            # Listening (udpin), the heartbeats sent so far went nowhere: ArduSub must
            # know its GCS before the first command, or it refuses to arm.
            self._send_heartbeat()
            self._request_streams()
            if self._found is not None:
                self._found.set()
        elif (msg.get_srcSystem(), msg.get_srcComponent()) != (self._system, self._component):
            return
        entered = msg.custom_mode != self.custom_mode
        self._heartbeat_at = self._now()
        self.armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode = msg.custom_mode
        self.mode = nav_mode(msg.custom_mode)
        if entered:
            self._refused_modes.discard(msg.custom_mode)
            if msg.custom_mode == SubMode.GUIDED and self.guided_available:
                self._send_target()
        self._enforce_mode()

    def _on_attitude(self, msg: Any) -> None:
        self._attitude_seen = True
        self.roll_deg = math.degrees(msg.roll)
        self.pitch_deg = math.degrees(msg.pitch)
        self._yaw_deg = math.degrees(msg.yaw) % 360
        self._yaw_rate_dps = math.degrees(msg.yawspeed)

    def _on_local_position(self, msg: Any) -> None:
        self._ned = (msg.x, msg.y, msg.z)
        self._velocity = (msg.vx, msg.vy, msg.vz)
        self._position_at = self._now()

    def _on_vfr_hud(self, msg: Any) -> None:
        # Without a position estimate ArduSub still knows its depth (the pressure sensor)
        # and its compass heading: keep those in the status.
        if self._position_at is None:
            self._ned = (self._ned[0], self._ned[1], -msg.alt)
        if not self._attitude_seen:
            self._yaw_deg = float(msg.heading % 360)

    def _on_command_ack(self, msg: Any) -> None:
        if msg.result == mavutil.mavlink.MAV_RESULT_IN_PROGRESS:
            return
        if msg.command == mavutil.mavlink.MAVLINK_MSG_ID_SET_MODE:
            self._on_mode_ack(msg.result)
        for future in self._waiting.pop(msg.command, []):
            if not future.done():
                future.set_result(msg.result)

    def _on_mode_ack(self, result: int) -> None:
        """ArduPilot answers SET_MODE with a COMMAND_ACK whose command is SET_MODE's id."""
        sent = self._mode_sent
        if result == mavutil.mavlink.MAV_RESULT_ACCEPTED or sent is None:
            return
        if sent == SubMode.GUIDED and self.guided_available and self._target is not None:
            self._fall_back(f"the autopilot refused GUIDED ({result_name(result)}{self._reason()})")
        elif sent not in self._refused_modes:
            self._refused_modes.add(sent)
            log.warning(
                "the autopilot refused mode %s (%s)%s; asking again on every heartbeat",
                nav_mode(sent).label,
                result_name(result),
                self._reason(),
            )

    _handlers: ClassVar[dict[str, Callable[[Autopilot, Any], None]]] = {
        "ATTITUDE": _on_attitude,
        "LOCAL_POSITION_NED": _on_local_position,
        "VFR_HUD": _on_vfr_hud,
        "COMMAND_ACK": _on_command_ack,
    }
