"""The report's figures: PNGs drawn with matplotlib's Agg backend, one function each.

Each function draws one figure from the record's series into ``out`` and returns its
:class:`Figure` (file, title, what it shows). Matplotlib's object API is used
(a :class:`~matplotlib.figure.Figure` on its own Agg canvas), not ``pyplot``, so no
state is left in the process and no display is needed.

The paper's figures they follow: throughput and delay over time per direction
(Figs 10-11), the ROV's trajectory with the link's losses and the recovery that
brought it back (Figs 12-13).
"""

from __future__ import annotations

import bisect
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure as MplFigure

from umci.config import Scenario
from umci.report.links import RecordedMedium
from umci.report.load import Record, Stamped
from umci.report.numbers import completions, outages, recoveries
from umci.report.psnr import MAX_IMAGES, Measured
from umci.runtime.messages import is_finite_number

#: Resolution of every PNG.
DPI = 100
#: Throughput is averaged over windows of this share of the run (at least MIN_WINDOW_S).
WINDOWS = 60
MIN_WINDOW_S = 5.0
#: A ROV's own map shows at least this many metres, so a ROV that holds still is a dot.
MIN_VIEW_M = 2.0


@dataclass(frozen=True)
class Figure:
    """One PNG of the report."""

    file: str
    title: str
    caption: str


#: A ROV's (t, north, east, down) over time.
Track = list[tuple[float, float, float, float]]


@dataclass
class Received:
    """One direction's receptions: when, how many bytes, after what delay (s)."""

    t: list[float]
    size: list[int]
    delay: list[float]


