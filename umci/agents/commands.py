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

A command is a row of :data:`COMMANDS`: the order it builds and its payload fields,
each an attribute of that order (in the client's unit where it differs: a full stick
is 127 of Move's) or a field of the command alone. The payload's *types* are checked
first, strictly: a flag is ``true`` or ``false`` only, a number is an int or a float
(never a boolean or a string, which lax parsing would take as 1 or convert), an
integer field takes a float only when it is integral, and NaN and infinities are
refused. Its *values* are then checked by building the order and encoding it
(:meth:`umci.stack.bits.Layout.problems`): every bound and rule is the field
table's (:mod:`umci.stack.orders`), so the validator, the encoder and
:func:`render_markdown` (the table in ``docs/runtime.md``) cannot disagree.

The payload is a client's bytes: at most :data:`MAX_PAYLOAD_BYTES`, parsed with
bounded nesting (msgpack's decoder stops at its stack limit; JSON's recursion is
caught), and whatever it holds the answer is a value or a :class:`CommandError`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, create_model
from pydantic import Field as Bounded
from pydantic_core import PydanticCustomError

from umci.errors import EncodeError, UmciError
from umci.keys import Command
from umci.runtime import messages
from umci.stack.bits import Field, Form, Layout, Scale
from umci.stack.operator_session import OperatorSession, OrderRejected
from umci.stack.orders import (
    ROI_CORNERS,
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


def _numbers_only(value: object) -> object:
    """Refuse what lax parsing would turn into a number: ``true`` is not 1, ``"3"`` not 3."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PydanticCustomError(
            "number_type", "Input should be a number, not {kind}", {"kind": type(value).__name__}
        )
    return value


_NUMBER = Annotated[float, BeforeValidator(_numbers_only)]
_INTEGER = Annotated[int, BeforeValidator(_numbers_only)]
_STRICT_BOOL = Annotated[bool, Bounded(strict=True)]
#: A payload field's default when the client must give it.
REQUIRED: Any = ...


@dataclass(frozen=True)
class Param:
    """A payload field that is the attribute of the same name of the command's order.

    ``scale`` is the attribute's steps per payload unit where they differ (a
    velocity's 1.0 is a full stick, 127 of Move's); ``kind``, when given, narrows the
    type the field table gives (a client may not ask for the mode ``unknown``).
    """

    name: str
    default: Any = REQUIRED
    scale: Scale | None = None
    kind: Any = None


@dataclass(frozen=True)
class Own:
    """A payload field of the command alone, not an order's (``off``, ``ticket``)."""

    name: str
    kind: Any
    default: Any = REQUIRED


@dataclass(frozen=True)
class Spec:
    """The order a command builds (None: it orders nothing), from which payload fields."""

    order: type[Order] | None
    params: tuple[Param | Own, ...]


#: Modes a client may ask for: every flight mode but ``unknown``, which only a
#: status reports.
_MODES = tuple(mode.label for mode in NavMode if mode is not NavMode.UNKNOWN)
_TICKET = Annotated[int, Bounded(ge=1), BeforeValidator(_numbers_only)]
#: A velocity's unit: a full stick, Move's 127.
FULL_STICK = Scale(STICK_LIMIT, "full stick")

#: Each command's order and payload, in the order of the docs.
COMMANDS: dict[Command, Spec] = {
    Command.VELOCITY: Spec(Move, tuple(Param(a, 0.0, scale=FULL_STICK) for a in "xyzr")),
    Command.GOTO: Spec(GoTo, (Param("x_m"), Param("y_m"), Param("z_m"), Param("heading_deg", 0))),
    Command.KEEP_HEADING: Spec(
        KeepOrientation, (Param("heading_deg", None), Own("off", _STRICT_BOOL, False))
    ),
    Command.HOLD_CHANNEL: Spec(HoldChannel, (Param("seconds"),)),
    Command.IMAGE_SETTINGS: Spec(
        ImageSettings,
        (Param("size_bytes"), Param("roi", (0, 0, 0, 0)), Param("shift", 0), Param("mono", True)),
    ),
    Command.ARM: Spec(Move, (Param("arm"),)),
    Command.MODE: Spec(Move, (Param("mode", kind=Literal[_MODES]),)),
    Command.CANCEL: Spec(None, (Own("ticket", _TICKET),)),
}


_O = TypeVar("_O", bound=Order)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def _wires(layout: Layout, param: Param) -> tuple[Field, ...]:
    """The table fields that carry ``param``: one, or a tuple attribute's items."""
    return layout.items.get(param.name) or (layout.field(param.name),)


def _is_number(param: Param, wire: Field) -> bool:
    """Whether a payload field takes any number (it is scaled) or integers only."""
    return param.scale is not None or wire.scale is not None


def _type(layout: Layout, param: Param) -> Any:
    """The type a payload field is checked against: the one its table field gives."""
    wires = _wires(layout, param)
    if param.kind is not None:
        return param.kind
    if len(wires) > 1:
        return tuple[tuple(_INTEGER for _ in wires)]  # type: ignore[misc]
    wire = wires[0]
    if wire.enum is not None:
        return Literal[tuple(m.name.lower() for m in wire.enum)]
    if wire.form is Form.FLAG:
        return _STRICT_BOOL
    return _NUMBER if _is_number(param, wire) else _INTEGER


def _payload_model(command: Command, spec: Spec) -> type[_Strict]:
    """The pydantic model of a command's payload: its fields' types and defaults."""
    fields: dict[str, Any] = {}
    for p in spec.params:
        if isinstance(p, Own) or spec.order is None:
            fields[p.name] = (p.kind, p.default)
        else:
            kind = _type(spec.order.LAYOUT, p)
            fields[p.name] = (kind | None if p.default is None else kind, p.default)
    return create_model(f"_{command.name.title()}", __base__=_Strict, **fields)


#: Each command's payload model, built from its row of :data:`COMMANDS`.
_MODELS = {command: _payload_model(command, spec) for command, spec in COMMANDS.items()}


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


def _cut(message: str) -> str:
    return message if len(message) <= MAX_ERROR_CHARS else message[:MAX_ERROR_CHARS] + "..."


def _payload(command: Command, values: dict[str, Any]) -> dict[str, Any]:
    """The payload's fields, their types checked (their values are the encoder's)."""
    try:
        model = _MODELS[command].model_validate(values)
    except ValidationError as exc:
        problems = "; ".join(f"{_where(e['loc'])}: {e['msg']}" for e in exc.errors())
        raise CommandError(_cut(problems)) from None
    return {p.name: getattr(model, p.name) for p in COMMANDS[command].params}


def _attributes(spec: Spec, payload: Mapping[str, Any]) -> dict[str, Any]:
    """The order attributes the payload gives (a field left out as None gives none)."""
    assert spec.order is not None
    out: dict[str, Any] = {}
    for p in spec.params:
        value = payload[p.name]
        if isinstance(p, Own) or value is None:
            continue
        wire = spec.order.LAYOUT.field(p.name)
        if wire.enum is not None:
            value = wire.enum[value.upper()]
        elif p.scale is not None:
            value = p.scale.steps(value, wire.bounds)
        out[p.name] = value
    return out


def _encodes(spec: Spec, order: _O, payload: Mapping[str, Any]) -> _O:
    """``order``, if it encodes; else CommandError naming each payload field that does not."""
    problems = order.LAYOUT.problems(order)
    if problems:
        raise CommandError(_cut("; ".join(_problem(spec, payload, e) for e in problems)))
    return order


def _problem(spec: Spec, payload: Mapping[str, Any], error: EncodeError) -> str:
    """An encoder's error in the client's terms: its payload field, value and range."""
    assert spec.order is not None
    layout = spec.order.LAYOUT
    said = str(error).removeprefix(f"{error.field}: ")
    for p in spec.params:
        if isinstance(p, Own):
            continue
        wires = _wires(layout, p)
        for k, wire in enumerate(wires):
            name, value = (p.name, payload[p.name]) if len(wires) == 1 else (
                f"{p.name}.{wire.name}", payload[p.name][k]
            )  # fmt: skip
            range_error = error.field == f"{layout.name}.{wire.name}" or (
                error.field == f"{layout.name}.{p.name}" and wire.scale is not None
            )
            if range_error:
                return f"{name}: {value!r} is out of range {_range(p, wire)} ({error.field})"
        if error.field == f"{layout.name}.{p.name}":  # a rule across the items: its words
            return f"{p.name}: {said}"
    return str(error)


def _per(param: Param, wire: Field) -> int:
    """Wire steps per payload unit."""
    steps = [s.per_unit for s in (param.scale, wire.scale) if s is not None]
    return math.prod(steps)


def _range(param: Param, wire: Field) -> str:
    """A field's bounds in the payload's units."""
    lo, hi = wire.bounds
    per = _per(param, wire)
    return f"{lo / per:g}..{hi / per:g}" if _is_number(param, wire) else f"{lo}..{hi}"


def velocity(values: dict[str, Any]) -> tuple[float, float, float, float]:
    """A ``velocity`` payload's sticks (x, y, z, r, fractions of a full stick), checked as
    the operator agent checks them; CommandError names what is wrong. The console
    checks a browser's sticks with it before pacing them."""
    spec = COMMANDS[Command.VELOCITY]
    v = _payload(Command.VELOCITY, values)
    _encodes(spec, Move(**_attributes(spec, v)), v)
    return v["x"], v["y"], v["z"], v["r"]


def apply(
    session: OperatorSession, command: Command, values: dict[str, Any], now: float
) -> dict[str, Any]:
    """Carry out ``command`` on ``session``; the reply's fields, or CommandError."""
    spec = COMMANDS[command]
    payload = _payload(command, values)
    if spec.order is None:  # cancel
        ticket = payload["ticket"]
        if ticket not in session.tickets:
            raise CommandError(f"no order with ticket {ticket}")
        session.cancel(ticket, now)
        return {"ok": True, "ticket": ticket, "state": session.tickets[ticket].state.value}
    attributes = _attributes(spec, payload)
    if spec.order is Move:  # the sticks, arming and mode of every PDU, not an order
        if command is Command.ARM:
            attributes["disarm"] = not attributes["arm"]
        session.set_move(_encodes(spec, replace(session.move, **attributes), payload))
        return {"ok": True}
    order: Order
    if command is Command.KEEP_HEADING and payload["off"] == (payload["heading_deg"] is not None):
        lo, hi = KeepOrientation.LAYOUT.field("heading_deg").bounds
        raise CommandError(f"give heading_deg ({lo}..{hi}) or off: true, one of them")
    if command is Command.KEEP_HEADING and payload["off"]:
        order = DisableKeepOrientation()
    else:
        order = _encodes(spec, spec.order(**attributes), payload)
    try:
        queued = session.submit(order, now)
    except OrderRejected as exc:  # the queue is full
        raise CommandError(_cut(str(exc))) from None
    return {"ok": True, "ticket": queued.id, "state": queued.state.value}


# --- the docs' table --------------------------------------------------------------------


def _allowed(spec: Spec, param: Param | Own, schema: dict[str, Any]) -> tuple[str, str]:
    """A payload field's allowed values and the wire field it travels in."""
    if "anyOf" in schema:  # an optional field: its non-null alternative
        schema = next(s for s in schema["anyOf"] if s.get("type") != "null")
    if isinstance(param, Own) or spec.order is None:
        if schema.get("type") == "boolean":
            return "`true` or `false`", "—"
        return f"≥ {schema['minimum']}", "—"
    layout = spec.order.LAYOUT
    wires = _wires(layout, param)
    wire = wires[0]
    if len(wires) > 1:
        ranges = [_range(param, w) for w in wires]
        same = ranges[0] if len(set(ranges)) == 1 else " / ".join(ranges)
        rules = "".join(f", {r.doc}" for r in layout.rules if r.attr == param.name)
        names = ", ".join(w.name for w in wires)
        travels = f"`{layout.name}.{{{','.join(w.name for w in wires)}}}`"
        return f"[{names}], each {same}{rules}", travels
    travels = f"`{layout.name}.{wire.name}`"
    if "enum" in schema:
        return ", ".join(f"`{v}`" for v in schema["enum"]), travels
    if wire.form is Form.FLAG:
        return "`true` or `false`", travels
    per = _per(param, wire)
    return _range(param, wire), f"{travels} / {per}" if per > 1 else travels


def render_markdown() -> str:
    """The commands' payloads as a Markdown table (in ``docs/runtime.md``)."""
    rows = [
        "| command | field | type | allowed | default | wire field |",
        "|---|---|---|---|---|---|",
    ]
    for command, spec in COMMANDS.items():
        schema = _MODELS[command].model_json_schema()
        required = set(schema.get("required", ()))
        for param in spec.params:
            field = schema["properties"][param.name]
            kind = field.get("type") or next(
                s["type"] for s in field["anyOf"] if s.get("type") != "null"
            )
            if "enum" in field:
                kind = "string"
            default = "required" if param.name in required else json.dumps(field.get("default"))
            allowed, travels = _allowed(spec, param, field)
            rows.append(
                f"| `{command.value}` | `{param.name}` | {kind} | {allowed} | {default} "
                f"| {travels} |"
            )
    return "\n".join(rows) + "\n"
