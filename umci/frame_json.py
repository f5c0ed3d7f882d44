"""Frames as JSON objects: what ``umci frame`` and the ``zenoh`` CLI decoder print.

The object names are part of UMCI's interface (scripts parse them)::

    {"framing": "umci", "src": 0, "dst": 3, "length": 7, "crc_ok": true,
     "direction": "op2rov",
     "pdu": {"eisn": 0, "ic": 0, "rit": 0, "oid": 1, "clo": 0, "pp": 0,
             "order": {"type": "move", "x": 10, "y": -20, "z": 0, "r": 5,
                       "arm": true, "disarm": false, "mode": "stabilize"}}}

The ``dcmac`` framing (the original multi-node MAC, :mod:`umci.stack.dcmac`) has a
``"mac"`` object instead of a PDU: ``{"type": "rts", "ack_mask": 0, "size_bytes": 58}``.

Given the swarm key (``auth``), a ``umci`` frame's payload is ``PDU ‖ CTR ‖ TAG``
(:mod:`umci.stack.frame_auth`): the PDU is decoded without the trailer, ``length``
is still the frame's ``LEN``, and an ``"auth"`` object shows the trailer and what a
receiver whose highest accepted counter of the pair is ``floor`` would decide::

    "auth": {"ctr": 44, "tag": "d77f0f", "counter": 300, "tag_ok": true,
             "verdict": "accepted"}

``counter`` is the full counter rebuilt from ``ctr``: where the tag matches among the
candidates a receiver tries (``tag_ok``), else the nearest; ``verdict`` is one of
:class:`~umci.stack.frame_auth.Verdict`'s values (a frame past a long gap has a good
tag and still the verdict ``tag``: a receiver accepts only the frame after it).

Single header bits (EISN, IC, OID, CLO, PP, FT, LT, ISN, CI, EOID, poll echo) are 0/1; flags with a
meaning of their own (arm, mono, ready, ...) are booleans. Only the ``umci`` and
``dcmac`` framings have ``src``/``dst``. A frame with no payload (a bare poll) has
``"pdu": null``. A frame whose payload is not a valid PDU has ``"pdu": null`` and an
``"error"``.

Every PDU object is derived from the field tables (:mod:`umci.stack.bits`): a field's
attribute is its JSON name, its enum is shown by the member's lower-case name, a
header bit (:attr:`~umci.stack.bits.Form.BIT`) as 0/1, a bitset as the list of its
bits, and the pydantic models that read JSON back are built from the same tables
(a JSON field may be left out when the dataclass has a default for it).
"""

from __future__ import annotations

import dataclasses
import enum
import hmac
from dataclasses import MISSING
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from umci.errors import DecodeError, EncodeError
from umci.stack.bits import Field as TableField
from umci.stack.bits import Form, Layout
from umci.stack.dcmac import DcMacFrame, DcMacType, encode_dcmac, inspect_dcmac
from umci.stack.frame import OPERATOR_ADDRESS, Frame, Framing, encode_frame, inspect_frame
from umci.stack.frame_auth import (
    COUNTER_LIMIT,
    MAX_GAP_CANDIDATES,
    REPLAY_LOOKBACK,
    AuthParams,
    FrameAuth,
    Verdict,
    mac_tag,
    reconstruct_counter,
    split_trailer,
)
from umci.stack.operator_pdu import (
    IMAGE_FLAGS,
    ORDER_CONTROL,
    OperatorPdu,
    decode_operator_pdu,
    encode_operator_pdu,
)
from umci.stack.orders import ORDER_CLASSES, Order, OrderType
from umci.stack.rov_pdu import INFO, TRUNK_INFO, RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import STATUS, RovStatus


class Direction(str, enum.Enum):
    """Which way a PDU travels, so which PDU it is."""

    OP2ROV = "op2rov"
    ROV2OP = "rov2op"


# --- bytes -> JSON ---------------------------------------------------------------


def _json_value(f: TableField, value: Any) -> Any:
    """An attribute's value as JSON shows it (see the module's docstring)."""
    if f.item is not None:
        return list(value)
    if f.enum is not None:
        return f.enum(value).name.lower()
    if f.form is Form.BIT:
        return int(value)
    if f.form is Form.BITSET:
        return [k for k in range(value.bit_length()) if value >> k & 1]
    return value


def layout_to_json(layout: Layout, obj: object) -> dict[str, Any]:
    """The attributes ``layout`` carries of ``obj``, as JSON, in wire order."""
    out: dict[str, Any] = {}
    for f in layout.values:
        if f.attribute not in out:
            out[f.attribute] = _json_value(f, getattr(obj, f.attribute))
    return out


def order_to_json(order: Order) -> dict[str, Any]:
    """One order as JSON."""
    return {"type": order.TYPE.label, **layout_to_json(order.LAYOUT, order)}


