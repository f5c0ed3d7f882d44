"""Scenarios: the swarm, its nodes, its links and the modems behind them, as data.

A scenario file (YAML, ``deploy/*.yaml``) says which nodes exist, where they start,
which vehicle and camera each ROV drives, and which modem joins which nodes. Every
runtime reads the same :class:`Scenario`: the simulator takes the channel models
from it, a node its address and links, the routing layer its next-hop tree. So
everything that can be checked is checked here, once, at load time, and a mistake
is reported as ``FILE:LINE: PATH: MESSAGE (got VALUE)`` for the person who wrote
the file, never as a stack trace later on a robot.

Loading is two-stage. Pydantic checks the shape of every field and reports all
field errors at once; then the scenario's semantic checks (unique names and
addresses, a topology that is a tree rooted at the operator, ...) run and stop at
the first problem, since later ones often follow from it.
"""

from __future__ import annotations

import difflib
import enum
import json
import math
import os
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from importlib import resources
from itertools import pairwise
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import ErrorDetails

from umci import keys
from umci.errors import ConfigError
from umci.expr import compile_expr
from umci.stack.frame import FORMATS
from umci.stack.orders import CM_PER_M, POSITION_LIMIT_CM

#: The operator's address; ROVs have 1..14.
OPERATOR_ADDRESS = 0
#: The broadcast address of the 4-bit address fields: no node may have it.
BROADCAST_ADDRESS = 15
#: The frame's length byte bounds a frame payload.
MAX_MTU_BYTES = 255

#: A modem's latency stays within this many jitter deviations of its typical value.
JITTER_BOUND_SIGMAS = 4.0
#: Beam attenuation of blue light in clear ocean water (1/m), and its growth per NTU.
CLEAR_WATER_ATTENUATION_PER_M = 0.05
TURBIDITY_ATTENUATION = 0.2

#: Scenarios shipped in the package (``umci/scenarios/<name>.yaml``).
PACKAGED_SCENARIOS = ("twinbot", "merbots")
#: The scenario ``umci swarm`` runs with no file.
DEFAULT_SCENARIO = "twinbot"


def _not_a_flag(value: object) -> object:
    """Refuse a boolean where a number belongs: pydantic's lax mode takes ``true`` as 1.

    Only booleans: a number YAML reads as a string (``1e-6``, which YAML 1.1 does not
    take for a float) still converts, as it always has.
    """
    if isinstance(value, bool):
        raise ValueError("a number is needed here, not true or false")
    return value


# Numbers are never booleans and booleans never numbers (a strict bool refuses ``1``
# and ``"yes"``; YAML has already read yes and no as booleans).
Number = Annotated[float, BeforeValidator(_not_a_flag)]
PositiveFloat = Annotated[float, BeforeValidator(_not_a_flag), Field(gt=0)]
NonNegativeFloat = Annotated[float, BeforeValidator(_not_a_flag), Field(ge=0)]
Integer = Annotated[int, BeforeValidator(_not_a_flag)]
PositiveInt = Annotated[int, BeforeValidator(_not_a_flag), Field(gt=0)]
Flag = Annotated[bool, Field(strict=True)]

#: A pose must be one the wire can carry: a ROV's status and a GoTo hold each NED
#: coordinate as an int16 of centimetres, so -327.68..327.67 m from the operator's
#: modem is the site every scenario lives in (TWINBOT's ROVs are 150 m out). Beyond
#: it a ROV could not report where it is, and 1e308 m overflows the channel models.
POSITION_MIN_M = POSITION_LIMIT_CM[0] / CM_PER_M
POSITION_MAX_M = POSITION_LIMIT_CM[1] / CM_PER_M
#: Headings are degrees; one turn either way covers every way of writing one.
HEADING_LIMIT_DEG = 360.0
#: A camera's side in pixels: DEBT's header carries up to 4096 (12 bits of width - 1),
#: and below 16 pixels the wavelet has no level to decompose.
CAMERA_MIN_PX = 16
CAMERA_MAX_PX = 4096
CameraSide = Annotated[int, BeforeValidator(_not_a_flag), Field(ge=CAMERA_MIN_PX, le=CAMERA_MAX_PX)]
#: More frames a second than a camera delivers would only spin the ROV's pipeline.
CAMERA_MAX_FPS = 60.0


class Medium(str, enum.Enum):
    """What carries a link's bits: it decides the physics the simulator applies."""

    ACOUSTIC = "acoustic"
    RF = "rf"
    OPTICAL = "optical"


class Role(str, enum.Enum):
    """A node is the one operator on the surface or one of the ROVs."""

    OPERATOR = "operator"
    ROV = "rov"


class _LocatedError(ValueError):
    """A problem found by a validator, with its place relative to the model validated.

    Pydantic reports a validator's ``ValueError`` at the model (or field) being
    validated; ``path`` goes on from there (``("address",)`` inside ``nodes[2]``), so
    that the report can name the exact field and find its line in the file.
    """

    def __init__(self, message: str, path: Sequence[str | int] = (), value: object = None):
        super().__init__(message)
        self.path = tuple(path)
        self.value = value


