"""A record read into series, one per kind of key and ROV, for the report.

A record is what ``umci record`` (or ``umci swarm --record``) wrote, or ``umci sim
--record``: the same keys, the same payloads. The MCAP metadata record ``umci``
says which it is; a simulated run's also holds its resolved scenario, seed,
profile, script, bit-error override and duration.

Times: every series item has ``t`` in seconds on the run's clock. In a simulated
record that is the virtual clock, which the log times are (from 0), and a payload
that carries its own ``t`` (statuses, orders, events) keeps it exactly, so figures
computed from it equal the simulator's. In a real record the processes' clocks
differ, so ``t`` is the recorder's log time from the record's first message.
Channel events keep their dicts as published (their own ``t`` is the channel's
clock).

A record's payloads came from a network anyone on the router may publish on: a
payload that does not decode, or is not a map, is skipped and counted.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader

from umci import keys
from umci.config import Scenario, load_packaged, load_scenario, parse_scenario
from umci.errors import DecodeError, UmciError
from umci.record.mcap_file import DERIVED, read
from umci.runtime import messages
from umci.simnet.recording import METADATA, SIMULATED

#: An MCAP file's first bytes.
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: The kinds of key the report reads.
READ = frozenset(
    {
        keys.KeyKind.ROV_STATUS,
        keys.KeyKind.ROV_IMAGE,
        keys.KeyKind.ROV_ORDERS,
        keys.KeyKind.ROV_EVENTS,
        keys.KeyKind.ROV_COMMANDS,
        keys.KeyKind.POSE,
        keys.KeyKind.SIMNET_EVENTS,
        keys.KeyKind.CAMERA_OFFERED,
    }
)


class NotARecord(UmciError):  # noqa: N818 (what the command says: the file is not one)
    """A file that is no UMCI record (not MCAP, or no UMCI key in it)."""


@dataclass(frozen=True)
class Stamped:
    """One payload and when it was said (seconds, on the run's clock: see the module)."""

    t: float
    value: dict[str, Any]


def _series() -> defaultdict[int, list[Stamped]]:
    return defaultdict(list)


@dataclass
class Record:
    """A record's series (see the module)."""

    path: Path
    metadata: dict[str, str]
    swarm: str
    #: Seconds from the record's time origin to its last message.
    end_s: float = 0.0
    #: ``simnet/events`` payloads, in file order.
    channel_events: list[dict[str, Any]] = field(default_factory=list)
    #: By ROV address.
    statuses: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    images: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    orders: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    events: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    commands: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    #: The ground truth: each image a simulated ROV offered (``<node>/camera/offered``),
    #: by the address its payload says.
    offered: defaultdict[int, list[Stamped]] = field(default_factory=_series)
    #: True poses by node name.
    poses: defaultdict[str, list[Stamped]] = field(default_factory=lambda: defaultdict(list))
    #: Payloads skipped because they did not decode to a map.
    undecodable: int = 0

    @property
    def simulated(self) -> bool:
        return self.metadata.get("runtime") == SIMULATED

    @property
    def duration_s(self) -> float:
        """The run's length: a simulated run's as it was asked, else the record's."""
        if self.simulated and self.metadata.get("duration_s"):
            return float(self.metadata["duration_s"])
        return self.end_s

    def option(self, name: str) -> str | None:
        """A simulated run's option as the metadata says it (None: not given)."""
        value = self.metadata.get(name)
        return value if value else None

    def scenario(self, given: Path | None = None) -> Scenario:
        """The run's scenario: ``given``, else the record's own (a simulated run's),
        else the packaged one of the swarm's name."""
        if given is not None:
            return load_scenario(given)
        if "scenario" in self.metadata:
            return parse_scenario(self.metadata["scenario"], f"{self.path} (its scenario)")
        try:
            return load_packaged(self.swarm)
        except (OSError, UmciError):
            raise UmciError(
                f"{self.path} does not say its scenario and none of the swarm's name "
                f"({self.swarm}) is packaged: give it with --config"
            ) from None


def read_metadata(path: Path) -> dict[str, str]:
    """The record's ``umci`` metadata ({} if none); NotARecord if it is no MCAP file."""
    with path.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise NotARecord(f"{path} is not an MCAP file (no MCAP magic at its start)")
        stream.seek(0)
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Metadata) and record.name == METADATA:
                    return dict(record.metadata)
                if isinstance(record, Message):
                    break  # the recorder writes its metadata before any message
        except (McapError, EOFError, ValueError):
            pass
    return {}


def load(path: Path) -> Record:
    """Read ``path`` (see the module); NotARecord if it is not a UMCI record."""
    metadata = read_metadata(path)
    parsed: dict[str, keys.ParsedKey | None] = {}
    record: Record | None = None
    origin: int | None = None
    last = 0
    for message in read(path):
        if message.metadata.get("kind") == DERIVED:
            continue
        key = parsed.get(message.topic, ())
        if key == ():
            key = parsed[message.topic] = keys.parse(message.topic)
        if key is None or not isinstance(key, keys.ParsedKey):
            continue
        if record is None:
            record = Record(path, metadata, metadata.get("swarm") or key.swarm)
            origin = 0 if record.simulated else message.log_time_ns
        assert origin is not None
        if key.swarm != record.swarm or key.kind not in READ:
            continue
        last = max(last, message.log_time_ns)
        if message.metadata.get("kind") == "liveliness":
            continue
        try:
            value = messages.unpack(message.data)
        except DecodeError:
            record.undecodable += 1
            continue
        _file(record, key, value, (message.log_time_ns - origin) / 1e9)
    if record is None:
        raise NotARecord(f"{path} holds no UMCI key (is it a record of umci record?)")
    assert origin is not None
    record.end_s = (last - origin) / 1e9
    return record


def _file(record: Record, key: keys.ParsedKey, value: dict[str, Any], log_s: float) -> None:
    """Put one payload in its series."""
    kind = key.kind
    if kind is keys.KeyKind.SIMNET_EVENTS:
        record.channel_events.append(value)
        return
    if kind is keys.KeyKind.POSE:
        if key.node is not None:
            record.poses[key.node].append(Stamped(log_s, value))
        return
    if kind is keys.KeyKind.CAMERA_OFFERED:
        addr = value.get("addr")
        if type(addr) is int and addr in keys.ROV_ADDRESSES:
            record.offered[addr].append(Stamped(log_s, value))
        return
    if key.addr is None:
        return
    t = value.get("t")
    own = record.simulated and messages.is_finite_number(t)
    stamped = Stamped(float(t) if own else log_s, value)  # type: ignore[arg-type]
    series = {
        keys.KeyKind.ROV_STATUS: record.statuses,
        keys.KeyKind.ROV_IMAGE: record.images,
        keys.KeyKind.ROV_ORDERS: record.orders,
        keys.KeyKind.ROV_EVENTS: record.events,
        keys.KeyKind.ROV_COMMANDS: record.commands,
    }[kind]
    series[key.addr].append(stamped)
