"""What the operator tells its clients about each ROV: the payloads of its keys, no I/O.

The operator agent (:mod:`umci.agents.operator`) publishes these on Zenoh; the
virtual-time simulator writes them into its record (:mod:`umci.simnet.recording`).
Both build them here, one function per key, so a record of a simulated run holds
what a real operator would have said, field for field, and one report tool reads
both:

* ``rov/<addr>/status`` (:func:`status_payload`): the decoded status, whether it says
  the ROV came back by its own recovery, the latest order update, and the ROV's
  typical status interval and its bound, so that a client can judge a status's age;
* ``rov/<addr>/orders`` (:func:`order_payload`): each change of an order's state;
* ``rov/<addr>/events`` (:func:`event_payload`): ``link_lost`` once no status came for
  the bound, ``link_restored`` with the next one, ``recovered``, ``node_up``,
  ``image_dropped``;
* ``rov/<addr>/image`` (:func:`image_payload`): a newly contiguous prefix or the whole
  image, as DEBT bytes and a PNG rendering (None when there is none);
* ``rov/<addr>/commands`` (:func:`command_payload`): a command answered and its reply.

:class:`OperatorFeed` keeps what those payloads need across events (the latest order
of each ROV, when each was last heard, which are lost) and is driven by the caller's
clock: the agent's event loop or the simulator's scheduler.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from umci import keys
from umci.frame_json import order_to_json, status_to_json
from umci.stack.operator_session import (
    ImageDropped,
    OperatorEvent,
    OrderUpdate,
    StatusReceived,
)

#: How often the operator looks for ROVs whose status is overdue (``link_lost``).
LINK_WATCH_S = 1.0


@dataclass(frozen=True)
class Publication:
    """One payload for one key; ``rov`` names the ROV it is about."""

    key: str
    rov: str
    payload: dict[str, Any]


def status_payload(
    event: StatusReceived,
    last_order: dict[str, Any] | None,
    typical_s: float,
    bound_s: float,
) -> dict[str, Any]:
    """``rov/<addr>/status``."""
    return {
        **status_to_json(event.status),
        "recovered": event.recovered,
        "t": event.time,
        "last_order": last_order,
        "interval_typical_s": round(typical_s, 3),
        "interval_bound_s": round(bound_s, 3),
    }


def order_payload(event: OrderUpdate) -> dict[str, Any]:
    """``rov/<addr>/orders``."""
    return {
        "ticket": event.ticket,
        "order": order_to_json(event.order),
        "state": event.state.value,
        "reason": event.reason,
        "t": event.time,
    }


def event_payload(kind: str, now: float, **fields: object) -> dict[str, Any]:
    """``rov/<addr>/events``: what happened (``kind``), when, and its particulars."""
    return {"event": kind, "t": now, **fields}


def image_payload(sequence: int, complete: bool, data: bytes, png: bytes | None) -> dict[str, Any]:
    """``rov/<addr>/image``."""
    return {"sequence": sequence, "complete": complete, "debt": data, "png": png}


def command_payload(
    command: str | None, payload: bytes, reply: dict[str, object], now: float
) -> dict[str, Any]:
    """``rov/<addr>/commands``: the payload as it came (bytes: it may be anything)."""
    return {"command": command, "payload": payload, "reply": reply, "t": now}


class OperatorFeed:
    """Turns the operator sessions' events into the payloads above, per ROV."""

    def __init__(
        self,
        swarm: str,
        address: Mapping[str, int],
        typical_s: Mapping[str, float],
        bound_s: Mapping[str, float],
    ):
        """``address``: each ROV's; ``typical_s`` and ``bound_s``: how often its status
        comes in the usual case and the longest the MAC lets it take
        (:class:`~umci.stack.plan.Plan`)."""
        self.swarm = swarm
        self.address = dict(address)
        self.by_address = {addr: name for name, addr in self.address.items()}
        self.typical_s = dict(typical_s)
        self.bound_s = dict(bound_s)
        self._last_order: dict[str, dict[str, Any]] = {}
        #: When each ROV was last heard (its status), or the feed started.
        self._heard: dict[str, float] = {}
        self._lost: set[str] = set()

    def start(self, now: float) -> None:
        """Count every ROV's silence from ``now``."""
        self._heard = dict.fromkeys(self.address, now)

    def event(self, name: str, kind: str, now: float, **fields: object) -> Publication:
        """One of ``name``'s events (see :func:`event_payload`)."""
        return Publication(
            keys.rov_events(self.swarm, self.address[name]),
            name,
            event_payload(kind, now, **fields),
        )

    def received(self, name: str, events: list[OperatorEvent], now: float) -> list[Publication]:
        """What the session with ``name`` reported, as publications (images aside: they
        are rendered first, by the caller, then built by :func:`image_payload`)."""
        addr = self.address[name]
        out: list[Publication] = []
        for event in events:
            if isinstance(event, StatusReceived):
                out.extend(self._status(name, addr, event, now))
            elif isinstance(event, OrderUpdate):
                self._last_order[name] = {
                    "ticket": event.ticket,
                    "order": event.order.TYPE.label,
                    "state": event.state.value,
                    "reason": event.reason,
                }
                out.append(Publication(keys.rov_orders(self.swarm, addr), name,
                                       order_payload(event)))  # fmt: skip
            elif isinstance(event, ImageDropped):
                out.append(self.event(name, "image_dropped", now, sequence=event.sequence,
                                      reason=event.reason))  # fmt: skip
        return out

    def _status(self, name: str, addr: int, event: StatusReceived, now: float) -> list[Publication]:
        status = status_payload(
            event, self._last_order.get(name), self.typical_s[name], self.bound_s[name]
        )
        out = [Publication(keys.rov_status(self.swarm, addr), name, status)]
        silent = event.time - self._heard.get(name, event.time)
        self._heard[name] = event.time
        if name in self._lost:
            self._lost.discard(name)
            out.append(self.event(name, "link_restored", now, silent_s=round(silent, 3)))
        if event.recovered:
            out.append(self.event(name, "recovered", now))
        return out

    def overdue(self, now: float) -> list[Publication]:
        """``link_lost`` for each ROV not heard for longer than its bound (once until it
        is heard again); call it every :data:`LINK_WATCH_S`."""
        out = []
        for name, heard in self._heard.items():
            silent = now - heard
            if name not in self._lost and silent > self.bound_s[name]:
                self._lost.add(name)
                out.append(self.event(name, "link_lost", now, silent_s=round(silent, 3),
                                      bound_s=round(self.bound_s[name], 3)))  # fmt: skip
        return out

    def command(
        self, key: str, payload: bytes, reply: dict[str, object], now: float
    ) -> Publication | None:
        """A command answered on ``key``, for ``rov/<addr>/commands``; None for a key with
        no address of this swarm's (no ROV to file it under)."""
        parsed = keys.parse(key)
        if parsed is None or parsed.addr is None or parsed.addr not in self.by_address:
            return None
        command = parsed.command.value if parsed.command is not None else None
        return Publication(
            keys.rov_commands(self.swarm, parsed.addr),
            self.by_address[parsed.addr],
            command_payload(command, payload, reply, now),
        )
