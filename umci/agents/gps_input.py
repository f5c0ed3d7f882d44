"""An external fix of the vehicle (acoustic or visual, in the local frame) as ``GPS_INPUT``.

ArduSub takes a position from outside through its MAVLink GPS driver (``GPS_TYPE`` 14),
which wants latitude, longitude and GPS time, as the original system's fake fixes gave
it; this module converts a local NED position around a configured origin, pure: the
fix and the UTC time in, the message out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from umci.stack.recovery import Position

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
#: The origin of the original system's fake GPS fixes (the CIRTESU tank, Castellón).
ORIGINAL_ORIGIN = (39.993428, -0.068574)
#: GPS time started on 1980-01-06, and runs 18 s ahead of UTC since 2017.
GPS_EPOCH_UNIX_S = 315964800
GPS_LEAP_S = 18
WEEK_S = 7 * 24 * 3600
#: GPS_INPUT fields the fix does not carry: altitude (the depth sensor has it),
#: velocities and accuracies, as the original's fake fixes.
GPS_IGNORE: int = (
    mavlink.GPS_INPUT_IGNORE_FLAG_ALT
    | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
    | mavlink.GPS_INPUT_IGNORE_FLAG_VEL_VERT
    | mavlink.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
    | mavlink.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
    | mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
)
#: What the fix claims: a 3D fix from ten satellites, dilutions of one.
SATELLITES = 10
DOP = 1.0


@dataclass(frozen=True)
class GeoOrigin:
    """Where the local NED frame's origin is on the WGS84 ellipsoid."""

    lat_deg: float = ORIGINAL_ORIGIN[0]
    lon_deg: float = ORIGINAL_ORIGIN[1]
    alt_m: float = 0.0


def ned_to_geodetic(position: Position, origin: GeoOrigin) -> tuple[float, float, float]:
    """Latitude, longitude (degrees) and altitude (m) of a local NED position.

    The tangent-plane approximation with the ellipsoid's radii of curvature at the
    origin: its error grows as the square of the distance, about a centimetre at
    one kilometre, far below any underwater fix.
    """
    lat0 = math.radians(origin.lat_deg)
    w = math.sqrt(1 - WGS84_E2 * math.sin(lat0) ** 2)
    meridian = WGS84_A_M * (1 - WGS84_E2) / w**3 + origin.alt_m
    prime = (WGS84_A_M / w + origin.alt_m) * math.cos(lat0)
    return (
        origin.lat_deg + math.degrees(position.north_m / meridian),
        origin.lon_deg + math.degrees(position.east_m / prime),
        origin.alt_m - position.down_m,
    )


def gps_week(unix_s: float) -> tuple[int, int]:
    """GPS week number and milliseconds into the week at ``unix_s``."""
    gps_s = unix_s - GPS_EPOCH_UNIX_S + GPS_LEAP_S
    week, into = divmod(gps_s, WEEK_S)
    return int(week), int(into * 1000)


def gps_input(position: Position, origin: GeoOrigin, unix_s: float) -> Any:
    """The ``GPS_INPUT`` message of a fix at ``position``, stamped with UTC time ``unix_s``."""
    lat, lon, alt = ned_to_geodetic(position, origin)
    week, week_ms = gps_week(unix_s)
    return mavlink.MAVLink_gps_input_message(
        int(unix_s * 1e6), 0, GPS_IGNORE, week_ms, week, mavlink.GPS_FIX_TYPE_3D_FIX,
        round(lat * 1e7), round(lon * 1e7), alt, DOP, DOP,
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, SATELLITES,
    )  # fmt: skip