class _Model(BaseModel):
    """Base of the scenario models: unknown fields are errors, loaded values immutable.

    ``extra="forbid"`` turns a misspelt key into an error instead of a silently
    ignored default; frozen models can be shared by every component of a runtime.
    Infinity and NaN are refused: no distance, rate or size can be either.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class GilbertElliott(_Model):
    """Bit errors in bursts: the two-state channel of Gilbert (1960) and Elliott (1963).

    The channel a receiver hears is, at each bit, in a good state or a bad one, and
    moves between them as a Markov chain, one step per bit period: from good to bad
    with probability p, from bad back to good with probability r. A bit is wrong
    with probability ``good_ber`` in the good state (Elliott's addition; Gilbert's
    good state was error-free) and ``bad_ber`` in the bad one. A burst is one stay in
    the bad state: it lasts 1/r bits on average (``mean_burst_bits``), and holds
    ``bad_ber`` x 1/r errors on average.

    The modem's ``ber`` is the long-run rate, the one a long measurement sees:
    ber = pi x bad_ber + (1 - pi) x good_ber, with pi = p / (p + r) the share of time
    in the bad state. So a scenario states the rate (and ``umci sim --ber`` changes
    it) in the same terms for both error models, and the chain follows from it:
    r = 1 / mean_burst_bits, pi = (ber - good_ber) / (bad_ber - good_ber),
    p = r x pi / (1 - pi). A rate below ``good_ber`` or above what bursts of that
    length can give (pi at most L / (L + 1), where p reaches 1) has no chain.
    """

    #: Mean length of a burst (a stay in the bad state), in bits; at least one.
    mean_burst_bits: Annotated[float, BeforeValidator(_not_a_flag), Field(ge=1)]
    #: Probability that a bit is wrong in the bad state: 0.5 is a receiver that has
    #: lost the signal and reads noise.
    bad_ber: Annotated[float, BeforeValidator(_not_a_flag), Field(gt=0, le=1)] = 0.5
    #: Probability that a bit is wrong in the good state (0: Gilbert's model).
    good_ber: Annotated[float, BeforeValidator(_not_a_flag), Field(ge=0, lt=1)] = 0.0

    @model_validator(mode="after")
    def _bad_is_worse(self) -> GilbertElliott:
        """The bad state must err more: else a burst is no burst, and with equal rates
        the long-run rate would fix no share of bad time."""
        if self.good_ber >= self.bad_ber:
            raise _LocatedError(
                f"good_ber must be below bad_ber ({self.bad_ber:g}): the bad state is the "
                "one that errs more",
                ("good_ber",),
                self.good_ber,
            )
        return self

    @property
    def max_ber(self) -> float:
        """The highest long-run rate: the bad state for L / (L + 1) of the time (p = 1)."""
        length = self.mean_burst_bits
        return self.good_ber + (self.bad_ber - self.good_ber) * length / (length + 1)

    def refusal(self, ber: float) -> str | None:
        """Why no chain of these bursts has the long-run rate ``ber``, or None if one has."""
        if ber < self.good_ber:
            return (
                f"a bit error rate of {ber:g} is below good_ber ({self.good_ber:g}): "
                "the good state alone errs more often"
            )
        if ber > self.max_ber:
            return (
                f"a bit error rate of {ber:g} is more than bursts of "
                f"{self.mean_burst_bits:g} bits at bad_ber {self.bad_ber:g} can give: at most "
                f"{self.max_ber:.6g} (bad_ber for L / (L + 1) of the time, L = mean_burst_bits)"
            )
        return None

    def transitions(self, ber: float) -> tuple[float, float]:
        """(p, r): the per-bit probabilities of entering and of leaving the bad state
        that give the long-run rate ``ber``. A rate without a chain (a distance where
        an expression leaves the window :meth:`refusal` describes) gets its nearest
        end: no bad state below ``good_ber``, p = 1 above :attr:`max_ber`."""
        leave = 1.0 / self.mean_burst_bits
        share = (ber - self.good_ber) / (self.bad_ber - self.good_ber)
        share = min(max(share, 0.0), 1.0 / (1.0 + leave))
        return min(leave * share / (1.0 - share), 1.0), leave


class ModemModel(_Model):
    """The channel model of one kind of modem, as the simulator and the GLL use it.

    The fields follow the original simulator's custom device and channel
    (``reference/original-umci.md`` §5.2): airtime from the bit rate, a fixed
    intrinsic delay before each transmission, jitter, propagation time per metre,
    a range window outside which nothing is received, and a bit error rate, whose
    errors fall independently of each other (the original's model) or in bursts
    (``bursts``).
    """

    medium: Medium
    bit_rate_bps: PositiveFloat
    intrinsic_delay_ms: NonNegativeFloat
    jitter_ms: NonNegativeFloat = 0.0
    #: How much a transmission's latency jitter follows the modem's previous one: the
    #: jitters are an AR(1) process of this lag-one correlation, each still of
    #: deviation ``jitter_ms``. 0: independent, the original simulator's model.
    jitter_correlation: Annotated[float, BeforeValidator(_not_a_flag), Field(ge=0, lt=1)] = 0.0
    propagation_ms_per_m: NonNegativeFloat
    min_range_m: NonNegativeFloat = 0.0
    max_range_m: PositiveFloat
    #: A constant in [0, 1] or an expression of the distance ``m`` in metres: the
    #: long-run bit error rate, whichever way the errors fall.
    ber: float | str = 0.0
    #: None: bit errors independent of each other, as the original simulator drew
    #: them; else they come in bursts, from a Gilbert-Elliott channel.
    bursts: GilbertElliott | None = None
    #: 2048 B is the original simulator's default TX FIFO.
    tx_fifo_bytes: PositiveInt = 2048
    half_duplex: Flag = True
    #: Largest frame payload: the frame's length byte.
    mtu_bytes: Annotated[int, BeforeValidator(_not_a_flag), Field(ge=1, le=MAX_MTU_BYTES)] = (
        MAX_MTU_BYTES
    )
    #: The device does its own medium access (EvoLogics), so UMCI's TDMA only paces it.
    own_mac: Flag = False
    #: Bytes the modem needs after each packet and sends with it (the S100's CR LF).
    terminator_bytes: Annotated[int, BeforeValidator(_not_a_flag), Field(ge=0, le=8)] = 0
    #: Water turbidity (NTU): shortens an optical link's range (see effective_max_range_m).
    turbidity_ntu: NonNegativeFloat = 0.0
    #: The rate its driver feeds it a packet over the serial line, when the modem sends
    #: only once the packet's terminator has arrived and that feeding takes a while
    #: (a slow serial line, or a driver that paces every byte at the air rate, as the
    #: original S100 driver did; None: the packet is handed over at once, as
    #: ``umci link s100`` does when it fits the TX FIFO). A TDMA slot allows for it.
    feed_bps: PositiveFloat | None = None

    @property
    def jitter_bound_ms(self) -> float:
        """The most a modem's latency strays from its typical value: 4 jitter deviations.

        The simulator draws jitter from a normal cut there, so a TDMA slot that waits
        this long for a reply cannot overlap the next one.
        """
        return JITTER_BOUND_SIGMAS * self.jitter_ms

    @property
    def effective_max_range_m(self) -> float:
        """The range the medium allows: ``max_range_m``, shortened by turbidity for light.

        Light's beam attenuation grows with turbidity, about c = 0.05 + 0.2 NTU per
        metre from clear ocean to turbid coastal water, and an optical link's range
        scales with 1 / c: ``max_range_m`` holds in clear water, half of it at
        0.25 NTU, a tenth at 2.25 NTU.
        """
        if self.medium is not Medium.OPTICAL or not self.turbidity_ntu:
            return self.max_range_m
        clear = CLEAR_WATER_ATTENUATION_PER_M
        return self.max_range_m * clear / (clear + TURBIDITY_ATTENUATION * self.turbidity_ntu)

    @field_validator("ber", mode="before")
    @classmethod
    def _ber_shape(cls, value: object) -> float | str:
        """Accept a number or an expression that compiles; the range is checked later."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ValueError(
                "ber must be a number in [0, 1] or an expression of the distance m in metres"
            )
        if isinstance(value, str):
            compile_expr(value)
            return value
        return float(value)

    @model_validator(mode="after")
    def _check_ranges(self) -> ModemModel:
        """The range window must be a window and the BER a probability over all of it."""
        if self.max_range_m < self.min_range_m:
            raise _LocatedError(
                f"max_range_m must not be below min_range_m ({self.min_range_m:g} m)",
                ("max_range_m",),
                self.max_range_m,
            )
        ber = self.ber_function()
        # Sampled, not proven: enough to catch a sign error or a unit slip.
        for distance in (0.0, self.max_range_m / 2, self.max_range_m):
            try:
                rate = ber(distance)
            except (ArithmeticError, ValueError) as exc:
                raise _LocatedError(
                    f"bit error rate cannot be evaluated at m = {distance:g}: {exc}",
                    ("ber",),
                    self.ber,
                ) from None
            if not 0.0 <= rate <= 1.0:  # also false for NaN
                raise _LocatedError(
                    f"bit error rate must be in [0, 1] at every distance, "
                    f"but is {rate:g} at m = {distance:g}",
                    ("ber",),
                    self.ber,
                )
            refusal = None if self.bursts is None else self.bursts.refusal(rate)
            if refusal is not None:
                where = f" (at m = {distance:g})" if isinstance(self.ber, str) else ""
                raise _LocatedError(refusal + where, ("ber",), self.ber)
        return self

    def ber_function(self) -> Callable[[float], float]:
        """The bit error rate as a function of distance in metres.

        Compiles the expression on each call: call it once per modem and keep it.
        """
        if isinstance(self.ber, str):
            return compile_expr(self.ber)
        constant = self.ber
        return lambda _distance_m: constant


