"""Where a ROV agent keeps its order sequence, so that a restart does not redo an order.

The RCP's one-bit order sequence (OID/EOID) lets the ROV recognise an order it has
already carried out when the operator sends it again; a process that restarted
and began again from EOID 0 would carry such an order out a second time (half
the time, when its OID was 0). So the agent writes the expected OID to a file
whenever an order changes it, before the reply goes out and before the order is
executed, and a new process of the same node resumes from it. The worst a crash
can then do is lose an order (accepted, never executed), never execute it twice.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)


class SequenceFile:
    """The expected OID of one ROV, in ``<directory>/<swarm>-<node>.eoid``."""

    def __init__(self, directory: Path, swarm: str, node: str):
        self.path = directory / f"{swarm}-{node}.eoid"

    def load(self) -> int | None:
        """The stored EOID (None: no earlier process, or an unreadable file)."""
        try:
            text = self.path.read_text().strip()
        except FileNotFoundError:
            return None
        except OSError as exc:
            log.warning("cannot read %s (%s): the order sequence starts afresh", self.path, exc)
            return None
        if text not in ("0", "1"):
            log.warning(
                "%s holds %r, not 0 or 1: the order sequence starts afresh", self.path, text
            )
            return None
        return int(text)

    def save(self, eoid: int) -> None:
        """Store ``eoid`` durably: a new file renamed over the old one, synced first."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_suffix(".tmp")
        with temporary.open("w") as out:
            out.write(f"{eoid}\n")
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, self.path)
