"""The commands clients send the operator agent about one ROV, validated before use.

A client sends a Zenoh query on ``rov/<addr>/cmd/<command>`` with a msgpack (or
JSON) map as payload, and gets one reply: ``{"ok": true, ...}`` or an error reply
``{"error": "..."}`` naming what is wrong. A command that does not validate is never
sent over the link.

=============== =============================================== ==========================
command         payload                                         does
=============== =============================================== ==========================
velocity        ``x, y, z, r`` in -1..1 (surge, sway, heave     teleoperation sticks
                with z > 0 climbing, yaw rate)
goto            ``x_m, y_m, z_m`` (NED), ``heading_deg`` 0..360 a GoTo order
keep_heading    ``heading_deg`` 0..360, or ``off: true``        hold (or stop holding) it
hold_channel    ``seconds`` 0..255                              the ROV streams images
image_settings  ``size_bytes``, ``roi`` [x0, y0, x1, y1],       new image settings
                ``shift`` 0..15, ``mono``
arm             ``arm`` true or false                           arm or disarm
mode            ``mode`` (manual, stabilize, depth_hold, ...)   the flight mode
cancel          ``ticket`` (from a command's reply)             cancel that order
=============== =============================================== ==========================
"""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from umci.errors import UmciError
from umci.keys import Command
from umci.runtime import messages
from umci.stack.operator_session import OperatorSession
from umci.stack.orders import (
    STICK_LIMIT,
    DisableKeepOrientation,
    GoTo,
    HoldChannel,
    ImageSettings,
    KeepOrientation,
    NavMode,
    Order,
)


class CommandError(UmciError):
    """A command that cannot be carried out, and why."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _Velocity(_Strict):
    x: float = Field(0.0, ge=-1.0, le=1.0)
    y: float = Field(0.0, ge=-1.0, le=1.0)
    z: float = Field(0.0, ge=-1.0, le=1.0)
    r: float = Field(0.0, ge=-1.0, le=1.0)


class _GoTo(_Strict):
    x_m: float = Field(ge=-327.68, le=327.67)
    y_m: float = Field(ge=-327.68, le=327.67)
    z_m: float = Field(ge=-327.68, le=327.67)
    heading_deg: int = Field(0, ge=0, le=360)


class _KeepHeading(_Strict):
    heading_deg: int | None = Field(None, ge=0, le=360)
    off: bool = False


class _HoldChannel(_Strict):
    seconds: int = Field(ge=0, le=255)


class _ImageSettings(_Strict):
    size_bytes: int = Field(ge=0, le=65535)
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)
    shift: int = Field(0, ge=0, le=15)
    mono: bool = True


class _Arm(_Strict):
    arm: bool


class _Mode(_Strict):
    mode: Literal["manual", "stabilize", "depth_hold", "pos_hold", "guided"]


class _Cancel(_Strict):
    ticket: int = Field(ge=1)


def parse_payload(data: bytes) -> dict[str, Any]:
    """A command's map, from msgpack or JSON; an empty payload is an empty map."""
    if not data:
        return {}
    try:
        return messages.unpack(data)
    except UmciError:
        pass
    try:
        value = json.loads(data)
    except ValueError:
        raise CommandError("the payload is neither a msgpack map nor a JSON object") from None
    if not isinstance(value, dict):
        raise CommandError("the payload is not a map")
    return value


def _validate(model: type[_Strict], values: dict[str, Any]) -> Any:
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'payload'}: {e['msg']}" for e in exc.errors()
        )
        raise CommandError(problems) from None


def _sticks(value: float) -> int:
    return round(STICK_LIMIT * value)


def apply(
    session: OperatorSession, command: Command, values: dict[str, Any], now: float
) -> dict[str, Any]:
    """Carry out ``command`` on ``session``; the reply's fields, or CommandError."""
    if command is Command.VELOCITY:
        v = _validate(_Velocity, values)
        move = session.move
        session.set_move(
            replace(move, x=_sticks(v.x), y=_sticks(v.y), z=_sticks(v.z), r=_sticks(v.r))
        )
        return {"ok": True}
    if command is Command.ARM:
        a = _validate(_Arm, values)
        session.set_move(replace(session.move, arm=a.arm, disarm=not a.arm))
        return {"ok": True}
    if command is Command.MODE:
        m = _validate(_Mode, values)
        session.set_move(replace(session.move, mode=NavMode[m.mode.upper()]))
        return {"ok": True}
    if command is Command.CANCEL:
        c = _validate(_Cancel, values)
        if c.ticket not in session.tickets:
            raise CommandError(f"no order with ticket {c.ticket}")
        session.cancel(c.ticket, now)
        return {"ok": True, "ticket": c.ticket, "state": session.tickets[c.ticket].state.value}
    order = _order(command, values)
    ticket = session.submit(order, now)
    return {"ok": True, "ticket": ticket.id, "state": ticket.state.value}


def _order(command: Command, values: dict[str, Any]) -> Order:
    if command is Command.GOTO:
        g = _validate(_GoTo, values)
        return GoTo(g.x_m, g.y_m, g.z_m, g.heading_deg)
    if command is Command.KEEP_HEADING:
        k = _validate(_KeepHeading, values)
        if k.off:
            return DisableKeepOrientation()
        if k.heading_deg is None:
            raise CommandError("heading_deg: give a heading (0..360) or off: true")
        return KeepOrientation(k.heading_deg)
    if command is Command.HOLD_CHANNEL:
        return HoldChannel(_validate(_HoldChannel, values).seconds)
    i = _validate(_ImageSettings, values)
    x0, y0, x1, y1 = i.roi
    if x1 < x0 or y1 < y0 or max(i.roi) > 1023:
        raise CommandError(f"roi: {list(i.roi)} must be x0 <= x1, y0 <= y1, each 0..1023")
    return ImageSettings(i.roi, i.shift, i.mono, i.size_bytes)
