"""FLEET14 and TWINBOT under ``umci swarm`` in real time: memory, CPU, first statuses.

    python bench/fleet_realtime.py [--duration 120] [--runs fleet14-pack,twinbot,...]

Each run is ``umci swarm SCENARIO --duration D --json`` on a free port (the nodes'
image coder warm, as on every run after the first): ``fleet14-pack`` is
``deploy/fleet14.yaml`` with ``--pack`` (the simulated nodes, modems and vehicles in a
few processes), ``fleet14`` the same fleet with a process per member, ``twinbot`` and
``twinbot-pack`` the built-in five-ROV scenario. For each it prints the children's
peak resident memory (``children_rss_mb``), their share of the cores, the process
count, and per ROV its hops, first status and first image (seconds from the
command), status interval (mean, longest) and images delivered, as Markdown, then the
issue's targets for FLEET14 (2.5 GB, 50 % of the cores, every first status within
20 s). Run it on an otherwise idle machine: the figures move with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from processes import free_port

ROOT = Path(__file__).resolve().parent.parent
RUNS = {
    "fleet14-pack": [str(ROOT / "deploy" / "fleet14.yaml"), "--pack"],
    "fleet14": [str(ROOT / "deploy" / "fleet14.yaml")],
    "twinbot-pack": ["--pack"],
    "twinbot": [],
}
#: The issue's targets for FLEET14.
RSS_TARGET_MB = 2500
CPU_TARGET = 0.5
FIRST_STATUS_TARGET_S = 20.0


def run(extra: list[str], duration: float) -> tuple[dict[str, Any], int]:
    """One swarm's report, and how many processes it ran (from its logs)."""
    logs = Path(tempfile.mkdtemp(prefix="umci-fleet-"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = [sys.executable, "-m", "umci", "swarm", *extra, "--duration", f"{duration:g}"]
    args += ["--json", "--listen", endpoint, "--logs", str(logs)]
    result = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, check=False)
    if result.returncode != 0:
        raise SystemExit(f"umci swarm {' '.join(extra)} exited {result.returncode}:\n"
                         f"{result.stderr[-2000:]}")  # fmt: skip
    processes = len([p for p in logs.glob("*.log") if p.name != "compile.log"])
    return json.loads(result.stdout), processes


def table(name: str, report: dict[str, Any], processes: int) -> None:
    """Print one run, and whether it met FLEET14's targets."""
    rovs = report["rovs"]
    firsts = [r["first_status_s"] for r in rovs.values()]
    print(f"\n### {name}: {report['scenario']}, {report['wall_seconds']:g} s\n")
    print(
        f"{processes} processes, children_rss_mb {report['children_rss_mb']:g}, "
        f"cpu_fraction {report['cpu_fraction']:g}, restarts {report['restarts'] or 'none'}\n"
    )
    print("| ROV | hops | first status s | first image s | status every s (max) | images |")
    print("|---|---|---|---|---|---|")
    for rov, r in rovs.items():
        print(
            f"| {rov} | {r['hops']} | {_s(r['first_status_s'])} | {_s(r['first_image_s'])} "
            f"| {r['status_interval_s_mean']:g} ({r['status_interval_s_max']:g}) "
            f"| {r['images_delivered']} |"
        )
    heard = all(f is not None and f <= FIRST_STATUS_TARGET_S for f in firsts)
    met = (
        report["children_rss_mb"] <= RSS_TARGET_MB
        and report["cpu_fraction"] <= CPU_TARGET
        and heard
    )
    known = [f for f in firsts if f is not None]
    print(
        f"\ntargets (RSS <= {RSS_TARGET_MB} MB, CPU <= {CPU_TARGET:.0%}, every first status "
        f"<= {FIRST_STATUS_TARGET_S:g} s): RSS {report['children_rss_mb']:g} MB, CPU "
        f"{report['cpu_fraction']:.0%}, first statuses "
        f"{min(known, default=0):g}-{max(known, default=0):g} s"
        f"{'' if len(known) == len(firsts) else ' (some ROV never heard)'}: "
        f"{'met' if met else 'NOT met'}"
    )


def _s(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="seconds per run")
    parser.add_argument(
        "--runs", default="fleet14-pack,twinbot", help=f"comma-separated: {', '.join(RUNS)}"
    )
    args = parser.parse_args()
    names = [name.strip() for name in args.runs.split(",") if name.strip()]
    unknown = [name for name in names if name not in RUNS]
    if unknown:
        parser.error(f"no run {', '.join(unknown)} (runs: {', '.join(RUNS)})")
    print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} at the start")
    for name in names:
        report, processes = run(RUNS[name], args.duration)
        table(name, report, processes)


if __name__ == "__main__":
    main()
