"""What a run counts on the operator's side, and the report's sections built from it.

Both worlds (one link, :mod:`umci.simnet.world`; multi-hop, :mod:`umci.simnet.swarm`)
feed the operator sessions' events here and build the same report sections, so
the JSON schema is one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from umci.simnet.channel import DirectionStats, mean_std
from umci.simnet.rov import SimRov
from umci.stack.operator_session import (
    ImageDelivered,
    OperatorEvent,
    OrderState,
    OrderUpdate,
    StatusReceived,
)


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


class Recorder:
    """Counts the operator sessions' events per ROV."""

    def __init__(self, rovs: Mapping[str, SimRov], log: Callable[[dict[str, Any]], None]) -> None:
        self.rovs = rovs
        self.log = log
        self.records = {name: RovRecord() for name in rovs}
        self._submitted: dict[tuple[str, int], float] = {}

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
        key = (name, event.ticket)
        if event.state is OrderState.QUEUED:
            self._submitted[key] = event.time
        elif event.state is OrderState.ACCEPTED:
            record.accepted += 1
        elif event.state is OrderState.DONE:
            record.done += 1
            record.order_latency.append(event.time - self._submitted.pop(key, event.time))
        elif event.state is OrderState.FAILED:
            record.failed += 1
        elif event.state is OrderState.CANCELLED:
            record.cancelled += 1
        self.log({"event": "order", "rov": name, "ticket": event.ticket,
                  "order": event.order.TYPE.label, "state": event.state.value,
                  "reason": event.reason})  # fmt: skip

    def sections(self, duration: float) -> dict[str, Any]:
        """The report's ``images``, ``orders`` and ``recovery`` sections."""
        images, orders, recovery = {}, {}, {}
        for name, record in self.records.items():
            images[name] = {
                "delivered": record.images,
                "goodput_bps": round(record.image_bytes * 8 / duration, 2),
                "latency_s_mean": round(mean_std(record.image_latency)[0], 3),
            }
            orders[name] = {
                "accepted": record.accepted,
                "done": record.done,
                "latency_s_mean": round(mean_std(record.order_latency)[0], 3),
                "failed": record.failed,
                "cancelled": record.cancelled,
            }
            rec = self.rovs[name].session.recovery
            recovery[name] = {
                "losses": rec.losses,
                "recovered": rec.recovered,
                "time_lost_s": round(rec.time_lost_s, 2),
            }
        return {"images": images, "orders": orders, "recovery": recovery}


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
