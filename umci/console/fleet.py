"""What the console shows of the fleet, built from the samples it hears (no I/O).

:class:`Fleet` takes the operator agent's samples (statuses, images, orders, events),
the link plugins' states, liveliness and the channel service's figures, keeps the
latest of each per ROV and link, and returns for each sample the messages every
browser must get (docs/console.md's WebSocket protocol); :meth:`Fleet.snapshot` is
the whole fleet for a page that connects (and ``GET /api/fleet``).

Anyone on the site's router can put on these keys, so nothing a sample holds may
raise here or break the page: payloads go through :func:`plain` (JSON scalars,
short strings, shallow lists and maps only), a payload that is not a msgpack map is
counted in :attr:`Fleet.refused` and dropped.
"""

from __future__ import annotations

import base64
import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from umci import config, keys
from umci.codecs.debt_header import MAX_SIZE, read_header
from umci.errors import DecodeError
from umci.runtime import messages
from umci.stack.orders import DEFAULT_IMAGE_BYTES

#: Complete images kept per ROV for the page's strip.
STRIP = 6
#: Positions kept per ROV for its track on the map.
TRACK = 300
#: A new track point only once the ROV moved this far (metres).
TRACK_STEP_M = 0.05
#: Alerts kept for a page that connects.
ALERTS = 200
#: Orders kept per ROV (the latest update of each ticket).
ORDERS = 50
#: A sample larger than this is refused (an image's PNG and DEBT bytes are < 1 MiB).
MAX_SAMPLE_BYTES = 4 << 20
#: Strings from samples are cut to this length before they reach a page.
MAX_STRING = 300

#: How each event of ``rov/<addr>/events`` reads in the alert log.
EVENT_LEVELS = {
    "link_lost": "warning",
    "link_restored": "info",
    "node_up": "info",
    "recovered": "warning",
    "image_dropped": "info",
}
#: Order states worth an alert.
ORDER_ALERTS = {"failed": "error", "cancelled": "info"}
#: Order states of an order still running (the map shows a running GoTo's target).
RUNNING = frozenset({"queued", "sent", "accepted"})


def plain(value: object, depth: int = 3) -> Any:
    """``value`` as JSON can carry it: finite numbers, short strings, booleans, None,
    and lists and maps of them ``depth`` deep; anything else (bytes, NaN, deeper
    nesting) becomes None."""
    if value is None or isinstance(value, bool | int):
        return value if not isinstance(value, int) or abs(value) < 2**53 else None
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, str):
        return value[:MAX_STRING]
    if depth <= 0:
        return None
    if isinstance(value, list | tuple):
        return [plain(v, depth - 1) for v in value[:64]]
    if isinstance(value, dict):
        return {str(k)[:64]: plain(v, depth - 1) for k, v in list(value.items())[:64]}
    return None


def number(value: object) -> float | None:
    """A finite number from a sample, else None."""
    return float(value) if messages.is_finite_number(value) else None  # type: ignore[arg-type]


def located(status: dict[str, Any]) -> bool:
    """Whether a status says where the ROV is: one whose autopilot has not reported a
    position yet answers 0, 0, 0, which would put it on the operator and draw a track
    from there (a ROV in the water is never exactly at the surface's origin)."""
    return not (status.get("x_m") == 0 and status.get("y_m") == 0 and status.get("z_m") == 0)


def png_url(png: object) -> str | None:
    """A PNG's bytes as a ``data:`` URL the page can show, or None."""
    if not isinstance(png, bytes) or not png.startswith(b"\x89PNG"):
        return None
    return "data:image/png;base64," + base64.b64encode(png).decode()


def coded_settings(debt: object) -> dict[str, Any] | None:
    """What a DEBT stream's header says it was coded with, or None."""
    if not isinstance(debt, bytes):
        return None
    try:
        info = read_header(debt, max_size=MAX_SIZE)
    except (DecodeError, ValueError, IndexError):
        return None
    return {
        "width": info.width,
        "height": info.height,
        "colour": info.colour,
        "roi": [list(r) for r in info.roi],
        "roi_shift": info.roi_shift,
    }


