"""The few ArduSub parameters the simulated vehicle has, served over the parameter protocol.

Names, meanings and defaults are ArduSub's, so that a ground station or script that
sets them on a real vehicle sets them here too; values are floats on the wire
(ArduPilot's ``PARAM_FLOAT`` convention), integers rounded when set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from umci.errors import UmciError

#: Failsafe actions of FS_PILOT_INPUT and FS_GCS_ENABLE.
FS_DISABLED, FS_WARN, FS_DISARM = 0, 1, 2

#: Telemetry streams and their default rates (Hz), the role of ArduPilot's SRx_ parameters.
DEFAULT_RATES = {"ATTITUDE": 10.0, "LOCAL_POSITION_NED": 10.0, "VFR_HUD": 4.0, "SYS_STATUS": 1.0}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its default, the values it may take and its MAVLink type
    (``MAV_PARAM_TYPE_<kind>``)."""

    name: str
    default: float
    minimum: float
    maximum: float
    kind: str = "REAL32"
    doc: str = ""

    def accepts(self, value: float) -> bool:
        return self.minimum <= value <= self.maximum

    def coerce(self, value: float) -> float:
        """The value as stored: integer parameters hold whole numbers."""
        return value if self.kind == "REAL32" else float(round(value))


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "FS_PILOT_INPUT", FS_DISARM, 0, 2, "INT8",
        "pilot-input failsafe when no MANUAL_CONTROL arrives: 0 disabled, 1 warn, 2 disarm",
    ),
    ParamSpec(
        "FS_PILOT_TIMEOUT", 3.0, 0.1, 10.0,
        doc="seconds without MANUAL_CONTROL before the pilot-input failsafe",
    ),
    ParamSpec(
        "FS_GCS_ENABLE", FS_DISARM, 0, 2, "INT8",
        "GCS failsafe when the GCS's heartbeats stop: 0 disabled, 1 warn, 2 disarm",
    ),
    ParamSpec(
        "FS_GCS_TIMEOUT", 2.5, 0.1, 120.0,
        doc="seconds without a GCS heartbeat before the GCS failsafe",
    ),
    ParamSpec(
        "SYSID_MYGCS", 255, 1, 255, "UINT8",
        "system id of the GCS whose heartbeats count (arming check, GCS failsafe)",
    ),
)  # fmt: skip


class Params:
    """Current values, by name and by index (the order of :data:`SPECS`)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self.specs = {spec.name: spec for spec in SPECS}
        self.values = {spec.name: float(spec.default) for spec in SPECS}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise UmciError(self.explain(name, value))

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def names(self) -> list[str]:
        return list(self.values)

    def set(self, name: str, value: float) -> bool:
        """Set a parameter; False (and no change) if unknown or out of range."""
        spec = self.specs.get(name)
        if spec is None or not spec.accepts(value):
            return False
        self.values[name] = spec.coerce(value)
        return True

    def explain(self, name: str, value: float) -> str:
        """Why :meth:`set` refused ``value``."""
        spec = self.specs.get(name)
        if spec is None:
            return f"unknown parameter {name!r} (known: {', '.join(self.values)})"
        return f"{name} = {value:g} is out of range {spec.minimum:g}..{spec.maximum:g}"

    def value_message(self, name: str) -> Any:
        """PARAM_VALUE for one parameter."""
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        kind = getattr(mavlink, f"MAV_PARAM_TYPE_{self.specs[name].kind}")
        index = self.names().index(name)
        return mavlink.MAVLink_param_value_message(
            name.encode(), self.values[name], kind, len(self.values), index
        )
