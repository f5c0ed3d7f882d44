"""Operator orders: the bodies that follow the order control byte of an operator PDU.

Each order is a frozen dataclass in physical units (metres, degrees, seconds) with
the field table of its body. The layouts are the original V2 ones bit for bit,
mixed endianness included: KeepOrientation's heading and the image size are big
endian, GoTo's fields little endian.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import ClassVar

from umci.errors import DecodeError, EncodeError
from umci.stack.bits import Field, Layout, flag, reserved


class OrderType(enum.IntEnum):
    """The 4-bit order type (OT).

    0..6 are the original's; 7 was its "order incoming", never used, and stays free so
    that captures of the original decode as they did. 8 and 9 are UMCI's own; 10..15
    are reserved.
    """

    NONE = 0
    MOVE = 1
    KEEP_ORIENTATION = 2
    HOLD_CHANNEL = 3
    IMAGE_SETTINGS = 4
    DISABLE_KEEP_ORIENTATION = 5
    GOTO = 6
    IMAGE_BURST = 8
    STICKS = 9

    @property
    def label(self) -> str:
        """The name used in JSON (``move``, ``keep_orientation``, ...)."""
        return self.name.lower()


class NavMode(enum.IntEnum):
    """The 3-bit flight mode of Move orders and of the ROV status (6 and 7 are reserved)."""

    MANUAL = 0
    STABILIZE = 1
    DEPTH_HOLD = 2
    POS_HOLD = 3
    GUIDED = 4
    UNKNOWN = 5

    @property
    def label(self) -> str:
        """The name used in JSON (``manual``, ``depth_hold``, ...)."""
        return self.name.lower()


#: Positions travel as int16 centimetres.
CM_PER_M = 100
POSITION_LIMIT_CM = (-(1 << 15), (1 << 15) - 1)
STICK_LIMIT = 127
HEADING_MAX_DEG = 360


def metres_to_cm(value: float, field: str) -> int:
    """Round metres to the wire's centimetres; reject what int16 cannot hold."""
    lo, hi = POSITION_LIMIT_CM
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise EncodeError(f"{value!r} is not a finite number of metres", field=field)
    if isinstance(value, float) and not math.isfinite(value):
        raise EncodeError(f"{value!r} is not a finite number of metres", field=field)
    # Bound the metres before scaling: 1e307 m scales to inf, which round() cannot take,
    # and math.isfinite() cannot take an int of 400 digits.
    near = lo / CM_PER_M - 1 <= value <= hi / CM_PER_M + 1
    cm = round(value * CM_PER_M) if near else lo - 1
    if not lo <= cm <= hi:
        raise EncodeError(
            f"{value} m is out of range {lo / CM_PER_M}..{hi / CM_PER_M} m", field=field
        )
    return cm


def cm_to_metres(value: int) -> float:
    """The metres a wire value in centimetres stands for."""
    return value / CM_PER_M


@dataclass(frozen=True)
class NoOrder:
    """Nothing to order (the PDU is only a heartbeat and an image request)."""

    TYPE: ClassVar[OrderType] = OrderType.NONE
    LAYOUT: ClassVar[Layout] = Layout("none", [])

    def fields(self) -> dict[str, int]:
        return {}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> NoOrder:
        return cls()


@dataclass(frozen=True)
class Move:
    """Teleoperation: normalised sticks (-127..127), arm/disarm requests and a flight mode.

    Not sequenced: the operator sends the latest sticks in every PDU that carries no
    high-level order, and the ROV applies each one it receives.
    """

    x: int = 0
    y: int = 0
    z: int = 0
    r: int = 0
    arm: bool = False
    disarm: bool = False
    mode: NavMode = NavMode.MANUAL

    TYPE: ClassVar[OrderType] = OrderType.MOVE
    LAYOUT: ClassVar[Layout] = Layout(
        "move",
        [
            Field("x", 8, signed=True, lo=-STICK_LIMIT, hi=STICK_LIMIT),
            Field("y", 8, signed=True, lo=-STICK_LIMIT, hi=STICK_LIMIT),
            Field("z", 8, signed=True, lo=-STICK_LIMIT, hi=STICK_LIMIT),
            Field("r", 8, signed=True, lo=-STICK_LIMIT, hi=STICK_LIMIT),
            flag("arm"),
            flag("disarm"),
            reserved(3),
            Field("mode", 3, hi=max(NavMode)),
        ],
    )

    def fields(self) -> dict[str, int]:
        return {
            "x": self.x,
            "y": self.y,
            "z": self.z,
            "r": self.r,
            "arm": self.arm,
            "disarm": self.disarm,
            "mode": self.mode,
        }

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> Move:
        return cls(
            x=values["x"],
            y=values["y"],
            z=values["z"],
            r=values["r"],
            arm=bool(values["arm"]),
            disarm=bool(values["disarm"]),
            mode=NavMode(values["mode"]),
        )


