"""Operator orders: the bodies that follow the order control byte of an operator PDU.

Each order is a frozen dataclass in physical units (metres, degrees, seconds) with
the field table of its body. The layouts are the original V2 ones bit for bit,
mixed endianness included: KeepOrientation's heading and the image size are big
endian, GoTo's fields little endian. A table also names the attribute each field
carries (with its scale and enum), so the codec below, the JSON of ``umci frame``
and the client command validators all derive from it: a new order is its class and
its place in the :data:`Order` union (docs/protocol.md, "Adding a field or an order").
"""

from __future__ import annotations

import enum
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from umci.errors import DecodeError, EncodeError
from umci.stack.bits import CENTIMETRES, Field, Form, Layout, Rule, flag, reserved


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
CM_PER_M = CENTIMETRES.per_unit
POSITION_LIMIT_CM = (-(1 << 15), (1 << 15) - 1)
STICK_LIMIT = 127
HEADING_MAX_DEG = 360


@dataclass(frozen=True)
class NoOrder:
    """Nothing to order (the PDU is only a heartbeat and an image request)."""

    TYPE: ClassVar[OrderType] = OrderType.NONE
    LAYOUT: ClassVar[Layout] = Layout("none", [])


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
            Field("mode", 3, hi=max(NavMode), enum=NavMode),
        ],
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


@dataclass(frozen=True)
class KeepOrientation:
    """Hold a heading (degrees, 0..360, NED: 0 north, clockwise)."""

    heading_deg: int

    TYPE: ClassVar[OrderType] = OrderType.KEEP_ORIENTATION
    LAYOUT: ClassVar[Layout] = Layout(
        "keep_orientation", [Field("heading_deg", 16, hi=HEADING_MAX_DEG)]
    )


@dataclass(frozen=True)
class HoldChannel:
    """Let the ROV stream image trunks on its own for ``seconds`` while the operator is silent."""

    seconds: int

    TYPE: ClassVar[OrderType] = OrderType.HOLD_CHANNEL
    LAYOUT: ClassVar[Layout] = Layout("hold_channel", [Field("seconds", 8)])


#: The image size a ROV codes at before any ImageSettings order (and for an order of
#: size 0): 10 trunks of 40 bytes, the MERBOTS GUI's packets setting in bytes.
DEFAULT_IMAGE_BYTES = 398


#: The ROI's corners, in the order of ``ImageSettings.roi``.
ROI_CORNERS = ("x0", "y0", "x1", "y1")


def _roi_out_of_order(v: Mapping[str, int]) -> str | None:
    """An ROI is a rectangle: its first corner is the lower one on both axes."""
    if v["x0"] <= v["x1"] and v["y0"] <= v["y1"]:
        return None
    return f"{tuple(v[c] for c in ROI_CORNERS)} has x1 < x0 or y1 < y0"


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
            *(Field(corner, 10, attr="roi", item=k) for k, corner in enumerate(ROI_CORNERS)),
            Field("shift", 4),
            reserved(3),
            flag("mono"),
            Field("size_bytes", 16),
        ],
        rules=(Rule("roi", _roi_out_of_order, "x0 ≤ x1, y0 ≤ y1"),),
    )


@dataclass(frozen=True)
class DisableKeepOrientation:
    """Stop holding a heading."""

    TYPE: ClassVar[OrderType] = OrderType.DISABLE_KEEP_ORIENTATION
    LAYOUT: ClassVar[Layout] = Layout("disable_keep_orientation", [])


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
            *(
                Field(
                    f"{a}_cm", 16, signed=True, little_endian=True, attr=f"{a}_m", scale=CENTIMETRES
                )
                for a in "xyz"
            ),
            Field("heading_deg", 16, signed=True, lo=0, hi=HEADING_MAX_DEG, little_endian=True),
        ],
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
    LAYOUT: ClassVar[Layout] = Layout("image_burst", [Field("have", 64, form=Form.BITSET)])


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

#: Each order class by its type, read from the union above: a new order is its class,
#: its member of :class:`OrderType` and its place in ``Order``.
ORDER_CLASSES: dict[OrderType, type[Order]] = {cls.TYPE: cls for cls in typing.get_args(Order)}


def encode_order(order: Order) -> bytes:
    """The body bytes of ``order`` (what follows the control byte)."""
    if type(order) not in ORDER_CLASSES.values():
        raise EncodeError(f"{order!r} is not an order", field="order")
    return order.LAYOUT.pack_object(order)


def decode_order(order_type: int, data: bytes, offset: int) -> Order:
    """Decode the body of an order of type ``order_type`` found at ``data[offset:]``."""
    try:
        cls = ORDER_CLASSES[OrderType(order_type)]
    except ValueError:
        raise DecodeError(
            f"order type {order_type} is reserved", field="control.ot", offset=offset - 1
        ) from None
    return cls(**cls.LAYOUT.read(data, offset))