#: Built-in modems, from the design's table and the reference §5.4. A scenario's
#: ``modems:`` entries are merged over these (``base:`` names the one to start from).
MODEM_CATALOGUE: Mapping[str, ModemModel] = MappingProxyType(
    {
        # The S100 RF modem of the MERBOTS experiment (the paper's values).
        "s100": ModemModel(
            medium=Medium.RF,
            bit_rate_bps=1900,
            intrinsic_delay_ms=85.28,
            jitter_ms=13.2,
            # The speed of light: 1 / 3e8 m/s = 3.336e-9 s/m = 3.336e-6 ms/m. The
            # design's table says "3.3e-9 ms/m", which is the value in seconds per metre.
            propagation_ms_per_m=3.336e-6,
            min_range_m=0.5,
            max_range_m=5,
            ber=0.0,
            tx_fifo_bytes=500,
            half_duplex=True,
            mtu_bytes=MAX_MTU_BYTES,
            own_mac=False,
            terminator_bytes=2,
        ),
        # EvoLogics S2CR acoustic modem, burst data mode; it runs its own medium access.
        "s2cr-burst": ModemModel(
            medium=Medium.ACOUSTIC,
            bit_rate_bps=1620,
            intrinsic_delay_ms=443,
            jitter_ms=413,
            propagation_ms_per_m=0.67,  # sound in water, about 1500 m/s
            min_range_m=0,
            max_range_m=3500,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=MAX_MTU_BYTES,
            own_mac=True,
        ),
        # The same modem, messages carried on D-MAC acknowledgements: slow, and an
        # instant message holds at most 64 bytes.
        "s2cr-ack": ModemModel(
            medium=Medium.ACOUSTIC,
            bit_rate_bps=100,
            intrinsic_delay_ms=443,
            jitter_ms=444,
            propagation_ms_per_m=0.67,
            min_range_m=0,
            max_range_m=3500,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=64,
            own_mac=True,
        ),
        # Blue-light optical modem: fast and short, less in turbid water.
        "vlc": ModemModel(
            medium=Medium.OPTICAL,
            bit_rate_bps=1_000_000,
            intrinsic_delay_ms=0.1,
            jitter_ms=0.05,
            propagation_ms_per_m=4.4e-6,  # light in water, n = 1.33: 2.25e8 m/s
            min_range_m=0,
            max_range_m=20,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=MAX_MTU_BYTES,
            own_mac=False,
        ),
    }
)


class Pose(_Model):
    """A position in the local NED frame (metres; yaw in degrees from north).

    The static or initial pose of a node: channel models compute distances from it
    until a simulated vehicle publishes where it really is.
    """

    north_m: Number = 0.0
    east_m: Number = 0.0
    down_m: Number = 0.0
    yaw_deg: Number = 0.0

    @field_validator("north_m", "east_m", "down_m")
    @classmethod
    def _on_site(cls, value: float) -> float:
        """A position the status and GoTo can carry (see :data:`POSITION_MIN_M`)."""
        if not POSITION_MIN_M <= value <= POSITION_MAX_M:
            raise ValueError(
                f"must be within {POSITION_MIN_M:g}..{POSITION_MAX_M:g} m of the operator's "
                f"modem: a status and a GoTo carry positions as int16 centimetres"
            )
        return value

    @field_validator("yaw_deg")
    @classmethod
    def _one_turn(cls, value: float) -> float:
        if not -HEADING_LIMIT_DEG <= value <= HEADING_LIMIT_DEG:
            raise ValueError(
                f"must be within -{HEADING_LIMIT_DEG:g}..{HEADING_LIMIT_DEG:g} degrees"
            )
        return value

    def distance_to(self, other: Pose) -> float:
        """Straight-line distance in metres, as the channel models use it."""
        return math.dist(
            (self.north_m, self.east_m, self.down_m), (other.north_m, other.east_m, other.down_m)
        )


#: pymavlink network connection strings, e.g. ``udpin:0.0.0.0:14550``.
_MAVLINK_NETWORK = re.compile(r"^(?:udpin|udpout|udp|tcpin|tcp):[A-Za-z0-9._-]+:(\d{1,5})$")
#: A serial device, optionally with a baud rate: ``/dev/ttyACM0,115200``.
_MAVLINK_SERIAL = re.compile(r"^/dev/[A-Za-z0-9._:/+-]+(?:,[1-9]\d*)?$")


class Vehicle(_Model):
    """The autopilot a ROV agent drives over MAVLink (ArduSub, or the simulated one)."""

    #: A pymavlink connection string.
    mavlink: str
    #: Whether ``umci swarm`` starts a simulated vehicle behind ``mavlink``.
    simulated: Flag = True
    #: Fly GoTo orders in ArduSub's GUIDED mode; false: with UMCI's position controller
    #: over MANUAL_CONTROL (for a vehicle without a position estimate ArduSub trusts).
    guided: Flag = True

    @field_validator("mavlink")
    @classmethod
    def _mavlink_shape(cls, value: str) -> str:
        """Catch a malformed connection string now rather than when the ROV starts."""
        network = _MAVLINK_NETWORK.match(value)
        if network and 1 <= int(network.group(1)) <= 65535:
            return value
        if _MAVLINK_SERIAL.match(value):
            return value
        raise ValueError(
            "mavlink must be udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, "
            "tcpin:HOST:PORT (port 1..65535) or a serial device such as /dev/ttyACM0 "
            "or /dev/ttyACM0,115200"
        )


