"""The msgpack payloads of UMCI's structured keys, declared once.

Frames travel as their own bytes; everything else (poses, device states, channel
events, frame metadata in attachments) is a msgpack map with the names below, sent
with the Zenoh encoding ``application/msgpack`` so generic tools can show it.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack

from umci.errors import DecodeError
from umci.stack.recovery import Position

#: The Zenoh encoding of every structured payload.
MSGPACK = "application/msgpack"


def pack(value: dict[str, Any]) -> bytes:
    """A map as msgpack."""
    return bytes(msgpack.packb(value, use_bin_type=True))


def unpack(data: bytes) -> dict[str, Any]:
    """A msgpack map; DecodeError for anything else."""
    try:
        value = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except (ValueError, msgpack.UnpackException, TypeError) as exc:
        raise DecodeError(f"not msgpack: {exc}", field="payload", offset=0) from None
    if not isinstance(value, dict):
        raise DecodeError(f"a msgpack {type(value).__name__}, not a map", field="payload")
    return value


def encode_pose(position: Position, yaw_deg: float = 0.0) -> bytes:
    """``<node>/nav/pose``: NED metres and heading in degrees."""
    return pack(
        {
            "north_m": position.north_m,
            "east_m": position.east_m,
            "down_m": position.down_m,
            "yaw_deg": yaw_deg,
        }
    )


def is_finite_number(value: object) -> bool:
    """An int or float (msgpack's: at most 64 bits) that is finite; not a boolean, nor a
    string that ``float`` would parse."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def decode_pose(data: bytes) -> Position:
    """The position in a ``<node>/nav/pose`` payload; DecodeError if it is not one.

    Each coordinate must be a finite number (an int or a float, not a string that
    ``float`` would parse, nor a boolean): a NaN position would make every distance
    NaN. A huge finite one (1e308 m) is a position, only out of every modem's range.
    """
    value = unpack(data)
    coordinates = []
    for name in ("north_m", "east_m", "down_m"):
        number = value.get(name)
        if not is_finite_number(number):
            raise DecodeError(f"{name} must be a finite number, not {number!r:.40}", field="pose")
        coordinates.append(float(number))  # type: ignore[arg-type]
    return Position(*coordinates)
