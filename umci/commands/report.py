"""``umci report``: the paper's evaluation of a record, as a folder of figures and numbers."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add ``umci report``."""
    parser = subparsers.add_parser(
        "report",
        help="draw the paper's figures and tables from a record (umci sim or swarm --record)",
        description=(
            "Read a record (an MCAP file of umci record, umci swarm --record or umci sim "
            "--record) and write a folder: index.html (opens with no network), one PNG per "
            "figure and report.json with the numbers. Table 4 per link direction "
            "(throughput, delay, jitter, inter-arrival time), beside the paper's when the "
            "scenario is MERBOTS; throughput and delay over time (Figs 10-11) and "
            "inter-arrival histograms; each ROV's trajectory with its link losses, "
            "backtracking and recovery (Figs 12-13) and its depth; images over time; status "
            "intervals against their bound; orders by outcome. report.json's links section "
            "has the schema of umci sim --json's, and for a simulated record its values."
        ),
    )
    parser.add_argument("record", metavar="FILE.mcap", type=Path, help="the record to report on")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DIR",
        help="the folder to write (default: FILE's name without .mcap, beside it)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="SCENARIO",
        help="the run's scenario file, for a real-time record (a simulated one holds its "
        "own; default: the packaged scenario of the record's swarm name)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the report; print where, and the links' figures."""
    from umci.errors import UmciError
    from umci.report.folder import write_report

    path: Path = args.record
    if not path.is_file():
        raise UmciError(f"{path}: no such file")
    out = args.output or path.with_suffix("")
    if out == path:
        raise UmciError(f"{path}: give the report's folder with -o")
    report = write_report(path, out, args.config)
    print(summary(report["table4"]))
    print(f"umci report: {len(report['figures'])} figures, index.html and report.json in {out}")
    return 0


def summary(table4: dict[str, Any]) -> str:
    """Table 4 as lines: each direction's figures, and for MERBOTS the paper's beside
    (at the run's bit error rate, with the difference), else at both of its rates."""
    from umci.report import paper

    lines = []
    for row in table4["rows"]:
        lines.append(row["direction"])
        for figure, heading in paper.FIGURES.items():
            cell = row["figures"][figure]
            line = f"  {heading:<26} {paper.in_table_unit(figure, cell['value']):>10g}"
            papers = {
                ber: paper.in_table_unit(figure, value)
                for ber, value in cell.get("paper", {}).items()
                if value is not None
            }
            at = table4["paper_ber"]
            if at is not None and str(at) in papers:
                line += f"  paper {papers[str(at)]:>7g}  {cell['difference']:+.1%}"
            elif papers:
                line += "  paper " + ", ".join(f"{v:g} at BER {b}" for b, v in papers.items())
            lines.append(line)
    return "\n".join(lines)