class Camera(_Model):
    """The ROV's camera: simulated, or anything ``cv2.VideoCapture`` opens."""

    #: ``sim``, a device index, a file path or a URL.
    source: int | str = "sim"
    width: CameraSide = 320
    height: CameraSide = 240
    fps: Annotated[float, BeforeValidator(_not_a_flag), Field(gt=0, le=CAMERA_MAX_FPS)] = 1.0

    @field_validator("source", mode="before")
    @classmethod
    def _source_shape(cls, value: object) -> int | str:
        """Only a non-negative device index or a non-empty string opens anything."""
        if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            return value
        if isinstance(value, str) and value.strip():
            return value
        raise ValueError("source must be sim, a camera index (0, 1, ...), a file path or a URL")


class Node(_Model):
    """One operator or ROV: its address on the wire, role, start pose and equipment."""

    name: str
    #: 4 bits on the wire: 0 is the operator, 1..14 the ROVs, 15 broadcast.
    address: Integer
    role: Role
    #: The ROV forwards traffic for the nodes below it (is master of a link).
    relay: Flag = False
    description: str | None = None
    pose: Pose = Field(default_factory=Pose)
    vehicle: Vehicle | None = None
    camera: Camera | None = None

    @field_validator("name")
    @classmethod
    def _name_is_key_chunk(cls, value: str) -> str:
        """Node names become parts of Zenoh keys."""
        return keys.check_name(value, "node name")

    @field_validator("address")
    @classmethod
    def _address_fits(cls, value: int) -> int:
        """An address must fit the 4-bit field and must not be the broadcast address."""
        if value == BROADCAST_ADDRESS:
            raise ValueError(
                f"address {BROADCAST_ADDRESS} is the broadcast address; give each node its "
                f"own address in 0..14 (0 is the operator)"
            )
        if not 0 <= value < BROADCAST_ADDRESS:
            raise ValueError(
                "address must be in 0..14: addresses are 4 bits on the wire, 0 is the "
                "operator and 15 broadcast"
            )
        return value

    @model_validator(mode="after")
    def _role_fits(self) -> Node:
        """Address 0 is the operator's and only the operator's; it has no vehicle."""
        if self.role is Role.OPERATOR and self.address != OPERATOR_ADDRESS:
            raise _LocatedError("the operator's address must be 0", ("address",), self.address)
        if self.role is Role.ROV and self.address == OPERATOR_ADDRESS:
            raise _LocatedError(
                f"address 0 is the operator's; give ROV {self.name} an address in 1..14",
                ("address",),
                self.address,
            )
        if self.role is Role.OPERATOR:
            for field in ("vehicle", "camera"):
                if getattr(self, field) is not None:
                    raise _LocatedError(
                        f"the operator has no {field}: {field} is for ROVs only", (field,)
                    )
        return self


class Link(_Model):
    """One medium joining two or more nodes: an acoustic channel, an RF cell, a light path.

    The master is the end nearer the operator: it polls the others (TDMA), so it is
    also their parent in the routing tree.
    """

    name: str
    modem: str
    #: Filled in from the modem when the file leaves it out.
    medium: Medium | None = None
    nodes: tuple[str, ...]
    master: str

    @field_validator("name")
    @classmethod
    def _name_is_key_chunk(cls, value: str) -> str:
        """Link names become parts of Zenoh keys."""
        return keys.check_name(value, "link name")

    @field_validator("nodes")
    @classmethod
    def _distinct_nodes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        """A link joins at least two different nodes."""
        if len(value) < 2:
            raise ValueError(f"a link joins at least two nodes, this one has {len(value)}")
        for index, name in enumerate(value):
            if name in value[:index]:
                raise _LocatedError(f"{name} is listed twice in this link", (index,), name)
        return value

    @model_validator(mode="after")
    def _master_is_member(self) -> Link:
        """The master polls the link's other nodes, so it must be on the link."""
        if self.master not in self.nodes:
            raise _LocatedError(
                f"master {self.master} is not one of the link's nodes ({', '.join(self.nodes)})",
                ("master",),
                self.master,
            )
        return self


class Scenario(_Model):
    """A whole swarm: what every runtime of UMCI is configured from.

    ``modems`` is the resolved table: the file's entries merged over
    :data:`MODEM_CATALOGUE`, plus every built-in modem a link uses.
    """

    swarm: str
    modems: dict[str, ModemModel] = Field(default_factory=dict)
    nodes: tuple[Node, ...]
    links: tuple[Link, ...] = ()

    @field_validator("swarm")
    @classmethod
    def _name_is_key_chunk(cls, value: str) -> str:
        """The swarm name is the second chunk of every key."""
        return keys.check_name(value, "swarm name")

    @model_validator(mode="before")
    @classmethod
    def _resolve(cls, data: Any) -> Any:
        """Merge the file's modems over the catalogue and give each link its medium.

        Done before field validation so that merged entries are validated as a
        whole and a resolved scenario dumps and reloads to itself. Malformed input is
        passed through untouched for field validation to report.
        """
        if not isinstance(data, dict):
            return data
        entries = {} if data.get("modems") is None else data["modems"]
        if not isinstance(entries, dict):
            return data
        resolved = {**data, "modems": _merge_modems(entries, _modem_names(data.get("links")))}
        if "links" in data:
            resolved["links"] = _with_media(data["links"], resolved["modems"])
        return resolved

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        """The checks that look at more than one field: names, references, the tree."""
        _check_nodes(self.nodes)
        _check_links(self)
        _check_tree(self)
        return self

    # Derived views. A scenario has at most 15 nodes, so linear scans are cheap and
    # keep the model plain data.

    def node(self, name: str) -> Node:
        """The node called ``name``."""
        for node in self.nodes:
            if node.name == name:
                return node
        names = ", ".join(node.name for node in self.nodes)
        raise ConfigError(f"swarm {self.swarm} has no node {name!r} (nodes: {names})")

    def node_by_address(self, address: int) -> Node | None:
        """The node with ``address``, or None: addresses come off the wire, unchecked."""
        return next((node for node in self.nodes if node.address == address), None)

    @property
    def operator(self) -> Node:
        """The one operator (validation guarantees there is exactly one)."""
        return next(node for node in self.nodes if node.role is Role.OPERATOR)

    @property
    def rovs(self) -> tuple[Node, ...]:
        """Every ROV, in file order."""
        return tuple(node for node in self.nodes if node.role is Role.ROV)

    def link(self, name: str) -> Link:
        """The link called ``name``."""
        for link in self.links:
            if link.name == name:
                return link
        names = ", ".join(link.name for link in self.links)
        raise ConfigError(f"swarm {self.swarm} has no link {name!r} (links: {names})")

    def parent(self, name: str) -> tuple[str, str] | None:
        """``(parent node, link)`` toward the operator; None for the operator."""
        self.node(name)
        for link in self.links:
            if name in link.nodes and link.master != name:
                return link.master, link.name
        return None

    def children(self, name: str) -> tuple[str, ...]:
        """The nodes ``name`` polls as master, in link then file order."""
        self.node(name)
        return tuple(
            child
            for link in self.links
            if link.master == name
            for child in link.nodes
            if child != name
        )

    def path_to(self, name: str) -> tuple[str, ...]:
        """Node names from the operator down to ``name``, both included."""
        path = [name]
        step = self.parent(name)
        while step is not None:
            path.append(step[0])
            step = self.parent(step[0])
        return tuple(reversed(path))

    def hops(self, name: str) -> int:
        """Number of links between the operator and ``name`` (0 for the operator)."""
        return len(self.path_to(name)) - 1

    def links_of(self, name: str) -> tuple[Link, ...]:
        """The links ``name`` is on, in file order."""
        self.node(name)
        return tuple(link for link in self.links if name in link.nodes)

    def modem_of(self, link_name: str) -> ModemModel:
        """The channel model of a link."""
        return self.modems[self.link(link_name).modem]


