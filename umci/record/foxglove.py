"""The channels that make a record open in Foxglove with no configuration.

Beside the raw channels (each key's payload as published), the recorder writes what
Foxglove's panels read, in the schemas as published by the ``foxglove-sdk`` package
(protobuf, each schema registered from ``get_schema()``, each message from
``encode()``):

* ``foxglove/rov/<addr>/image``: ``foxglove.CompressedImage`` (PNG) of each prefix and
  whole image the operator rendered;
* ``foxglove/<node>/pose``: ``foxglove.PoseInFrame`` in the local ``ned`` frame, from a
  simulated vehicle's true pose, and ``foxglove/rov/<addr>/pose`` from each status
  (where the ROV says it is); both also as ``foxglove.FrameTransform`` on
  ``foxglove/tf`` (``ned`` -> ``<node>`` and ``ned`` -> ``rov<addr>``), for the 3D panel;
* ``foxglove/log``: ``foxglove.Log`` of the operator's events (link lost and restored,
  node up, recovery, image dropped) and of orders that failed or were cancelled;
* statuses and order updates as JSON (``foxglove/rov/<addr>/status``, ``/orders``),
  for the plot and table panels.

Everything here reads samples anyone on the router could have put, so a payload that
is not what its key should carry is skipped, never raised.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import foxglove.messages as fm

from umci import keys
from umci.console.fleet import plain
from umci.errors import DecodeError
from umci.runtime import messages

#: The local frame every pose is in: metres north, east and down of the scenario's origin.
FRAME = "ned"
#: The kinds of key whose samples give Foxglove messages.
SOURCES = frozenset({
    keys.KeyKind.ROV_IMAGE, keys.KeyKind.POSE, keys.KeyKind.ROV_STATUS,
    keys.KeyKind.ROV_ORDERS, keys.KeyKind.ROV_EVENTS,
})  # fmt: skip
#: Events that are warnings in the log panel (the others are information).
WARNINGS = frozenset({"link_lost", "recovered"})


def _stamp(log_time_ns: int) -> fm.Timestamp:
    return fm.Timestamp(log_time_ns // 1_000_000_000, log_time_ns % 1_000_000_000)


def _yaw(heading_deg: float) -> fm.Quaternion:
    """A rotation about the down axis by the heading (NED: clockwise from north)."""
    half = math.radians(heading_deg) / 2
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _finite(*values: object) -> bool:
    return all(messages.is_finite_number(v) for v in values)


class FoxgloveTap:
    """Turns recorded samples into Foxglove messages (see the module)."""

    def __init__(self, write: Callable[[str, Any, bytes, int], None]):
        """``write(topic, schema, data, log_time_ns)``: schema is a foxglove Schema, or
        None for a JSON channel."""
        self._write = write

    def sample(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """One recorded sample; writes what it is for Foxglove, if anything."""
        parsed = keys.parse(key)
        if parsed is None:
            return
        kind = parsed.kind
        if kind not in SOURCES:
            return
        try:
            value = messages.unpack(payload)
        except DecodeError:
            return
        stamp = _stamp(log_time_ns)
        if kind is keys.KeyKind.ROV_IMAGE:
            self._image(parsed.addr, value, stamp, log_time_ns)
        elif kind is keys.KeyKind.POSE and parsed.node is not None:
            north, east, down = (value.get(k) for k in ("north_m", "east_m", "down_m"))
            yaw = value.get("yaw_deg", 0.0)
            if _finite(north, east, down, yaw):
                self._pose(f"foxglove/{parsed.node}/pose", parsed.node,
                           (north, east, down, yaw), stamp, log_time_ns)  # fmt: skip
        elif kind is keys.KeyKind.ROV_STATUS:
            self._json(f"foxglove/rov/{parsed.addr}/status", value, log_time_ns)
            north, east, down = (value.get(k) for k in ("x_m", "y_m", "z_m"))
            heading = value.get("heading_deg", 0)
            if _finite(north, east, down, heading):
                self._pose(f"foxglove/rov/{parsed.addr}/pose", f"rov{parsed.addr}",
                           (north, east, down, heading), stamp, log_time_ns)  # fmt: skip
        elif kind is keys.KeyKind.ROV_ORDERS:
            self._json(f"foxglove/rov/{parsed.addr}/orders", value, log_time_ns)
            state = value.get("state")
            if state in ("failed", "cancelled"):
                order = value.get("order")
                label = order.get("type") if isinstance(order, dict) else None
                text = f"order {value.get('ticket')} ({label}) {state}: {value.get('reason', '')}"
                level = fm.LogLevel.Error if state == "failed" else fm.LogLevel.Info
                self._log(level, text, f"rov{parsed.addr}", stamp, log_time_ns)
        elif kind is keys.KeyKind.ROV_EVENTS:
            event = value.get("event")
            if isinstance(event, str):
                fields = {k: v for k, v in value.items() if k not in ("event", "t")}
                text = f"{event} {json.dumps(plain(fields), sort_keys=True)}"
                level = fm.LogLevel.Warning if event in WARNINGS else fm.LogLevel.Info
                self._log(level, text[:500], f"rov{parsed.addr}", stamp, log_time_ns)

    def _image(self, addr: int | None, value: dict[str, Any], stamp: fm.Timestamp,
               log_time_ns: int) -> None:  # fmt: skip
        png = value.get("png")
        if not isinstance(png, bytes) or not png.startswith(b"\x89PNG"):
            return
        image = fm.CompressedImage(timestamp=stamp, frame_id=f"rov{addr}", data=png, format="png")
        self._write(f"foxglove/rov/{addr}/image", fm.CompressedImage.get_schema(),
                    image.encode(), log_time_ns)  # fmt: skip

    def _pose(self, topic: str, child: str, where: tuple[Any, ...], stamp: fm.Timestamp,
              log_time_ns: int) -> None:  # fmt: skip
        north, east, down, heading = (float(v) for v in where)
        position = fm.Vector3(x=north, y=east, z=down)
        rotation = _yaw(heading)
        pose = fm.PoseInFrame(
            timestamp=stamp, frame_id=FRAME, pose=fm.Pose(position=position, orientation=rotation)
        )
        self._write(topic, fm.PoseInFrame.get_schema(), pose.encode(), log_time_ns)
        transform = fm.FrameTransform(
            timestamp=stamp, parent_frame_id=FRAME, child_frame_id=child,
            translation=position, rotation=rotation,
        )  # fmt: skip
        self._write("foxglove/tf", fm.FrameTransform.get_schema(), transform.encode(), log_time_ns)

    def _log(self, level: Any, text: str, name: str, stamp: fm.Timestamp,
             log_time_ns: int) -> None:  # fmt: skip
        entry = fm.Log(timestamp=stamp, level=level, message=text, name=name)
        self._write("foxglove/log", fm.Log.get_schema(), entry.encode(), log_time_ns)

    def _json(self, topic: str, value: dict[str, Any], log_time_ns: int) -> None:
        self._write(topic, None, json.dumps(plain(value)).encode(), log_time_ns)
