"""The ArduSub parameters of the simulated vehicle, served over the parameter protocol.

Names, meanings, defaults and MAVLink types are ArduSub 4.5's (``ArduSub/Parameters.cpp``,
``Parameters.h``), so that a ground station or script that reads or sets them on a real
vehicle does the same here. The set is what the simulation implements plus what ground
stations read on connect; those the model fixes (its frame, its speeds and
accelerations) are read-only and hold the model's own figures, so that a ground station
shows what the simulated vehicle really does. Values are floats on the wire, an integer
parameter's value cast to a float (ArduPilot's "C cast" encoding, which the vehicle
announces in AUTOPILOT_VERSION).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from umci.errors import UmciError
from umci.models.vehicle import Axis, VehicleParams

#: Failsafe actions of FS_PILOT_INPUT and FS_GCS_ENABLE.
FS_DISABLED, FS_WARN, FS_DISARM = 0, 1, 2

#: Telemetry streams and their default rates (Hz), the role of ArduPilot's SRx_ parameters.
DEFAULT_RATES = {"ATTITUDE": 10.0, "LOCAL_POSITION_NED": 10.0, "VFR_HUD": 4.0, "SYS_STATUS": 1.0}

#: ARMING_CHECK bits (ArduPilot's ``AP_Arming``): every check, the barometer's.
ARMING_CHECK_ALL, ARMING_CHECK_BARO = 1 << 0, 1 << 1

#: ArduSub's top climb and dive rate in the depth-hold modes (cm/s), PILOT_SPEED_UP's
#: default: far above the model's own top heave speed, which therefore limits it.
PILOT_VELZ_MAX = 500


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its default, the values it may take, its MAVLink type
    (``MAV_PARAM_TYPE_<kind>``, ArduPilot's ``AP_Int8`` ... ``AP_Float``) and whether a
    ground station may change it."""

    name: str
    default: float
    minimum: float
    maximum: float
    kind: str = "REAL32"
    doc: str = ""
    read_only: bool = False

    def accepts(self, value: float) -> bool:
        return self.minimum <= value <= self.maximum

    def coerce(self, value: float) -> float:
        """The value as stored: integer parameters hold whole numbers."""
        return value if self.kind == "REAL32" else float(round(value))


def _model_figure(name: str, value: float, kind: str, doc: str) -> ParamSpec:
    """A read-only parameter that states a figure of the model."""
    return ParamSpec(name, value, value, value, kind, f"{doc} (read-only: the model's)", True)


_MODEL = VehicleParams()
_CM = 100.0


def _accel_cm(axis: Axis) -> float:
    """An axis's acceleration from rest at full thrust (cm/s/s)."""
    return round(axis.max_thrust / axis.inertia * _CM)


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "SYSID_THISMAV", 1, 1, 255, "INT16",
        "this vehicle's MAVLink system id (read at start: set it with --param)",
    ),
    ParamSpec(
        "SYSID_MYGCS", 255, 1, 255, "INT16",
        "system id of the GCS whose heartbeats the GCS failsafe watches",
    ),
    ParamSpec(
        "ARMING_CHECK", ARMING_CHECK_ALL, 0, 0x7FFFFFFF, "INT32",
        "pre-arm checks: bit 0 all, bit 1 the barometer (the depth sensor), the only "
        "sensor the simulation can fail (SIM_BARO_DISABLE); 0 none",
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
        "FS_PILOT_INPUT", FS_DISARM, 0, 2, "INT8",
        "pilot-input failsafe when no MANUAL_CONTROL arrives: 0 disabled, 1 warn, 2 disarm",
    ),
    ParamSpec(
        "FS_PILOT_TIMEOUT", 3.0, 0.1, 10.0,
        doc="seconds without MANUAL_CONTROL before the pilot-input failsafe",
    ),
    ParamSpec(
        "PILOT_SPEED_UP", PILOT_VELZ_MAX, 20, 500, "INT16",
        "top climb rate the heave stick asks in ALT_HOLD and POSHOLD (cm/s)",
    ),
    ParamSpec(
        "PILOT_SPEED_DN", 0, 0, 500, "INT16",
        "top dive rate the heave stick asks in ALT_HOLD and POSHOLD (cm/s; 0: PILOT_SPEED_UP)",
    ),
    ParamSpec(
        "SIM_BARO_DISABLE", 0, 0, 1, "INT8",
        "SITL's fault injection: 1 makes the depth sensor (a barometer) unhealthy, so that "
        "arming is refused unless forced or ARMING_CHECK skips it",
    ),
    _model_figure(
        "PILOT_SPEED", round(_MODEL.surge.top_speed * _CM), "INT16",
        "top horizontal speed (cm/s)",
    ),
    _model_figure(
        "PILOT_ACCEL_Z", _accel_cm(_MODEL.heave), "INT16", "vertical acceleration (cm/s/s)"
    ),
    _model_figure(
        "WPNAV_SPEED", round(_MODEL.surge.top_speed * _CM), "REAL32",
        "GUIDED horizontal speed (cm/s)",
    ),
    _model_figure(
        "WPNAV_SPEED_UP", round(_MODEL.heave.top_speed * _CM), "REAL32",
        "GUIDED climb rate (cm/s)",
    ),
    _model_figure(
        "WPNAV_SPEED_DN", round(_MODEL.heave.top_speed * _CM), "REAL32",
        "GUIDED dive rate (cm/s)",
    ),
    _model_figure(
        "WPNAV_ACCEL", _accel_cm(_MODEL.surge), "REAL32", "GUIDED horizontal acceleration (cm/s/s)"
    ),
    _model_figure("FRAME_CONFIG", 1, "INT8", "frame: 1 Vectored, the BlueROV2's"),
    _model_figure("SURFACE_DEPTH", 0, "REAL32", "depth reading at the surface (cm)"),
)  # fmt: skip
#: The specs by name.
BY_NAME = {spec.name: spec for spec in SPECS}


class Params:
    """Current values, by name and by index (the order of :data:`SPECS`)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self.specs = BY_NAME
        self.values = {spec.name: float(spec.default) for spec in SPECS}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise UmciError(self.explain(name, value))

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def names(self) -> list[str]:
        return list(self.values)

    def set(self, name: str, value: float) -> bool:
        """Set a parameter; False (and no change) if unknown, read-only or out of range."""
        spec = self.specs.get(name)
        if spec is None or spec.read_only or not spec.accepts(value):
            return False
        self.values[name] = spec.coerce(value)
        return True

    def explain(self, name: str, value: float) -> str:
        """Why :meth:`set` refused ``value``."""
        spec = self.specs.get(name)
        if spec is None:
            return f"unknown parameter {name!r} (known: {', '.join(self.values)})"
        if spec.read_only:
            return f"{name} is read-only: the simulated vehicle's {spec.default:g}"
        return f"{name} = {value:g} is out of range {spec.minimum:g}..{spec.maximum:g}"

    def value_message(self, name: str) -> Any:
        """PARAM_VALUE for one parameter."""
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        kind = getattr(mavlink, f"MAV_PARAM_TYPE_{self.specs[name].kind}")
        index = self.names().index(name)
        return mavlink.MAVLink_param_value_message(
            name.encode(), self.values[name], kind, len(self.values), index
        )
