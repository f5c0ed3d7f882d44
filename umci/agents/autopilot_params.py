"""How the ROV agent's autopilot adapter talks to ArduSub and flies it: one frozen record,
shared by the sans-IO core (:mod:`umci.agents.autopilot_core`) and its driver
(:mod:`umci.agents.autopilot`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from umci.agents.gps_input import GeoOrigin
from umci.agents.guidance import GuidanceGains
from umci.stack.orders import NavMode


@dataclass(frozen=True)
class AutopilotParams:
    """How the adapter talks to the autopilot and flies it."""

    #: Fly go-to targets in ArduSub's GUIDED mode; False flies them with the position
    #: controller over MANUAL_CONTROL (also what happens once GUIDED is refused).
    use_guided: bool = True
    #: The mode the position controller flies in: one that obeys MANUAL_CONTROL, and
    #: holds depth when the heave effort is zero, so buoyancy needs no integral.
    controller_mode: NavMode = NavMode.DEPTH_HOLD
    source_system: int = 255
    source_component: int = 0
    heartbeat_interval_s: float = 1.0
    control_interval_s: float = 0.1
    #: How often the driver reads its connection.
    poll_interval_s: float = 0.02
    gps_interval_s: float = 0.25
    #: An external fix older than this is not sent: better no GPS than a frozen one.
    gps_stale_s: float = 1.0
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    #: A go-to target counts as reached this close (the recovery tolerance is 0.5 m).
    arrival_m: float = 0.3
    #: COMMAND_LONG: wait this long for the ACK, this many times.
    command_timeout_s: float = 1.0
    command_attempts: int = 3
    #: After an arm/disarm asked by a Move, Moves asking again are ignored this long.
    command_retry_s: float = 3.0
    #: A go-to falls back to the controller if GUIDED is not (back) in the heartbeat by then.
    guided_timeout_s: float = 5.0
    #: No position for this long: the position controller stops (neutral sticks).
    state_stale_s: float = 1.0
    #: Rate asked of ATTITUDE, LOCAL_POSITION_NED and VFR_HUD (0: leave the autopilot's).
    stream_hz: float = 10.0
    gains: GuidanceGains = field(default_factory=GuidanceGains)
