"""Every Zenoh key expression UMCI uses, and nothing else formats one.

All keys live under ``umci/<swarm>/`` so that ``zenoh subscribe -k 'umci/**'`` sees
the whole system. Keeping the builders (and their inverse, :func:`parse`) in one
module means a key can be renamed in one place, and a tool that reads the key space
(the ``zenoh`` CLI decoder, a recorder) understands every key the agents write.

Key space (``<node>`` and ``<link>`` are scenario names, ``<addr>`` a ROV's 4-bit
address in decimal)::

    umci/<swarm>/<node>/gpli/<link>/tx      frame bytes, node -> link plugin
    umci/<swarm>/<node>/gpli/<link>/rx      frame bytes, link plugin -> node
    umci/<swarm>/<node>/gpli/<link>/state   device state and counters (msgpack)
    umci/<swarm>/<node>/nav/pose            true pose of a simulated vehicle (msgpack)
    umci/<swarm>/<node>/camera/offered      each image a simulated ROV offered, uncoded (msgpack)
    umci/<swarm>/<node>/alive               liveliness token
    umci/<swarm>/rov/<addr>/status          status received by the operator (msgpack)
    umci/<swarm>/rov/<addr>/image           latest image received by the operator (msgpack)
    umci/<swarm>/rov/<addr>/cmd/<command>   commands from clients to the operator agent
    umci/<swarm>/rov/<addr>/orders          each change of state of an order (msgpack)
    umci/<swarm>/rov/<addr>/events          link lost and restored, node up, image dropped (msgpack)
    umci/<swarm>/rov/<addr>/commands        each command answered, and its reply (msgpack)
    umci/<swarm>/simnet/events              channel events of the simulated media (msgpack)
    umci/<swarm>/simnet/alive               liveliness token of the channel service
    umci/<swarm>/simnet/stats               queryable: traffic per link direction (msgpack)
    umci/<swarm>/simnet/<link>/<node>/air   frames a node's simulated modem sends (bytes)
    umci/<swarm>/simnet/<link>/<node>/heard frames it receives from the simulated water

The ``simnet/<link>/<node>`` keys are the simulated water's side of a modem: the
``sim`` link plugin and the modem emulators put on ``air`` what the node's modem
would transmit, and the channel service answers on ``heard`` with what reaches it.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

ROOT = "umci"

#: A name that can be one chunk of a key: no '/', no wildcard or selector characters,
#: lower case so that a scenario cannot hold two nodes that differ only in case.
NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")

#: Names reserved for the swarm-wide chunks that sit beside node names.
RESERVED_NAMES = frozenset({"rov", "simnet"})

#: A ROV's address as a key chunk: ASCII decimal digits only, no sign and no leading
#: zero, so each address has one spelling (``str.isdigit`` and ``int`` would take
#: ``"²"``, Arabic-Indic digits, ``"+3"``, ``"03"`` or 5,000 digits).
ADDRESS_PATTERN = re.compile(r"[1-9][0-9]?")
ROV_ADDRESSES = range(1, 15)


class Command(str, enum.Enum):
    """Commands a client may send to the operator agent about one ROV."""

    VELOCITY = "velocity"
    GOTO = "goto"
    KEEP_HEADING = "keep_heading"
    HOLD_CHANNEL = "hold_channel"
    IMAGE_SETTINGS = "image_settings"
    ARM = "arm"
    MODE = "mode"
    CANCEL = "cancel"


class GpliStream(str, enum.Enum):
    """The three GPLI keys of one link of one node."""

    TX = "tx"
    RX = "rx"
    STATE = "state"


class KeyKind(str, enum.Enum):
    """What a parsed key is."""

    GPLI = "gpli"
    POSE = "pose"
    ALIVE = "alive"
    ROV_STATUS = "rov_status"
    ROV_IMAGE = "rov_image"
    ROV_CMD = "rov_cmd"
    ROV_ORDERS = "rov_orders"
    ROV_EVENTS = "rov_events"
    SIMNET_EVENTS = "simnet_events"
    SIMNET_STATS = "simnet_stats"
    SIMNET_FRAME = "simnet_frame"
    ROV_COMMANDS = "rov_commands"
    CAMERA_OFFERED = "camera_offered"


class WaterStream(str, enum.Enum):
    """The two keys of a simulated modem on the channel service's side."""

    AIR = "air"
    HEARD = "heard"


