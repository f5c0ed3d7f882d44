"""Frames as JSON objects: what ``umci frame`` and the ``zenoh`` CLI decoder print.

The object names are part of UMCI's interface (scripts parse them)::

    {"framing": "umci", "src": 0, "dst": 3, "length": 7, "crc_ok": true,
     "direction": "op2rov",
     "pdu": {"eisn": 0, "ic": 0, "rit": 0, "oid": 1, "clo": 0, "pp": 0,
             "order": {"type": "move", "x": 10, "y": -20, "z": 0, "r": 5,
                       "arm": true, "disarm": false, "mode": "stabilize"}}}

The ``dcmac`` framing (the original multi-node MAC, :mod:`umci.stack.dcmac`) has a
``"mac"`` object instead of a PDU: ``{"type": "rts", "ack_mask": 0, "size_bytes": 58}``.

Single header bits (EISN, IC, OID, CLO, PP, FT, LT, ISN, CI, EOID, poll echo) are 0/1; flags with a
meaning of their own (arm, mono, ready, ...) are booleans. Only the ``umci`` and
``dcmac`` framings have ``src``/``dst``. A frame with no payload (a bare poll) has
``"pdu": null``. A frame whose payload is not a valid PDU has ``"pdu": null`` and an
``"error"``.
"""

from __future__ import annotations

import enum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from umci.errors import DecodeError, EncodeError
from umci.stack.dcmac import DcMacFrame, DcMacType, encode_dcmac, inspect_dcmac
from umci.stack.frame import OPERATOR_ADDRESS, Frame, Framing, encode_frame, inspect_frame
from umci.stack.operator_pdu import OperatorPdu, decode_operator_pdu, encode_operator_pdu
from umci.stack.orders import (
    DisableKeepOrientation,
    GoTo,
    HoldChannel,
    ImageBurst,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
    NoOrder,
    Order,
    Sticks,
)
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import RovStatus


class Direction(str, enum.Enum):
    """Which way a PDU travels, so which PDU it is."""

    OP2ROV = "op2rov"
    ROV2OP = "rov2op"


# --- bytes -> JSON ---------------------------------------------------------------


def order_to_json(order: Order) -> dict[str, Any]:
    """One order as JSON."""
    out: dict[str, Any] = {"type": order.TYPE.label}
    if isinstance(order, Move):
        out.update(
            x=order.x, y=order.y, z=order.z, r=order.r, arm=order.arm, disarm=order.disarm,
            mode=NavMode(order.mode).label,
        )  # fmt: skip
    elif isinstance(order, KeepOrientation):
        out["heading_deg"] = order.heading_deg
    elif isinstance(order, HoldChannel):
        out["seconds"] = order.seconds
    elif isinstance(order, ImageSettings):
        out.update(
            roi=list(order.roi), shift=order.shift, mono=order.mono, size_bytes=order.size_bytes
        )
    elif isinstance(order, GoTo):
        out.update(x_m=order.x_m, y_m=order.y_m, z_m=order.z_m, heading_deg=order.heading_deg)
    elif isinstance(order, Sticks):
        out.update(x=order.x, y=order.y, z=order.z, r=order.r)
    elif isinstance(order, ImageBurst):
        out["have"] = [k for k in range(order.have.bit_length()) if order.have >> k & 1]
    return out


def operator_pdu_to_json(pdu: OperatorPdu) -> dict[str, Any]:
    """An operator PDU as JSON."""
    return {
        "eisn": pdu.eisn,
        "ic": int(pdu.ic),
        "rit": pdu.rit,
        "oid": pdu.oid,
        "clo": int(pdu.clo),
        "pp": int(pdu.pp),
        "order": order_to_json(pdu.order),
    }


def status_to_json(status: RovStatus) -> dict[str, Any]:
    """A ROV status as JSON."""
    return {
        "ready": status.ready,
        "eoid": status.eoid,
        "loc": status.loc,
        "hold_heading": status.hold_heading,
        "armed": status.armed,
        "mode": NavMode(status.mode).label,
        "x_m": status.x_m,
        "y_m": status.y_m,
        "z_m": status.z_m,
        "heading_deg": status.heading_deg,
        "roll_deg": status.roll_deg,
        "pitch_deg": status.pitch_deg,
        "poll_echo": int(status.poll_echo),
    }


