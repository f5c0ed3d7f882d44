"""The ROV -> operator PDU: info byte, status, trunk info byte, image trunk.

::

    byte 0       FT:1 | LT:1 | RC:1 | STATUS LENGTH:5  first trunk, last trunk, recovered,
                                                       status length (12, or 0)
    bytes 1..12  status (:mod:`umci.stack.status`)
    byte 13      ISN:1 | CI:1 | ITSN:6                 image sequence bit (echoes EISN),
                                                       image cancelled, trunk index
    bytes 14..   the trunk's bytes (none when no image is being sent)

A status length of 0 (no status bytes; the trunk info is byte 1) is UMCI's: the PDUs
after the first of one burst transmission (:class:`umci.stack.orders.ImageBurst`)
leave out the status the first one already carries, 12 bytes of every 87 on the S100.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from umci.errors import DecodeError, EncodeError
from umci.stack.bits import Field, Form, Layout, bit
from umci.stack.frame import MAX_PAYLOAD
from umci.stack.status import STATUS_SIZE, RovStatus, decode_status, encode_status

#: Bit 5 is unused in the original (always 0); the default profile sets it in the
#: replies that follow a link-loss recovery, so the operator sees the ROV retraced.
INFO = Layout(
    "info", [bit("ft"), bit("lt"), bit("recovered"), Field("status_len", 5, form=Form.COMPUTED)]
)
TRUNK_INFO = Layout("trunk_info", [Field("isn", 1), bit("ci"), Field("itsn", 6)])
HEADER_SIZE = INFO.size + STATUS_SIZE + TRUNK_INFO.size
#: The header of a PDU without status.
BARE_HEADER_SIZE = INFO.size + TRUNK_INFO.size
#: The largest trunk one frame can carry.
MAX_TRUNK = MAX_PAYLOAD - HEADER_SIZE


@dataclass(frozen=True)
class RovPdu:
    """What a ROV sends in reply to each operator PDU: its status and one image trunk."""

    #: None in the status-less PDUs of a burst (status length 0).
    status: RovStatus | None = field(default_factory=RovStatus)
    ft: bool = False
    lt: bool = False
    isn: int = 0
    ci: bool = False
    itsn: int = 0
    trunk: bytes = b""
    recovered: bool = False


def encode_rov_pdu(pdu: RovPdu) -> bytes:
    """The bytes of ``pdu``; EncodeError names the field that does not fit."""
    if len(pdu.trunk) > MAX_TRUNK:
        raise EncodeError(f"{len(pdu.trunk)} bytes is more than {MAX_TRUNK}", field="trunk")
    status = b"" if pdu.status is None else encode_status(pdu.status)
    return (
        INFO.pack_object(pdu, status_len=len(status))
        + status
        + TRUNK_INFO.pack_object(pdu)
        + bytes(pdu.trunk)
    )


def decode_rov_pdu(data: bytes) -> RovPdu:
    """Parse a ROV PDU that fills ``data``; DecodeError otherwise."""
    data = bytes(data)
    info = INFO.read(data, 0)
    status_len = info.pop("status_len")
    if status_len not in (0, STATUS_SIZE):
        raise DecodeError(
            f"status length {status_len}, expected {STATUS_SIZE} or 0",
            field="info.status_len",
            offset=0,
        )
    status = decode_status(data, INFO.size) if status_len else None
    trunk_info = TRUNK_INFO.read(data, INFO.size + status_len)
    trunk_at = INFO.size + status_len + TRUNK_INFO.size
    # A status-less PDU has room for 12 bytes more, but its trunk belongs to an image
    # whose trunks all have one length, and the first PDU of every transmission
    # carries the status: no trunk is longer than MAX_TRUNK, which the encoder holds to.
    if len(data) - trunk_at > MAX_TRUNK:
        raise DecodeError(
            f"{len(data) - trunk_at} bytes is more than {MAX_TRUNK}", field="trunk", offset=trunk_at
        )
    return RovPdu(status=status, trunk=data[trunk_at:], **info, **trunk_info)