def check_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it can be a key chunk, else raise ``ValueError`` saying why."""
    if NAME_PATTERN.fullmatch(name) is None:
        raise ValueError(
            f"{what} {name!r} must start with a lower-case letter and hold only a-z, 0-9, "
            "'_' or '-' (at most 32 characters), since it becomes part of Zenoh keys"
        )
    if name in RESERVED_NAMES:
        raise ValueError(f"{what} {name!r} is reserved for UMCI's own keys")
    return name


def _is_name(chunk: str) -> bool:
    """Whether ``chunk`` can be a swarm, node or link name (see :func:`check_name`)."""
    return NAME_PATTERN.fullmatch(chunk) is not None and chunk not in RESERVED_NAMES


def parse_address(chunk: str) -> int | None:
    """The ROV address a key chunk spells (``"1"`` to ``"14"``), or None."""
    if ADDRESS_PATTERN.fullmatch(chunk) is None:
        return None
    addr = int(chunk)
    return addr if addr in ROV_ADDRESSES else None


def _address(addr: int) -> str:
    if addr not in ROV_ADDRESSES:
        raise ValueError(f"ROV address {addr} is not in 1..14")
    return str(addr)


def swarm_prefix(swarm: str) -> str:
    """``umci/<swarm>``."""
    return f"{ROOT}/{check_name(swarm, 'swarm')}"


def everything(swarm: str | None = None) -> str:
    """All keys of one swarm, or of every swarm when ``swarm`` is None."""
    return f"{ROOT}/**" if swarm is None else f"{swarm_prefix(swarm)}/**"


def gpli(swarm: str, node: str, link: str, stream: GpliStream) -> str:
    """One GPLI key of one link of one node."""
    return (
        f"{swarm_prefix(swarm)}/{check_name(node, 'node')}/gpli/"
        f"{check_name(link, 'link')}/{GpliStream(stream).value}"
    )


def gpli_tx(swarm: str, node: str, link: str) -> str:
    """Frames the node hands to its link plugin."""
    return gpli(swarm, node, link, GpliStream.TX)


def gpli_rx(swarm: str, node: str, link: str) -> str:
    """Frames the link plugin hands up to the node."""
    return gpli(swarm, node, link, GpliStream.RX)


def gpli_state(swarm: str, node: str, link: str) -> str:
    """Device state and counters published by the link plugin."""
    return gpli(swarm, node, link, GpliStream.STATE)


def gpli_all(swarm: str, node: str = "*") -> str:
    """Every GPLI key of one node (or, by default, of every node)."""
    node_chunk = node if node == "*" else check_name(node, "node")
    return f"{swarm_prefix(swarm)}/{node_chunk}/gpli/*/*"


def nav_pose(swarm: str, node: str) -> str:
    """True pose of a (simulated) vehicle, read by the channel model."""
    return f"{swarm_prefix(swarm)}/{check_name(node, 'node')}/nav/pose"


def nav_pose_all(swarm: str) -> str:
    """Every node's pose (what the channel service listens to)."""
    return f"{swarm_prefix(swarm)}/*/nav/pose"


def camera_offered(swarm: str, node: str) -> str:
    """Each image the ROV ``node`` offered, as its camera saw it before DEBT coded it:
    the ground truth a report measures the operator's prefixes against (written by
    ``umci sim --record``)."""
    return f"{swarm_prefix(swarm)}/{check_name(node, 'node')}/camera/offered"


def simnet_alive(swarm: str) -> str:
    """Liveliness token of the channel service (the ``sim`` plugins watch it)."""
    return f"{swarm_prefix(swarm)}/simnet/alive"


def alive(swarm: str, node: str = "*") -> str:
    """Liveliness token of one node (or, by default, the expression for all)."""
    node_chunk = node if node == "*" else check_name(node, "node")
    return f"{swarm_prefix(swarm)}/{node_chunk}/alive"


def rov_status(swarm: str, addr: int) -> str:
    """Status of ROV ``addr`` as received over the link by the operator."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/status"


def rov_image(swarm: str, addr: int) -> str:
    """Latest image of ROV ``addr`` as received by the operator."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/image"


def rov_orders(swarm: str, addr: int) -> str:
    """Each change of state of an order to the ROV at ``addr``, as the operator saw it."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/orders"


def rov_events(swarm: str, addr: int) -> str:
    """What happened to the ROV at ``addr``'s link, node and images, as the operator saw it."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/events"


