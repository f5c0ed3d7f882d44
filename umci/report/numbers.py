"""The report's numbers (``report.json``) from a record's series.

Where ``umci sim --json`` reports a figure, it is computed here by the simulator's
own code from what the record holds of the same events, so a simulated run's record
gives the same value: ``links`` (:func:`~umci.simnet.report.links_section` over the
media rebuilt from ``simnet/events``), each ROV's ``images`` delivered and goodput
and its ``orders`` by outcome (:class:`~umci.simnet.report.RovRecord` fed from
``rov/<addr>/image`` and ``rov/<addr>/orders``), and under ``rovs`` its status
intervals (:func:`~umci.simnet.report.status_intervals` over ``rov/<addr>/status``).

What the simulator measures where no key sees it (an image's latency from the
camera, a command's delay to the ROV, the ROV's own count of link losses) is not
in a record; the report gives instead what the operator saw: the time from an
image's first contiguous prefix to its whole, an order's time from queued to
accepted, and the link losses of ``rov/<addr>/events``. When the record holds the
ground truth (a simulated one: ``<node>/camera/offered``), each ROV's ``images`` also
give the PSNR of what the operator saw (:mod:`umci.report.psnr`), else ``psnr_db`` is
None.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from umci.config import Scenario
from umci.models.channel import mean_std
from umci.report import paper
from umci.report.links import RecordedMedium
from umci.report.load import Record, Stamped
from umci.report.psnr import Measured
from umci.runtime.messages import is_finite_number
from umci.simnet.report import (
    RovRecord,
    image_figures,
    links_section,
    order_figures,
    status_intervals,
)
from umci.stack.operator_session import OrderState

#: Order states as their payloads spell them.
STATES = {state.value: state for state in OrderState}


@dataclass(frozen=True)
class Outage:
    """A link loss the operator said: from ``link_lost`` to ``link_restored`` (None:
    not restored before the record ends)."""

    lost_s: float
    restored_s: float | None


def rov_names(record: Record, scenario: Scenario) -> dict[int, str]:
    """Address -> name of every ROV of the scenario, and of any other address the
    record holds (``rov<addr>``)."""
    names = {rov.address: rov.name for rov in scenario.rovs}
    seen = set(record.statuses) | set(record.images) | set(record.orders) | set(record.events)
    for addr in sorted(seen - names.keys()):
        names[addr] = f"rov{addr}"
    return names


def rov_record(record: Record, addr: int) -> RovRecord:
    """What the simulator's recorder would have counted for the ROV at ``addr``."""
    counts = RovRecord()
    counts.statuses.extend(s.t for s in record.statuses.get(addr, []))
    for image in record.images.get(addr, []):
        data = image.value.get("debt")
        if image.value.get("complete") is True and isinstance(data, bytes):
            counts.images += 1
            counts.image_bytes += len(data)
    for order in record.orders.get(addr, []):
        ticket, state = order.value.get("ticket"), STATES.get(order.value.get("state"))  # type: ignore[arg-type]
        if isinstance(ticket, int) and state is not None:
            counts.order_changed(ticket, state, order.t)
    return counts


def completions(images: list[Stamped]) -> list[tuple[float, float]]:
    """(when whole, seconds from its first contiguous prefix) of each whole image."""
    out = []
    first: tuple[object, float] | None = None
    for image in images:
        sequence = image.value.get("sequence")
        if first is None or first[0] != sequence:
            first = (sequence, image.t)
        if image.value.get("complete") is True:
            out.append((image.t, image.t - first[1]))
            first = None
    return out


def outages(events: list[Stamped]) -> list[Outage]:
    """The link losses in a ROV's events, in order."""
    out: list[Outage] = []
    lost: float | None = None
    for event in events:
        kind = event.value.get("event")
        if kind == "link_lost" and lost is None:
            lost = event.t
        elif kind == "link_restored" and lost is not None:
            out.append(Outage(lost, event.t))
            lost = None
    if lost is not None:
        out.append(Outage(lost, None))
    return out


def recoveries(statuses: list[Stamped]) -> list[float]:
    """When a ROV came back by its own recovery: the first of each run of statuses that
    say so (the ROV sets the flag for a while after it is heard again)."""
    out, before = [], False
    for status in statuses:
        now = status.value.get("recovered") is True
        if now and not before:
            out.append(status.t)
        before = now
    return out


def _status_field(statuses: list[Stamped], name: str) -> float | None:
    """A figure every status repeats (its bound, its typical interval): the last one's."""
    for status in reversed(statuses):
        value = status.value.get(name)
        if is_finite_number(value):
            return float(value)  # type: ignore[arg-type]
    return None


def _number(text: str | None, kind: type[int] | type[float]) -> float | None:
    """A simulated run's option as a number (None: not given)."""
    return None if text is None else kind(text)


def _mean(values: list[float], digits: int) -> float:
    return round(mean_std(values)[0], digits)