# ---------------------------------------------------------------------------------------
# Resolution of the modem table (before field validation, on raw data)


def _modem_names(links: object) -> list[str]:
    """The modem names the (raw) links use, in order; malformed entries are skipped."""
    if not isinstance(links, list):
        return []
    return [
        link["modem"]
        for link in links
        if isinstance(link, dict) and isinstance(link.get("modem"), str)
    ]


def _merge_modems(entries: dict[Any, Any], used: list[str]) -> dict[Any, Any]:
    """The file's modem entries merged over their bases, plus the built-ins ``used``."""
    table = {name: _merge_modem(name, entry) for name, entry in entries.items()}
    for name in used:
        if name not in table and name in MODEM_CATALOGUE:
            table[name] = MODEM_CATALOGUE[name]
    return table


def _merge_modem(name: object, entry: object) -> object:
    """One entry over its base: ``base:`` if given, else the built-in of the same name."""
    if not isinstance(entry, dict):
        return entry
    default_base = name if name in MODEM_CATALOGUE else None
    base = entry.get("base", default_base)
    overrides = {key: value for key, value in entry.items() if key != "base"}
    if base is None:
        return overrides
    if not isinstance(base, str) or base not in MODEM_CATALOGUE:
        raise _LocatedError(
            f"unknown base modem; the built-in modems are {', '.join(MODEM_CATALOGUE)}",
            ("modems", str(name), "base"),
            base,
        )
    return {**MODEM_CATALOGUE[base].model_dump(), **overrides}


def _with_media(links: object, table: dict[Any, Any]) -> object:
    """The (raw) links, each given its modem's medium where the file leaves it out."""
    if not isinstance(links, list):
        return links
    return [_with_medium(link, table) for link in links]


def _with_medium(link: object, table: dict[Any, Any]) -> object:
    if not isinstance(link, dict) or link.get("medium") is not None:
        return link
    modem = table.get(link["modem"]) if isinstance(link.get("modem"), str) else None
    medium = _medium_of(modem)
    # Only a valid medium is copied: a bad one is reported once, at the modem.
    return link if medium is None else {**link, "medium": medium}


def _medium_of(modem: object) -> Medium | None:
    """The medium of a (raw or validated) modem entry, if it has a valid one."""
    raw = modem.get("medium") if isinstance(modem, dict) else getattr(modem, "medium", None)
    try:
        return Medium(raw)
    except (ValueError, TypeError):
        return None


# ---------------------------------------------------------------------------------------
# Semantic checks (after field validation, on models)


def _check_nodes(nodes: tuple[Node, ...]) -> None:
    """Names and addresses are unique, and there is exactly one operator."""
    seen_names: dict[str, int] = {}
    seen_addresses: dict[int, int] = {}
    for index, node in enumerate(nodes):
        if node.name in seen_names:
            raise _LocatedError(
                f"name {node.name} is already used by nodes[{seen_names[node.name]}]",
                ("nodes", index, "name"),
                node.name,
            )
        if node.address in seen_addresses:
            first = seen_addresses[node.address]
            raise _LocatedError(
                f"address {node.address} is already used by nodes[{first}] ({nodes[first].name})",
                ("nodes", index, "address"),
                node.address,
            )
        seen_names[node.name] = index
        seen_addresses[node.address] = index
    if OPERATOR_ADDRESS not in seen_addresses:
        raise _LocatedError(
            "no operator: exactly one node must have role operator and address 0", ("nodes",)
        )


def _check_links(scenario: Scenario) -> None:
    """Link names are unique and every link names known nodes and a known modem."""
    node_names = [node.name for node in scenario.nodes]
    seen: dict[str, int] = {}
    for index, link in enumerate(scenario.links):
        if link.name in seen:
            raise _LocatedError(
                f"name {link.name} is already used by links[{seen[link.name]}]",
                ("links", index, "name"),
                link.name,
            )
        seen[link.name] = index
        for position, name in enumerate(link.nodes):
            if name not in node_names:
                raise _LocatedError(
                    f"unknown node {name}; the nodes are {', '.join(node_names)}",
                    ("links", index, "nodes", position),
                    name,
                )
        _check_modem_reference(scenario, index, link)


def _check_modem_reference(scenario: Scenario, index: int, link: Link) -> None:
    """The link's modem exists, and its medium is the one the link says."""
    modem = scenario.modems.get(link.modem)
    if modem is None:
        known = sorted(set(MODEM_CATALOGUE) | set(scenario.modems))
        raise _LocatedError(
            f"unknown modem {link.modem}; the known modems are {', '.join(known)}",
            ("links", index, "modem"),
            link.modem,
        )
    if link.medium is not modem.medium:
        raise _LocatedError(
            f"medium does not match modem {link.modem}, which is {modem.medium.value}",
            ("links", index, "medium"),
            link.medium.value if link.medium else None,
        )


