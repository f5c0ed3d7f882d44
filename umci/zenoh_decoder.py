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
import json
from typing import Any

import msgpack

from umci import keys
from umci.errors import DecodeError
from umci.frame_json import frame_to_json


def _jsonable(value: Any) -> Any:
    """msgpack's types as JSON's: bytes as hex, map keys as strings."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).hex()
    if isinstance(value, dict):
        return {str(_jsonable(k)): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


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
        return _jsonable(msgpack.unpackb(payload, raw=False, strict_map_key=False))
    except (ValueError, msgpack.UnpackException, TypeError):
        return {"error": "not msgpack", "base64": base64.b64encode(payload).decode()}


def decode(key: Any, payload: bytes) -> str:
    """The entry point zenoh-cli calls: one line of JSON for one sample."""
    return json.dumps(decode_payload(str(key), bytes(payload)), separators=(",", ":"))