def rov_figures(
    record: Record, scenario: Scenario, addr: int, name: str, counts: RovRecord
) -> dict[str, Any]:
    """The ``rovs`` entry of one ROV: the status figures as the multi-hop simulator
    reports them, and what the operator saw of its link, orders and commands."""
    duration = record.duration_s
    statuses = record.statuses.get(addr, [])
    bound = _status_field(statuses, "interval_bound_s")
    gaps = [b - a for a, b in zip(counts.statuses, counts.statuses[1:], strict=False)]
    losses = outages(record.events.get(addr, []))
    accepted = _acceptance(record.orders.get(addr, []))
    commands = record.commands.get(addr, [])
    refused = [c for c in commands if not _ok(c.value.get("reply"))]
    images = image_figures(counts, duration)
    hops = scenario.hops(name) if any(r.name == name for r in scenario.rovs) else None
    return {
        "hops": hops,
        **status_intervals(counts.statuses, 0.0, duration),
        "first_status_s": round(counts.statuses[0], 3) if counts.statuses else None,
        "status_interval_bound_s": bound,
        "status_interval_typical_s": _status_field(statuses, "interval_typical_s"),
        "image_goodput_bps": images["goodput_bps"],
        "images_delivered": images["delivered"],
        "statuses": len(counts.statuses),
        "status_intervals_over_bound": sum(g > bound for g in gaps) if bound else 0,
        "order_accept_s_mean": _mean(accepted, 3),
        "commands": len(commands),
        "commands_refused": len(refused),
        "link_losses": len(losses),
        "link_restored": sum(o.restored_s is not None for o in losses),
        "time_lost_s": round(
            sum(
                (o.restored_s if o.restored_s is not None else duration) - o.lost_s for o in losses
            ),
            2,
        ),
        "recovered": len(recoveries(statuses)),
    }


def _ok(reply: object) -> bool:
    return isinstance(reply, dict) and reply.get("ok") is not False and "error" not in reply


def _acceptance(orders: list[Stamped]) -> list[float]:
    """Seconds from queued to accepted of each accepted order."""
    queued: dict[object, float] = {}
    out = []
    for order in orders:
        ticket, state = order.value.get("ticket"), order.value.get("state")
        if state == OrderState.QUEUED.value:
            queued[ticket] = order.t
        elif state == OrderState.ACCEPTED.value and ticket in queued:
            out.append(order.t - queued.pop(ticket))
    return out


def run_ber(record: Record, scenario: Scenario) -> float | None:
    """The run's bit error rate on its one link: the override of a simulated run, else
    the scenario's (None where it is a function of the distance)."""
    override = record.option("ber")
    if override is not None:
        return float(override)
    ber = scenario.modem_of(scenario.links[0].name).ber
    return float(ber) if isinstance(ber, int | float) else None


def table4(record: Record, scenario: Scenario, links: dict[str, Any]) -> dict[str, Any]:
    """Table 4's layout: per direction, throughput, delay, jitter and inter-arrival
    time; for MERBOTS, the paper's values beside (at both of its bit error rates) and
    the difference to those at the run's rate, if it is one of them."""
    merbots = paper.is_merbots(scenario)
    ber = run_ber(record, scenario) if merbots else None
    at = next((b for b in paper.BERS if ber is not None and math.isclose(b, ber)), None)
    sides = {key: side for side, key in paper.directions(scenario).items()} if merbots else {}
    rows = []
    for key, figures in links.items():
        side = sides.get(key)
        if merbots and side is None:
            continue
        row: dict[str, Any] = {"direction": key, "figures": {}}
        for figure in paper.FIGURES:
            cell: dict[str, Any] = {"value": figures[figure]}
            if side is not None:
                cell["paper"] = {str(b): paper.TABLE4.get((b, side, figure)) for b in paper.BERS}
                expected = paper.TABLE4.get((at, side, figure)) if at is not None else None
                cell["difference"] = (
                    round((figures[figure] - expected) / expected, 4) if expected else None
                )
            row["figures"][figure] = cell
        rows.append(row)
    return {"merbots": merbots, "ber": ber, "paper_ber": at, "rows": rows}


def numbers(
    record: Record,
    scenario: Scenario,
    rebuilt: Mapping[str, RecordedMedium],
    quality: Mapping[int, Measured],
) -> dict[str, Any]:
    """Everything ``report.json`` holds but its figures and notes; ``rebuilt``: the
    record's media (:func:`umci.report.links.media`); ``quality``: the PSNR measured
    by ROV address (:func:`umci.report.psnr.measure`), if the record holds ground truth
    (else ``psnr_db`` is None)."""
    duration = record.duration_s
    links = links_section(scenario, rebuilt, duration)
    images, orders, rovs = {}, {}, {}
    for addr, name in rov_names(record, scenario).items():
        counts = rov_record(record, addr)
        done = completions(record.images.get(addr, []))
        images[name] = {
            **image_figures(counts, duration),
            "first_trunk_to_whole_s_mean": _mean([d for _, d in done], 3),
            "psnr_db": quality[addr].summary() if addr in quality else None,
        }
        orders[name] = order_figures(counts)
        rovs[name] = rov_figures(record, scenario, addr, name, counts)
    return {
        "record": {
            "file": record.path.name,
            "swarm": record.swarm,
            "runtime": "simulated" if record.simulated else "real time",
            "seed": _number(record.option("seed"), int),
            "profile": record.option("profile"),
            "script": record.option("script"),
            "ber_override": _number(record.option("ber"), float),
            "duration_s": round(duration, 3),
            "undecodable_payloads": record.undecodable,
        },
        "links": links,
        "table4": table4(record, scenario, links),
        "images": images,
        "orders": orders,
        "rovs": rovs,
    }
