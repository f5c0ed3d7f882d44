"""``python -m umci.codecs.warm_up``: load (or compile) DEBT's kernels in a process of
their own and say how it goes, one JSON object a line (``umci swarm`` runs it before
its nodes and shows the progress); with ``--part``, one half of a parallel compile
(:func:`umci.codecs.compiled.compile_in_parallel`).

Apart from :mod:`umci.codecs.compiled`, which the coder itself imports: this entry
point needs the coder, and the coder needs the compile lock, not the other way round.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from typing import Any

from umci.codecs import compiled, debt
from umci.codecs.compiled import PARTS


def main(argv: list[str] | None = None) -> int:
    """Warm the coder up and say so on stdout, one JSON object a line: ``phase`` events
    (``compiling`` carries the index files, for a progress count, and the time it began
    on the wall clock), then ``done`` with the seconds it took. A cold cache is compiled
    in two processes at once when there are two cores. With ``--part encoder`` or
    ``--part decoder``: run that half's kernels and nothing else, without the lock (the
    helpers of :func:`compile_in_parallel`)."""
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["--part"] and args[1:] in (["encoder"], ["decoder"]):
        (debt.exercise_encoder if args[1] == "encoder" else debt.exercise_decoder)()
        return 0
    if args:
        print(f"usage: python -m umci.codecs.warm_up [--part {{{','.join(PARTS)}}}]",
              file=sys.stderr)  # fmt: skip
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    started = time.monotonic()

    def say(event: dict[str, Any]) -> None:
        print(json.dumps(event), flush=True)

    def report(phase: compiled.Phase) -> None:
        event: dict[str, Any] = {"phase": phase.value}
        if phase is compiled.Phase.COMPILING:
            found = compiled.cache()
            event |= {
                "since": time.time(),
                "indexes": [] if found is None else [str(p) for p in found.indexes],
                "estimate_s": compiled.COLD_COMPILE_S,
            }
        say(event)

    done = debt.warm_up(report, parallel=len(os.sched_getaffinity(0)) > 1)
    say({"phase": "done", "compiled": done, "seconds": round(time.monotonic() - started, 3)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