def rov_commands(swarm: str, addr: int) -> str:
    """Each command the operator agent answered about the ROV at ``addr``, and its
    reply: queries never reach subscribers, so a recorder learns them here."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/commands"


def rov_cmd(swarm: str, addr: int, command: Command) -> str:
    """A command from a client to the operator agent for ROV ``addr``."""
    return f"{swarm_prefix(swarm)}/rov/{_address(addr)}/cmd/{Command(command).value}"


def rov_cmd_all(swarm: str) -> str:
    """Every command key of every ROV (what the operator agent listens to)."""
    return f"{swarm_prefix(swarm)}/rov/*/cmd/*"


def simnet_events(swarm: str) -> str:
    """Events of the simulated channel."""
    return f"{swarm_prefix(swarm)}/simnet/events"


def simnet_stats(swarm: str) -> str:
    """The channel service's traffic figures, answered to a query (``umci sim``'s links)."""
    return f"{swarm_prefix(swarm)}/simnet/stats"


def simnet_water(swarm: str, link: str, node: str, stream: WaterStream) -> str:
    """One side of a node's simulated modem on one link."""
    return (
        f"{swarm_prefix(swarm)}/simnet/{check_name(link, 'link')}/"
        f"{check_name(node, 'node')}/{WaterStream(stream).value}"
    )


def simnet_air(swarm: str, link: str, node: str) -> str:
    """What the node's simulated modem transmits (one transmission per sample)."""
    return simnet_water(swarm, link, node, WaterStream.AIR)


def simnet_heard(swarm: str, link: str, node: str) -> str:
    """What reaches the node's simulated modem through the water."""
    return simnet_water(swarm, link, node, WaterStream.HEARD)


def simnet_air_all(swarm: str) -> str:
    """Every simulated modem's transmissions (what the channel service listens to)."""
    return f"{swarm_prefix(swarm)}/simnet/*/*/{WaterStream.AIR.value}"


@dataclass(frozen=True)
class ParsedKey:
    """What :func:`parse` learned from a key."""

    kind: KeyKind
    swarm: str
    node: str | None = None
    link: str | None = None
    stream: GpliStream | None = None
    addr: int | None = None
    command: Command | None = None
    water: WaterStream | None = None


def parse(key: str) -> ParsedKey | None:
    """Tell what a concrete UMCI key is, or None when it is not one of UMCI's keys.

    Only what the builders above can write is recognised: names that pass
    :func:`check_name`, addresses spelled as :func:`rov_status` spells them. The key
    comes from the network, so nothing in it may raise.
    """
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != ROOT or not _is_name(parts[1]):
        return None
    swarm, rest = parts[1], parts[2:]
    if rest[0] == "rov":
        return _parse_rov(swarm, rest[1:])
    if rest == ["simnet", "events"]:
        return ParsedKey(KeyKind.SIMNET_EVENTS, swarm)
    if rest == ["simnet", "stats"]:
        return ParsedKey(KeyKind.SIMNET_STATS, swarm)
    if rest == ["simnet", "alive"]:
        return ParsedKey(KeyKind.ALIVE, swarm, node="simnet")
    if (
        len(rest) == 4
        and rest[0] == "simnet"
        and _is_name(rest[1])
        and _is_name(rest[2])
        and rest[3] in WaterStream._value2member_map_
    ):
        return ParsedKey(
            KeyKind.SIMNET_FRAME, swarm, node=rest[2], link=rest[1], water=WaterStream(rest[3])
        )
    node, tail = rest[0], rest[1:]
    if not _is_name(node):
        return None
    if tail == ["alive"]:
        return ParsedKey(KeyKind.ALIVE, swarm, node=node)
    if tail == ["nav", "pose"]:
        return ParsedKey(KeyKind.POSE, swarm, node=node)
    if tail == ["camera", "offered"]:
        return ParsedKey(KeyKind.CAMERA_OFFERED, swarm, node=node)
    if (
        len(tail) == 3
        and tail[0] == "gpli"
        and _is_name(tail[1])
        and tail[2] in GpliStream._value2member_map_
    ):
        return ParsedKey(KeyKind.GPLI, swarm, node=node, link=tail[1], stream=GpliStream(tail[2]))
    return None


def _parse_rov(swarm: str, rest: list[str]) -> ParsedKey | None:
    """``rov/<addr>/...`` keys, ``rest`` being what follows ``rov``."""
    if len(rest) < 2:
        return None
    addr = parse_address(rest[0])
    if addr is None:
        return None
    tail = rest[1:]
    if tail == ["status"]:
        return ParsedKey(KeyKind.ROV_STATUS, swarm, addr=addr)
    if tail == ["image"]:
        return ParsedKey(KeyKind.ROV_IMAGE, swarm, addr=addr)
    if tail == ["orders"]:
        return ParsedKey(KeyKind.ROV_ORDERS, swarm, addr=addr)
    if tail == ["events"]:
        return ParsedKey(KeyKind.ROV_EVENTS, swarm, addr=addr)
    if tail == ["commands"]:
        return ParsedKey(KeyKind.ROV_COMMANDS, swarm, addr=addr)
    if len(tail) == 2 and tail[0] == "cmd" and tail[1] in Command._value2member_map_:
        return ParsedKey(KeyKind.ROV_CMD, swarm, addr=addr, command=Command(tail[1]))
    return None
