"""Client commands: every bound from the field tables, both ends, strict types, and a
payload that cannot make the parser raise anything but CommandError."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import msgpack
import pytest

from umci.agents import commands
from umci.agents.commands import MAX_PAYLOAD_BYTES, CommandError, apply, parse_payload
from umci.keys import Command
from umci.stack.bits import Layout
from umci.stack.operator_pdu import decode_operator_pdu
from umci.stack.operator_session import OperatorParams, OperatorSession
from umci.stack.orders import (
    CM_PER_M,
    STICK_LIMIT,
    GoTo,
    HoldChannel,
    ImageSettings,
    KeepOrientation,
    Move,
    NoOrder,
)

ROOT = Path(__file__).resolve().parent.parent


def bounds(layout: Layout, name: str) -> tuple[int, int]:
    return next(f for f in layout.fields if f.name == name).bounds


def run(command: Command, payload: dict[str, Any]) -> tuple[OperatorSession, dict[str, Any]]:
    """``payload`` carried out on a fresh session, which then builds its next PDU (so a
    value the validator let through but the wire cannot carry would raise here)."""
    session = OperatorSession(OperatorParams())
    reply = apply(session, command, payload, 0.0)
    decode_operator_pdu(session.next_pdu(0.0) or b"")
    return session, reply


def refused(command: Command, payload: dict[str, Any]) -> str:
    """The error of a refused command; the session it was sent to has queued nothing."""
    session = OperatorSession(OperatorParams())
    with pytest.raises(CommandError) as info:
        apply(session, command, payload, 0.0)
    assert session.tickets == {}
    pdu = decode_operator_pdu(session.next_pdu(0.0) or b"")
    assert isinstance(pdu.order, Move | NoOrder)  # nothing but the sticks goes out
    return str(info.value)


GOTO_BASE = {"x_m": 0.0, "y_m": 0.0, "z_m": 0.0}

# (command, payload field, base payload, wire layout, wire field, wire steps per unit)
SCALAR_FIELDS = [
    *[(Command.VELOCITY, a, {}, Move.LAYOUT, a, STICK_LIMIT) for a in "xyzr"],
    *[(Command.GOTO, f"{a}_m", GOTO_BASE, GoTo.LAYOUT, f"{a}_cm", CM_PER_M) for a in "xyz"],
    (Command.GOTO, "heading_deg", GOTO_BASE, GoTo.LAYOUT, "heading_deg", 1),
    (Command.KEEP_HEADING, "heading_deg", {}, KeepOrientation.LAYOUT, "heading_deg", 1),
    (Command.HOLD_CHANNEL, "seconds", {}, HoldChannel.LAYOUT, "seconds", 1),
    (Command.IMAGE_SETTINGS, "size_bytes", {}, ImageSettings.LAYOUT, "size_bytes", 1),
    (Command.IMAGE_SETTINGS, "shift", {"size_bytes": 100}, ImageSettings.LAYOUT, "shift", 1),
]


@pytest.mark.parametrize(
    ("command", "name", "base", "layout", "wire", "per_unit"),
    SCALAR_FIELDS,
    ids=[f"{c.value}.{n}" for c, n, *_ in SCALAR_FIELDS],
)
def test_each_bound_is_the_field_tables_at_both_ends(
    command: Command, name: str, base: dict[str, Any], layout: Layout, wire: str, per_unit: int
) -> None:
    lo, hi = bounds(layout, wire)
    for end in (lo, hi):  # each end is taken, and goes over the wire
        run(command, {**base, name: end / per_unit if per_unit > 1 else end})
    for past in (lo - 1, hi + 1):  # one wire step beyond is refused, naming the field
        message = refused(command, {**base, name: past / per_unit if per_unit > 1 else past})
        assert message.startswith(f"{name}: ")
        assert f"is out of range {lo / per_unit:g}..{hi / per_unit:g} ({layout.name}." in message


def test_the_derived_bounds_are_the_known_ones() -> None:
    """The derivation itself, against numbers a reader can check in docs/protocol.md."""
    run(Command.GOTO, {"x_m": 327.67, "y_m": -327.68, "z_m": 0})
    assert "327.67" in refused(Command.GOTO, {"x_m": 327.68, "y_m": 0, "z_m": 0})
    assert "-327.68" in refused(Command.GOTO, {"x_m": 0, "y_m": -327.69, "z_m": 0})
    assert "360" in refused(Command.KEEP_HEADING, {"heading_deg": 361})
    assert "255" in refused(Command.HOLD_CHANNEL, {"seconds": 256})
    assert "15" in refused(Command.IMAGE_SETTINGS, {"size_bytes": 1, "shift": 16})
    assert "1" in refused(Command.VELOCITY, {"x": 1.01})
    session, _ = run(Command.VELOCITY, {"x": -1, "r": 1.0})
    assert (session.move.x, session.move.r) == (-127, 127)


CORNERS = list(enumerate(commands.ROI_CORNERS))


@pytest.mark.parametrize(("index", "corner"), CORNERS, ids=[c for _, c in CORNERS])
def test_each_roi_corner_at_both_ends_of_its_field(index: int, corner: str) -> None:
    lo, hi = bounds(ImageSettings.LAYOUT, corner)
    widest = [lo, lo, hi, hi]  # x0, y0 at their lowest, x1, y1 at their highest
    for end in (lo, hi):
        roi = [*widest]
        roi[index] = end
        if index < 2:  # a lower corner at its highest needs the upper one there too
            roi[index + 2] = max(roi[index + 2], end)
        else:
            roi[index - 2] = min(roi[index - 2], end)
        _, reply = run(Command.IMAGE_SETTINGS, {"size_bytes": 100, "roi": roi})
        assert reply["ok"] is True
    for past in (lo - 1, hi + 1):
        roi = [*widest]
        roi[index] = past
        message = refused(Command.IMAGE_SETTINGS, {"size_bytes": 100, "roi": roi})
        assert f"roi.{corner}: {past} is out of range {lo}..{hi}" in message


def test_the_negative_roi_of_the_issue_is_refused_before_it_can_reach_the_cycle() -> None:
    message = refused(Command.IMAGE_SETTINGS, {"size_bytes": 400, "roi": [-5, -5, 10, 10]})
    assert "roi.x0: -5 is out of range 0..1023" in message
    assert "roi.y0" in message


@pytest.mark.parametrize(
    "roi", [[10, 0, 9, 0], [0, 10, 0, 9], [0, 0, 0], [0, 0, 0, 0, 0], "0,0,1,1", None]
)
def test_a_roi_in_the_wrong_order_or_shape_is_refused(roi: object) -> None:
    assert "roi" in refused(Command.IMAGE_SETTINGS, {"size_bytes": 400, "roi": roi})


@pytest.mark.parametrize(
    ("command", "payload"),
    [
        (Command.ARM, {"arm": "yes"}),
        (Command.ARM, {"arm": 1}),
        (Command.ARM, {"arm": 0}),
        (Command.ARM, {"arm": "true"}),
        (Command.ARM, {"arm": None}),
        (Command.ARM, {}),
        (Command.VELOCITY, {"x": True}),
        (Command.VELOCITY, {"y": False}),
        (Command.VELOCITY, {"x": "1"}),
        (Command.VELOCITY, {"x": None}),
        (Command.VELOCITY, {"x": [1]}),
        (Command.VELOCITY, {"x": math.nan}),
        (Command.VELOCITY, {"x": math.inf}),
        (Command.GOTO, {**GOTO_BASE, "x_m": True}),
        (Command.GOTO, {**GOTO_BASE, "x_m": "3"}),
        (Command.GOTO, {**GOTO_BASE, "x_m": -math.inf}),
        (Command.GOTO, {**GOTO_BASE, "x_m": 10**400}),
        (Command.GOTO, {**GOTO_BASE, "heading_deg": True}),
        (Command.GOTO, {**GOTO_BASE, "heading_deg": 90.5}),
        (Command.GOTO, {**GOTO_BASE, "heading_deg": "90"}),
        (Command.KEEP_HEADING, {"off": "yes"}),
        (Command.KEEP_HEADING, {"off": 1}),
        (Command.KEEP_HEADING, {"heading_deg": 90, "off": True}),  # which one?
        (Command.KEEP_HEADING, {}),
        (Command.HOLD_CHANNEL, {"seconds": True}),
        (Command.HOLD_CHANNEL, {"seconds": 1.5}),
        (Command.IMAGE_SETTINGS, {"size_bytes": 100, "mono": 1}),
        (Command.IMAGE_SETTINGS, {"size_bytes": 100, "roi": [True, 0, 1, 1]}),
        (Command.IMAGE_SETTINGS, {"size_bytes": "100"}),
        (Command.MODE, {"mode": "unknown"}),  # a status reports it; nobody asks for it
        (Command.MODE, {"mode": 1}),
        (Command.CANCEL, {"ticket": True}),
        (Command.CANCEL, {"ticket": 0}),
        (Command.VELOCITY, {"w": 0.5}),
        (Command.VELOCITY, {1: 0.5}),
    ],
)
def test_strict_types(command: Command, payload: dict[str, Any]) -> None:
    refused(command, payload)


def test_what_strict_types_still_take() -> None:
    run(Command.ARM, {"arm": True})
    session, _ = run(Command.ARM, {"arm": False})
    assert session.move.disarm is True
    run(Command.VELOCITY, {"x": 1, "y": -0.5})  # an int is a number
    run(Command.GOTO, {"x_m": 1, "y_m": 2, "z_m": 3, "heading_deg": 90.0})  # integral
    run(Command.KEEP_HEADING, {"off": True})
    run(Command.KEEP_HEADING, {"heading_deg": 0})
    run(Command.IMAGE_SETTINGS, {"size_bytes": 100, "mono": False, "roi": [0, 0, 10, 10]})
    run(Command.MODE, {"mode": "depth_hold"})


def test_a_full_order_queue_is_an_error_reply_not_an_exception() -> None:
    session = OperatorSession(OperatorParams())
    for _ in range(session.params.max_queued):
        assert apply(session, Command.HOLD_CHANNEL, {"seconds": 1}, 0.0)["ok"] is True
    with pytest.raises(CommandError, match="hold_channel"):
        apply(session, Command.HOLD_CHANNEL, {"seconds": 1}, 0.0)
    assert len(session.tickets) == session.params.max_queued


# --- payloads ---------------------------------------------------------------------------


def test_a_json_nested_100_000_deep_is_a_command_error() -> None:
    deep = b"[" * 100_000 + b"]" * 100_000
    with pytest.raises(CommandError, match="bytes; at most"):
        parse_payload(deep)  # 200 kB: refused on its size before it is parsed
    nested = b'{"x": ' + b"[" * 30_000 + b"]" * 30_000 + b"}"
    assert len(nested) < MAX_PAYLOAD_BYTES
    with pytest.raises(CommandError, match="nested too deeply"):
        parse_payload(nested)


def test_a_deep_msgpack_is_a_command_error() -> None:
    deep = b"\x91" * 60_000 + b"\xc0"  # arrays of one array, 60,000 deep
    with pytest.raises(CommandError):
        parse_payload(deep)


@pytest.mark.parametrize(
    "data",
    [
        b"\xff",
        b"[1, 2]",
        b"1e999",
        b'"text"',
        msgpack.packb([1, 2]),
        msgpack.packb({"x": 1})[:-1],
        b"{" + b" " * (MAX_PAYLOAD_BYTES) + b"}",
        b'{"x": "\xff"}',  # not UTF-8
    ],
)
def test_payloads_that_are_no_map(data: bytes) -> None:
    with pytest.raises(CommandError):
        parse_payload(data)


def test_payloads_that_are_maps() -> None:
    assert parse_payload(b"") == {}
    assert parse_payload(json.dumps({"x": 0.5}).encode()) == {"x": 0.5}
    assert parse_payload(msgpack.packb({"arm": True})) == {"arm": True}


def test_an_error_message_is_bounded() -> None:
    payload = {f"field_{k}_{'x' * 50}": 1 for k in range(500)}
    message = refused(Command.VELOCITY, payload)
    assert len(message) <= commands.MAX_ERROR_CHARS + 3


# --- docs -------------------------------------------------------------------------------


def test_runtime_doc_has_the_command_table_generated_from_the_validators() -> None:
    doc = (ROOT / "docs" / "runtime.md").read_text()
    embedded = doc.split("<!-- commands:begin -->\n", 1)[1].split("<!-- commands:end -->", 1)[0]
    assert embedded == commands.render_markdown(), (
        "regenerate with: python -c 'from umci.agents.commands import render_markdown; "
        'print(render_markdown(), end="")\''
    )


def test_every_command_has_a_model() -> None:
    assert set(commands.COMMANDS) == set(Command)