def operator_pdu_to_json(pdu: OperatorPdu) -> dict[str, Any]:
    """An operator PDU as JSON."""
    return {
        **layout_to_json(IMAGE_FLAGS, pdu),
        **layout_to_json(ORDER_CONTROL, pdu),
        "order": order_to_json(pdu.order),
    }


def status_to_json(status: RovStatus) -> dict[str, Any]:
    """A ROV status as JSON."""
    return layout_to_json(STATUS, status)


def rov_pdu_to_json(pdu: RovPdu) -> dict[str, Any]:
    """A ROV PDU as JSON."""
    return {
        **layout_to_json(INFO, pdu),
        "status": None if pdu.status is None else status_to_json(pdu.status),
        **layout_to_json(TRUNK_INFO, pdu),
        "trunk_hex": pdu.trunk.hex(),
    }


def _guess_direction(frame: Frame) -> list[Direction]:
    """Directions to try, most likely first: addresses decide when the frame has them."""
    if frame.src == OPERATOR_ADDRESS:
        return [Direction.OP2ROV]
    if frame.dst == OPERATOR_ADDRESS:
        return [Direction.ROV2OP]
    return (
        [Direction.ROV2OP, Direction.OP2ROV]
        if len(frame.payload) >= 14
        else [
            Direction.OP2ROV,
            Direction.ROV2OP,
        ]
    )


def _parse_frame(data: bytes, framing: str) -> tuple[Framing, Frame, bool]:
    """Parse with the given framing, or for ``auto`` the one whose CRC matches."""
    if framing != "auto":
        return (Framing(framing), *inspect_frame(data, framing))
    parsed: list[tuple[Framing, Frame, bool]] = []
    errors: list[str] = []
    for candidate in Framing:
        try:
            parsed.append((candidate, *inspect_frame(data, candidate)))
        except DecodeError as exc:
            errors.append(f"as {candidate.value}: {exc}")
    for entry in parsed:
        if entry[2]:
            return entry
    if parsed:
        return parsed[0]
    raise DecodeError("not a frame (" + "; ".join(errors) + ")")


def dcmac_to_json(data: bytes) -> dict[str, Any]:
    """Describe one frame of the original DcMac."""
    frame, crc_ok = inspect_dcmac(data)
    mac: dict[str, Any] = {"type": frame.type.name.lower()}
    if frame.type is DcMacType.DATA:
        mac["payload_hex"] = frame.payload.hex()
    else:
        mac["ack_mask"] = frame.ack_mask
        if frame.type is not DcMacType.SYNC:
            mac["size_bytes"] = frame.size_bytes
    return {
        "framing": "dcmac",
        "src": frame.src,
        "dst": frame.dst,
        "length": len(frame.payload),
        "crc_ok": crc_ok,
        "mac": mac,
    }


def auth_to_json(params: AuthParams, frame: Frame, floor: int | None) -> dict[str, Any]:
    """The trailer of a sealed ``umci`` frame, the counter at which its tag matches (among
    the candidates a receiver tries), and the verdict of a receiver at ``floor`` (None:
    one that has accepted nothing of the pair)."""
    parts = split_trailer(params, frame.payload)
    if parts is None or frame.src is None or frame.dst is None:
        return {"verdict": Verdict.SHORT.value}
    pdu, low, tag = parts
    pair = (frame.src, frame.dst)
    first = reconstruct_counter(params, low, -1 if floor is None else floor)
    candidates = (
        first + k * params.counter_modulus for k in range(-REPLAY_LOOKBACK, MAX_GAP_CANDIDATES + 1)
    )
    matched = next(
        (
            c
            for c in candidates
            if 0 <= c < COUNTER_LIMIT and hmac.compare_digest(mac_tag(params, *pair, pdu, c), tag)
        ),
        None,
    )
    receiver = FrameAuth(params, receive_floors=None if floor is None else {pair: floor})
    return {
        "ctr": low,
        "tag": tag.hex(),
        "counter": first if matched is None else matched,
        "tag_ok": matched is not None,
        "verdict": receiver.open(frame)[1].value,
    }


