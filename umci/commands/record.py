"""``umci record``: every sample of a swarm's keys into MCAP files."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from umci.commands.common import (
    client_session,
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
)
from umci.errors import UmciError
from umci.runtime.node_host import announce

#: How often the recorder says how far it got, on stderr.
PROGRESS_S = 10.0
#: The line ``umci record`` prints once it listens.
RECORD_READY = "umci record:"


def register(subparsers: Any) -> None:
    """Add ``umci record``."""
    record = subparsers.add_parser(
        "record",
        help="record every sample of a swarm's keys into MCAP files",
        description=(
            "Subscribe to umci/<swarm>/** and its liveliness tokens and write each sample "
            "as it came (msgpack or frame bytes) to an MCAP file, one channel per key, "
            "zstd-compressed in chunks closed at least every second: a recorder killed "
            "with SIGKILL loses at most the last second, and what it leaves reads back. "
            "Commands are queries, which no subscriber sees: the operator agent says each "
            "one and its reply on rov/<addr>/commands. Stops on Ctrl-C or SIGTERM."
        ),
    )
    record.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FILE.mcap",
        help="where to write (default: umci-<swarm>-<date>-<time>.mcap here)",
    )
    scenario_argument(record)
    record.add_argument("--swarm", help="the swarm to record (default: the scenario's)")
    record.add_argument(
        "--keys", metavar="EXPR", help="a Zenoh key expression instead of umci/<swarm>/**"
    )
    record.add_argument(
        "--split-size",
        type=float,
        metavar="MB",
        help="start a new file (FILE-001.mcap, -002, ...) once one reaches this many MB",
    )
    record.add_argument(
        "--split-duration",
        type=float,
        metavar="S",
        help="start a new file every S seconds",
    )
    session_arguments(record)
    record.set_defaults(func=run_record)


def run_record(args: argparse.Namespace) -> int:
    """Record until stopped; print what was written."""
    from umci import __version__, keys
    from umci.record.mcap_file import RecordWriter
    from umci.record.recorder import Recorder

    setup_logging()
    for option, value in (("--split-size", args.split_size),
                          ("--split-duration", args.split_duration)):  # fmt: skip
        if value is not None and not value > 0:
            raise UmciError(f"{option} {value:g}: expected a positive number")
    try:
        swarm = (
            keys.check_name(args.swarm, "swarm") if args.swarm else scenario_from_args(args).swarm
        )
    except ValueError as exc:
        raise UmciError(str(exc)) from None
    expr = args.keys or keys.everything(swarm)
    path = args.output or Path(f"umci-{swarm}-{time.strftime('%Y%m%d-%H%M%S')}.mcap")
    if path.suffix != ".mcap":
        raise UmciError(f"{path}: an MCAP file's name ends in .mcap")
    split = None if args.split_size is None else int(args.split_size * 1e6)
    try:
        writer = RecordWriter(
            path, split_bytes=split, split_s=args.split_duration,
            metadata={"swarm": swarm, "keys": expr, "umci": __version__},
        )  # fmt: skip
    except OSError as exc:
        raise UmciError(f"cannot write {path}: {exc.strerror or exc}") from None
    stop = stop_on_signals()
    session = client_session(args)
    started = time.monotonic()
    try:
        recorder = Recorder(session, expr, writer)
        announce(f"{RECORD_READY} {expr} -> {writer.files[-1]}")
        while not stop.wait(PROGRESS_S):
            counts, elapsed = recorder.counts, time.monotonic() - started
            print(f"umci record: {counts.received} samples in {elapsed:.0f} s, "
                  f"{counts.dropped} dropped, file {writer.files[-1]}",
                  file=sys.stderr, flush=True)  # fmt: skip
        recorder.close()
    finally:
        session.close()
    counts = recorder.counts
    files = ", ".join(str(f) for f in writer.files)
    announce(f"{RECORD_READY} {writer.written} samples written ({counts.dropped} dropped) "
             f"to {files}")  # fmt: skip
    return 0
