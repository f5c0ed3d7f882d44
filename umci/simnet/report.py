"""What a run counts on the operator's side, and the report's sections built from it.

The world (:mod:`umci.simnet.world`, one link or many) feeds the operator sessions'
events here and builds the report's sections from them, and ``umci swarm``
(:mod:`umci.runtime.swarm`) its ``rovs`` with :func:`rov_section`, so the JSON schema
is one. ``umci report`` (:mod:`umci.report`) builds the same
sections from a record with the same functions (:func:`links_section`,
:meth:`RovRecord.order_changed`, :func:`image_figures`, :func:`order_figures`,
:func:`status_intervals`), so that a simulated run's record gives the simulator's
figures exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from umci.config import Scenario
from umci.models.channel import DirectionStats, mean_std
from umci.stack.cycle import is_one_link
from umci.stack.operator_session import (
    ImageDelivered,
    OperatorEvent,
    OrderState,
    OrderUpdate,
    StatusReceived,
)

if TYPE_CHECKING:  # the report needs no vehicle, camera or codec to be imported
    from umci.assembly.rov_core import RovCore


@dataclass
class RovRecord:
    """What the operator side counts for one ROV."""

    images: int = 0
    image_bytes: int = 0
    image_latency: list[float] = field(default_factory=list)
    accepted: int = 0
    done: int = 0
    failed: int = 0
    cancelled: int = 0
    order_latency: list[float] = field(default_factory=list)
    #: When each status arrived (the intervals between them are reported).
    statuses: list[float] = field(default_factory=list)
    #: When each order still running was queued, by ticket.
    submitted: dict[int, float] = field(default_factory=dict)

    def order_changed(self, ticket: int, state: OrderState, time: float) -> None:
        """Count an order's change of state (its latency: from queued to done)."""
        if state is OrderState.QUEUED:
            self.submitted[ticket] = time
        elif state is OrderState.ACCEPTED:
            self.accepted += 1
        elif state is OrderState.DONE:
            self.done += 1
            self.order_latency.append(time - self.submitted.pop(ticket, time))
        elif state is OrderState.FAILED:
            self.failed += 1
        elif state is OrderState.CANCELLED:
            self.cancelled += 1


class Recorder:
    """Counts the operator sessions' events per ROV."""

    def __init__(self, rovs: Mapping[str, RovCore], log: Callable[[dict[str, Any]], None]) -> None:
        self.rovs = rovs
        self.log = log
        self.records = {name: RovRecord() for name in rovs}

    def collect(self, name: str, events: list[OperatorEvent]) -> None:
        """Count what the operator's session with ``name`` reported."""
        record = self.records[name]
        for event in events:
            if isinstance(event, StatusReceived):
                record.statuses.append(event.time)
            elif isinstance(event, ImageDelivered):
                record.images += 1
                record.image_bytes += len(event.image)
                offered = self.rovs[name].delivered(event.image)
                if offered is not None:
                    record.image_latency.append(event.time - offered)
                self.log({"event": "image", "rov": name, "bytes": len(event.image)})
            elif isinstance(event, OrderUpdate):
                self._order(name, record, event)

    def _order(self, name: str, record: RovRecord, event: OrderUpdate) -> None:
        record.order_changed(event.ticket, event.state, event.time)
        self.log({"event": "order", "rov": name, "ticket": event.ticket,
                  "order": event.order.TYPE.label, "state": event.state.value,
                  "reason": event.reason})  # fmt: skip

    def sections(self, duration: float) -> dict[str, Any]:
        """The report's ``images``, ``orders`` and ``recovery`` sections."""
        images, orders, recovery = {}, {}, {}
        for name, record in self.records.items():
            images[name] = {
                **image_figures(record, duration),
                "latency_s_mean": round(mean_std(record.image_latency)[0], 3),
            }
            orders[name] = order_figures(record)
            rec = self.rovs[name].session.recovery
            recovery[name] = {
                "losses": rec.losses,
                "recovered": rec.recovered,
                "time_lost_s": round(rec.time_lost_s, 2),
            }
        return {"images": images, "orders": orders, "recovery": recovery}


def image_figures(record: RovRecord, duration: float) -> dict[str, Any]:
    """A ROV's images whole at the operator, and their goodput."""
    return {
        "delivered": record.images,
        "goodput_bps": round(record.image_bytes * 8 / duration, 2),
    }


def order_figures(record: RovRecord) -> dict[str, Any]:
    """A ROV's orders by outcome, and the mean time from queued to done."""
    return {
        "accepted": record.accepted,
        "done": record.done,
        "latency_s_mean": round(mean_std(record.order_latency)[0], 3),
        "failed": record.failed,
        "cancelled": record.cancelled,
    }


def run_header(
    scenario: str, profile: str, seed: int, duration: float, wall_seconds: float
) -> dict[str, Any]:
    """The report's first fields: what ran, how long, how fast."""
    return {
        "scenario": scenario,
        "profile": profile,
        "seed": seed,
        "sim_seconds": round(duration, 3),
        "wall_seconds": round(wall_seconds, 3),
    }