@dataclass
class RovView:
    """One ROV as the page shows it."""

    name: str
    address: int
    hops: int
    parent: str | None
    pose: dict[str, float]
    status: dict[str, Any] | None = None
    received: float | None = None
    image: dict[str, Any] | None = None
    strip: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=STRIP))
    orders: dict[int, dict[str, Any]] = field(default_factory=dict)
    track: deque[list[float]] = field(default_factory=lambda: deque(maxlen=TRACK))
    link_losses: int = 0
    recoveries: int = 0
    restarts: int = 0
    owner: str | None = None
    sticks: dict[str, Any] | None = None
    budget_bytes: int = DEFAULT_IMAGE_BYTES

    def to_json(self) -> dict[str, Any]:
        newest_first = sorted(self.orders.values(), key=lambda o: -o["ticket"])
        return {
            "name": self.name,
            "address": self.address,
            "hops": self.hops,
            "parent": self.parent,
            "pose": self.pose,
            "status": self.status,
            "received": self.received,
            "image": self.image,
            "strip": list(self.strip),
            "orders": newest_first,
            "track": list(self.track),
            "link_losses": self.link_losses,
            "recoveries": self.recoveries,
            "restarts": self.restarts,
            "owner": self.owner,
            "sticks": self.sticks,
            "budget_bytes": self.budget_bytes,
        }


