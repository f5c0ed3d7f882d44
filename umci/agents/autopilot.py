"""The ROV agent's autopilot adapter: ArduSub over MAVLink, through pymavlink.

The agent's built-in vehicle model (:class:`umci.models.vehicle.Vehicle`) is flown
by setting sticks and go-to targets and reading a pose back; :class:`Autopilot`
offers the same shape (``teleop``, ``go_to``, ``arrived``, ``position``,
``heading_deg``) for a real BlueROV, or ``umci vehicle-sim``, behind a pymavlink
connection string. What it says and when, and what it makes of what it hears, is
:class:`umci.agents.autopilot_core.AutopilotCore`, which has no I/O; this module is
the thin driver around it: it opens the connection, reads it without blocking every
20 ms (a ``recvfrom`` that returns at once when nothing is there; the same for UDP,
TCP and serial ports, and robust to pymavlink replacing its socket on a TCP
reconnect), hands what arrived and the loop's time to the core, sends what the core
returns, and wakes for the core's next timer, all in one task on the agent's
asyncio loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from typing import Any

from pymavlink import mavutil

from umci.agents.arming import ArmingOutcome
from umci.agents.autopilot_core import AutopilotCore, Message, log
from umci.agents.autopilot_params import AutopilotParams
from umci.errors import UmciError
from umci.stack.orders import Move, NavMode
from umci.stack.recovery import Position
from umci.vehicle.ardusub_conventions import ManualControl

#: Messages read in one poll at most, so that a flood cannot starve the loop.
MAX_MESSAGES_PER_POLL = 200


class AutopilotError(UmciError):
    """The autopilot cannot be reached, or refused or ignored a command."""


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
    :meth:`keep_heading` for the heading orders, :meth:`close` at the end. The state
    is what the latest messages said (:attr:`core` holds it).
    """

    def __init__(self, connection: str, params: AutopilotParams | None = None):
        self.connection = connection
        self.params = params or AutopilotParams()
        self.core = AutopilotCore(self.params, name=connection)
        self._conn: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self._found: asyncio.Event | None = None
        self._waiting: dict[int, list[asyncio.Future[ArmingOutcome]]] = {}
        self._link_error: str | None = None

    # --- lifetime ---------------------------------------------------------------

    def start(self) -> None:
        """Open the connection and start exchanging messages on the running loop."""
        self._loop = loop = asyncio.get_running_loop()
        self._conn = open_connection(self.connection, self.params)
        self._found = asyncio.Event()
        self.core.start(loop.time())
        self._task = loop.create_task(self._run())
        self._task.add_done_callback(self._ended)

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
        """Stop, and close the connection, leaving neutral sticks as the last word.

        ArduSub's pilot-input failsafe then acts (warns, or disarms) after
        FS_PILOT_TIMEOUT, which is what should happen when the agent goes away.
        """
        if self._task is not None:
            self._task.cancel()
            self._task = None
        for futures in self._waiting.values():
            for future in futures:
                if not future.done():
                    future.set_exception(AutopilotError("the autopilot adapter was closed"))
        self._waiting.clear()
        if self._conn is not None:
            with contextlib.suppress(OSError):
                for message in self.core.close():
                    self._conn.mav.send(message)
            self._conn.close()
            self._conn = None

    async def _run(self) -> None:
        """Read, tick, sleep until the next poll or the core's next timer, whichever is first.

        An exception other than a link error is a bug: :meth:`_ended` logs it and closes
        the whole adapter, because a broken adapter must stop streaming MANUAL_CONTROL
        (rather than stream sticks nothing updates) so that ArduSub's failsafe takes over.
        """
        loop = asyncio.get_running_loop()
        while True:
            self._poll()
            self._pump()
            now = loop.time()
            wake = min(now + self.params.poll_interval_s, self.core.next_timer())
            await asyncio.sleep(max(0.0, wake - now))

    def _ended(self, task: asyncio.Task[None]) -> None:
        if not task.cancelled() and task.exception() is not None:
            log.error("autopilot adapter stopped by an error", exc_info=task.exception())
            self.close()

    # --- exchanging with the core -------------------------------------------------------

    def _now(self) -> float:
        return self._loop.time() if self._loop is not None else 0.0

    def _poll(self) -> None:
        for _ in range(MAX_MESSAGES_PER_POLL):
            try:
                message = self._conn.recv_msg()
            except OSError as exc:
                self._link_failed(exc)
                return
            if message is None:
                return
            self._send(self.core.receive(message, self._now()))

    def _pump(self) -> None:
        """Send what the orders queued and what is due (once started)."""
        if self._conn is not None:
            self._send(self.core.tick(self._now(), time.time()))

    def _send(self, messages: list[Message]) -> None:
        for message in messages:
            try:
                self._conn.mav.send(message)
            except OSError as exc:
                self._link_failed(exc)
        if self._found is not None and self.core.system is not None:
            self._found.set()
        for outcome in self.core.arming_outcomes():
            for future in self._waiting.pop(outcome.ticket, []):
                if not future.done():
                    future.set_result(outcome)

    def _link_failed(self, exc: OSError) -> None:
        """A link error is logged once while it lasts: the link may come back."""
        if str(exc) != self._link_error:
            log.error("MAVLink connection %s: %s", self.connection, exc)
            self._link_error = str(exc)

    # --- state --------------------------------------------------------------------

    @property
    def position(self) -> Position:
        """NED position (m) from LOCAL_POSITION_NED; before one, the origin at VFR_HUD's depth."""
        return self.core.state.position

    @property
    def position_known(self) -> bool:
        return self.core.state.position_known

    @property
    def heading_deg(self) -> int:
        return self.core.heading_deg

    @property
    def connected(self) -> bool:
        """Whether the autopilot's heartbeat was heard in the last three seconds."""
        return self._loop is not None and self.core.connected(self._loop.time())

    @property
    def target(self) -> Position | None:
        return self.core.target

    @property
    def armed(self) -> bool:
        return self.core.armed

    @property
    def mode(self) -> NavMode:
        return self.core.mode

    @property
    def custom_mode(self) -> int | None:
        return self.core.custom_mode

    @property
    def roll_deg(self) -> float:
        return self.core.state.roll_deg

    @property
    def pitch_deg(self) -> float:
        return self.core.state.pitch_deg

    @property
    def guided_available(self) -> bool:
        return self.core.guided_available

    @property
    def last_manual_control(self) -> ManualControl:
        return self.core.last_manual_control

    @property
    def last_error(self) -> str | None:
        return self.core.last_error

    def arrived(self) -> bool:
        return self.core.arrived()

    # --- orders: the core's, sent at once ----------------------------------------------

    def teleop(self, move: Move) -> None:
        """An operator Move (:meth:`AutopilotCore.teleop`)."""
        self.core.teleop(move, self._now())
        self._pump()

    def set_mode(self, mode: NavMode) -> None:
        self.core.set_mode(mode)
        self._pump()

    async def arm(self, armed: bool) -> None:
        """Arm (or disarm) with MAV_CMD_COMPONENT_ARM_DISARM; AutopilotError unless accepted."""
        if self._loop is None or self._conn is None:
            raise AutopilotError("the autopilot adapter is not started")
        future: asyncio.Future[ArmingOutcome] = self._loop.create_future()
        ticket = self.core.arm(armed, self._loop.time())
        self._waiting.setdefault(ticket, []).append(future)
        self._pump()
        outcome = await future
        if outcome.error is not None:
            raise AutopilotError(outcome.error)

    def go_to(self, target: Position | None, heading_deg: float | None = None) -> None:
        """A go-to target, or None to end it (:meth:`AutopilotCore.go_to`)."""
        self.core.go_to(target, heading_deg, self._now())
        self._pump()

    def keep_heading(self, heading_deg: float | None) -> None:
        self.core.keep_heading(heading_deg)

    def set_external_position(self, position: Position | None) -> None:
        """A fix of the vehicle in the local frame, sent as GPS_INPUT at 4 Hz while fresh."""
        self.core.set_external_position(position, self._now())