@dataclass
class StatusTimes:
    """When a ROV's statuses came, summed up as they come: constant memory, so that a
    flood of statuses (anyone on a site's router can publish them) cannot grow it."""

    count: int = 0
    first: float = 0.0
    last: float = 0.0
    longest_gap: float = 0.0

    def add(self, time: float) -> None:
        if self.count:
            self.longest_gap = max(self.longest_gap, time - self.last)
        else:
            self.first = time
        self.last = time
        self.count += 1

    def intervals(self, start: float, end: float) -> dict[str, float]:
        """The mean interval between the statuses, and the longest time without one.

        The longest silence includes the one after the last status until ``end``, the
        end of the run: a link that went quiet for good would otherwise show only the
        gaps before it (a 95 s outage at the end of a run reported "max 14 s"). A ROV
        never heard was silent the whole run, from ``start``. The time before the first
        status is left out: every run starts with the nodes' start-up, which says
        nothing of the link.
        """
        mean = (self.last - self.first) / (self.count - 1) if self.count > 1 else 0.0
        silence = end - (self.last if self.count else start)
        return {
            "status_interval_s_mean": round(mean, 3),
            "status_interval_s_max": round(max(self.longest_gap, silence, 0.0), 3),
        }


@dataclass(frozen=True)
class Undecodable:
    """The PDUs between the operator and one ROV that a good frame brought and their
    sessions could not decode, counted and dropped
    (:attr:`~umci.stack.operator_session.OperatorSession.undecodable`,
    :attr:`~umci.stack.rov_session.RovSession.undecodable`): none in a healthy run."""

    #: ROV PDUs the operator's session with this ROV dropped.
    operator: int
    #: Operator PDUs this ROV's session dropped.
    rov: int


def rov_section(
    hops: int,
    statuses: Mapping[str, float],
    first_status_s: float | None,
    images: int,
    image_bytes: int,
    duration: float,
    *,
    undecodable: Undecodable | None,
    **more: object,
) -> dict[str, Any]:
    """One ROV's entry in the report's ``rovs``, the same in ``umci sim`` (multi-hop) and
    ``umci swarm``: its hops, its status figures (:meth:`StatusTimes.intervals`), when
    its first status came (None: never), its images' goodput over ``duration`` and the
    PDUs its sessions dropped undecoded (None: the runtime does not know them).
    ``more``: what only one runtime knows (the simulator's bounds and command delay,
    the real-time first image), after the first status."""
    return {
        "hops": hops,
        **statuses,
        "first_status_s": None if first_status_s is None else round(first_status_s, 3),
        **more,
        "image_goodput_bps": round(image_bytes * 8 / duration, 2),
        "images_delivered": images,
        "undecodable_pdus": None if undecodable is None else asdict(undecodable),
    }


def status_intervals(times: Sequence[float], start: float, end: float) -> dict[str, float]:
    """A ROV's status figures from its status times, the same in both runtimes
    (:meth:`StatusTimes.intervals`)."""
    summary = StatusTimes()
    for time in times:
        summary.add(time)
    return summary.intervals(start, end)


def direction_report(stats: DirectionStats, duration: float) -> dict[str, Any]:
    """One ``"<from>-><to>"`` entry of the report's ``links``."""
    delay, jitter = mean_std(stats.delays)
    gaps = [b - a for a, b in zip(stats.tx_starts, stats.tx_starts[1:], strict=False)]
    iat, iat_std = mean_std(gaps)
    return {
        "throughput_bps": round(stats.bytes_received * 8 / duration, 2),
        "delay_ms_mean": round(delay * 1000, 2),
        "jitter_ms": round(jitter * 1000, 2),
        "iat_ms_mean": round(iat * 1000, 2),
        "iat_ms_std": round(iat_std * 1000, 2),
        "frames_sent": stats.frames_sent,
        "frames_received": stats.frames_received,
        "lost": dict(stats.lost),
    }


class Medium(Protocol):
    """What the links section needs of one link: a simulated
    :class:`~umci.models.channel.Channel`, or one rebuilt from a record's events."""

    @property
    def stats(self) -> Mapping[str, DirectionStats]: ...

    def utilisation(self, duration: float) -> float: ...


def links_section(
    scenario: Scenario, media: Mapping[str, Medium], duration: float
) -> dict[str, Any]:
    """The report's ``links``: each direction of each link's ``media`` (by link name).

    A one-link scenario reports every direction as it is. A multi-hop one reports the
    directions to and from each link's master (two slaves overhearing each other carry
    nothing), each with its link, the link's utilisation and its collisions.
    """
    if is_one_link(scenario.topology()):
        return {
            key: direction_report(direction, duration)
            for medium in media.values()
            for key, direction in medium.stats.items()
        }
    links: dict[str, Any] = {}
    for link in scenario.links:
        directions = media[link.name].stats
        collisions = sum(s.lost["collision"] for s in directions.values())
        utilization = round(media[link.name].utilisation(duration), 4)
        for key, direction in directions.items():
            if link.master not in key.split("->"):
                continue
            links[key] = {
                **direction_report(direction, duration),
                "link": link.name,
                "utilization": utilization,
                "collisions": collisions,
            }
    return links