@dataclass(frozen=True)
class Sticks:
    """Teleoperation sticks alone: a Move that keeps the ROV's flight mode and arming.

    The default profile sends it instead of a Move whenever the Move would only
    repeat the mode the ROV reports and asks for no arming change: one byte less
    than a Move, which with the address byte of the ``umci`` framing makes the
    teleoperation frame as short as the original's.
    """

    x: int = 0
    y: int = 0
    z: int = 0
    r: int = 0

    TYPE: ClassVar[OrderType] = OrderType.STICKS
    LAYOUT: ClassVar[Layout] = Layout(
        "sticks",
        [
            Field(axis, 8, signed=True, lo=-STICK_LIMIT, hi=STICK_LIMIT)
            for axis in ("x", "y", "z", "r")
        ],
    )

    def fields(self) -> dict[str, int]:
        return {"x": self.x, "y": self.y, "z": self.z, "r": self.r}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> Sticks:
        return cls(x=values["x"], y=values["y"], z=values["z"], r=values["r"])


@dataclass(frozen=True)
class KeepOrientation:
    """Hold a heading (degrees, 0..360, NED: 0 north, clockwise)."""

    heading_deg: int

    TYPE: ClassVar[OrderType] = OrderType.KEEP_ORIENTATION
    LAYOUT: ClassVar[Layout] = Layout(
        "keep_orientation", [Field("heading_deg", 16, hi=HEADING_MAX_DEG)]
    )

    def fields(self) -> dict[str, int]:
        return {"heading_deg": self.heading_deg}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> KeepOrientation:
        return cls(heading_deg=values["heading_deg"])


@dataclass(frozen=True)
class HoldChannel:
    """Let the ROV stream image trunks on its own for ``seconds`` while the operator is silent."""

    seconds: int

    TYPE: ClassVar[OrderType] = OrderType.HOLD_CHANNEL
    LAYOUT: ClassVar[Layout] = Layout("hold_channel", [Field("seconds", 8)])

    def fields(self) -> dict[str, int]:
        return {"seconds": self.seconds}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> HoldChannel:
        return cls(seconds=values["seconds"])


#: The image size a ROV codes at before any ImageSettings order (and for an order of
#: size 0): 10 trunks of 40 bytes, the MERBOTS GUI's packets setting in bytes.
DEFAULT_IMAGE_BYTES = 398


@dataclass(frozen=True)
class ImageSettings:
    """Image coder settings: ROI rectangle in pixels, ROI shift, grey or colour, size in bytes.

    ``roi`` is ``(x0, y0, x1, y1)`` with ``x0 <= x1`` and ``y0 <= y1``, each 0..1023;
    ``size_bytes`` is the size of the encoded image (its 2-byte CRC excluded).
    """

    roi: tuple[int, int, int, int] = (0, 0, 0, 0)
    shift: int = 0
    mono: bool = True
    size_bytes: int = 0

    TYPE: ClassVar[OrderType] = OrderType.IMAGE_SETTINGS
    LAYOUT: ClassVar[Layout] = Layout(
        "image_settings",
        [
            Field("x0", 10),
            Field("y0", 10),
            Field("x1", 10),
            Field("y1", 10),
            Field("shift", 4),
            reserved(3),
            flag("mono"),
            Field("size_bytes", 16),
        ],
    )

    def fields(self) -> dict[str, int]:
        if len(self.roi) != 4:
            raise EncodeError(f"{self.roi!r} is not (x0, y0, x1, y1)", field="image_settings.roi")
        x0, y0, x1, y1 = self.roi
        if not (x0 <= x1 and y0 <= y1):
            raise EncodeError(f"{self.roi!r} has x1 < x0 or y1 < y0", field="image_settings.roi")
        return {
            "x0": x0,
            "y0": y0,
            "x1": x1,
            "y1": y1,
            "shift": self.shift,
            "mono": self.mono,
            "size_bytes": self.size_bytes,
        }

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> ImageSettings:
        roi = (values["x0"], values["y0"], values["x1"], values["y1"])
        if roi[2] < roi[0] or roi[3] < roi[1]:
            raise DecodeError(
                f"ROI {roi} has x1 < x0 or y1 < y0", field="image_settings.roi", offset=offset
            )
        return cls(
            roi=roi,
            shift=values["shift"],
            mono=bool(values["mono"]),
            size_bytes=values["size_bytes"],
        )


