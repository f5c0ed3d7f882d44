"""``umci report``'s folder: ``report.json``, the PNG figures and ``index.html``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from umci.agents.image_worker import largest_camera
from umci.report import figures, psnr
from umci.report.links import media
from umci.report.load import load
from umci.report.numbers import numbers, rov_names
from umci.report.page import page

#: What index.html says of a record with no ground truth (the camera's own images).
NO_GROUND_TRUTH = (
    "The record holds no ground truth (the images the camera took, before coding), so "
    "the PSNR of each image against the bytes received is not drawn."
)
#: What it says of a record with ground truth but no image received it holds.
NO_IMAGE_MEASURED = (
    "The record holds the ground truth, but no image the operator received matches one "
    "the camera offered: no PSNR is drawn."
)


def write_report(path: Path, out: Path, scenario_file: Path | None = None) -> dict[str, Any]:
    """Read the record at ``path``, write its report into ``out`` (created if need be);
    return what ``report.json`` holds. ``scenario_file``: the run's scenario, for a
    record that does not hold it (a real-time one)."""
    record = load(path)
    scenario = record.scenario(scenario_file)
    rebuilt = media(scenario, record.channel_events)
    names = rov_names(record, scenario)
    quality = {
        addr: psnr.measure(record, addr, largest_camera(scenario))
        for addr in names
        if record.offered.get(addr)
    }
    figures_of = numbers(record, scenario, rebuilt, quality)
    out.mkdir(parents=True, exist_ok=True)
    groups = figures.by_link(figures_of["links"], scenario)
    rx = figures.receptions(record, [d for ds in groups.values() for d in ds])
    drawn = [
        figures.throughput(out, groups, rx, record.duration_s),
        figures.delay(out, groups, rx),
        figures.inter_arrival(out, groups, rebuilt),
        figures.trajectories(out, record, scenario, names),
        figures.depth(out, record, names),
        figures.images(out, record, names),
        figures.status_intervals(out, record, names),
        figures.orders(out, figures_of),
    ]
    measured = {names[a]: q for a, q in quality.items() if q.curves}
    if measured:
        drawn.append(figures.psnr(out, measured))
    notes = _notes(record.simulated, record.channel_events, quality=bool(quality),
                   measured=bool(measured))  # fmt: skip
    report = {**figures_of, "figures": [f.file for f in drawn], "notes": notes}
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "index.html").write_text(page(figures_of, drawn, notes))
    return report


def _notes(
    simulated: bool, events: list[dict[str, Any]], *, quality: bool, measured: bool
) -> list[str]:
    """What a reader must know of this record's figures; ``quality``: the record holds
    ground truth, ``measured``: some image received was measured against it."""
    notes = []
    if simulated:
        notes.append(
            "A simulated run (umci sim --record): its links, images delivered and goodput, "
            "orders and status intervals are those umci sim --json reports for the same "
            "scenario, seed, profile, script and duration; times are the virtual clock's."
        )
    else:
        notes.append("A real-time record: times are the recorder's, from its first message.")
    if not events:
        notes.append(
            "The record has no channel events (simnet/events): real modems, or no channel "
            "service; the link figures are empty."
        )
    elif any(e.get("event") == "rx" and "delay_s" not in e for e in events):
        notes.append(
            "Its channel events do not say each reception's size and delay (a record of "
            "an older version): frames are counted, but throughput and delay read 0."
        )
    if not quality:
        notes.append(NO_GROUND_TRUTH)
    elif not measured:
        notes.append(NO_IMAGE_MEASURED)
    return notes