def frame_to_json(
    data: bytes,
    framing: str = "auto",
    direction: str = "auto",
    auth: AuthParams | None = None,
    floor: int | None = None,
) -> dict[str, Any]:
    """Describe one frame; DecodeError only when ``data`` is not a frame at all, or
    when ``auth`` is given and it is not a ``umci`` frame (only they carry a tag).

    ``framing`` is ``umci``, ``paper``, ``waframe``, ``dcmac``, or ``auto``: the
    first whose CRC matches, trying DcMac last (it is only in captures of the original).
    ``auth`` and ``floor``: see the module's docstring.
    """
    data = bytes(data)
    if auth is not None and framing == "auto":
        framing = Framing.UMCI.value
    if framing == "dcmac":
        return dcmac_to_json(data)
    try:
        found, frame, crc_ok = _parse_frame(data, framing)
    except DecodeError:
        if framing != "auto":
            raise
        found, frame, crc_ok = None, Frame(b""), False
    if not crc_ok and framing == "auto":
        try:
            dcmac = dcmac_to_json(data)
        except DecodeError:
            dcmac = None
        if dcmac is not None and (dcmac["crc_ok"] or found is None):
            return dcmac
    if found is None:
        raise DecodeError("not a umci, paper, waframe or dcmac frame", field="frame", offset=0)
    out: dict[str, Any] = {"framing": found.value}
    if frame.src is not None:
        out.update(src=frame.src, dst=frame.dst)
    out.update(length=len(frame.payload), crc_ok=crc_ok)
    if auth is not None:
        if found is not Framing.UMCI:
            raise DecodeError(f"a {found.value} frame carries no tag", field="framing")
        out["auth"] = auth_to_json(auth, frame, floor)
        parts = split_trailer(auth, frame.payload)
        frame = Frame(b"" if parts is None else parts[0], frame.src, frame.dst)
    directions = _guess_direction(frame) if direction == "auto" else [Direction(direction)]
    out["direction"] = directions[0].value
    out["pdu"] = None
    if not frame.payload:
        return out
    first_error: DecodeError | None = None
    for d in directions:
        try:
            if d is Direction.OP2ROV:
                out["pdu"] = operator_pdu_to_json(decode_operator_pdu(frame.payload))
            else:
                out["pdu"] = rov_pdu_to_json(decode_rov_pdu(frame.payload))
        except DecodeError as exc:
            first_error = first_error or exc
            continue
        out["direction"] = d.value
        return out
    out["error"] = str(first_error)
    return out


# --- JSON -> bytes ---------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _json_type(f: TableField) -> Any:
    """The type pydantic checks a field's JSON value against."""
    if f.enum is not None:
        return Literal[tuple(m.name.lower() for m in f.enum)]
    if f.form is Form.FLAG:
        return bool
    if f.form is Form.BITSET:
        return list[Annotated[int, Field(ge=0, le=f.bits - 1)]]
    return float if f.scale is not None else int


def _model(name: str, layouts: tuple[Layout, ...], cls: type, **more: Any) -> type[_Strict]:
    """The pydantic model of the JSON of ``layouts`` (plus ``more`` fields), its
    defaults those of the dataclass ``cls`` that holds the attributes."""
    defaults = {d.name: _default(d) for d in dataclasses.fields(cls)}
    fields: dict[str, Any] = {}
    for layout in layouts:
        for f in layout.values:
            if f.attribute not in fields:
                fields[f.attribute] = _model_field(layout, f, defaults)
    return create_model(name, __base__=_Strict, **fields, **more)


def _default(d: dataclasses.Field[Any]) -> Any:
    """A dataclass field's default, or ``...`` when it has none (JSON must give it)."""
    if d.default is not MISSING:
        return d.default
    if d.default_factory is not MISSING:
        return d.default_factory()
    return ...


def _model_field(layout: Layout, f: TableField, defaults: dict[str, Any]) -> tuple[Any, Any]:
    """A model field's type and default (``...``: required)."""
    items = layout.items.get(f.attribute)
    kind = tuple[tuple(int for _ in items)] if items else _json_type(f)  # type: ignore[misc]
    default = defaults.get(f.attribute, ...)
    return kind, ... if default is ... else _json_value(f, default)


def _attributes(layout: Layout, model: BaseModel) -> dict[str, Any]:
    """The dataclass attributes ``layout`` carries, from a validated JSON ``model``."""
    out: dict[str, Any] = {}
    for f in layout.values:
        if f.attribute in out:
            continue
        value = getattr(model, f.attribute)
        if f.item is not None:
            value = tuple(value)
        elif f.enum is not None:
            value = f.enum[value.upper()]
        elif f.form is Form.BIT:
            value = bool(value)
        elif f.form is Form.BITSET:
            value = sum(1 << k for k in set(value))
        out[f.attribute] = value
    return out


_ORDER_MODELS = {
    order_type.label: _model(
        f"_{cls.__name__}J", (cls.LAYOUT,), cls, type=(Literal[order_type.label], ...)
    )
    for order_type, cls in ORDER_CLASSES.items()
}
_OrderJ: Any = Annotated[Union[tuple(_ORDER_MODELS.values())], Field(discriminator="type")]  # noqa: UP007
_OPERATOR_PDU = _model(
    "_OperatorPduJ",
    (IMAGE_FLAGS, ORDER_CONTROL),
    OperatorPdu,
    order=(_OrderJ, ...),
)
_STATUS = _model("_StatusJ", (STATUS,), RovStatus)
#: status is None for the status-less PDUs that follow the first one of a burst transmission
_ROV_PDU = _model(
    "_RovPduJ",
    (INFO, TRUNK_INFO),
    RovPdu,
    status=(_STATUS | None, ...),
    trunk_hex=(str, ""),
)


