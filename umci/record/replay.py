"""``umci replay``: a record's samples published again on Zenoh at their recorded pace.

Each message goes out once ``rate`` times the wall time since the replay began has
reached its log time since the record's first (Goby's playback rule), as fast as
possible with ``rate`` 0. Keys keep their chunks but may move to another swarm's
name, so that the console, ``zenoh subscribe`` or a second recorder watch a past
mission as if live; liveliness tokens are declared and undeclared as they were
(the console sees the operator come and go). Commands were queries and stay in the
past: only what the operator said of them (``rov/<addr>/commands``) is published.

A replay into a swarm whose nodes are alive would mix the past with the present
(statuses a live console takes for real), so :func:`live_nodes` is asked first.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import zenoh

from umci import keys
from umci.record.mcap_file import DERIVED, MSGPACK, Recorded, read


@dataclass(frozen=True)
class Window:
    """Which part of a record to play: seconds from its first message."""

    start_s: float = 0.0
    end_s: float | None = None


def rename(key: str, swarm: str | None) -> str:
    """``key`` under ``umci/<swarm>/`` instead of its recorded swarm (None: as recorded)."""
    if swarm is None:
        return key
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != keys.ROOT:
        return key
    return f"{keys.swarm_prefix(swarm)}/{parts[2]}"


def timeline(paths: list[Path], window: Window) -> Iterator[tuple[float, Recorded]]:
    """Each message of the files (in their order) within ``window``, with its time in
    seconds from the first message of the first file."""
    first: int | None = None
    for path in paths:
        for message in read(path):
            if first is None:
                first = message.log_time_ns
            at = (message.log_time_ns - first) / 1e9
            if at < window.start_s:
                continue
            if window.end_s is not None and at > window.end_s:
                return
            yield at - window.start_s, message


def live_nodes(session: zenoh.Session, swarm: str) -> list[str]:
    """The liveliness tokens of ``swarm``'s nodes that are up now."""
    replies = session.liveliness().get(keys.alive(swarm), timeout=2.0)
    return [str(reply.ok.key_expr) for reply in replies if reply.ok is not None]


#: How long a replay waits after its last sample before it closes (see Replayer.close).
LINGER_S = 1.0


class Replayer:
    """Publishes a record's messages on ``session``."""

    def __init__(self, session: zenoh.Session, swarm: str | None, rate: float):
        self.session = session
        self.swarm = swarm
        self.rate = rate
        self.published = 0
        self._tokens: dict[str, zenoh.LivelinessToken] = {}

    def play(self, messages: Iterator[tuple[float, Recorded]], stop: Callable[[], bool]) -> None:
        """Publish each message at its time (see the module) until done or ``stop()``."""
        began = time.monotonic()
        for at, message in messages:
            if stop():
                return
            if self.rate > 0:
                wait = at / self.rate - (time.monotonic() - began)
                if wait > 0 and _sleep(wait, stop):
                    return
            self._publish(message)

    def _publish(self, message: Recorded) -> None:
        key = rename(message.topic, self.swarm)
        kind = message.metadata.get("kind")
        if kind == DERIVED:
            return  # written for Foxglove from the samples, which go out themselves
        if kind == "liveliness":
            if message.data == b"put" and key not in self._tokens:
                self._tokens[key] = self.session.liveliness().declare_token(key)
            elif message.data == b"delete" and key in self._tokens:
                self._tokens.pop(key).undeclare()
            return
        encoding = message.metadata.get("zenoh_encoding") or (
            MSGPACK if message.message_encoding == "msgpack" else "application/octet-stream"
        )
        self.session.put(
            key,
            message.data,
            encoding=zenoh.Encoding(encoding),
            attachment=message.attachment,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        self.published += 1

    def close(self) -> None:
        """Take the tokens down, a moment after the last sample.

        Zenoh says nothing of when the router has passed on what a session sent, and
        closing the session at once lost the last samples at ``--rate 0``: a recorder
        of the replay missed the last 9 to 77 images (20 KB each) of a TWINBOT record in
        4 of 7 tries, with or without a query sent behind them as a barrier. Waiting
        :data:`LINGER_S` lost none in 5 tries, an hour's record among them.
        """
        time.sleep(LINGER_S)
        for token in self._tokens.values():
            token.undeclare()
        self._tokens.clear()


def _sleep(seconds: float, stop: Callable[[], bool]) -> bool:
    """Sleep ``seconds`` in short steps; True if ``stop()`` came meanwhile."""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        if stop():
            return True
        time.sleep(min(left, 0.1))
    return False
