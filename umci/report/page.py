"""The report's ``index.html``: its figures and tables on one page, with nothing fetched.

The page is one file with its style inline and the figures beside it as PNGs, so it
opens from a disk, an archive or a mail with no network (no CDN, no web font).
"""

from __future__ import annotations

from collections.abc import Sequence
from html import escape
from typing import Any

from umci.report import paper
from umci.report.figures import Figure

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
tr.paper td { color: #555; font-style: italic; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; }
figcaption { color: #444; font-size: 0.9em; }
.note { background: #f4f4e8; border-left: 4px solid #cc9; padding: 0.5em 1em; }
"""


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    return escape(str(value))


def _table(
    head: Sequence[str], rows: Sequence[Sequence[object]], classes: Sequence[str] | None = None
) -> str:
    out = ["<table><tr>", *(f"<th>{escape(h)}</th>" for h in head), "</tr>"]
    for k, row in enumerate(rows):
        cls = f' class="{classes[k]}"' if classes and classes[k] else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>")
    out.append("</table>")
    return "".join(out)


def table4(section: dict[str, Any]) -> str:
    """Table 4's layout: a row per direction; for MERBOTS the paper's rows under it."""
    head = ["direction", *paper.FIGURES.values()]
    rows: list[list[object]] = []
    classes: list[str] = []
    for row in section["rows"]:
        cells = row["figures"]
        values = (paper.in_table_unit(f, c["value"]) for f, c in cells.items())
        rows.append([row["direction"], *values])
        classes.append("")
        if not section["merbots"]:
            continue
        for ber in paper.BERS:
            rows.append(
                [
                    f"paper, BER {ber:.2%}",
                    *(paper.in_table_unit(f, c["paper"][str(ber)]) for f, c in cells.items()),
                ]
            )
            classes.append("paper")
        if section["paper_ber"] is not None:
            rows.append(
                [
                    f"difference to BER {section['paper_ber']:.2%}",
                    *(_percent(c["difference"]) for c in cells.values()),
                ]
            )
            classes.append("paper")
    return _table(head, rows, classes)


def _percent(value: float | None) -> str | None:
    return None if value is None else f"{value:+.1%}"


def _psnr_cells(measured: dict[str, Any] | None) -> list[object]:
    """The mean PSNR of the measured images' first and last prefixes (None: no ground
    truth in the record)."""
    if measured is None:
        return [None, None]
    return [measured["first_prefix_mean"], measured["last_prefix_mean"]]


def rov_tables(numbers: dict[str, Any]) -> str:
    """Per ROV: statuses against the bound, images, orders, link losses."""
    status_head = [
        "ROV",
        "hops",
        "statuses",
        "interval mean (s)",
        "max (s)",
        "bound (s)",
        "typical (s)",
        "over bound",
        "first (s)",
    ]
    status_rows = [
        [
            n,
            r["hops"],
            r["statuses"],
            r["status_interval_s_mean"],
            r["status_interval_s_max"],
            r["status_interval_bound_s"],
            r["status_interval_typical_s"],
            r["status_intervals_over_bound"],
            r["first_status_s"],
        ]
        for n, r in numbers["rovs"].items()
    ]
    image_head = ["ROV", "images whole", "goodput (bit/s)", "first trunk to whole (s)",
                  "PSNR first prefix (dB)", "PSNR last prefix (dB)"]  # fmt: skip
    image_rows = [
        [
            n,
            i["delivered"],
            i["goodput_bps"],
            i["first_trunk_to_whole_s_mean"],
            *_psnr_cells(i["psnr_db"]),
        ]
        for n, i in numbers["images"].items()
    ]
    order_head = [
        "ROV",
        "accepted",
        "done",
        "failed",
        "cancelled",
        "queued to done (s)",
        "queued to accepted (s)",
        "commands",
        "refused",
    ]
    order_rows = [
        [
            n,
            o["accepted"],
            o["done"],
            o["failed"],
            o["cancelled"],
            o["latency_s_mean"],
            numbers["rovs"][n]["order_accept_s_mean"],
            numbers["rovs"][n]["commands"],
            numbers["rovs"][n]["commands_refused"],
        ]
        for n, o in numbers["orders"].items()
    ]
    link_head = ["ROV", "link lost", "restored", "time lost (s)", "recovered by itself"]
    link_rows = [
        [n, r["link_losses"], r["link_restored"], r["time_lost_s"], r["recovered"]]
        for n, r in numbers["rovs"].items()
    ]
    return (
        "<h3>Statuses</h3>"
        + _table(status_head, status_rows)
        + "<h3>Images</h3>"
        + _table(image_head, image_rows)
        + "<h3>Orders and commands</h3>"
        + _table(order_head, order_rows)
        + "<h3>Link losses (as the operator said them)</h3>"
        + _table(link_head, link_rows)
    )


def _figure(figure: Figure) -> str:
    title = escape(figure.title)
    return (
        f"<figure><h3>{title}</h3><img src='{escape(figure.file)}' alt='{title}'>"
        f"<figcaption>{escape(figure.caption)}</figcaption></figure>"
    )


def page(numbers: dict[str, Any], figures: Sequence[Figure], notes: Sequence[str]) -> str:
    """The whole ``index.html``."""
    run = numbers["record"]
    facts = ", ".join(
        f"{k} {escape(str(v))}" for k, v in run.items() if v is not None and k != "file"
    )
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>UMCI report: {escape(run['file'])}</title><style>{STYLE}</style></head><body>",
        f"<h1>UMCI report: {escape(run['file'])}</h1><p>{facts}.</p>",
        *(f"<p class='note'>{escape(n)}</p>" for n in notes),
        "<h2>Links (Table 4)</h2>",
        "<p>Per direction: throughput of the frames received, their delay from the "
        "hand-over to the modem to the end of the reception, its standard deviation "
        "(jitter), and the time between the starts of transmissions. "
        "All figures are in <code>report.json</code>.</p>",
        table4(numbers["table4"]),
        "<h2>Per ROV</h2>",
        rov_tables(numbers),
        "<h2>Figures</h2>",
        *(_figure(f) for f in figures),
        "</body></html>",
    ]
    return "\n".join(parts)
