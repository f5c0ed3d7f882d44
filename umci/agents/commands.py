"""The commands clients send the operator agent about one ROV, validated before use.

A client sends a Zenoh query on ``rov/<addr>/cmd/<command>`` with a msgpack (or
JSON) map as payload, and gets one reply: ``{"ok": true, ...}`` or an error reply
``{"error": "..."}`` naming what is wrong. A command that does not validate is never
sent over the link.

=============== ================================================================
command         does
=============== ================================================================
velocity        teleoperation sticks ``x, y, z, r`` (surge, sway, heave with z > 0
                climbing, yaw rate), as fractions of a full stick
goto            a GoTo order to ``x_m, y_m, z_m`` (NED) with ``heading_deg``
keep_heading    hold ``heading_deg``, or stop holding it (``off: true``)
hold_channel    the ROV streams images for ``seconds``
image_settings  new image settings: ``size_bytes``, ``roi`` [x0, y0, x1, y1],
                ``shift``, ``mono``
arm             arm (``arm: true``) or disarm (``arm: false``)
mode            the flight mode (``manual``, ``stabilize``, ``depth_hold``, ...)
cancel          cancel the order of ``ticket`` (from a command's reply)
=============== ================================================================

Every bound comes from the field table of the order that carries the value
(:mod:`umci.stack.orders`): a payload field is declared with the wire field it
travels in and the scale between them (metres per centimetre, stick units per full
stick), so the validator, the encoder and :func:`render_markdown` (the table in
``docs/runtime.md``) cannot disagree. Types are strict: a flag is ``true`` or
``false`` only, a number is an int or a float (never a boolean or a string, which
lax parsing would take as 1 or convert), an integer field takes a float only when
it is integral, and NaN and infinities are refused.

The payload is a client's bytes: at most :data:`MAX_PAYLOAD_BYTES`, parsed with
bounded nesting (msgpack's decoder stops at its stack limit; JSON's recursion is
caught), and whatever it holds the answer is a value or a :class:`CommandError`.
"""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, model_validator
from pydantic import Field as Bounded
from pydantic_core import PydanticCustomError

from umci.errors import UmciError
from umci.keys import Command
from umci.runtime import messages
from umci.stack.bits import Field, Layout
from umci.stack.operator_session import OperatorSession, OrderRejected
from umci.stack.orders import (
    CM_PER_M,
    STICK_LIMIT,
    DisableKeepOrientation,
    GoTo,
    HoldChannel,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
    Order,
)

#: The largest payload a command may have. The largest valid one (an image_settings
#: with every field) is under 100 bytes in msgpack; 64 KiB leaves room for verbose
#: JSON and bounds what a client can make the agent parse and echo in an error.
MAX_PAYLOAD_BYTES = 64 * 1024
#: An error reply's message is cut here: it echoes field names a client chose.
MAX_ERROR_CHARS = 1000


class CommandError(UmciError):
    """A command that cannot be carried out, and why."""


def _wire_field(layout: Layout, name: str) -> Field:
    """The field ``name`` of ``layout`` (a KeyError is a bug of this module)."""
    return next(f for f in layout.fields if f.name == name)