class _MacJ(_Strict):
    type: Literal["sync", "rts", "cts", "data"]
    ack_mask: int = 0
    size_bytes: int = 0
    payload_hex: str = ""


class _AuthJ(_Strict):
    """The ``auth`` object of a decode: only ``counter`` is read back (the rest is
    recomputed when the frame is sealed again)."""

    ctr: int | None = None
    tag: str | None = None
    counter: Annotated[int, Field(ge=0, lt=COUNTER_LIMIT)] = 0
    tag_ok: bool | None = None
    verdict: str | None = None


class _FrameJ(_Strict):
    framing: Literal["umci", "paper", "waframe", "dcmac"] = "umci"
    src: int | None = None
    dst: int | None = None
    length: int | None = None
    crc_ok: bool | None = None
    direction: Literal["op2rov", "rov2op"] | None = None
    pdu: dict[str, Any] | None = None
    mac: _MacJ | None = None
    error: str | None = None
    auth: _AuthJ | None = None


def _hex(text: str, field: str) -> bytes:
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise EncodeError(f"{text!r} is not hex", field=field) from None


def _dcmac_from_json(frame_j: _FrameJ) -> bytes:
    if frame_j.mac is None or frame_j.src is None or frame_j.dst is None:
        raise EncodeError("a dcmac frame needs src, dst and mac", field="mac")
    mac = frame_j.mac
    return encode_dcmac(
        DcMacFrame(
            DcMacType[mac.type.upper()],
            frame_j.src,
            frame_j.dst,
            mac.ack_mask,
            mac.size_bytes,
            _hex(mac.payload_hex, "mac.payload_hex"),
        )
    )


def _payload_from_json(pdu: dict[str, Any], direction: str | None) -> bytes:
    if direction is None:
        direction = "op2rov" if "order" in pdu else "rov2op"
    if direction == "op2rov":
        op = _OPERATOR_PDU.model_validate(pdu)
        order_j = op.order  # type: ignore[attr-defined]
        cls = ORDER_CLASSES[OrderType[order_j.type.upper()]]
        return encode_operator_pdu(
            OperatorPdu(
                order=cls(**_attributes(cls.LAYOUT, order_j)),
                **_attributes(IMAGE_FLAGS, op),
                **_attributes(ORDER_CONTROL, op),
            )
        )
    rov = _ROV_PDU.model_validate(pdu)
    s = rov.status  # type: ignore[attr-defined]
    return encode_rov_pdu(
        RovPdu(
            status=None if s is None else RovStatus(**_attributes(STATUS, s)),
            trunk=_hex(rov.trunk_hex, "pdu.trunk_hex"),  # type: ignore[attr-defined]
            **_attributes(INFO, rov),
            **_attributes(TRUNK_INFO, rov),
        )
    )


def _pydantic_message(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        path = ".".join(str(p) for p in err["loc"])
        parts.append(f"{path or 'frame'}: {err['msg']}")
    return "; ".join(parts)


def frame_from_json(obj: Any, auth: AuthParams | None = None) -> bytes:
    """The frame bytes an object of :func:`frame_to_json`'s shape describes.

    ``length`` and ``crc_ok`` may be present (output of a decode): a ``length`` that
    does not match the payload is an error, ``crc_ok`` is ignored (the CRC written is
    always right). Given ``auth``, the frame is sealed at the ``auth`` object's
    ``counter`` (0 when absent). EncodeError names what is wrong.
    """
    try:
        frame_j = _FrameJ.model_validate(obj)
        if frame_j.framing == "dcmac":
            return _dcmac_from_json(frame_j)
        payload = b"" if frame_j.pdu is None else _payload_from_json(frame_j.pdu, frame_j.direction)
    except ValidationError as exc:
        raise EncodeError(_pydantic_message(exc)) from None
    frame = Frame(payload, frame_j.src, frame_j.dst)
    if auth is not None:
        if frame_j.framing != Framing.UMCI.value or frame.src is None or frame.dst is None:
            raise EncodeError("only umci frames (with src and dst) carry a tag", field="framing")
        counter = 0 if frame_j.auth is None else frame_j.auth.counter
        sender = FrameAuth(auth, send_counters={(frame.src, frame.dst): counter})
        frame = sender.seal(frame)
    if frame_j.length is not None and frame_j.length != len(frame.payload):
        raise EncodeError(
            f"{frame_j.length} does not match the {len(frame.payload)}-byte payload",
            field="length",
        )
    return encode_frame(frame, frame_j.framing)