def _check_tree(scenario: Scenario) -> None:
    """Masters-to-members edges form a tree rooted at the operator; relays say so."""
    index_of = {node.name: index for index, node in enumerate(scenario.nodes)}
    parents = _unique_parents(scenario, index_of)
    for node in scenario.rovs:
        _check_reaches_operator(node.name, scenario.operator.name, parents, index_of)
    for node in scenario.rovs:
        mastered = [link.name for link in scenario.links if link.master == node.name]
        if mastered and not node.relay:
            raise _LocatedError(
                f"{node.name} is master of link {mastered[0]} but relay is false",
                ("nodes", index_of[node.name], "relay"),
                node.relay,
            )


def _unique_parents(scenario: Scenario, index_of: Mapping[str, int]) -> dict[str, str]:
    """Child -> parent; each node is a non-master on at most one link, never the operator."""
    parents: dict[str, str] = {}
    via: dict[str, str] = {}
    for index, link in enumerate(scenario.links):
        for position, child in enumerate(link.nodes):
            if child == link.master:
                continue
            where = ("links", index, "nodes", position)
            if scenario.nodes[index_of[child]].role is Role.OPERATOR:
                raise _LocatedError(
                    f"the operator is the root of the tree and must be the master of "
                    f"every link it is on, not polled by {link.master}",
                    where,
                    child,
                )
            if child in parents:
                raise _LocatedError(
                    f"{child} has two parents: {parents[child]} on link {via[child]} and "
                    f"{link.master} on link {link.name}",
                    where,
                    child,
                )
            parents[child] = link.master
            via[child] = link.name
    return parents


def _check_reaches_operator(
    name: str, operator: str, parents: Mapping[str, str], index_of: Mapping[str, int]
) -> None:
    """Following parents from ``name`` ends at the operator, not in a loop or a dead end."""
    chain = [name]
    while chain[-1] in parents:
        step = parents[chain[-1]]
        if step in chain:
            # Printed parent first: "rov1 -> rov2" reads "rov1 polls rov2".
            loop = [*chain[chain.index(step) :], step]
            raise _LocatedError(
                "cycle: " + " -> ".join(reversed(loop)), ("nodes", index_of[step]), step
            )
        chain.append(step)
    top = chain[-1]
    if top != operator:
        raise _LocatedError(
            f"{top} is not connected to the operator: no link has it as a polled (non-master) node",
            ("nodes", index_of[top]),
            top,
        )


# ---------------------------------------------------------------------------------------
# Warnings: what loads but cannot work as placed
#
# A scenario can be valid and still leave a ROV silent from the first second: its link's
# two ends start farther apart than the modem reaches (or closer than its minimum), or
# the bit error rate there lets nothing through. Nothing moves a ROV that hears no
# order, so in virtual time it stays silent for the whole run. These are warnings, not
# errors: a scenario may mean it (a ROV that a pilot brings into range in real time).

#: The shortest frame on any link: the smallest framing's overhead and one payload byte.
_SHORTEST_FRAME_BITS = 8 * min(fmt.size(1) for fmt in FORMATS.values())
#: Below this chance of arriving intact, a frame "never" gets through.
_HOPELESS_FRAME_ODDS = 1e-6


def scenario_warnings(scenario: Scenario) -> list[str]:
    """One line per problem of the start poses, for ``umci config check`` and the runtimes.

    First every hop (a link's master and one of the nodes it polls) that carries
    nothing at the start: out of the modem's range window, or a bit error rate at which
    not one frame in a million arrives intact (the shortest frame, so no frame does
    better), or a rate that cannot be computed there. Then every ROV whose path to the
    operator crosses such a hop, since the operator can never hear it.
    """
    dead: dict[tuple[str, str], str] = {}
    lines: list[str] = []
    for link in scenario.links:
        modem = scenario.modems[link.modem]
        master = scenario.node(link.master)
        for name in link.nodes:
            if name == link.master:
                continue
            distance = master.pose.distance_to(scenario.node(name).pose)
            problem = _hop_problem(link.modem, modem, distance)
            if problem is not None:
                dead[(link.master, name)] = link.name
                lines.append(
                    f"link {link.name}: {name} starts {_metres(distance)} from {link.master}, "
                    f"{problem}"
                )
    for rov in scenario.rovs:
        crossed = [dead[hop] for hop in pairwise(scenario.path_to(rov.name)) if hop in dead]
        if crossed:
            verb = "carries" if len(crossed) == 1 else "carry"
            lines.append(
                f"ROV {rov.name} can never be heard: its path to the operator crosses "
                f"{', '.join(crossed)}, which {verb} nothing at the start poses"
            )
    return lines


def _metres(value: float) -> str:
    """``9.06 m``, ``0.952 m``, ``1134 m``: three figures, never an exponent."""
    return f"{value:.3g} m" if value < 1000 else f"{value:.0f} m"


def _hop_problem(name: str, modem: ModemModel, distance: float) -> str | None:
    """Why a hop ``distance`` metres long carries nothing on modem ``name``, or None."""
    reach = modem.effective_max_range_m
    if distance > reach:
        murk = f" at {modem.turbidity_ntu:g} NTU" if reach < modem.max_range_m else ""
        return f"beyond the {name} modem's range of {_metres(reach)}{murk}"
    if distance < modem.min_range_m:
        return f"closer than the {name} modem's minimum range of {_metres(modem.min_range_m)}"
    try:
        rate = modem.ber_function()(distance)
    except (ArithmeticError, ValueError) as exc:
        return f"where the {name} modem's bit error rate cannot be evaluated: {exc}"
    if math.isnan(rate):
        return f"where the {name} modem's bit error rate is not a number"
    ber = min(max(rate, 0.0), 1.0)  # as the channel takes it
    if (1.0 - ber) ** _SHORTEST_FRAME_BITS < _HOPELESS_FRAME_ODDS:  # also true for BER 1
        return f"where the {name} modem's bit error rate is {ber:g}: no frame gets through"
    return None


