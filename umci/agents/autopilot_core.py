"""The ROV agent's autopilot adapter without I/O: MAVLink messages and the time in,
MAVLink messages out.

:class:`AutopilotCore` flies an ArduSub vehicle the way the built-in model is flown
(sticks, go-to targets, a pose read back). It speaks as a ground station (system
255), as the original system's GCS did (``reference/original-umci.md`` §7):

* a ``HEARTBEAT`` every second, so ArduSub's GCS failsafe stays quiet;
* ``MANUAL_CONTROL`` at 10 Hz, always: the operator's sticks mapped as in the
  original (percent ``p = 200/256·v``, then :meth:`ManualControl.from_percent`),
  neutral sticks when there is no order, or the position controller's efforts. The
  stream never stops while the adapter runs, even while the UMCI link is lost, so
  ArduSub's pilot-input failsafe fires only when the agent itself is gone;
* ``SET_MODE`` with ArduSub's custom modes, re-sent whenever a heartbeat shows
  another mode than the one wanted;
* arming and disarming with ``COMMAND_LONG`` 400, retried until its ``COMMAND_ACK``;
* go-to targets as ``SET_POSITION_TARGET_LOCAL_NED`` in GUIDED, or, where GUIDED is
  refused, not entered in time, or not wanted, flown through ``MANUAL_CONTROL`` by
  :class:`umci.agents.guidance.PositionController`;
* ``GPS_INPUT`` at 4 Hz from an external fix (:mod:`umci.agents.gps_input`).

The shape is :class:`umci.vehicle.ardusub.ArduSub`'s, the vehicle it is tested
against: :meth:`~AutopilotCore.receive` and :meth:`~AutopilotCore.tick` return the
messages to send, :meth:`~AutopilotCore.next_timer` says when the next one is due,
and the orders (:meth:`~AutopilotCore.teleop`, :meth:`~AutopilotCore.go_to`, ...)
change state and queue what they must say for the next of those two calls. No
sockets, no tasks, no clock: :mod:`umci.agents.autopilot` runs it on a connection.

About 500 lines in one module on purpose: one machine whose handlers share the
wanted mode, the target and the link's health; arming, the vehicle's state and the
GPS feed are already modules of their own.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from umci.agents.arming import ACCEPTED, ARM_DISARM, Arming, ArmingOutcome, result_name
from umci.agents.autopilot_params import AutopilotParams
from umci.agents.gps_input import gps_input
from umci.agents.guidance import Effort, HeadingHold, PositionController, wrap_deg
from umci.agents.vehicle_state import VehicleState
from umci.stack.orders import Move, NavMode
from umci.stack.recovery import Position
from umci.vehicle.ardusub_conventions import (
    NAV_TO_SUB,
    NEUTRAL,
    POSITION_AND_YAW,
    SET_MODE_ACK,
    ManualControl,
    Mode,
    nav_mode,
)

#: The adapter's one logger, whether the core or the driver speaks.
log = logging.getLogger("umci.agents.autopilot")

Message = Any
"""A pymavlink message object (``mavlink.MAVLink_*_message``)."""

# --- sticks ------------------------------------------------------------------------


def stick_percent(value: int) -> float:
    """A Move stick (-127..127) as percent of full deflection, as the original scaled it."""
    return value * 200 / 256


def move_effort(move: Move) -> Effort:
    """The efforts the operator's sticks ask for."""
    return Effort(
        stick_percent(move.x), stick_percent(move.y), stick_percent(move.z), stick_percent(move.r)
    )


def manual_control(effort: Effort) -> ManualControl:
    """``MANUAL_CONTROL`` axes for stick efforts in percent (z positive climbs)."""
    return ManualControl.from_percent(effort.x, effort.y, effort.z, effort.r)


#: A STATUSTEXT this recent is quoted when a command is refused (ArduPilot says why).
REASON_WINDOW_S = 3.0
#: The autopilot is connected while its heartbeats are at most this many periods apart.
CONNECTED_HEARTBEATS = 3
STREAMED = (
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
)


# --- the core --------------------------------------------------------------------------


