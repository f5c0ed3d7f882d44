"""The 12-byte ROV status carried by every ROV PDU (the original ``HROVMessageV2``).

::

    byte 0      RD:1 EOID:1 LOC:1 HH:1 ARM:1 MODE:3   ready, expected order id, last order
                                                      cancelled, holding heading, armed, mode
    bytes 1..6  X, Y, Z: int16 little endian, centimetres, NED (north, east, down)
    bytes 7..11 heading:9 (degrees 0..360) | roll:13 | pitch:13 (two's complement
                degrees) | PE:1 | 4 unused bits, one MSB-first bitstream

``PE`` (poll echo, unused and 0 in the original) repeats the ``PP`` bit of the
operator PDU this status answers, so an operator that polled again before a late
reply arrived can tell that reply from the answer to its latest poll.

The original sign-extends the 13-bit angles with the wrong mask; here the layout's
signed fields are sign-extended over their whole range.
"""

from __future__ import annotations

from dataclasses import dataclass

from umci.stack.bits import CENTIMETRES, Field, Layout, bit, flag, reserved
from umci.stack.orders import HEADING_MAX_DEG, NavMode

ANGLE_LIMIT_DEG = 180

STATUS = Layout(
    "status",
    [
        flag("ready"),
        Field("eoid", 1),
        flag("loc"),
        flag("hold_heading"),
        flag("armed"),
        Field("mode", 3, hi=max(NavMode), enum=NavMode),
        *(
            Field(f"{a}_cm", 16, signed=True, little_endian=True, attr=f"{a}_m", scale=CENTIMETRES)
            for a in "xyz"
        ),
        Field("heading_deg", 9, hi=HEADING_MAX_DEG),
        Field("roll_deg", 13, signed=True, lo=-ANGLE_LIMIT_DEG, hi=ANGLE_LIMIT_DEG),
        Field("pitch_deg", 13, signed=True, lo=-ANGLE_LIMIT_DEG, hi=ANGLE_LIMIT_DEG),
        bit("poll_echo"),
        reserved(4),
    ],
)
STATUS_SIZE = STATUS.size


@dataclass(frozen=True)
class RovStatus:
    """What a ROV reports about itself, in metres and degrees (the attributes of :data:`STATUS`)."""

    ready: bool = True
    eoid: int = 0
    loc: bool = False
    hold_heading: bool = False
    armed: bool = False
    mode: NavMode = NavMode.MANUAL
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    heading_deg: int = 0
    roll_deg: int = 0
    pitch_deg: int = 0
    #: The PP bit of the operator PDU this status answers.
    poll_echo: bool = False


def encode_status(status: RovStatus) -> bytes:
    """The 12 bytes of ``status``."""
    return STATUS.pack_object(status)


def decode_status(data: bytes, offset: int = 0) -> RovStatus:
    """The status at ``data[offset:]``."""
    return RovStatus(**STATUS.read(data, offset))