def rov_pdu_to_json(pdu: RovPdu) -> dict[str, Any]:
    """A ROV PDU as JSON."""
    return {
        "ft": int(pdu.ft),
        "lt": int(pdu.lt),
        "recovered": int(pdu.recovered),
        "status": None if pdu.status is None else status_to_json(pdu.status),
        "isn": pdu.isn,
        "ci": int(pdu.ci),
        "itsn": pdu.itsn,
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


def frame_to_json(data: bytes, framing: str = "auto", direction: str = "auto") -> dict[str, Any]:
    """Describe one frame; DecodeError only when ``data`` is not a frame at all.

    ``framing`` is ``umci``, ``paper``, ``waframe``, ``dcmac``, or ``auto``: the
    first whose CRC matches, trying DcMac last (it is only in captures of the original).
    """
    data = bytes(data)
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

ModeName = Literal["manual", "stabilize", "depth_hold", "pos_hold", "guided", "unknown"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _NoOrderJ(_Strict):
    type: Literal["none"]


class _MoveJ(_Strict):
    type: Literal["move"]
    x: int = 0
    y: int = 0
    z: int = 0
    r: int = 0
    arm: bool = False
    disarm: bool = False
    mode: ModeName = "manual"


class _KeepOrientationJ(_Strict):
    type: Literal["keep_orientation"]
    heading_deg: int


class _HoldChannelJ(_Strict):
    type: Literal["hold_channel"]
    seconds: int


class _ImageSettingsJ(_Strict):
    type: Literal["image_settings"]
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)
    shift: int = 0
    mono: bool = True
    size_bytes: int


class _DisableKeepOrientationJ(_Strict):
    type: Literal["disable_keep_orientation"]


class _GoToJ(_Strict):
    type: Literal["goto"]
    x_m: float
    y_m: float
    z_m: float
    heading_deg: int


class _SticksJ(_Strict):
    type: Literal["sticks"]
    x: int = 0
    y: int = 0
    z: int = 0
    r: int = 0


class _ImageBurstJ(_Strict):
    type: Literal["image_burst"]
    #: indices of the trunks the operator holds
    have: list[Annotated[int, Field(ge=0, le=63)]] = []


_OrderJ = Annotated[
    _NoOrderJ
    | _MoveJ
    | _KeepOrientationJ
    | _HoldChannelJ
    | _ImageSettingsJ
    | _DisableKeepOrientationJ
    | _GoToJ
    | _ImageBurstJ
    | _SticksJ,
    Field(discriminator="type"),
]


class _OperatorPduJ(_Strict):
    eisn: int = 0
    ic: int = 0
    rit: int = 0
    oid: int = 0
    clo: int = 0
    pp: int = 0
    order: _OrderJ


class _StatusJ(_Strict):
    ready: bool = True
    eoid: int = 0
    loc: bool = False
    hold_heading: bool = False
    armed: bool = False
    mode: ModeName = "manual"
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    heading_deg: int = 0
    roll_deg: int = 0
    pitch_deg: int = 0
    poll_echo: int = 0


class _RovPduJ(_Strict):
    ft: int = 0
    lt: int = 0
    recovered: int = 0
    #: None for the status-less PDUs that follow the first one of a burst transmission
    status: _StatusJ | None
    isn: int = 0
    ci: int = 0
    itsn: int = 0
    trunk_hex: str = ""


class _MacJ(_Strict):
    type: Literal["sync", "rts", "cts", "data"]
    ack_mask: int = 0
    size_bytes: int = 0
    payload_hex: str = ""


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


def _order_from_json(o: _OrderJ) -> Order:
    if isinstance(o, _MoveJ):
        return Move(o.x, o.y, o.z, o.r, o.arm, o.disarm, NavMode[o.mode.upper()])
    if isinstance(o, _KeepOrientationJ):
        return KeepOrientation(o.heading_deg)
    if isinstance(o, _HoldChannelJ):
        return HoldChannel(o.seconds)
    if isinstance(o, _ImageSettingsJ):
        return ImageSettings(o.roi, o.shift, o.mono, o.size_bytes)
    if isinstance(o, _DisableKeepOrientationJ):
        return DisableKeepOrientation()
    if isinstance(o, _GoToJ):
        return GoTo(o.x_m, o.y_m, o.z_m, o.heading_deg)
    if isinstance(o, _SticksJ):
        return Sticks(o.x, o.y, o.z, o.r)
    if isinstance(o, _ImageBurstJ):
        return ImageBurst(sum(1 << k for k in set(o.have)))
    return NoOrder()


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
        op = _OperatorPduJ.model_validate(pdu)
        return encode_operator_pdu(
            OperatorPdu(
                order=_order_from_json(op.order),
                oid=op.oid,
                clo=bool(op.clo),
                pp=bool(op.pp),
                eisn=op.eisn,
                ic=bool(op.ic),
                rit=op.rit,
            )
        )
    rov = _RovPduJ.model_validate(pdu)
    s = rov.status
    trunk = _hex(rov.trunk_hex, "pdu.trunk_hex")
    status = None if s is None else RovStatus(
        s.ready, s.eoid, s.loc, s.hold_heading, s.armed, NavMode[s.mode.upper()],
        s.x_m, s.y_m, s.z_m, s.heading_deg, s.roll_deg, s.pitch_deg, bool(s.poll_echo),
    )  # fmt: skip
    return encode_rov_pdu(
        RovPdu(
            status,
            bool(rov.ft),
            bool(rov.lt),
            rov.isn,
            bool(rov.ci),
            rov.itsn,
            trunk,
            bool(rov.recovered),
        )
    )


def _pydantic_message(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        path = ".".join(str(p) for p in err["loc"])
        parts.append(f"{path or 'frame'}: {err['msg']}")
    return "; ".join(parts)


def frame_from_json(obj: Any) -> bytes:
    """The frame bytes an object of :func:`frame_to_json`'s shape describes.

    ``length`` and ``crc_ok`` may be present (output of a decode): a ``length`` that
    does not match the payload is an error, ``crc_ok`` is ignored (the CRC written is
    always right). EncodeError names what is wrong.
    """
    try:
        frame_j = _FrameJ.model_validate(obj)
        if frame_j.framing == "dcmac":
            return _dcmac_from_json(frame_j)
        payload = b"" if frame_j.pdu is None else _payload_from_json(frame_j.pdu, frame_j.direction)
    except ValidationError as exc:
        raise EncodeError(_pydantic_message(exc)) from None
    if frame_j.length is not None and frame_j.length != len(payload):
        raise EncodeError(
            f"{frame_j.length} does not match the {len(payload)}-byte PDU", field="length"
        )
    return encode_frame(Frame(payload, frame_j.src, frame_j.dst), frame_j.framing)