# ---------------------------------------------------------------------------------------
# Loading and dumping


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario file; any problem raises :class:`ConfigError`.

    Reads at most :data:`MAX_SCENARIO_BYTES` and one more byte, so a huge file (or
    ``/dev/zero``) is refused without being read.
    """
    file = Path(path)
    try:
        with file.open("rb") as stream:
            raw = stream.read(MAX_SCENARIO_BYTES + 1)
        _check_size(len(raw), str(file))
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such scenario file") from None
    except IsADirectoryError:
        raise ConfigError(f"{file}: is a directory, not a scenario file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc.strerror}") from None
    return parse_scenario(text, str(file))


def packaged_text(name: str = DEFAULT_SCENARIO) -> str:
    """A scenario file shipped in the package, as shipped (comments included)."""
    if name not in PACKAGED_SCENARIOS:
        raise ConfigError(
            f"no packaged scenario {name!r}; there are {', '.join(PACKAGED_SCENARIOS)}"
        )
    # importlib.resources, not a path next to __file__: works from a wheel or a zip.
    return (resources.files("umci") / "scenarios" / f"{name}.yaml").read_text(encoding="utf-8")


def load_packaged(name: str = DEFAULT_SCENARIO) -> Scenario:
    """A scenario shipped in the package, validated."""
    return parse_scenario(packaged_text(name), f"umci/scenarios/{name}.yaml")


def load_default() -> Scenario:
    """The embedded default scenario (TWINBOT), so that ``umci swarm`` needs no file."""
    return load_packaged(DEFAULT_SCENARIO)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Validate scenario YAML ``text``; ``source`` names it in error messages."""
    _check_size(len(text.encode("utf-8", errors="surrogatepass")), source)
    data = _load_yaml(text, source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_report(exc, data, text, source)) from None


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as YAML: every default filled in, loadable to an equal one.

    Keys come in the models' field order, so the output is stable; absent optional
    parts (a description, the operator's vehicle) are left out rather than null.
    """
    data = scenario.model_dump(mode="json", exclude_none=True)
    return yaml.dump(data, Dumper=_dumper(), sort_keys=False, allow_unicode=True, width=100)


def _is_scalar(value: object) -> bool:
    return isinstance(value, (str, int, float, bool))


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    """A list of names on one line, as a person writes it: ``[relay, iv1, inspector]``."""
    flow = all(_is_scalar(item) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _represent_dict(dumper: yaml.SafeDumper, data: dict[Any, Any]) -> yaml.Node:
    """A small mapping of scalars on one line: ``pose: {north_m: 150.0, ...}``."""
    flow = len(data) <= _FLOW_MAPPING_SIZE and all(_is_scalar(item) for item in data.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data, flow_style=flow)


#: Mappings up to this size (a pose, a vehicle, a camera) are written on one line.
_FLOW_MAPPING_SIZE = 4


def _dumper() -> type[yaml.SafeDumper]:
    """The safe dumper, writing small parts in flow style so a dump reads like a scenario.

    A fresh subclass per dump: registering representers on a shared class would be
    module-level state.
    """

    class Dumper(yaml.SafeDumper):
        pass

    Dumper.add_representer(list, _represent_list)
    Dumper.add_representer(dict, _represent_dict)
    return Dumper


# ---------------------------------------------------------------------------------------
# The YAML loader, bounded
#
# A scenario is a page of YAML: the shipped ones are 1.9 and 4.2 KB, about 150 YAML
# nodes, 4 levels deep, with no alias. A file from anyone must not cost more than a
# page does, whatever it holds, so the loader refuses (one line, FILE:LINE) what no
# scenario needs: a billion-laughs file of nested aliases (2 KB that expand to 10^8
# nodes, which every later step -- validation, the error report -- would walk), a
# nesting deep enough to exhaust the composer's recursion, an integer too long for
# int() to convert in reasonable time, and a duplicated key (PyYAML lets the last one
# win silently).

#: Largest scenario file: fifteen times the largest shipped one.
MAX_SCENARIO_BYTES = 64 * 1024
#: Most aliases (``*name``) in a file: enough to share a pose or a modem entry.
MAX_ALIASES = 32
#: Most YAML nodes once every alias is expanded (what validation walks): the largest
#: shipped scenario has about 150.
MAX_YAML_NODES = 10_000
#: Deepest nesting of mappings and sequences (a scenario needs 4).
MAX_YAML_DEPTH = 32
#: Longest integer, in characters: no field takes more than a few digits, and
#: int() on thousands of them is slow or refused.
MAX_INT_CHARS = 40

_MERGE_TAG = "tag:yaml.org,2002:merge"


def _check_size(size: int, source: str) -> None:
    if size > MAX_SCENARIO_BYTES:
        raise ConfigError(
            f"{source}: larger than {MAX_SCENARIO_BYTES // 1024} KiB: a scenario file is a "
            f"page of YAML (the shipped ones are under 5 KB)"
        )


class _RefusedYaml(yaml.YAMLError):
    """YAML that parses but goes beyond the limits of a scenario file, at ``mark``."""

    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        self.mark = mark


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the limits above, checked while the file is composed.

    The expanded size of every node is counted as it is composed (an alias costs
    what it stands for), so a bomb stops at the first level that goes past
    :data:`MAX_YAML_NODES`, after a few thousand nodes of work.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0
        #: Expanded size of each composed node, by id: nodes live as long as the loader.
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _RefusedYaml(
                    f"more than {MAX_ALIASES} aliases (*{event.anchor}): a scenario "
                    f"needs few, and nested ones can expand beyond any size",
                    event.start_mark,
                )
        elif self._depth >= MAX_YAML_DEPTH:
            raise _RefusedYaml(
                f"nested more than {MAX_YAML_DEPTH} levels deep: a scenario needs 4",
                event.start_mark,
            )
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if node is None:
            return None
        size = self._sizes.get(id(node))
        if size is None:
            size = 1 + sum(self._sizes.get(id(child), 1) for child in _children(node))
            self._sizes[id(node)] = size
        if size > MAX_YAML_NODES:
            raise _RefusedYaml(
                f"more than {MAX_YAML_NODES} values once its aliases are expanded: a "
                f"scenario has a few hundred",
                node.start_mark,
            )
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """A mapping whose explicit keys are unique (a merge ``<<`` may still override)."""
        seen: dict[object, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable: the base constructor reports it
            if first is None:
                seen[key] = key_node.start_mark.line + 1
            else:
                raise _RefusedYaml(
                    f"duplicate key {_show(key)} (first on line {first}): a key may appear "
                    f"only once in a mapping",
                    key_node.start_mark,
                )
        mapping: dict[Any, Any] = super().construct_mapping(node, deep=deep)
        return mapping

    def construct_bounded_int(self, node: yaml.ScalarNode) -> int:
        """An integer, unless its text is too long for any field."""
        text = str(node.value)
        if len(text) > MAX_INT_CHARS:
            raise _RefusedYaml(
                f"an integer of {len(text)} characters: no field takes more than {MAX_INT_CHARS}",
                node.start_mark,
            )
        return self.construct_yaml_int(node)


_ScenarioLoader.add_constructor("tag:yaml.org,2002:int", _ScenarioLoader.construct_bounded_int)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _load_yaml(text: str, source: str) -> dict[str, Any]:
    """Parse YAML into the mapping a scenario is, or raise a one-line ConfigError."""
    loader = _ScenarioLoader(text)
    try:
        data = loader.get_single_data()
    except _RefusedYaml as exc:
        where = f"{source}:{exc.mark.line + 1}" if exc.mark else source
        raise ConfigError(f"{where}: {exc.problem}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = exc.problem or exc.context or "invalid YAML"
        raise ConfigError(f"{where}: YAML syntax error: {problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: YAML error: {exc}") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}:1: a scenario must be a mapping with swarm, modems, nodes and links "
            f"(got {'an empty file' if data is None else type(data).__name__})"
        )
    return data


# ---------------------------------------------------------------------------------------
# Error reports: pydantic's errors as FILE:LINE: PATH: MESSAGE (got VALUE)


def _report(exc: ValidationError, data: dict[str, Any], text: str, source: str) -> str:
    """One line per problem, in pydantic's order, without repeats."""
    root = yaml.compose(text, Loader=_ScenarioLoader)
    lines = [_report_line(error, data, root, source) for error in exc.errors()]
    return "\n".join(dict.fromkeys(lines))


def _report_line(error: ErrorDetails, data: object, root: yaml.Node | None, source: str) -> str:
    problem = error.get("ctx", {}).get("error")
    if isinstance(problem, _LocatedError):
        loc: tuple[str | int, ...] = (*error["loc"], *problem.path)
        message, value, show = str(problem), problem.value, problem.value is not None
    else:
        loc = tuple(error["loc"])
        message, value, show = _message(error), error["input"], error["type"] != "missing"
    path = _format_path(loc, data)
    line = f"{source}:{_line_of(root, loc)}: " + (f"{path}: " if path else "") + message
    return f"{line} (got {_show(value)})" if show else line


def _message(error: ErrorDetails) -> str:
    """Pydantic's message, reworded where it does not speak to a scenario's author."""
    if error["type"] == "missing":
        return "required field is missing"
    if error["type"] == "extra_forbidden":
        return "unknown field" + _suggestion(error["loc"])
    message = error["msg"]
    return message.removeprefix("Value error, ")


def _suggestion(loc: tuple[str | int, ...]) -> str:
    """``(did you mean 'address'?)`` or the list of fields the model has."""
    model = _model_at(loc[:-1])
    if model is None:
        return ""
    fields = list(model.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), fields, n=1)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (the fields are {', '.join(fields)})"


