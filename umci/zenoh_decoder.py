"""A decoder plugin for the ``zenoh`` CLI (PyPI ``zenoh-cli``).

Registered under the entry point group ``zenoh_cli.codecs.decoders`` as ``umci``, so::

    zenoh subscribe -k 'umci/**' --decoder umci

prints every GPLI frame as the JSON of ``umci frame decode`` and every structured
(msgpack) payload as JSON. The CLI gives a decoder the key and the payload only, so
the key (through :func:`umci.keys.parse`) tells a frame from a structured payload.
The decoder never raises: what it cannot read is shown as an ``error`` with the raw
bytes, since a tool watching a link must keep going.
"""

from __future__ import annotations

import base64
import datetime
import json
import math
from typing import Any

import msgpack

from umci import keys
from umci.errors import DecodeError
from umci.frame_json import frame_to_json

#: Deeper structures are cut: JSON encoders recurse, and a 2 KB msgpack sample can
#: nest a thousand levels (msgpack's own limit is 1,024).
MAX_DEPTH = 32


def _timestamp(ts: msgpack.Timestamp) -> dict[str, Any]:
    """A msgpack Timestamp (extension type -1): its parts and, when a date can hold it, UTC."""
    out: dict[str, Any] = {"seconds": ts.seconds, "nanoseconds": ts.nanoseconds}
    try:
        when = datetime.datetime.fromtimestamp(ts.seconds, datetime.timezone.utc)
    except (OverflowError, OSError, ValueError):  # beyond year 1..9999
        out["utc"] = None
    else:
        out["utc"] = f"{when:%Y-%m-%dT%H:%M:%S}.{ts.nanoseconds:09d}Z"
    return {"timestamp": out}


def _jsonable(value: Any, depth: int = 0) -> Any:
    """msgpack's types as JSON's: bytes as hex, map keys as strings, extensions spelled out.

    Everything msgpack can unpack has a JSON form here (a float that is not finite as
    its name, since strict JSON has no NaN), so the line printed is always valid JSON.
    """
    if depth > MAX_DEPTH:
        return {"error": f"nested deeper than {MAX_DEPTH}"}
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).hex()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, msgpack.Timestamp):
        return _timestamp(value)
    if isinstance(value, msgpack.ExtType):
        return {"ext": value.code, "hex": value.data.hex()}
    if isinstance(value, dict):
        return {_key(k, depth): _jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, depth + 1) for v in value]
    return value


def _key(key: Any, depth: int) -> str:
    """A map key as JSON's string (msgpack allows any hashable: ints, bytes, tuples...)."""
    shown = _jsonable(key, depth + 1)
    return shown if isinstance(shown, str) else json.dumps(shown, separators=(",", ":"))


def decode_payload(key: str, payload: bytes) -> dict[str, Any] | Any:
    """The JSON value shown for ``payload`` published on ``key``."""
    parsed = keys.parse(str(key))
    frames = parsed is not None and (
        parsed.kind is keys.KeyKind.SIMNET_FRAME
        or (parsed.kind is keys.KeyKind.GPLI and parsed.stream is not keys.GpliStream.STATE)
    )
    if frames:
        try:
            return frame_to_json(payload)
        except DecodeError as exc:
            return {"error": str(exc), "hex": payload.hex()}
    try:
        # Tuples for arrays, so that an array can be a map key as msgpack allows; a
        # string that is not UTF-8 is shown with replacement characters, not refused.
        value = msgpack.unpackb(
            payload, raw=False, strict_map_key=False, use_list=False, unicode_errors="replace"
        )
    except (ValueError, msgpack.UnpackException, TypeError) as exc:
        reason = str(exc) or type(exc).__name__
        return {"error": f"not msgpack: {reason}", "base64": base64.b64encode(payload).decode()}
    return _jsonable(value)


def decode(key: Any, payload: bytes) -> str:
    """The entry point zenoh-cli calls: one line of JSON for one sample."""
    return json.dumps(decode_payload(str(key), bytes(payload)), separators=(",", ":"))