class Fleet:
    """The fleet of one scenario, as its operator agent, plugins and channel report it."""

    def __init__(self, scenario: config.Scenario, swarm: str | None = None):
        self.scenario = scenario
        self.swarm = swarm or scenario.swarm
        self.rovs: dict[str, RovView] = {}
        for rov in scenario.rovs:
            parent = scenario.parent(rov.name)
            self.rovs[rov.name] = RovView(
                rov.name, rov.address, scenario.hops(rov.name),
                parent[0] if parent else None, _pose(rov),
            )  # fmt: skip
        self._by_address = {rov.address: rov.name for rov in scenario.rovs}
        self.operator_alive = False
        self.alerts: deque[dict[str, Any]] = deque(maxlen=ALERTS)
        self._states: dict[str, dict[str, Any]] = {link.name: {} for link in scenario.links}
        self._stats: dict[str, list[dict[str, Any]]] = {}
        self._handlers = {
            keys.KeyKind.ROV_STATUS: self._status,
            keys.KeyKind.ROV_IMAGE: self._image,
            keys.KeyKind.ROV_ORDERS: self._order,
            keys.KeyKind.ROV_EVENTS: self._event,
        }
        #: Samples refused, by kind (a payload that is not a msgpack map, one too large).
        self.refused: Counter[str] = Counter()

    # --- what comes in -------------------------------------------------------------------

    def on_sample(self, key: str, data: bytes, now: float) -> list[dict[str, Any]]:
        """One sample of the swarm's keys; the messages for every page."""
        parsed = keys.parse(key)
        if parsed is None or parsed.swarm != self.swarm:
            return []
        if len(data) > MAX_SAMPLE_BYTES:
            self.refused[f"{parsed.kind.value}_too_large"] += 1
            return []
        if parsed.kind is keys.KeyKind.GPLI:
            if parsed.stream is not keys.GpliStream.STATE:
                return []
            return self._link_state(parsed.link, parsed.node, data)
        name = self._by_address.get(parsed.addr if parsed.addr is not None else -1)
        if name is None:
            return []
        handler = self._handlers.get(parsed.kind)
        if handler is None:
            return []
        try:
            value = messages.unpack(data)
        except DecodeError:
            self.refused[f"{parsed.kind.value}_invalid"] += 1
            return []
        return handler(self.rovs[name], value, now)

    def on_operator(self, alive: bool, now: float) -> list[dict[str, Any]]:
        """The operator node's liveliness token appeared or went."""
        if alive == self.operator_alive:
            return []
        self.operator_alive = alive
        text = "the operator node is up" if alive else "the operator node is gone"
        level = "info" if alive else "error"
        return [
            {"type": "operator", "alive": alive},
            self._alert(now, None, "operator", level, text),
        ]

    def on_stats(self, report: dict[str, Any]) -> list[dict[str, Any]]:
        """The channel service's figures per link direction (``simnet/stats``'s ``links``:
        ``"<sender>-><receiver>"`` and, on a multi-hop scenario, the link's name)."""
        directions = report.get("links")
        if not isinstance(directions, dict):
            self.refused["simnet_stats_invalid"] += 1
            return []
        stats: dict[str, list[dict[str, Any]]] = {}
        for direction, figures in directions.items():
            link = self._link_of(str(direction), figures)
            if link is None:
                continue
            row: dict[str, Any] = {"direction": str(direction)[:64]}
            for name, value in figures.items():
                if name == "lost" and isinstance(value, dict):
                    row.update({f"lost_{k}"[:64]: number(v) for k, v in value.items()})
                elif name != "link":
                    row[str(name)[:64]] = number(value)
            stats.setdefault(link, []).append(row)
        self._stats = stats
        return [{"type": "links", "links": self.links()}]

    def _link_of(self, direction: str, figures: object) -> str | None:
        """The scenario link a direction's figures are about, or None."""
        if not isinstance(figures, dict):
            return None
        named = figures.get("link")
        if isinstance(named, str):
            return named if named in self._states else None
        sender, _, receiver = direction.partition("->")
        for link in self.scenario.links:
            if sender in link.nodes and receiver in link.nodes:
                return link.name
        return None

    def set_owner(self, rov: str, owner: str | None) -> list[dict[str, Any]]:
        """Who controls ``rov``'s sticks now (a client id, or None)."""
        self.rovs[rov].owner = owner
        return [{"type": "control", "rov": rov, "owner": owner}]

    def sticks_sent(self, rov: str, sticks: dict[str, float], now: float) -> list[dict[str, Any]]:
        """The sticks last sent to ``rov``, for every page to show."""
        view = self.rovs[rov]
        view.sticks = {**sticks, "sent": now}
        return [{"type": "sticks", "rov": rov, "sticks": sticks, "sent": now}]

    # --- per kind --------------------------------------------------------------------------

    def _status(self, rov: RovView, value: dict[str, Any], now: float) -> list[dict[str, Any]]:
        status = plain(value)
        rov.status, rov.received = status, now
        north, east = number(status.get("x_m")), number(status.get("y_m"))
        if north is not None and east is not None and located(status):
            last = rov.track[-1] if rov.track else None
            if last is None or math.hypot(north - last[0], east - last[1]) >= TRACK_STEP_M:
                rov.track.append([north, east])
        return [{"type": "status", "rov": rov.name, "status": status, "received": now}]

    def _image(self, rov: RovView, value: dict[str, Any], now: float) -> list[dict[str, Any]]:
        debt = value.get("debt")
        sequence = value.get("sequence")
        image = {
            "sequence": sequence if isinstance(sequence, int) else None,
            "complete": value.get("complete") is True,
            "bytes": len(debt) if isinstance(debt, bytes) else 0,
            "png": png_url(value.get("png")),
            "coded": coded_settings(debt),
            "received": now,
        }
        rov.image = image
        if image["complete"] and image["png"] is not None:
            rov.strip.append({"sequence": image["sequence"], "png": image["png"]})
        return [{"type": "image", "rov": rov.name, "image": image}]

    def _order(self, rov: RovView, value: dict[str, Any], now: float) -> list[dict[str, Any]]:
        ticket = value.get("ticket")
        if not isinstance(ticket, int) or isinstance(ticket, bool):
            self.refused["rov_orders_invalid"] += 1
            return []
        order = {**plain(value), "received": now}
        rov.orders[ticket] = order
        if len(rov.orders) > ORDERS:
            del rov.orders[min(rov.orders)]
        given = order.get("order")
        fields: dict[str, Any] = given if isinstance(given, dict) else {}
        size = fields.get("size_bytes") if fields.get("type") == "image_settings" else None
        if isinstance(size, int) and size > 0 and order.get("state") in RUNNING | {"done"}:
            rov.budget_bytes = size
        out = [{"type": "order", "rov": rov.name, "order": order}]
        level = ORDER_ALERTS.get(str(order.get("state")))
        if level is not None:
            reason = f": {order['reason']}" if order.get("reason") else ""
            text = f"order {ticket} ({fields.get('type')}) {order['state']}{reason}"
            out.append(self._alert(now, rov.name, f"order_{order['state']}", level, text))
        return out

    def _event(self, rov: RovView, value: dict[str, Any], now: float) -> list[dict[str, Any]]:
        event = value.get("event")
        if not isinstance(event, str) or event not in EVENT_LEVELS:
            self.refused["rov_events_invalid"] += 1
            return []
        if event == "link_lost":
            rov.link_losses += 1
            silent, bound = value.get("silent_s"), value.get("bound_s")
            text = f"link lost: no status for {silent} s (bound {bound} s)"
        elif event == "link_restored":
            text = f"link restored after {value.get('silent_s')} s"
        elif event == "node_up":
            rov.restarts += 1
            cuts_off = plain(value.get("cuts_off"), 1) or []
            text = f"node (re)started; polled at once: {', '.join(map(str, cuts_off))}"
        elif event == "recovered":
            rov.recoveries += 1
            text = "came back by its own link-loss recovery"
        else:
            text = f"image {value.get('sequence')} dropped: {plain(value.get('reason'))}"
        return [self._alert(now, rov.name, event, EVENT_LEVELS[event], text)]

    def _link_state(self, link: str | None, node: str | None, data: bytes) -> list[dict[str, Any]]:
        if link not in self._states or node is None:
            return []
        try:
            value = messages.unpack(data)
        except DecodeError:
            self.refused["gpli_state_invalid"] += 1
            return []
        self._states[link][node] = plain(value, 2)
        return [{"type": "links", "links": self.links()}]

    def _alert(
        self, now: float, rov: str | None, event: str, level: str, text: str
    ) -> dict[str, Any]:
        alert = {"t": now, "rov": rov, "event": event, "level": level, "text": text}
        self.alerts.append(alert)
        return {"type": "alert", "alert": alert}

    # --- what goes out ---------------------------------------------------------------------

    def links(self) -> list[dict[str, Any]]:
        """Every link of the scenario with what its plugins and the channel said."""
        return [
            {
                "name": link.name,
                "medium": self.scenario.modem_of(link.name).medium.value,
                "master": link.master,
                "nodes": list(link.nodes),
                "state": self._states.get(link.name, {}),
                "stats": self._stats.get(link.name),
            }
            for link in self.scenario.links
        ]

    def snapshot(self, now: float) -> dict[str, Any]:
        """The whole fleet (``GET /api/fleet``, and the first message of every page)."""
        operator = self.scenario.operator
        return {
            "swarm": self.swarm,
            "server_time": now,
            "operator_alive": self.operator_alive,
            "operator": {"name": operator.name, **_pose(operator)},
            "links": self.links(),
            "rovs": {name: rov.to_json() for name, rov in self.rovs.items()},
            "alerts": list(self.alerts),
        }


def _pose(node: config.Node) -> dict[str, float]:
    return {"north_m": node.pose.north_m, "east_m": node.pose.east_m, "down_m": node.pose.down_m}