def _model_at(loc: tuple[str | int, ...]) -> type[BaseModel] | None:
    """The model validating the value at ``loc``, following field annotations."""
    model: type[BaseModel] = Scenario
    parts = iter(loc)
    for part in parts:
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        inner, keyed = _inner_model(field.annotation)
        if inner is None:
            return None
        if keyed:
            next(parts, None)  # the list index or the dict key after the field
        model = inner
    return model


def _inner_model(annotation: object) -> tuple[type[BaseModel] | None, bool]:
    """The model inside ``X``, ``X | None``, ``tuple[X, ...]`` or ``dict[str, X]``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    origin = getattr(annotation, "__origin__", None)
    for arg in getattr(annotation, "__args__", ()):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg, origin in (tuple, dict)
    return None, False


def _format_path(loc: tuple[str | int, ...], data: object) -> str:
    """``nodes[2] (rov3).address``: the node's or link's name helps find the entry."""
    text = ""
    here = data
    for part in loc:
        if isinstance(part, int):
            here = here[part] if isinstance(here, list) and 0 <= part < len(here) else None
            name = here.get("name") if isinstance(here, dict) else None
            text += f"[{part}]" + (f" ({name})" if isinstance(name, str) else "")
        else:
            here = here.get(part) if isinstance(here, dict) else None
            text += f".{part}" if text else part
    return text


def _line_of(root: yaml.Node | None, loc: tuple[str | int, ...]) -> int:
    """The line of the deepest part of ``loc`` found in the YAML (a key's own line)."""
    if root is None:
        return 1
    node = root
    line = root.start_mark.line + 1
    for part in loc:
        found = _child(node, part)
        if found is None:
            break
        line, node = found
    return line


def _child(node: yaml.Node, part: str | int) -> tuple[int, yaml.Node] | None:
    """The line and node of one step into a YAML mapping or sequence."""
    if isinstance(node, yaml.MappingNode) and isinstance(part, str):
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.value == part:
                return key.start_mark.line + 1, value
    if (
        isinstance(node, yaml.SequenceNode)
        and isinstance(part, int)
        and 0 <= part < len(node.value)
    ):
        item = node.value[part]
        return item.start_mark.line + 1, item
    return None


#: Longest value shown in an error report.
_SHOW_CHARS = 60


def _show(value: object) -> str:
    """A value as a short, single-line string, spelt as in JSON (and so YAML): ``false``.

    Only the start of the value is spelt out: a value can hold millions of items (an
    expanded alias), and the report shows 60 characters of it.
    """
    text = _json_prefix(value, _SHOW_CHARS + 1)
    return text if len(text) <= _SHOW_CHARS else text[: _SHOW_CHARS - 3] + "..."


class _Punctuation(str):
    """A piece of JSON between values (``, ``, ``]``), as opposed to a string value."""


def _json_prefix(value: object, limit: int) -> str:
    """At least the first ``limit`` characters of ``value`` in JSON (all of it if shorter).

    Walks containers with a stack of iterators, so neither the size nor the depth of
    the value matters beyond the part shown.
    """
    pieces: list[str] = []
    size = 0
    stack: list[Iterator[object]] = [iter((value,))]
    while stack and size < limit:
        item = next(stack[-1], stack)  # the stack itself marks the end of an iterator
        if item is stack:
            stack.pop()
            continue
        if isinstance(item, _Punctuation):
            piece = str(item)
        elif isinstance(item, dict):
            piece = "{"
            stack.append(_mapping_pieces(item, limit))
        elif isinstance(item, (list, tuple)):
            piece = "["
            stack.append(_sequence_pieces(item))
        else:
            piece = _json_scalar(item, limit)
        pieces.append(piece)
        size += len(piece)
    return "".join(pieces)


def _sequence_pieces(items: Sequence[object]) -> Iterator[object]:
    for index, item in enumerate(items):
        if index:
            yield _Punctuation(", ")
        yield item
    yield _Punctuation("]")


def _mapping_pieces(items: Mapping[object, object], limit: int) -> Iterator[object]:
    for index, (key, item) in enumerate(items.items()):
        name = key if isinstance(key, str) else str(key)
        yield _Punctuation((", " if index else "") + _json_scalar(name, limit) + ": ")
        yield item
    yield _Punctuation("}")


def _json_scalar(value: object, limit: int) -> str:
    """One scalar in JSON, cut to about ``limit`` characters before it is spelt."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 4 * limit:
        return "an integer of more than 60 digits"  # str() of thousands is slow or refused
    if value is None or isinstance(value, (bool, int, float)):
        return json.dumps(value)
    text = value if isinstance(value, str) else str(value)
    return json.dumps(text[:limit], ensure_ascii=False)
