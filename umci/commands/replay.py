"""``umci replay``: a record published again on Zenoh (umci/record/replay.py)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from umci.commands.common import (
    client_session,
    session_arguments,
    setup_logging,
    stop_on_signals,
)
from umci.errors import UmciError
from umci.runtime.node_host import announce


def register(subparsers: Any) -> None:
    """Add ``umci replay``."""
    replay = subparsers.add_parser(
        "replay",
        help="publish a record (umci record's MCAP files) on Zenoh again, at its pace",
        description=(
            "Publish every sample of the files, in order, on its recorded key at the "
            "recorded pace times --rate (as fast as possible with --rate 0), its liveliness "
            "tokens declared and undeclared as they were, so that umci console --swarm, "
            "zenoh subscribe or another recorder watch the mission as if live. Commands "
            "(queries) are not replayed. Refuses to publish into a swarm whose nodes are "
            "alive unless --force. Stops at the end (or loops), on Ctrl-C or SIGTERM."
        ),
    )
    replay.add_argument("files", metavar="FILE.mcap", nargs="+", type=Path,
                        help="the record, its split files in order")  # fmt: skip
    replay.add_argument("--rate", type=float, default=1.0,
                        help="times the recorded pace (1; 0: as fast as possible)")  # fmt: skip
    replay.add_argument("--swarm", help="publish under this swarm's name instead of the record's")
    replay.add_argument("--from", dest="start", type=float, default=0.0, metavar="S",
                        help="start S seconds into the record")  # fmt: skip
    replay.add_argument("--to", dest="end", type=float, metavar="S",
                        help="stop S seconds into the record")  # fmt: skip
    replay.add_argument("--loop", action="store_true", help="start again at the end")
    replay.add_argument("--force", action="store_true",
                        help="publish even where the swarm's nodes are alive")  # fmt: skip
    session_arguments(replay)
    replay.set_defaults(func=run_replay)


def run_replay(args: argparse.Namespace) -> int:
    """Replay until the end (or stopped)."""
    from umci import keys
    from umci.record.mcap_file import read
    from umci.record.replay import Replayer, Window, live_nodes, rename, timeline

    setup_logging()
    if args.rate < 0:
        raise UmciError(f"--rate {args.rate:g}: expected 0 or more")
    if args.end is not None and args.end <= args.start:
        raise UmciError(f"--to {args.end:g} must come after --from {args.start:g}")
    for path in args.files:
        if not path.is_file():
            raise UmciError(f"{path}: no such file")
    first = next(read(args.files[0]), None)
    if first is None:
        raise UmciError(f"{args.files[0]}: no sample in it (not one of umci record's files?)")
    recorded = keys.parse(first.topic)
    target = args.swarm or (recorded.swarm if recorded is not None else None)
    if args.swarm:
        try:
            keys.check_name(args.swarm, "swarm")
        except ValueError as exc:
            raise UmciError(str(exc)) from None
    stop = stop_on_signals()
    session = client_session(args)
    try:
        if target is not None and not args.force:
            alive = live_nodes(session, target)
            if alive:
                raise UmciError(
                    f"swarm {target} is live ({', '.join(alive[:3])}): replaying into it would "
                    "mix the past with the present; use --swarm another name, or --force"
                )
        player = Replayer(session, args.swarm, args.rate)
        window = Window(args.start, args.end)
        shown = rename(first.topic, args.swarm).split("/")[1]
        announce(f"umci replay: {len(args.files)} file(s) into swarm {shown} at rate {args.rate:g}")
        try:
            while True:
                player.play(timeline(args.files, window), stop.is_set)
                if not args.loop or stop.is_set():
                    break
        finally:
            player.close()
    finally:
        session.close()
    announce(f"umci replay: {player.published} samples published")
    return 0