@dataclass(frozen=True)
class DisableKeepOrientation:
    """Stop holding a heading."""

    TYPE: ClassVar[OrderType] = OrderType.DISABLE_KEEP_ORIENTATION
    LAYOUT: ClassVar[Layout] = Layout("disable_keep_orientation", [])

    def fields(self) -> dict[str, int]:
        return {}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> DisableKeepOrientation:
        return cls()


@dataclass(frozen=True)
class GoTo:
    """Go to a NED position (metres, sent as centimetres) with a heading (degrees 0..360)."""

    x_m: float
    y_m: float
    z_m: float
    heading_deg: int

    TYPE: ClassVar[OrderType] = OrderType.GOTO
    LAYOUT: ClassVar[Layout] = Layout(
        "goto",
        [
            Field("x_cm", 16, signed=True, little_endian=True),
            Field("y_cm", 16, signed=True, little_endian=True),
            Field("z_cm", 16, signed=True, little_endian=True),
            Field("heading_deg", 16, signed=True, lo=0, hi=HEADING_MAX_DEG, little_endian=True),
        ],
    )

    def fields(self) -> dict[str, int]:
        return {
            "x_cm": metres_to_cm(self.x_m, "goto.x_m"),
            "y_cm": metres_to_cm(self.y_m, "goto.y_m"),
            "z_cm": metres_to_cm(self.z_m, "goto.z_m"),
            "heading_deg": self.heading_deg,
        }

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> GoTo:
        return cls(
            x_m=cm_to_metres(values["x_cm"]),
            y_m=cm_to_metres(values["y_cm"]),
            z_m=cm_to_metres(values["z_cm"]),
            heading_deg=values["heading_deg"],
        )


@dataclass(frozen=True)
class ImageBurst:
    """Send back to back every trunk of the image in transfer that the operator lacks.

    UMCI's bulk-image order (the default profile's answer to the original's hold
    channel, which streamed each trunk once and could never repair a loss): ``have``
    has bit k set for each trunk k the operator holds, so one burst repeats exactly
    what was lost, and the next burst order, with the new bitmap, is the
    acknowledgement. The ROV packs several trunk PDUs into each transmission and
    reports ready again with the last one.
    """

    have: int = 0

    TYPE: ClassVar[OrderType] = OrderType.IMAGE_BURST
    LAYOUT: ClassVar[Layout] = Layout("image_burst", [Field("have", 64)])

    def fields(self) -> dict[str, int]:
        return {"have": self.have}

    @classmethod
    def from_fields(cls, values: dict[str, int], offset: int) -> ImageBurst:
        return cls(have=values["have"])


Order = (
    NoOrder
    | Move
    | KeepOrientation
    | HoldChannel
    | ImageSettings
    | DisableKeepOrientation
    | GoTo
    | ImageBurst
    | Sticks
)

ORDER_CLASSES: dict[OrderType, type[Order]] = {
    cls.TYPE: cls
    for cls in (
        NoOrder,
        Move,
        KeepOrientation,
        HoldChannel,
        ImageSettings,
        DisableKeepOrientation,
        GoTo,
        ImageBurst,
        Sticks,
    )
}


def encode_order(order: Order) -> bytes:
    """The body bytes of ``order`` (what follows the control byte)."""
    if type(order) not in ORDER_CLASSES.values():
        raise EncodeError(f"{order!r} is not an order", field="order")
    return order.LAYOUT.pack(order.fields())


def decode_order(order_type: int, data: bytes, offset: int) -> Order:
    """Decode the body of an order of type ``order_type`` found at ``data[offset:]``."""
    try:
        cls = ORDER_CLASSES[OrderType(order_type)]
    except ValueError:
        raise DecodeError(
            f"order type {order_type} is reserved", field="control.ot", offset=offset - 1
        ) from None
    values = cls.LAYOUT.unpack(data, offset)
    return cls.from_fields(values, offset)
