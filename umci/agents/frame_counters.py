"""Where a node keeps its frame counters, so that a restart neither reuses nor accepts one twice.

A sender that began again from counter 0 after a restart would reuse counters its
peers have accepted already: they would refuse it as a replay (a lockout of the
node), or, worse, a receiver that had restarted too would accept an attacker's
recording of the old frames. So each node keeps ``<directory>/<swarm>-<node>.ctr``:

- its send counters *reserved ahead*: :class:`~umci.stack.frame_auth.FrameAuth`
  calls its ``reserve`` hook (:meth:`CounterFile.save`) before a frame whose counter
  reaches the reserved mark leaves, with every pair's mark moved
  :attr:`~umci.stack.frame_auth.AuthParams.reserve_margin` ahead; a new process
  starts from the marks, so a restart skips at most that many counters and never
  reuses one;
- its receive floors (the highest counter accepted per pair), written before an
  accepted frame is handed up, so that a restarted receiver still refuses a replay
  of anything it accepted before (synced to the disk with the next reservation:
  see :meth:`CounterFile.save` for why).

The file names the key it was kept for (:attr:`~umci.stack.frame_auth.AuthParams.key_id`,
a fingerprint): under a new key the old floors would refuse every peer's new
frames (counters from 0 again) as replays, so a file of another key counts as none.
A missing file is a node's first start (counters from 0). A file that cannot be read
or does not parse is not: starting afresh then could reuse counters, so
:meth:`CounterFile.load` warns and raises :class:`CounterFileError`, and the node
refuses to start authenticated until the file is restored or the swarm has a new key.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from umci.errors import UmciError
from umci.stack.frame_auth import COUNTER_LIMIT, Pair

log = logging.getLogger(__name__)


class CounterFileError(UmciError):
    """A counter file that exists but cannot be trusted."""


class CounterFile:
    """The send counters and receive floors of one node, in ``<directory>/<swarm>-<node>.ctr``."""

    def __init__(self, directory: Path, swarm: str, node: str, key_id: str):
        """``key_id``: the fingerprint of the swarm key the counters are kept for."""
        self.path = directory / f"{swarm}-{node}.ctr"
        self.key_id = key_id
        #: the send counters last synced to the disk
        self._synced: dict[Pair, int] | None = None

    def load(self) -> tuple[dict[Pair, int], dict[Pair, int]] | None:
        """``(send counters to start from, receive floors)``; None when there is no file,
        or one kept for another key (the swarm was given a new one).

        CounterFileError (after a warning) when the file is there but unusable.
        """
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise self._refuse(f"cannot be read ({exc})") from None
        try:
            obj = json.loads(text)
            if obj["key"] != self.key_id:
                log.info("%s was kept for another key: the frame counters start afresh", self.path)
                return None
            return _pairs(obj["send"]), _pairs(obj["floors"])
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise self._refuse(f"does not parse ({exc})") from None

    def _refuse(self, why: str) -> CounterFileError:
        message = (
            f"the frame counter file {self.path} {why}: refusing to start authenticated, "
            "since starting afresh could reuse counters (restore the file, or give the "
            "swarm a new key)"
        )
        log.warning("%s", message)
        return CounterFileError(message)

    def save(self, send: dict[Pair, int], floors: dict[Pair, int]) -> None:
        """Store both (a new file renamed over the old): the ``reserve`` hook of
        :class:`~umci.stack.frame_auth.FrameAuth`.

        A new reservation of send counters is synced to the disk (file and directory)
        before this returns, since a reused counter is the one thing a restart must
        never do; it comes once per ``reserve_margin`` frames. A change of the floors
        alone (every accepted frame) is written but not synced, which costs ~0.1 ms
        instead of ~10 ms: it survives a crash of the process at once and a power
        loss once the kernel writes it back (30 s by default on Linux), and all a
        lost floor allows is the replay of a frame accepted in those seconds.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        obj = {"key": self.key_id, "send": _strings(send), "floors": _strings(floors)}
        durable = send != self._synced
        temporary = self.path.with_suffix(".tmp")
        with temporary.open("w") as out:
            out.write(json.dumps(obj, sort_keys=True) + "\n")
            if durable:
                out.flush()
                os.fsync(out.fileno())
        os.replace(temporary, self.path)
        if durable:
            directory = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(directory)
            finally:
                os.close(directory)
            self._synced = dict(send)


def _strings(counters: dict[Pair, int]) -> dict[str, int]:
    return {f"{src}-{dst}": value for (src, dst), value in sorted(counters.items())}


def _pairs(obj: object) -> dict[Pair, int]:
    """The counters of a ``{"src-dst": n}`` object, every address and count checked."""
    if not isinstance(obj, dict):
        raise TypeError(f"{obj!r} is not an object")
    out: dict[Pair, int] = {}
    for name, value in obj.items():
        src, dst = (int(part) for part in name.split("-"))
        if not (0 <= src <= 15 and 0 <= dst <= 15):
            raise ValueError(f"{name!r} is not a pair of 4-bit addresses")
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= COUNTER_LIMIT:
            raise ValueError(f"{value!r} is not a counter")
        out[(src, dst)] = value
    return out
