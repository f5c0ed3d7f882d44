"""Fuzz every decoder for minutes and print what each run did.

    python bench/fuzz.py                    # 60 s per target, every target
    python bench/fuzz.py --time 300 frame deframer --seed 7

For each target (``tests/fuzz/targets.py``): the seed inputs, executions, executions
per second, coverage (libFuzzer's ``cov`` and ``ft`` under atheris; lines and edges
under the fallback mutator) and the corpus at the end; a finding is printed with its
input in hex and makes the exit status 1. ``--keep DIR`` keeps the inputs each target
found (``DIR/<target>/``), to inspect or to add to the seed corpus.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.fuzz.run import fuzz, have_atheris
from tests.fuzz.targets import TARGETS


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", help=f"default: all of {', '.join(TARGETS)}")
    parser.add_argument("--time", type=float, default=60.0, help="seconds per target")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--engine", choices=["auto", "atheris", "mutate"], default="auto")
    parser.add_argument("--keep", type=Path, default=None, help="keep the inputs found here")
    args = parser.parse_args()
    names = args.targets or list(TARGETS)
    unknown = set(names) - set(TARGETS)
    if unknown:
        parser.error(f"no target {', '.join(sorted(unknown))}")
    engine = args.engine if args.engine != "auto" else "atheris" if have_atheris() else "mutate"
    print(f"{len(names)} targets, {args.time:g} s each, engine {engine}, seed {args.seed}")
    print(f"{'target':<14}{'seeds':>6}{'execs':>11}{'exec/s':>8}{'cov':>6}{'ft':>7}{'corpus':>8}")
    findings = 0
    for name in names:
        work = None if args.keep is None else args.keep / name
        result = fuzz(name, seconds=args.time, seed=args.seed, engine=engine, work=work)
        print(
            f"{name:<14}{result.seeds:>6}{result.execs:>11}{result.exec_per_s:>8}"
            f"{result.cov:>6}{result.ft:>7}{result.corpus:>8}",
            flush=True,
        )
        if result.finding:
            findings += 1
            print(f"  FINDING: {result.finding}", flush=True)
    return 1 if findings else 0


if __name__ == "__main__":
    raise SystemExit(main())
