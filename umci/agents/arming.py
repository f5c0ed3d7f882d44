"""Arming and disarming an ArduSub vehicle: one ``COMMAND_LONG`` 400 at a time, retried
until its ``COMMAND_ACK``, a refusal explained by the ``STATUSTEXT`` ArduPilot sends.

A small machine of the autopilot adapter's core (:mod:`umci.agents.autopilot_core`),
with no I/O: requests, acknowledgements and the time in, the commands to send and the
outcomes out.

================  ==========================  ===========================================
state             event                       next
================  ==========================  ===========================================
idle              ``request``                 sent (attempt 0), ACK due in ``timeout_s``
sent              ACK accepted                idle; outcome: no error
sent              ACK refused                 refused; the reason awaited ``REASON_WAIT_S``
sent              ACK due, attempts left      sent (attempt + 1), sent again
sent              ACK due, none left          idle; outcome: no COMMAND_ACK
refused           reason awaited              idle; outcome: refused, and why
sent, refused     ``request`` the other way   sent (the new one); outcome: abandoned
================  ==========================  ===========================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
ARM_DISARM: int = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
#: ArduPilot may queue the STATUSTEXT that says why behind the refusing ACK.
REASON_WAIT_S = 0.3


def result_name(result: int) -> str:
    """``MAV_RESULT_DENIED`` for 2, and so on."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return str(entry.name) if entry is not None else f"MAV_RESULT {result}"


@dataclass(frozen=True)
class ArmingOutcome:
    """How one request ended: ``error`` None when the autopilot accepted it."""

    ticket: int
    armed: bool
    by_move: bool
    error: str | None = None


@dataclass
class _Request:
    ticket: int
    armed: bool
    by_move: bool
    attempt: int = 0
    deadline: float = 0.0
    refused: int | None = None

    @property
    def what(self) -> str:
        return "arming" if self.armed else "disarming"


class Arming:
    """The arm/disarm command under way, if any (see the table above).

    ``name`` names the autopilot in errors; ``target`` (system, component) is where the
    commands go, as the caller knows it at the time.
    """

    def __init__(self, timeout_s: float, attempts: int, name: str):
        self.timeout_s = timeout_s
        self.attempts = attempts
        self.name = name
        self._running: _Request | None = None
        self._tickets = 0
        self._outcomes: list[ArmingOutcome] = []

    @property
    def busy(self) -> bool:
        return self._running is not None

    @property
    def deadline(self) -> float | None:
        """When :meth:`on_timer` has something to do (None: nothing under way)."""
        return None if self._running is None else self._running.deadline

    def request(
        self, armed: bool, now: float, target: tuple[int, int], *, by_move: bool
    ) -> tuple[int, list[Any]]:
        """Ask to arm (or disarm): the request's ticket and the commands to send. Asking
        what is under way joins it; asking the opposite abandons it."""
        running = self._running
        if running is not None:
            if running.armed == armed:
                return running.ticket, []
            self._finish(f"{running.what} abandoned: {'arming' if armed else 'disarming'} asked")
        self._tickets += 1
        self._running = _Request(self._tickets, armed, by_move)
        return self._tickets, [self._send(now, target)]

    def on_ack(self, result: int, now: float) -> None:
        """The command's COMMAND_ACK (an outcome if it accepted)."""
        running = self._running
        if running is None or running.refused is not None:
            return
        if result == ACCEPTED:
            self._finish(None)
        else:
            running.refused, running.deadline = result, now + REASON_WAIT_S

    def on_timer(self, now: float, target: tuple[int, int], reason: str) -> list[Any]:
        """At the deadline: the retry to send, or the end; ``reason`` quotes the autopilot."""
        running = self._running
        if running is None or now < running.deadline:
            return []
        if running.refused is not None:
            self._finish(
                f"{running.what} refused by the autopilot: {result_name(running.refused)}{reason}"
            )
        elif running.attempt + 1 < self.attempts:
            running.attempt += 1
            return [self._send(now, target)]
        else:
            self._finish(
                f"{running.what}: no COMMAND_ACK from the autopilot on {self.name!r} "
                f"after {self.attempts} attempts"
            )
        return []

    def outcomes(self) -> list[ArmingOutcome]:
        """The requests that ended since the last call."""
        outcomes, self._outcomes = self._outcomes, []
        return outcomes

    def _send(self, now: float, target: tuple[int, int]) -> Any:
        running = self._running
        assert running is not None
        running.deadline = now + self.timeout_s
        return mavlink.MAVLink_command_long_message(
            *target, ARM_DISARM, running.attempt, float(running.armed), 0, 0, 0, 0, 0, 0
        )

    def _finish(self, error: str | None) -> None:
        running = self._running
        assert running is not None
        self._running = None
        self._outcomes.append(ArmingOutcome(running.ticket, running.armed, running.by_move, error))
