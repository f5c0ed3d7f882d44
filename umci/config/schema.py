"""The scenario's models: the swarm, its nodes (pose, vehicle, camera) and its links.

Each model checks its own fields as it is validated; :class:`Scenario` then runs the
checks that look at more than one (:mod:`umci.config.checks`) and stops at the first
problem. The stack reads none of this: :meth:`Scenario.topology` builds the plain
data it takes (:mod:`umci.stack.topology`), and :meth:`Pose.position` is the one
place where a pose becomes the stack's :class:`~umci.stack.recovery.Position`.
"""

from __future__ import annotations

import enum
import functools
import re
from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator

from umci import keys
from umci.config.checks import check_links, check_nodes, check_tree
from umci.config.fields import Flag, Integer, LocatedError, Model, NotAFlag, Number
from umci.config.modems import Medium, ModemModel, resolve_modems
from umci.config.security import Security
from umci.stack.frame import BROADCAST_ADDRESS, OPERATOR_ADDRESS
from umci.stack.orders import CM_PER_M, POSITION_LIMIT_CM
from umci.stack.recovery import Position
from umci.stack.topology import Topology, TopologyLink, TopologyNode, by_name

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
CameraSide = Annotated[int, NotAFlag, Field(ge=CAMERA_MIN_PX, le=CAMERA_MAX_PX)]
#: More frames a second than a camera delivers would only spin the ROV's pipeline.
CAMERA_MAX_FPS = 60.0


class Role(str, enum.Enum):
    """A node is the one operator on the surface or one of the ROVs."""

    OPERATOR = "operator"
    ROV = "rov"


class Pose(Model):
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

    def position(self) -> Position:
        """The position part, as the stack and the vehicle models take it."""
        return Position(self.north_m, self.east_m, self.down_m)

    def distance_to(self, other: Pose) -> float:
        """Straight-line distance in metres, as the channel models use it."""
        return self.position().distance_to(other.position())


#: pymavlink network connection strings, e.g. ``udpin:0.0.0.0:14550``.
_MAVLINK_NETWORK = re.compile(r"^(?:udpin|udpout|udp|tcpin|tcp):[A-Za-z0-9._-]+:(\d{1,5})$")
#: A serial device, optionally with a baud rate: ``/dev/ttyACM0,115200``.
_MAVLINK_SERIAL = re.compile(r"^/dev/[A-Za-z0-9._:/+-]+(?:,[1-9]\d*)?$")


class Vehicle(Model):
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


class Camera(Model):
    """The ROV's camera: simulated, or anything ``cv2.VideoCapture`` opens."""

    #: ``sim``, a device index, a file path or a URL.
    source: int | str = "sim"
    width: CameraSide = 320
    height: CameraSide = 240
    fps: Annotated[float, NotAFlag, Field(gt=0, le=CAMERA_MAX_FPS)] = 1.0

    @field_validator("source", mode="before")
    @classmethod
    def _source_shape(cls, value: object) -> int | str:
        """Only a non-negative device index or a non-empty string opens anything."""
        if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            return value
        if isinstance(value, str) and value.strip():
            return value
        raise ValueError("source must be sim, a camera index (0, 1, ...), a file path or a URL")


class Node(Model):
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
            raise LocatedError("the operator's address must be 0", ("address",), self.address)
        if self.role is Role.ROV and self.address == OPERATOR_ADDRESS:
            raise LocatedError(
                f"address 0 is the operator's; give ROV {self.name} an address in 1..14",
                ("address",),
                self.address,
            )
        if self.role is Role.OPERATOR:
            for field in ("vehicle", "camera"):
                if getattr(self, field) is not None:
                    raise LocatedError(
                        f"the operator has no {field}: {field} is for ROVs only", (field,)
                    )
        return self


class Link(Model):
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
                raise LocatedError(f"{name} is listed twice in this link", (index,), name)
        return value

    @model_validator(mode="after")
    def _master_is_member(self) -> Link:
        """The master polls the link's other nodes, so it must be on the link."""
        if self.master not in self.nodes:
            raise LocatedError(
                f"master {self.master} is not one of the link's nodes ({', '.join(self.nodes)})",
                ("master",),
                self.master,
            )
        return self


class Scenario(Model):
    """A whole swarm: what every runtime of UMCI is configured from.

    ``modems`` is the resolved table: the file's entries merged over
    :data:`~umci.config.modems.MODEM_CATALOGUE`, plus every built-in modem a link uses.
    """

    swarm: str
    modems: dict[str, ModemModel] = Field(default_factory=dict)
    nodes: tuple[Node, ...]
    links: tuple[Link, ...] = ()
    #: Frame authentication over the water (None: frames are not authenticated).
    security: Security | None = None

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
        return resolve_modems(data) if isinstance(data, dict) else data

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        """The checks that look at more than one field: names, references, the tree."""
        check_nodes(self.nodes)
        check_links(self)
        check_tree(self)
        return self

    def topology(self) -> Topology:
        """The swarm as the protocol stack sees it: built once, on first use."""
        return self._topology

    @functools.cached_property
    def _topology(self) -> Topology:
        # Kept in the instance's __dict__, outside the fields: equality, hashing and
        # dumps see only the fields, and model_copy drops it when fields change.
        nodes = tuple(
            TopologyNode(node.name, node.address, node.role is Role.OPERATOR, node.pose.position())
            for node in self.nodes
        )
        links = tuple(
            TopologyLink(link.name, link.nodes, link.master, self.modem_of(link.name).link_model())
            for link in self.links
        )
        auth = None if self.security is None else self.security.auth_params()
        return Topology(self.swarm, nodes, links, auth)

    def model_copy(
        self, *, update: Mapping[str, Any] | None = None, deep: bool = False
    ) -> Scenario:
        """A copy; one whose fields ``update`` changes builds its own topology."""
        copied = super().model_copy(update=update, deep=deep)
        if update:
            copied.__dict__.pop("_topology", None)
        return copied

    # Derived views. A scenario has at most 15 nodes, so linear scans are cheap and
    # keep the model plain data. The tree's walks are the topology's, so that the
    # stack and everything else walk it one way.

    def node(self, name: str) -> Node:
        """The node called ``name``."""
        return by_name(self.nodes, name, kind="node", swarm=self.swarm)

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
        return by_name(self.links, name, kind="link", swarm=self.swarm)

    def parent(self, name: str) -> tuple[str, str] | None:
        """``(parent node, link)`` toward the operator; None for the operator."""
        return self.topology().parent(name)

    def children(self, name: str) -> tuple[str, ...]:
        """The nodes ``name`` polls as master, in link then file order."""
        return self.topology().children(name)

    def path_to(self, name: str) -> tuple[str, ...]:
        """Node names from the operator down to ``name``, both included."""
        return self.topology().path_to(name)

    def hops(self, name: str) -> int:
        """Number of links between the operator and ``name`` (0 for the operator)."""
        return self.topology().hops(name)

    def links_of(self, name: str) -> tuple[Link, ...]:
        """The links ``name`` is on, in file order."""
        return tuple(self.link(link.name) for link in self.topology().links_of(name))

    def modem_of(self, link_name: str) -> ModemModel:
        """The channel model of a link."""
        return self.modems[self.link(link_name).modem]
