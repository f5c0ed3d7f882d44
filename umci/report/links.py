"""The channel's counts rebuilt from a record's ``simnet/events``, and the links section.

The simulated channel (:class:`~umci.models.channel.Channel`) counts each direction
of a link in a :class:`~umci.models.channel.DirectionStats` and says each event on
its trace; :class:`RecordedMedium` replays those events into the same counts, in the
same order, and :func:`~umci.simnet.report.links_section` (the simulator's) makes the
section. So a simulated run's record gives ``umci sim --json``'s ``links`` exactly:

* ``tx`` (a transmission starting at ``t``, ``frames`` frames, ``bytes`` on the air
  with the modem's terminator): every other node of the link is sent the frames and
  counts a start; the medium is busy for the airtime, as the channel computes it;
* ``lost`` (``from``, ``to``, ``cause``): one frame lost; an ``overflow`` (the
  sender's TX FIFO full) was never on the air, so it counts as sent too;
* ``rx`` (``from``, ``to``): one frame received, with its ``bytes`` and ``delay_s``
  (the simulator's record adds both; an event without them counts the frame only).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from umci.config import Scenario
from umci.models.channel import DirectionStats, LossCause
from umci.runtime.messages import is_finite_number

CAUSES = frozenset(c.value for c in LossCause)


class RecordedMedium:
    """One link's counts, rebuilt from its channel events."""

    def __init__(self, nodes: tuple[str, ...], bit_rate_bps: float):
        self.nodes = nodes
        self.bit_rate_bps = bit_rate_bps
        self.stats = {f"{a}->{b}": DirectionStats() for a in nodes for b in nodes if a != b}
        self.busy_time = 0.0
        #: Events that named a node not on the link, or lacked a field.
        self.skipped = 0

    def add(self, event: Mapping[str, Any]) -> None:
        """One event of this link (see the module)."""
        kind = event.get("event")
        sender = event.get("from")
        if kind == "tx":
            self._tx(sender, event)
            return
        direction = self.stats.get(f"{sender}->{event.get('to')}")
        if direction is None:
            self.skipped += 1
        elif kind == "rx":
            direction.frames_received += 1
            size, delay = event.get("bytes"), _number(event.get("delay_s"))
            if isinstance(size, int) and delay is not None:
                direction.bytes_received += size
                direction.delays.append(delay)
        elif kind == "lost" and event.get("cause") in CAUSES:
            cause = event["cause"]
            direction.frames_sent += cause == LossCause.OVERFLOW.value
            direction.lost[cause] += 1
        else:
            self.skipped += 1

    def _tx(self, sender: object, event: Mapping[str, Any]) -> None:
        start, frames, size = _number(event.get("t")), event.get("frames"), event.get("bytes")
        if (
            sender not in self.nodes
            or start is None
            or not isinstance(frames, int)
            or not isinstance(size, int)
        ):
            self.skipped += 1
            return
        for receiver in self.nodes:
            if receiver != sender:
                direction = self.stats[f"{sender}->{receiver}"]
                direction.frames_sent += frames
                direction.tx_starts.append(start)
        # As the channel adds it: end = start + airtime, then end - start.
        end = start + size * 8 / self.bit_rate_bps
        self.busy_time += end - start

    def utilisation(self, duration: float) -> float:
        """Fraction of ``duration`` the medium was busy (as the channel's)."""
        return min(self.busy_time / duration, 1.0) if duration > 0 else 0.0


def media(scenario: Scenario, events: list[dict[str, Any]]) -> dict[str, RecordedMedium]:
    """Every link of ``scenario`` rebuilt from ``events``."""
    rebuilt = {
        link.name: RecordedMedium(link.nodes, scenario.modem_of(link.name).bit_rate_bps)
        for link in scenario.links
    }
    for event in events:
        medium = rebuilt.get(event.get("link"))  # type: ignore[arg-type]
        if medium is not None:
            medium.add(event)
    return rebuilt


def _number(value: object) -> float | None:
    """A finite number as it was (an int stays an int: the sums must be the channel's),
    or None."""
    return value if is_finite_number(value) else None  # type: ignore[return-value]
