"""UMCI's records as MCAP files: what one sample becomes, rotation, and reading back.

Each Zenoh key gets one channel, created the first time the key is heard: its
``message_encoding`` is ``msgpack`` for UMCI's structured payloads (``application/
msgpack``) and ``application/octet-stream`` for frame bytes, its metadata the
sample's Zenoh encoding and kind (``foxglove`` for the channels written for
Foxglove's panels, which are no key's). A sample's attachment (the sender of a simulated
modem's frame) goes on a companion channel ``<key>/@attachment`` with the same log
time and sequence, and a liveliness token's appearing or going on ``<key>`` with
the kind ``liveliness`` and a payload of ``put`` or ``delete``.

The file is chunked and compressed (zstd); the writer closes its chunk at least every
:data:`FLUSH_S`, so a recorder killed with SIGKILL loses at most that, and what it
left reads with :func:`read` (which stops at the torn end instead of failing:
such a file has no summary). ``--split-size`` and ``--split-duration`` start a new
file (``<stem>-001.mcap``, ``-002``, ...) with its channels registered again. No file
is ever overwritten: a name in use gets the next number (``<stem>-2.mcap``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from umci import __version__
from umci.record.foxglove import FoxgloveTap

#: The MCAP profile: none of the registered ones (ros1, ros2) fits Zenoh keys.
PROFILE = "umci"
#: The longest a written sample stays in an unfinished chunk.
FLUSH_S = 1.0
#: A chunk is closed at this size even before a second has passed.
CHUNK_BYTES = 256 << 10
#: The companion channel of a key's attachments.
ATTACHMENT_SUFFIX = "/@attachment"
MSGPACK = "application/msgpack"
#: The kind of a channel written for Foxglove (:mod:`umci.record.foxglove`), not a key.
DERIVED = "foxglove"


@dataclass(frozen=True)
class Sample:
    """What the recorder took from one Zenoh sample."""

    key: str
    payload: bytes
    encoding: str
    kind: str  # "put", "delete" or "liveliness"
    attachment: bytes | None
    log_time_ns: int


def message_encoding(encoding: str) -> str:
    """The MCAP message encoding for a Zenoh encoding (the registry's ``msgpack`` for
    UMCI's structured keys, raw bytes otherwise)."""
    return "msgpack" if encoding.split(";")[0] == MSGPACK else "application/octet-stream"


class RecordWriter:
    """MCAP files of one recording, rotated by size or duration."""

    def __init__(
        self,
        path: Path,
        *,
        split_bytes: int | None = None,
        split_s: float | None = None,
        metadata: dict[str, str] | None = None,
        foxglove: bool = True,
    ):
        """``foxglove``: also write the channels Foxglove's panels read
        (:mod:`umci.record.foxglove`)."""
        self.path = path
        self.split_bytes = split_bytes
        self.split_s = split_s
        self.metadata = metadata or {}
        #: Every file written so far, the one in progress last.
        self.files: list[Path] = []
        #: Samples written, over every file.
        self.written = 0
        self._out: BinaryIO | None = None
        self._writer: Writer | None = None
        self._channels: dict[tuple[str, str, str], int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._tap = FoxgloveTap(self._derived) if foxglove else None
        self._opened = 0.0
        self._flushed = 0.0
        self._open()

    def _name(self) -> Path:
        """The next file's name; never one that exists (a recorder started again, by
        ``umci swarm`` after a crash or by hand, must not overwrite what was recorded)."""
        stem, suffix = self.path.stem, self.path.suffix
        if self.split_bytes is None and self.split_s is None:
            candidates = (self.path if n == 1 else self.path.with_name(f"{stem}-{n}{suffix}")
                          for n in range(1, 10_000))  # fmt: skip
        else:
            candidates = (self.path.with_name(f"{stem}-{n:03d}{suffix}")
                          for n in range(len(self.files) + 1, 100_000))  # fmt: skip
        for candidate in candidates:
            if not candidate.exists():
                return candidate
        raise FileExistsError(f"{self.path}: every name after it is taken too")

    def _open(self) -> None:
        path = self._name()
        self._out = path.open("wb")
        self._writer = Writer(self._out, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"umci {__version__}")
        if self.metadata:
            self._writer.add_metadata("umci", self.metadata)
        self._channels.clear()
        self._schemas.clear()
        self._sequence.clear()
        self.files.append(path)
        self._opened = self._flushed = time.monotonic()

    def write(self, sample: Sample) -> None:
        """Add one sample (and its attachment), then rotate if the file is full."""
        assert self._writer is not None
        channel = self._channel(sample.key, message_encoding(sample.encoding), sample)
        self._add(channel, sample.log_time_ns, sample.payload)
        if sample.attachment is not None:
            key = sample.key + ATTACHMENT_SUFFIX
            companion = self._channel(key, "application/octet-stream", sample)
            self._add(companion, sample.log_time_ns, sample.attachment)
        if self._tap is not None and sample.kind == "put":
            self._tap.sample(sample.key, sample.payload, sample.log_time_ns)
        self.written += 1
        if self._full():
            self._rotate()

    def _channel(self, key: str, encoding: str, sample: Sample) -> int:
        assert self._writer is not None
        ident = (key, encoding, sample.kind if sample.kind == "liveliness" else "sample")
        channel = self._channels.get(ident)
        if channel is None:
            metadata = {"zenoh_encoding": sample.encoding, "kind": ident[2]}
            channel = self._writer.register_channel(key, encoding, 0, metadata)
            self._channels[ident] = channel
        return channel

    def _derived(self, topic: str, schema: Any, data: bytes, log_time_ns: int) -> None:
        """A Foxglove message: protobuf with its schema, or JSON when ``schema`` is None."""
        assert self._writer is not None
        ident = (topic, "derived", "")
        channel = self._channels.get(ident)
        if channel is None:
            schema_id = 0
            if schema is not None:
                schema_id = self._schemas.get(schema.name, 0)
                if not schema_id:
                    schema_id = self._writer.register_schema(
                        schema.name, schema.encoding, bytes(schema.data)
                    )
                    self._schemas[schema.name] = schema_id
            encoding = "json" if schema is None else schema.encoding
            channel = self._writer.register_channel(topic, encoding, schema_id, {"kind": DERIVED})
            self._channels[ident] = channel
        self._add(channel, log_time_ns, data)

    def _add(self, channel: int, log_time_ns: int, data: bytes) -> None:
        assert self._writer is not None
        sequence = self._sequence.get(channel, 0)
        self._sequence[channel] = sequence + 1
        self._writer.add_message(channel, log_time_ns, data, log_time_ns, sequence)

    def tick(self) -> None:
        """Close the chunk in progress once it is :data:`FLUSH_S` old (what a SIGKILL
        may lose), and rotate a file whose duration is up."""
        now = time.monotonic()
        if now - self._flushed >= FLUSH_S:
            assert self._writer is not None
            self._writer.flush()  # type: ignore[no-untyped-call]
            self._flushed = now
        if self.split_s is not None and now - self._opened >= self.split_s:
            self._rotate()

    def _full(self) -> bool:
        return (
            self.split_bytes is not None
            and self._out is not None
            and self._out.tell() >= self.split_bytes
        )

    def _rotate(self) -> None:
        self._finish()
        self._open()

    def _finish(self) -> None:
        if self._writer is not None:
            self._writer.finish()  # type: ignore[no-untyped-call]
        if self._out is not None:
            self._out.close()
        self._writer, self._out = None, None

    def close(self) -> None:
        """Write the last chunk and the summary."""
        self._finish()


@dataclass(frozen=True)
class Recorded:
    """One sample read back from a record (its attachment joined to it again)."""

    topic: str
    message_encoding: str
    metadata: dict[str, str]
    log_time_ns: int
    sequence: int
    data: bytes
    attachment: bytes | None = None


def read(path: Path) -> Iterator[Recorded]:
    """Every sample of a record in file order, also from a file whose recorder was
    killed: reading stops at its torn end (the last chunk it had not closed). An
    attachment, written on its companion channel right after its sample, comes back
    as that sample's ``attachment``."""
    channels: dict[int, Channel] = {}
    held: Recorded | None = None
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                    continue
                if not isinstance(record, Message) or record.channel_id not in channels:
                    continue
                channel = channels[record.channel_id]
                if (
                    held is not None
                    and channel.topic == held.topic + ATTACHMENT_SUFFIX
                    and record.log_time == held.log_time_ns
                ):
                    held = replace(held, attachment=bytes(record.data))
                    continue
                if held is not None:
                    yield held
                held = Recorded(
                    channel.topic, channel.message_encoding, dict(channel.metadata),
                    record.log_time, record.sequence, bytes(record.data),
                )  # fmt: skip
        except (McapError, EOFError, ValueError):
            pass  # the torn end of a killed recorder's file
    if held is not None:
        yield held
