"""The operator -> ROV PDU: image request flags, order control byte, order body.

::

    byte 0   EISN:1 | IC:1 | RIT:6      expected image sequence bit, "image cancel seen",
                                        requested image trunk (lowest one missing)
    byte 1   OID:1 | CLO:1 | PP:1 | -:1 | OT:4   order id bit, cancel last order, poll
                                                 parity, order type
    byte 2.. order body (0..8 bytes, by OT; see :mod:`umci.stack.orders`)

``PP`` (unused and 0 in the original) toggles with every PDU the operator sends a
ROV; the ROV's status echoes it (``PE``), so a reply to an older poll is told apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from umci.errors import DecodeError
from umci.stack.bits import Field, Form, Layout, bit, reserved
from umci.stack.orders import NoOrder, Order, OrderType, decode_order, encode_order

IMAGE_FLAGS = Layout("image_flags", [Field("eisn", 1), bit("ic"), Field("rit", 6)])
ORDER_CONTROL = Layout(
    "control",
    [
        Field("oid", 1),
        bit("clo"),
        bit("pp"),
        reserved(1),
        Field("ot", 4, hi=max(OrderType), form=Form.COMPUTED),
    ],
)
HEADER_SIZE = IMAGE_FLAGS.size + ORDER_CONTROL.size


@dataclass(frozen=True)
class OperatorPdu:
    """What the operator sends every cycle: an image request and (maybe) an order."""

    order: Order = field(default_factory=NoOrder)
    oid: int = 0
    clo: bool = False
    eisn: int = 0
    ic: bool = False
    rit: int = 0
    #: Poll parity: toggles with every PDU; the reply's status echoes it.
    pp: bool = False


def encode_operator_pdu(pdu: OperatorPdu) -> bytes:
    """The bytes of ``pdu``; EncodeError names the field that does not fit."""
    body = encode_order(pdu.order)
    return IMAGE_FLAGS.pack_object(pdu) + ORDER_CONTROL.pack_object(pdu, ot=pdu.order.TYPE) + body


def decode_operator_pdu(data: bytes) -> OperatorPdu:
    """Parse an operator PDU that fills ``data`` exactly; DecodeError otherwise."""
    data = bytes(data)
    flags = IMAGE_FLAGS.read(data, 0)
    control = ORDER_CONTROL.read(data, IMAGE_FLAGS.size)
    order = decode_order(control.pop("ot"), data, HEADER_SIZE)
    end = HEADER_SIZE + order.LAYOUT.size
    if len(data) != end:
        raise DecodeError(
            f"{len(data) - end} bytes after the {order.TYPE.label} order", field="pdu", offset=end
        )
    return OperatorPdu(order=order, **flags, **control)
