"""``umci report`` on an hour's TWINBOT record: how long it takes (target <= 30 s).

    python bench/report.py [--duration 3600] [--seed 1] [--keep DIR]

Makes the record with ``umci sim --record --duration 3600`` (the built-in TWINBOT),
then times ``umci report`` on it, each as a process as a user runs it. Prints the
record's size and messages, how long the simulation with its record took, how long
the report took (target, issue 15: <= 30 s for an hour), its figures, and whether
its ``links`` equal the simulator's (they must, exactly).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from umci.record.mcap_file import read

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 30.0


def timed(*args: str) -> tuple[float, str]:
    """``umci ARGS`` as a process: its wall time and its output."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "umci", *args], cwd=ROOT, check=True,
                          capture_output=True, text=True)  # fmt: skip
    return time.perf_counter() - started, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", type=Path, help="write the record and report here")
    args = parser.parse_args()
    where = args.keep or Path(tempfile.mkdtemp(prefix="umci-report-"))
    where.mkdir(parents=True, exist_ok=True)
    record, folder = where / "twinbot.mcap", where / "report"
    record.unlink(missing_ok=True)
    sim_s, out = timed("sim", "--duration", f"{args.duration:g}", "--seed", str(args.seed),
                       "--json", "--record", str(record))  # fmt: skip
    sim = json.loads(out)
    messages = sum(1 for _ in read(record))
    report_s, _ = timed("report", str(record), "-o", str(folder))
    report = json.loads((folder / "report.json").read_text())
    print("| virtual time | record | messages | sim with record | umci report | target |")
    print("|---|---|---|---|---|---|")
    print(f"| {args.duration:g} s | {record.stat().st_size / 1e6:.1f} MB | {messages} | "
          f"{sim_s:.1f} s | {report_s:.1f} s | <= {TARGET_S:g} s: "
          f"{'met' if report_s <= TARGET_S else 'NOT met'} |")  # fmt: skip
    print()
    print(f"links equal umci sim --json's: {report['links'] == sim['links']}")
    print(f"figures ({len(report['figures'])}): {', '.join(report['figures'])}")
    print(f"report: {folder / 'index.html'}")


if __name__ == "__main__":
    main()