def _numbers_only(value: object) -> object:
    """Refuse what lax parsing would turn into a number: ``true`` is not 1, ``"3"`` not 3."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PydanticCustomError(
            "number_type", "Input should be a number, not {kind}", {"kind": type(value).__name__}
        )
    return value


def _integer(layout: Layout, name: str) -> Any:
    """An integer payload field bounded as the wire field ``layout.name`` is."""
    wire = _wire_field(layout, name)
    lo, hi = wire.bounds
    return Annotated[
        int,
        Bounded(ge=lo, le=hi, json_schema_extra={"wire": f"{layout.name}.{name}"}),
        BeforeValidator(_numbers_only),
    ]


def _scaled(layout: Layout, name: str, per_unit: int) -> Any:
    """A number whose wire field ``layout.name`` carries ``per_unit`` steps per unit:
    its bounds are the wire's divided by ``per_unit`` (GoTo's int16 centimetres are
    -327.68..327.67 m)."""
    wire = _wire_field(layout, name)
    lo, hi = wire.bounds
    return Annotated[
        float,
        Bounded(
            ge=lo / per_unit,
            le=hi / per_unit,
            json_schema_extra={"wire": f"{layout.name}.{name}", "per_unit": per_unit},
        ),
        BeforeValidator(_numbers_only),
    ]


def _flag(layout: Layout, name: str) -> Any:
    """A flag payload field: ``true`` or ``false``, nothing else."""
    wire = _wire_field(layout, name)
    if wire.bounds != (0, 1):
        raise TypeError(f"{layout.name}.{name} is no flag")
    return Annotated[
        bool, Bounded(strict=True, json_schema_extra={"wire": f"{layout.name}.{name}"})
    ]


_STRICT_BOOL = Annotated[bool, Bounded(strict=True)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _Velocity(_Strict):
    """Sticks as fractions of a full stick (Move's -127..127)."""

    x: _scaled(Move.LAYOUT, "x", STICK_LIMIT) = 0.0
    y: _scaled(Move.LAYOUT, "y", STICK_LIMIT) = 0.0
    z: _scaled(Move.LAYOUT, "z", STICK_LIMIT) = 0.0
    r: _scaled(Move.LAYOUT, "r", STICK_LIMIT) = 0.0


class _GoTo(_Strict):
    x_m: _scaled(GoTo.LAYOUT, "x_cm", CM_PER_M)
    y_m: _scaled(GoTo.LAYOUT, "y_cm", CM_PER_M)
    z_m: _scaled(GoTo.LAYOUT, "z_cm", CM_PER_M)
    heading_deg: _integer(GoTo.LAYOUT, "heading_deg") = 0


_HEADING = _wire_field(KeepOrientation.LAYOUT, "heading_deg").bounds


class _KeepHeading(_Strict):
    heading_deg: _integer(KeepOrientation.LAYOUT, "heading_deg") | None = None
    off: _STRICT_BOOL = False

    @model_validator(mode="after")
    def _one_of(self) -> _KeepHeading:
        """A heading to hold or ``off``: both at once is a client's mistake, not a choice."""
        if self.off == (self.heading_deg is not None):
            lo, hi = _HEADING
            raise ValueError(f"give heading_deg ({lo}..{hi}) or off: true, one of them")
        return self


class _HoldChannel(_Strict):
    seconds: _integer(HoldChannel.LAYOUT, "seconds")


_IMAGE = ImageSettings.LAYOUT
#: The ROI's corners, in the order of the payload's ``roi`` list and of the table.
ROI_CORNERS = ("x0", "y0", "x1", "y1")


class _ImageSettings(_Strict):
    size_bytes: _integer(_IMAGE, "size_bytes")
    roi: tuple[
        _integer(_IMAGE, "x0"),
        _integer(_IMAGE, "y0"),
        _integer(_IMAGE, "x1"),
        _integer(_IMAGE, "y1"),
    ] = (0, 0, 0, 0)
    shift: _integer(_IMAGE, "shift") = 0
    mono: _flag(_IMAGE, "mono") = True

    @model_validator(mode="after")
    def _corners_in_order(self) -> _ImageSettings:
        x0, y0, x1, y1 = self.roi
        if x1 < x0 or y1 < y0:
            raise ValueError(f"roi {list(self.roi)} must have x0 <= x1 and y0 <= y1")
        return self


class _Arm(_Strict):
    arm: _flag(Move.LAYOUT, "arm")


#: Modes a client may ask for: every flight mode but ``unknown``, which only a
#: status reports.
_MODES = tuple(mode.label for mode in NavMode if mode is not NavMode.UNKNOWN)


class _Mode(_Strict):
    mode: Annotated[Literal[_MODES], Bounded(json_schema_extra={"wire": "move.mode"})]


class _Cancel(_Strict):
    ticket: Annotated[int, Bounded(ge=1), BeforeValidator(_numbers_only)]


#: Each command's payload model, in the order of the docs.
MODELS: dict[Command, type[_Strict]] = {
    Command.VELOCITY: _Velocity,
    Command.GOTO: _GoTo,
    Command.KEEP_HEADING: _KeepHeading,
    Command.HOLD_CHANNEL: _HoldChannel,
    Command.IMAGE_SETTINGS: _ImageSettings,
    Command.ARM: _Arm,
    Command.MODE: _Mode,
    Command.CANCEL: _Cancel,
}


def parse_payload(data: bytes) -> dict[str, Any]:
    """A command's map, from msgpack or JSON; an empty payload is an empty map."""
    if len(data) > MAX_PAYLOAD_BYTES:
        raise CommandError(f"the payload has {len(data)} bytes; at most {MAX_PAYLOAD_BYTES}")
    if not data:
        return {}
    try:
        return messages.unpack(data)  # msgpack's own stack limit bounds the nesting
    except UmciError:
        pass
    try:
        value = json.loads(data)
    except RecursionError:
        raise CommandError("the payload is nested too deeply") from None
    except ValueError:
        raise CommandError("the payload is neither a msgpack map nor a JSON object") from None
    if not isinstance(value, dict):
        raise CommandError("the payload is not a map")
    return value


def _where(loc: tuple[int | str, ...]) -> str:
    """A field's path for a message: ``roi.x0`` rather than ``roi.0``."""
    parts = [str(p) for p in loc]
    if len(parts) >= 2 and parts[0] == "roi" and parts[1] in {"0", "1", "2", "3"}:
        parts[1] = ROI_CORNERS[int(parts[1])]
    return ".".join(parts) or "payload"


def _validate(model: type[_Strict], values: dict[str, Any]) -> Any:
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        problems = "; ".join(f"{_where(e['loc'])}: {e['msg']}" for e in exc.errors())
        raise CommandError(_cut(problems)) from None


def _cut(message: str) -> str:
    return message if len(message) <= MAX_ERROR_CHARS else message[:MAX_ERROR_CHARS] + "..."


def _sticks(value: float) -> int:
    return round(STICK_LIMIT * value)


def velocity(values: dict[str, Any]) -> tuple[float, float, float, float]:
    """A ``velocity`` payload's sticks (x, y, z, r, fractions of a full stick), checked as
    the operator agent checks them; CommandError names what is wrong. The console
    checks a browser's sticks with it before pacing them."""
    v = _validate(_Velocity, values)
    return v.x, v.y, v.z, v.r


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
    try:
        ticket = session.submit(order, now)
    except OrderRejected as exc:  # the queue is full, or the order does not encode
        raise CommandError(_cut(str(exc))) from None
    return {"ok": True, "ticket": ticket.id, "state": ticket.state.value}


def _order(command: Command, values: dict[str, Any]) -> Order:
    if command is Command.GOTO:
        g = _validate(_GoTo, values)
        return GoTo(g.x_m, g.y_m, g.z_m, g.heading_deg)
    if command is Command.KEEP_HEADING:
        k = _validate(_KeepHeading, values)
        return DisableKeepOrientation() if k.off else KeepOrientation(k.heading_deg)
    if command is Command.HOLD_CHANNEL:
        return HoldChannel(_validate(_HoldChannel, values).seconds)
    i = _validate(_ImageSettings, values)
    return ImageSettings(i.roi, i.shift, i.mono, i.size_bytes)


# --- the docs' table --------------------------------------------------------------------


def _range(schema: dict[str, Any]) -> str:
    """A field's allowed values, from its JSON schema."""
    if "anyOf" in schema:  # an optional field: its non-null alternative
        schema = next(s for s in schema["anyOf"] if s.get("type") != "null")
    kind = schema.get("type")
    if "enum" in schema:
        return ", ".join(f"`{v}`" for v in schema["enum"])
    if kind == "boolean":
        return "`true` or `false`"
    if kind == "array":
        corners = ", ".join(ROI_CORNERS)
        items = [_range(item) for item in schema["prefixItems"]]
        same = items[0] if len(set(items)) == 1 else " / ".join(items)
        return f"[{corners}], each {same}, x0 ≤ x1, y0 ≤ y1"
    lo, hi = schema.get("minimum"), schema.get("maximum")
    if kind == "number":
        return f"{lo:g}..{hi:g}"
    return f"{lo}..{hi}" if hi is not None else f"≥ {lo}"


def _wire(schema: dict[str, Any]) -> str:
    if "anyOf" in schema:
        schema = next(s for s in schema["anyOf"] if s.get("type") != "null")
    if schema.get("type") == "array":
        wires = [item["wire"] for item in schema["prefixItems"]]
        return f"`{wires[0].split('.')[0]}.{{{','.join(w.split('.')[1] for w in wires)}}}`"
    wire = schema.get("wire")
    if wire is None:
        return "—"
    per_unit = schema.get("per_unit")
    return f"`{wire}` / {per_unit}" if per_unit else f"`{wire}`"


def render_markdown() -> str:
    """The commands' payloads as a Markdown table (in ``docs/runtime.md``)."""
    rows = [
        "| command | field | type | allowed | default | wire field |",
        "|---|---|---|---|---|---|",
    ]
    for command, model in MODELS.items():
        schema = model.model_json_schema()
        required = set(schema.get("required", ()))
        for name, field in schema["properties"].items():
            kind = field.get("type") or next(
                s["type"] for s in field["anyOf"] if s.get("type") != "null"
            )
            if "enum" in field:
                kind = "string"
            default = "required" if name in required else json.dumps(field.get("default"))
            rows.append(
                f"| `{command.value}` | `{name}` | {kind} | {_range(field)} | {default} "
                f"| {_wire(field)} |"
            )
    return "\n".join(rows) + "\n"