class AutopilotCore:
    """One ArduSub vehicle seen from its ground station: the adapter's state and rules.

    ``name`` (the connection string) names the autopilot in logs and errors. Nothing is
    sent before :meth:`start`; ``now`` is any monotonic clock in seconds, and
    :meth:`tick` also takes the UTC time that stamps ``GPS_INPUT``.
    """

    def __init__(self, params: AutopilotParams | None = None, *, name: str = "the autopilot"):
        self.params = p = params or AutopilotParams()
        self.name = name
        #: The operator's latest sticks (neutral until the first Move).
        self.sticks = Move()
        #: Reported by the autopilot's heartbeat.
        self.armed = False
        self.mode = NavMode.UNKNOWN
        self.custom_mode: int | None = None
        #: What the telemetry says of the vehicle.
        self.state = VehicleState()
        #: The autopilot's system id, from its first heartbeat (None: not heard yet).
        self.system: int | None = None
        self.component = 1
        #: Whether go-to targets still go to ArduSub's GUIDED mode.
        self.guided_available = p.use_guided
        #: What the latest MANUAL_CONTROL carried.
        self.last_manual_control = NEUTRAL
        #: The latest failure of an arm or disarm asked by a Move (None: none yet).
        self.last_error: str | None = None
        self._heartbeat_at: float | None = None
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
        self._arming = Arming(p.command_timeout_s, p.command_attempts, name)
        self._outcomes: list[ArmingOutcome] = []
        self._arming_retry_at = -math.inf
        self._stale_logged = False
        self._started_at = 0.0
        self._heartbeat_due = self._control_due = self._gps_due = math.inf
        self._last_control = 0.0
        self._outbox: list[Message] = []
        self._handlers: dict[str, Callable[[Message, float], None]] = {
            "ATTITUDE": self.state.on_attitude,
            "LOCAL_POSITION_NED": self.state.on_local_position,
            "VFR_HUD": self.state.on_vfr_hud,
            "COMMAND_ACK": self._on_command_ack,
        }

    def start(self, now: float) -> None:
        """Begin the periodic messages at ``now``: the first heartbeat and sticks are due."""
        self._started_at = self._last_control = now
        self._heartbeat_due = self._control_due = self._gps_due = now
        # Orders given before had no autopilot to go to; the first heartbeat's mode
        # check says again what still matters.
        self._outbox.clear()

    # --- state ------------------------------------------------------------------------

    @property
    def heading_deg(self) -> int:
        """Heading in whole degrees, 0..359 (0 north, clockwise), as the status carries it."""
        return round(self.state.yaw_deg) % 360

    @property
    def target(self) -> Position | None:
        """The go-to target being flown to (None: under the operator's sticks)."""
        return self._target

    def connected(self, now: float) -> bool:
        """Whether the autopilot's heartbeat was heard in the last three periods."""
        return (
            self._heartbeat_at is not None
            and now - self._heartbeat_at < CONNECTED_HEARTBEATS * self.params.heartbeat_interval_s
        )

    def arrived(self) -> bool:
        """Whether the go-to target is reached (within ``arrival_m``)."""
        return (
            self._target is not None
            and self.state.position_known
            and self.state.position.distance_to(self._target) <= self.params.arrival_m
        )

    def arming_outcomes(self) -> list[ArmingOutcome]:
        """The arm and disarm requests that ended since the last call."""
        outcomes, self._outcomes = self._outcomes, []
        return outcomes

    # --- orders -----------------------------------------------------------------------

    def teleop(self, move: Move, now: float) -> None:
        """Apply an operator Move: its sticks, its flight mode, and an arm or disarm request.

        Moves repeat every few hundred milliseconds, so arming is asked only when the
        heartbeat's state differs, one request at a time, and not again for
        ``command_retry_s`` (a failure goes to :attr:`last_error` and the log). While a
        go-to target is being flown the sticks wait; the mode becomes the one restored
        when it ends.
        """
        self.sticks = move
        self.set_mode(move.mode)
        wanted = True if move.arm else False if move.disarm else None
        if (
            wanted is not None
            and wanted != self.armed
            and not self._arming.busy
            and now >= self._arming_retry_at
        ):
            self._arming_retry_at = now + self.params.command_retry_s
            self._request_arming(wanted, now, by_move=True)

    def set_mode(self, mode: NavMode) -> None:
        """Fly in ``mode`` (UNKNOWN: leave the mode alone); re-sent until the heartbeat agrees."""
        if mode is NavMode.UNKNOWN:
            return
        custom = self._sub_mode(mode)
        if custom != self._pilot_custom:
            self._pilot_custom = custom
            self._enforce_mode()

    def arm(self, armed: bool, now: float) -> int:
        """Arm (or disarm) with MAV_CMD_COMPONENT_ARM_DISARM; the ticket names its outcome
        in :meth:`arming_outcomes`. Asking what is already being asked joins that request;
        asking the opposite abandons it."""
        return self._request_arming(armed, now, by_move=False)

    def go_to(self, target: Position | None, heading_deg: float | None, now: float) -> None:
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
            heading_deg = self._target_heading if self._target is not None else self.state.yaw_deg
        if target == self._target and heading_deg == self._target_heading:
            return
        if self._target is None:
            self._guidance_since = now
            if self._pilot_custom is None:
                self._pilot_custom = self.custom_mode
        self._target, self._target_heading = target, heading_deg
        self._controller.reset()
        self._enforce_mode()
        if self.guided_available:
            # Right behind the SET_MODE: the autopilot takes them in order, and ignores
            # the target if it refuses the mode. Heartbeats repeat it.
            self._send_target(now)

    def keep_heading(self, heading_deg: float | None) -> None:
        """Hold ``heading_deg`` under teleoperation, replacing the yaw stick (None: stop)."""
        if heading_deg is not None and self._keep_heading is None:
            self._heading_hold.reset()
        self._keep_heading = heading_deg

    def set_external_position(self, position: Position | None, now: float) -> None:
        """A fix of the vehicle in the local frame, sent as GPS_INPUT at 4 Hz while fresh."""
        self._fix = None if position is None else (position, now)

    def close(self) -> list[Message]:
        """The last word: neutral sticks (then ArduSub's pilot-input failsafe, if the
        stream does not resume, acts after FS_PILOT_TIMEOUT)."""
        self._heartbeat_due = self._control_due = self._gps_due = math.inf
        return [*self._take_outbox(), self._manual(NEUTRAL)]

    # --- modes --------------------------------------------------------------------------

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
        if wanted is None or wanted == self.custom_mode:
            return
        self._mode_sent = wanted
        self._outbox.append(
            mavlink.MAVLink_set_mode_message(
                self.system or 1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, wanted
            )
        )

    def _fall_back(self, reason: str) -> None:
        """GUIDED will not do: fly go-to targets with the position controller from now on."""
        self.guided_available = False
        log.warning(
            "%s: go-to targets are flown with the MANUAL_CONTROL position controller in %s",
            reason,
            self.params.controller_mode.label,
        )
        if self._pilot_custom == Mode.GUIDED:
            self._pilot_custom = self._sub_mode(NavMode.GUIDED)
        self._controller.reset()
        self._enforce_mode()

    # --- arming -------------------------------------------------------------------------

    def _request_arming(self, armed: bool, now: float, *, by_move: bool) -> int:
        ticket, commands = self._arming.request(armed, now, self._target_ids(), by_move=by_move)
        self._outbox += commands
        self._collect_outcomes()
        return ticket

    def _target_ids(self) -> tuple[int, int]:
        return self.system or 1, self.component

    def _collect_outcomes(self) -> None:
        """Take the arming machine's outcomes: a Move's failure goes to the log and
        :attr:`last_error`, every one to :meth:`arming_outcomes`."""
        for outcome in self._arming.outcomes():
            if outcome.error is None:
                self.armed = outcome.armed
                log.info("autopilot %s", "armed" if outcome.armed else "disarmed")
            elif outcome.by_move:
                self.last_error = outcome.error
                log.error("%s", outcome.error)
            self._outcomes.append(outcome)

    def _reason(self, now: float) -> str:
        if self._statustext is not None and now - self._statustext[1] < REASON_WINDOW_S:
            return f' (the autopilot said: "{self._statustext[0]}")'
        return ""

    # --- what goes out on its own ------------------------------------------------------

    def next_timer(self) -> float:
        """When :meth:`tick` has something to do next (infinity before :meth:`start`)."""
        due = min(self._heartbeat_due, self._control_due, self._gps_due)
        arming = self._arming.deadline
        return due if arming is None else min(due, arming)

    def tick(self, now: float, unix_s: float) -> list[Message]:
        """What is queued and what is due at ``now``: heartbeat, sticks, GPS_INPUT, the
        arming command's retries; ``unix_s`` (UTC) stamps GPS_INPUT."""
        p = self.params
        self._outbox += self._arming.on_timer(now, self._target_ids(), self._reason(now))
        self._collect_outcomes()
        if now >= self._heartbeat_due:
            self._heartbeat_due = max(self._heartbeat_due + p.heartbeat_interval_s, now)
            self._heartbeat(now)
        if now >= self._control_due:
            self._control_due = max(self._control_due + p.control_interval_s, now)
            dt, self._last_control = now - self._last_control, now
            self._outbox.append(self._manual(manual_control(self._effort(now, dt))))
        if now >= self._gps_due:
            self._gps_due = max(self._gps_due + p.gps_interval_s, now)
            if self._fix is not None and now - self._fix[1] <= p.gps_stale_s:
                self._outbox.append(gps_input(self._fix[0], p.origin, unix_s))
        return self._take_outbox()

    def _heartbeat(self, now: float) -> None:
        self._outbox.append(_gcs_heartbeat())
        if self._target is None or not self.guided_available:
            return
        if self.custom_mode == Mode.GUIDED:
            # Position targets persist in ArduSub, but one may be lost on UDP.
            self._send_target(now)
            self._guidance_since = now
        elif now - self._guidance_since > self.params.guided_timeout_s:
            self._fall_back(f"GUIDED not entered within {self.params.guided_timeout_s:g} s")

    def _effort(self, now: float, dt: float) -> Effort:
        """What the sticks say now: the operator's, the heading loop's or the controller's."""
        fresh = self.state.position_fresh(now, self.params.state_stale_s)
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
                self._target, self._target_heading, self.state.kinematics(), dt
            )
        effort = move_effort(self.sticks)
        if self._keep_heading is not None and self.state.attitude_seen:
            r = self._heading_hold.update(self._keep_heading, self.state.kinematics(), dt)
            effort = Effort(effort.x, effort.y, effort.z, r)
        return effort

    def _manual(self, axes: ManualControl) -> Message:
        self.last_manual_control = axes
        return mavlink.MAVLink_manual_control_message(
            self.system or 1, axes.x, axes.y, axes.z, axes.r, 0
        )

    def _send_target(self, now: float) -> None:
        target = self._target
        if target is None:
            return
        boot_ms = int((now - self._started_at) * 1000) & 0xFFFFFFFF
        self._outbox.append(
            mavlink.MAVLink_set_position_target_local_ned_message(
                boot_ms, self.system or 1, self.component, mavlink.MAV_FRAME_LOCAL_NED,
                POSITION_AND_YAW, target.north_m, target.east_m, target.down_m,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(wrap_deg(self._target_heading)), 0.0,
            )
        )  # fmt: skip

    def _request_streams(self) -> None:
        if self.params.stream_hz <= 0:
            return
        interval_us = 1e6 / self.params.stream_hz
        for message_id in STREAMED:
            self._outbox.append(
                mavlink.MAVLink_command_long_message(
                    self.system, self.component, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                    message_id, interval_us, 0, 0, 0, 0, 0,
                )
            )  # fmt: skip

    def _take_outbox(self) -> list[Message]:
        out, self._outbox = self._outbox, []
        return out

    # --- what comes in -------------------------------------------------------------------

    def receive(self, message: Message, now: float) -> list[Message]:
        """Handle one message from the connection; return what is to be sent."""
        kind = message.get_type()
        if kind == "HEARTBEAT":
            self._on_heartbeat(message, now)
        elif self.system is not None and message.get_srcSystem() == self.system:
            if kind == "STATUSTEXT":
                text = message.text.rstrip("\x00")
                self._statustext = (text, now)
                log.info("autopilot says: %s", text)
            handler = self._handlers.get(kind)
            if handler is not None and message.get_srcComponent() == self.component:
                handler(message, now)
        return self._take_outbox()

    def _on_heartbeat(self, message: Message, now: float) -> None:
        # Other ground stations, companion computers and cameras send heartbeats too.
        if (
            message.autopilot == mavlink.MAV_AUTOPILOT_INVALID
            or message.type == mavlink.MAV_TYPE_GCS
        ):
            return
        source = (message.get_srcSystem(), message.get_srcComponent())
        if self.system is None:
            self.system, self.component = source
            log.info(
                "autopilot found on %s: system %d component %d", self.name, *source
            )  # fmt: skip
            # Listening (udpin), the heartbeats sent so far went nowhere: ArduSub must
            # know its GCS before the first command, or it refuses to arm.
            self._outbox.append(_gcs_heartbeat())
            self._request_streams()
        elif source != (self.system, self.component):
            return
        entered = message.custom_mode != self.custom_mode
        self._heartbeat_at = now
        self.armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode = message.custom_mode
        self.mode = nav_mode(message.custom_mode)
        if entered:
            self._refused_modes.discard(message.custom_mode)
            if message.custom_mode == Mode.GUIDED and self.guided_available:
                self._send_target(now)
        self._enforce_mode()

    def _on_command_ack(self, message: Message, now: float) -> None:
        if message.result == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        if message.command == SET_MODE_ACK:
            self._on_mode_ack(message.result, now)
        elif message.command == ARM_DISARM:
            self._arming.on_ack(message.result, now)
            self._collect_outcomes()

    def _on_mode_ack(self, result: int, now: float) -> None:
        sent = self._mode_sent
        if result == ACCEPTED or sent is None:
            return
        if sent == Mode.GUIDED and self.guided_available and self._target is not None:
            self._fall_back(
                f"the autopilot refused GUIDED ({result_name(result)}{self._reason(now)})"
            )
        elif sent not in self._refused_modes:
            self._refused_modes.add(sent)
            log.warning(
                "the autopilot refused mode %s (%s)%s; asking again on every heartbeat",
                nav_mode(sent).label,
                result_name(result),
                self._reason(now),
            )


def _gcs_heartbeat() -> Message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
    )