def _new(
    rows: int, cols: int = 1, *, width: float = 10.0, height: float = 3.0, sharex: bool = True
) -> tuple[MplFigure, list[Axes]]:
    figure = MplFigure(figsize=(width, height * rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, cols, sharex=sharex, squeeze=False)
    return figure, [a for row in axes for a in row]


def _legend(ax: Axes, **options: Any) -> None:
    """The legend of ``ax``, if anything on it has a label."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**options)


def _save(figure: MplFigure, out: Path, name: str) -> str:
    figure.savefig(out / name, dpi=DPI)
    return name


def receptions(record: Record, directions: Sequence[str]) -> dict[str, Received]:
    """Each direction's receptions, from the channel events that carry size and delay."""
    wanted = set(directions)
    out = {d: Received([], [], []) for d in directions}
    for event in record.channel_events:
        if event.get("event") != "rx":
            continue
        direction = f"{event.get('from')}->{event.get('to')}"
        t, size, delay = event.get("t"), event.get("bytes"), event.get("delay_s")
        if direction in wanted and isinstance(size, int) and _finite(t, delay):
            series = out[direction]
            series.t.append(float(t))  # type: ignore[arg-type]
            series.size.append(size)
            series.delay.append(float(delay))  # type: ignore[arg-type]
    return out


def _finite(*values: object) -> bool:
    return all(is_finite_number(v) for v in values)


def by_link(links: dict[str, Any], scenario: Scenario) -> dict[str, list[str]]:
    """The plotted directions of each link: the links section's (a multi-hop run's are
    to and from each master), on one link those to and from the operator."""
    out: dict[str, list[str]] = defaultdict(list)
    operator = scenario.operator.name
    for key, figures in links.items():
        link = figures.get("link") or scenario.links[0].name
        if "link" in figures or operator in key.split("->"):
            out[link].append(key)
    return dict(out)


def throughput(
    out: Path, groups: dict[str, list[str]], rx: dict[str, Received], duration: float
) -> Figure:
    """Throughput over time per direction (the paper's Fig. 10)."""
    width = max(duration / WINDOWS, MIN_WINDOW_S)
    edges = np.arange(0.0, duration + width, width)
    figure, axes = _new(len(groups))
    for ax, (link, directions) in zip(axes, groups.items(), strict=False):
        for direction in directions:
            series = rx[direction]
            sums, _ = np.histogram(series.t, bins=edges, weights=series.size)
            ax.step(edges[1:], sums * 8 / width / 1000, where="pre", label=direction)
        ax.set_title(f"link {link}")
        ax.set_ylabel("kbit/s")
        _legend(ax, fontsize="small", loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return Figure(
        _save(figure, out, "throughput.png"),
        "Throughput over time (Fig. 10)",
        f"Bytes received per direction, averaged over {width:g} s windows.",
    )


def delay(out: Path, groups: dict[str, list[str]], rx: dict[str, Received]) -> Figure:
    """Each frame's delay over time per direction (the paper's Fig. 11)."""
    figure, axes = _new(len(groups))
    for ax, (link, directions) in zip(axes, groups.items(), strict=False):
        for direction in directions:
            series = rx[direction]
            ax.plot(
                series.t,
                np.asarray(series.delay) * 1000,
                ".",
                markersize=2,
                label=direction,
                rasterized=True,
            )
        ax.set_title(f"link {link}")
        ax.set_ylabel("delay (ms)")
        _legend(ax, fontsize="small", loc="upper right", markerscale=4)
    axes[-1].set_xlabel("time (s)")
    return Figure(
        _save(figure, out, "delay.png"),
        "Delay over time (Fig. 11)",
        "Each frame received: from its hand-over to the modem to the end of its reception.",
    )


def inter_arrival(
    out: Path, groups: dict[str, list[str]], media: dict[str, RecordedMedium]
) -> Figure:
    """Histograms of the time between transmissions' starts, per direction."""
    directions = [(link, d) for link, ds in groups.items() for d in ds]
    cols = min(len(directions), 3) or 1
    rows = max(math.ceil(len(directions) / cols), 1)
    figure, axes = _new(rows, cols, width=4.0 * cols, height=2.6, sharex=False)
    for ax, (link, direction) in zip(axes, directions, strict=False):
        starts = media[link].stats[direction].tx_starts
        gaps = np.diff(np.asarray(starts)) * 1000
        if len(gaps):
            ax.hist(gaps, bins=50, histtype="stepfilled")
        ax.set_title(direction, fontsize="small")
        ax.set_xlabel("inter-arrival (ms)")
    for ax in axes[len(directions) :]:
        ax.set_visible(False)
    return Figure(
        _save(figure, out, "inter_arrival.png"),
        "Inter-arrival times",
        "Time between the starts of consecutive transmissions, per direction.",
    )


def _track(record: Record, addr: int, name: str) -> Track:
    """(t, north, east, down) of a ROV: its true poses if the record has them (a
    simulated vehicle's), else where its statuses say it is."""
    points = []
    poses = record.poses.get(name)
    source: list[Stamped] = poses if poses else record.statuses.get(addr, [])
    fields = ("north_m", "east_m", "down_m") if poses else ("x_m", "y_m", "z_m")
    for item in source:
        north, east, down = (item.value.get(f) for f in fields)
        if _finite(north, east, down):
            points.append((item.t, float(north), float(east), float(down)))  # type: ignore[arg-type]
    return points


def _at(track: Track, t: float) -> tuple[float, float] | None:
    """(east, north) of the track at ``t`` (its last point before)."""
    if not track:
        return None
    k = max(bisect.bisect_right([p[0] for p in track], t) - 1, 0)
    return track[k][2], track[k][1]


def trajectories(out: Path, record: Record, scenario: Scenario, names: dict[int, str]) -> Figure:
    """Each ROV's path on the map, with its link losses, backtracking and recovery
    (the paper's Figs 12-13): the site with every node first, then each ROV's own
    path at its own scale."""
    tracks = {addr: _track(record, addr, name) for addr, name in names.items()}
    shown = [addr for addr, track in tracks.items() if track]
    cols = min(len(shown) + 1, 3)
    rows = math.ceil((len(shown) + 1) / cols)
    figure, axes = _new(rows, cols, width=4.5 * cols, height=4.5, sharex=False)
    site = axes[0]
    fixed = [n for n in scenario.nodes if n.name not in {r.name for r in scenario.rovs}]
    for ax in axes[: len(shown) + 1]:
        for node in fixed:
            ax.plot(node.pose.east_m, node.pose.north_m, "k^", markersize=8)
            ax.annotate(node.name, (node.pose.east_m, node.pose.north_m), fontsize="small")
    for addr in shown:
        site.plot(
            [p[2] for p in tracks[addr]], [p[1] for p in tracks[addr]], lw=1, label=names[addr]
        )
    site.set_title("the site", fontsize="small")
    _legend(site, fontsize="x-small")
    for ax, addr in zip(axes[1:], shown, strict=False):
        _path(ax, tracks[addr], record.events.get(addr, []), record.statuses.get(addr, []))
        ax.set_title(names[addr], fontsize="small")
        north = [p[1] for p in tracks[addr]]
        east = [p[2] for p in tracks[addr]]
        half = max(max(north) - min(north), max(east) - min(east), MIN_VIEW_M) * 0.65
        middle = ((max(east) + min(east)) / 2, (max(north) + min(north)) / 2)
        ax.set_xlim(middle[0] - half, middle[0] + half)
        ax.set_ylim(middle[1] - half, middle[1] + half)
    for k, ax in enumerate(axes):
        if k > len(shown):
            ax.set_visible(False)
            continue
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_aspect("equal", adjustable="datalim" if ax is site else "box")
    return Figure(
        _save(figure, out, "trajectories.png"),
        "Trajectories (Figs 12-13)",
        "Where each ROV went from its start (the dot; true poses of simulated vehicles, "
        "else its statuses): "
        "red crosses where the operator said the link lost, in orange the path until "
        "the link was restored (green circles), the ROV backtracking, and blue stars "
        "where the first status after a loss said the ROV came back by its own recovery.",
    )


def _path(ax: Axes, track: Track, events: list[Stamped], statuses: list[Stamped]) -> None:
    """One ROV's path, its link losses, backtracking and recoveries (each kind of mark
    in the legend once, so that the PNG reads without the page's caption)."""
    labelled: set[str] = set()

    def label(text: str) -> str:
        first = text not in labelled
        labelled.add(text)
        return text if first else "_nolegend_"

    times = [p[0] for p in track]
    ax.plot([p[2] for p in track], [p[1] for p in track], lw=1, color="tab:blue")
    ax.plot(track[0][2], track[0][1], "o", color="tab:blue", markersize=4, label="start")
    for outage in outages(events):
        end = outage.restored_s if outage.restored_s is not None else math.inf
        lo, hi = bisect.bisect_left(times, outage.lost_s), bisect.bisect_right(times, end)
        part = track[max(lo - 1, 0) : hi]
        ax.plot([p[2] for p in part], [p[1] for p in part], color="tab:orange", lw=3,
                alpha=0.6, label=label("until the link was restored"))  # fmt: skip
        lost = _at(track, outage.lost_s)
        if lost is not None:
            ax.plot(*lost, "rx", markersize=9, mew=2, label=label("link lost"))
        if outage.restored_s is not None and (back := _at(track, outage.restored_s)):
            ax.plot(*back, "go", markersize=7, label=label("link restored"))
    for t in recoveries(statuses):
        if where := _at(track, t):
            ax.plot(*where, "b*", markersize=11, label=label("back by its own recovery"))
    _legend(ax, fontsize="x-small")


def depth(out: Path, record: Record, names: dict[int, str]) -> Figure:
    """Each ROV's depth over time."""
    figure, (ax,) = _new(1)
    for addr, name in names.items():
        track = _track(record, addr, name)
        ax.plot([p[0] for p in track], [p[3] for p in track], label=name)
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("depth (m)")
    _legend(ax, fontsize="small")
    return Figure(_save(figure, out, "depth.png"), "Depth over time", "Down is down.")


def images(out: Path, record: Record, names: dict[int, str]) -> Figure:
    """Image bytes over time, and the time from an image's first trunk to its whole."""
    figure, axes = _new(3, sharex=False)
    for addr, name in names.items():
        series = record.images.get(addr, [])
        sized = [
            (s.t, len(s.value["debt"])) for s in series if isinstance(s.value.get("debt"), bytes)
        ]
        axes[0].plot([t for t, _ in sized], [b for _, b in sized], ".", markersize=2, label=name)
        whole = [
            (s.t, len(s.value["debt"]))
            for s in series
            if s.value.get("complete") is True and isinstance(s.value.get("debt"), bytes)
        ]
        axes[1].step(
            [t for t, _ in whole], np.cumsum([b for _, b in whole]) / 1000, where="post", label=name
        )
        done = [d for _, d in completions(series)]
        if done:
            axes[2].hist(done, bins=30, histtype="step", label=name)
    axes[0].set_ylabel("bytes of the image")
    axes[0].set_title("contiguous bytes of the image in transfer, as each prefix arrived")
    axes[1].set_ylabel("kB")
    axes[1].set_title("whole images received, cumulated")
    axes[1].set_xlabel("time (s)")
    axes[2].set_xlabel("seconds from the first contiguous prefix to the whole image")
    for ax in axes:
        _legend(ax, fontsize="small")
    return Figure(
        _save(figure, out, "images.png"),
        "Images",
        "Bytes received over time, and how long each image took once it began.",
    )


def status_intervals(out: Path, record: Record, names: dict[int, str]) -> Figure:
    """Each ROV's status intervals over time against its bound."""
    shown = [(a, n) for a, n in names.items() if len(record.statuses.get(a, [])) > 1]
    figure, axes = _new(max(len(shown), 1), height=2.0)
    for ax, (addr, name) in zip(axes, shown, strict=False):
        statuses = record.statuses[addr]
        times = [s.t for s in statuses]
        ax.plot(times[1:], np.diff(times), ".", markersize=3, label="interval")
        for field, style, label in (
            ("interval_bound_s", "r--", "bound"),
            ("interval_typical_s", "g:", "typical"),
        ):
            value = statuses[-1].value.get(field)
            if is_finite_number(value):
                ax.axhline(float(value), color=style[0], ls=style[1:], label=label)  # type: ignore[arg-type]
        ax.set_ylabel(f"{name} (s)")
        _legend(ax, fontsize="x-small", loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return Figure(
        _save(figure, out, "status_intervals.png"),
        "Status intervals",
        "Seconds between consecutive statuses of each ROV, with the bound the MAC "
        "guarantees and the typical interval its statuses announce.",
    )


def orders(out: Path, numbers: dict[str, Any]) -> Figure:
    """Each ROV's orders by outcome."""
    figure, (ax,) = _new(1, height=max(2.0, 0.4 * len(numbers["orders"]) + 1))
    names = list(numbers["orders"])
    left = np.zeros(len(names))
    for outcome, colour in (
        ("done", "tab:green"),
        ("cancelled", "tab:gray"),
        ("failed", "tab:red"),
    ):
        counts = np.asarray([numbers["orders"][n][outcome] for n in names], dtype=float)
        ax.barh(names, counts, left=left, color=colour, label=outcome)
        left += counts
    ax.set_xlabel("orders")
    _legend(ax, fontsize="small")
    return Figure(
        _save(figure, out, "orders.png"),
        "Orders by outcome",
        "Every order of each ROV that ended: done, cancelled or failed.",
    )


def psnr(out: Path, measured: dict[str, Measured]) -> Figure:
    """Each measured image's PSNR against the bytes the operator had of it."""
    figure, (ax,) = _new(1, height=4.0)
    for k, (name, rov) in enumerate(measured.items()):
        colour = f"C{k % 10}"
        for n, curve in enumerate(rov.curves):
            shown = [p for p in curve if math.isfinite(p.psnr_db)]
            ax.plot([p.size for p in shown], [p.psnr_db for p in shown], ".-", color=colour,
                    lw=0.6, markersize=3, alpha=0.7, label=None if n else name)  # fmt: skip
            whole = [p for p in shown if p.complete]
            ax.plot([p.size for p in whole], [p.psnr_db for p in whole], "o", color=colour,
                    markersize=4)  # fmt: skip
    ax.set_xlabel("bytes of the image received")
    ax.set_ylabel("PSNR (dB)")
    _legend(ax, fontsize="small")
    return Figure(
        _save(figure, out, "psnr.png"),
        "Image quality against bytes received",
        "PSNR of each contiguous prefix the operator had, decoded with DEBT, against the "
        "image the simulated camera took (the record's ground truth); one line per image, "
        f"a dot where it came whole; at most {MAX_IMAGES} images per ROV, spread over "
        "the run.",
    )
