"""Run one fuzz target for a bounded time and report what it did.

    python -m tests.fuzz.run frame --time 60 --seed 1
    python -m tests.fuzz.run zenoh --runs 100000 --engine mutate

The target runs in a child process (an abort in a native decoder must not take the
report with it). With atheris, the child is libFuzzer over the instrumented ``umci``
package (``-max_total_time``, ``-runs``, ``-seed``, a scratch corpus directory that
grows, then the seed corpus, which is only read). Without atheris, or with
``--engine mutate``, the child is a small coverage-guided mutator of its own: line
coverage of ``umci`` by ``sys.settrace``, byte mutations and splices of the corpus,
an input kept when it reaches a new line or a new line-to-line edge.

One line reports the target: seeds, executions, executions per second, coverage
(libFuzzer's ``cov``/``ft``; the mutator's lines and edges) and the corpus at the end.
A finding (an exception other than the decoder's refusal, an abort, a timeout, an
out-of-memory) exits 1 and shows the input in hex.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

ROOT = Path(__file__).resolve().parent.parent.parent
CORPUS = Path(__file__).resolve().parent / "corpus"
UMCI_DIR = str(ROOT / "umci") + os.sep
#: Modules compiled by numba: instrumented bytecode would not compile.
NUMBA_MODULES = ["umci.codecs.bitplane", "umci.codecs.wavelet"]
#: Largest input per target: streams are longer than one frame.
MAX_LEN = {"deframer": 4096, "s2cr_at": 4096, "zenoh": 4096, "debt": 4096, "frame_encode": 2048}
DEFAULT_MAX_LEN = 600
#: What the child prints before anything else when an input raised: then its hex.
CRASH_MARK = "FUZZ-CRASH"

_COV = re.compile(r"^#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)/")
_STAT = re.compile(r"^stat::(\w+):\s+(\d+)")
_ARTIFACT = re.compile(r"Test unit written to (\S+)")
_SUMMARY = re.compile(r"^FUZZ-SUMMARY (.*)$")


@dataclass
class Result:
    """What one run of one target did."""

    target: str
    engine: str
    seeds: int
    execs: int = 0
    exec_per_s: int = 0
    cov: int = 0
    ft: int = 0
    corpus: int = 0
    seconds: float = 0.0
    #: "" when nothing was found; else what happened, with the input in hex
    finding: str = ""
    log: list[str] = field(default_factory=list)

    def line(self) -> str:
        """The one-line report."""
        text = (
            f"fuzz {self.target}: engine={self.engine} seeds={self.seeds} execs={self.execs} "
            f"exec/s={self.exec_per_s} cov={self.cov} ft={self.ft} corpus={self.corpus} "
            f"time={self.seconds:.1f}s"
        )
        return text + (f" FINDING: {self.finding}" if self.finding else "")


def have_atheris() -> bool:
    """Whether atheris imports here (it has wheels for CPython on Linux only)."""
    try:
        import atheris  # noqa: F401
    except ImportError:
        return False
    return True


def fuzz(
    target: str,
    *,
    seconds: float = 5.0,
    runs: int | None = None,
    seed: int = 1,
    engine: str = "auto",
    corpus: Path | None = None,
    work: Path | None = None,
    timeout_s: int = 20,
    rss_limit_mb: int = 2048,
    extra: Sequence[str] = (),
    echo: Callable[[str], None] | None = None,
) -> Result:
    """Fuzz ``target`` in a child process for ``seconds`` (or ``runs`` inputs).

    ``corpus`` is the seed directory (default ``corpus/<target>``), only read; the
    inputs found go to ``work`` (a temporary directory unless given). ``timeout_s`` and
    ``rss_limit_mb`` bound one input: beyond them it is a finding. ``echo`` sees
    every line the child prints.
    """
    if engine == "auto":
        engine = "atheris" if have_atheris() else "mutate"
    seeds_dir = corpus or CORPUS / target
    seeds = len(list(seeds_dir.iterdir())) if seeds_dir.is_dir() else 0
    scratch = Path(tempfile.mkdtemp(prefix=f"fuzz-{target}-"))
    grown = work or scratch / "corpus"
    grown.mkdir(parents=True, exist_ok=True)
    result = Result(target, engine, seeds)
    command = [sys.executable, "-m", "tests.fuzz.run", target, "--child", "--engine", engine]
    command += ["--seed", str(seed), "--time", str(seconds), "--timeout", str(timeout_s)]
    command += ["--rss-limit-mb", str(rss_limit_mb), "--corpus", str(seeds_dir)]
    command += ["--work", str(grown), "--artifacts", str(scratch)]
    if runs is not None:
        command += ["--runs", str(runs)]
    command += [f"--extra={flag}" for flag in extra]
    started = time.monotonic()
    try:
        proc = subprocess.Popen(
            command,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
        )
        assert proc.stdout is not None
        for raw in proc.stdout:
            line = raw.rstrip("\n")
            result.log.append(line)
            if echo is not None:
                echo(line)
            _parse(line, result)
        status = proc.wait()
        result.seconds = time.monotonic() - started
        if status != 0 and not result.finding:
            result.finding = _finding_from_log(result.log, status)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    if result.exec_per_s == 0 and result.seconds > 0:
        result.exec_per_s = int(result.execs / result.seconds)
    return result


def _parse(line: str, result: Result) -> None:
    if m := _COV.match(line):
        result.execs, result.cov, result.ft, result.corpus = map(int, m.groups())
    elif m := _STAT.match(line):
        if m[1] == "number_of_executed_units":
            result.execs = int(m[2])
        elif m[1] == "average_exec_per_sec":
            result.exec_per_s = int(m[2])
    elif m := _SUMMARY.match(line):
        values = dict(item.split("=", 1) for item in m[1].split())
        result.execs, result.exec_per_s = int(values["execs"]), int(values["exec_per_s"])
        result.cov, result.ft = int(values["cov"]), int(values["ft"])
        result.corpus = int(values["corpus"])
    elif line.startswith(CRASH_MARK) and not result.finding:
        result.finding = line[len(CRASH_MARK) :].strip()
    elif (m := _ARTIFACT.search(line)) and not result.finding:
        path = Path(m[1])
        data = path.read_bytes() if path.is_file() else b""
        kind = path.name.split("-", 1)[0]  # crash, timeout, oom, leak, slow-unit
        result.finding = f"{kind}: input {data.hex() or '(empty)'}"


def _finding_from_log(log: list[str], status: int) -> str:
    tail = " | ".join(line for line in log[-8:] if line.strip())
    return f"child exited with status {status}: {tail}"


# --- the child -----------------------------------------------------------------------


def _report(target: str, data: bytes, exc: BaseException) -> None:
    """Say what raised, on which input, before the engine prints its own account."""
    name = type(exc).__name__
    print(f"{CRASH_MARK} {target}: {name}: {exc} -- input {data.hex() or '(empty)'}", flush=True)
    traceback.print_exception(exc, file=sys.stdout)
    sys.stdout.flush()


def _atheris_child(args: argparse.Namespace) -> None:
    import atheris

    with atheris.instrument_imports(include=["umci"], exclude=NUMBA_MODULES):
        from tests.fuzz import targets
    targets.prepare(args.target)

    def one_input(data: bytes) -> None:
        try:
            targets.run_one(args.target, data)
        except Exception as exc:
            _report(args.target, data, exc)
            raise

    flags = [
        f"-max_total_time={max(1, round(args.time))}",
        f"-seed={args.seed}",
        f"-timeout={args.timeout}",
        f"-rss_limit_mb={args.rss_limit_mb}",
        f"-max_len={MAX_LEN.get(args.target, DEFAULT_MAX_LEN)}",
        f"-artifact_prefix={args.artifacts}{os.sep}",
        "-print_final_stats=1",
        *args.extra,
    ]
    if args.runs is not None:
        flags.append(f"-runs={args.runs}")
    sys.stdout.flush()
    # libFuzzer writes to file descriptor 2: send it where the parent reads.
    os.dup2(1, 2)
    dirs = [str(args.work)] + ([str(args.corpus)] if args.corpus.is_dir() else [])
    atheris.Setup([sys.argv[0], *flags, *dirs], one_input)
    atheris.Fuzz()


class _Coverage:
    """Lines and line-to-line edges of ``umci`` reached, by ``sys.settrace``."""

    def __init__(self) -> None:
        self.lines: set[tuple[int, int]] = set()
        self.edges: set[tuple[int, int, int]] = set()
        self._new = False

    def run(self, fn: Callable[[], None]) -> bool:
        """Call ``fn`` under the tracer; True when it reached something new."""
        self._new = False
        sys.settrace(self._global)
        try:
            fn()
        finally:
            sys.settrace(None)
        return self._new

    def _global(self, frame: FrameType, event: str, arg: Any) -> Any:
        if not frame.f_code.co_filename.startswith(UMCI_DIR):
            return None
        code, last = id(frame.f_code), frame.f_lineno

        def local(frame: FrameType, event: str, arg: Any) -> Any:
            nonlocal last
            if event == "line":
                line = frame.f_lineno
                if (code, line) not in self.lines:
                    self.lines.add((code, line))
                    self._new = True
                if (code, last, line) not in self.edges:
                    self.edges.add((code, last, line))
                    self._new = True
                last = line
            return local

        return local


INTERESTING = (0x00, 0x01, 0x0C, 0x55, 0x7F, 0x80, 0xFE, 0xFF)


def mutate(data: bytes, pool: Sequence[bytes], rng: random.Random, max_len: int) -> bytes:
    """One to four random edits of ``data``: bit flips, bytes set, inserted, deleted,
    repeated, or a splice with another input of the pool."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(7)
        at = rng.randrange(len(out) + 1)
        if op == 0 and out:
            out[at % len(out)] ^= 1 << rng.randrange(8)
        elif op == 1 and out:
            out[at % len(out)] = (
                rng.choice(INTERESTING) if rng.random() < 0.5 else rng.randrange(256)
            )
        elif op == 2:
            out[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == 3 and out:
            del out[at : at + rng.randint(1, 16)]
        elif op == 4 and out:
            start = rng.randrange(len(out))
            out[at:at] = out[start : start + rng.randint(1, 32)] * rng.randint(1, 4)
        elif op == 5:
            other = rng.choice(pool)
            cut = rng.randrange(len(other) + 1)
            out = out[:at] + bytearray(other[cut:])
        elif op == 6:
            del out[at:]
    return bytes(out[:max_len])


def _mutate_child(args: argparse.Namespace) -> int:
    from tests.fuzz import targets

    targets.prepare(args.target)
    rng = random.Random(args.seed)
    max_len = MAX_LEN.get(args.target, DEFAULT_MAX_LEN)
    seeds = sorted(args.corpus.iterdir()) if args.corpus.is_dir() else []
    pool = [p.read_bytes()[:max_len] for p in seeds] or [b""]
    coverage = _Coverage()
    execs, started = 0, time.monotonic()
    deadline = started + args.time

    def one(data: bytes) -> bool:
        nonlocal execs
        execs += 1
        try:
            return coverage.run(lambda: targets.run_one(args.target, data))
        except Exception as exc:
            _report(args.target, data, exc)
            (args.artifacts / f"crash-{execs}").write_bytes(data)
            raise SystemExit(1) from None

    for data in list(pool):
        one(data)
    while time.monotonic() < deadline and (args.runs is None or execs < args.runs):
        data = mutate(rng.choice(pool), pool, rng, max_len)
        if one(data):
            pool.append(data)
            (args.work / f"{execs:08d}").write_bytes(data)
    elapsed = max(time.monotonic() - started, 1e-9)
    print(
        f"FUZZ-SUMMARY execs={execs} exec_per_s={int(execs / elapsed)} "
        f"cov={len(coverage.lines)} ft={len(coverage.edges)} corpus={len(pool)}",
        flush=True,
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz.run", description=__doc__)
    parser.add_argument("target", help="a name of tests.fuzz.targets.TARGETS")
    parser.add_argument("--time", type=float, default=5.0, help="seconds (default 5)")
    parser.add_argument("--runs", type=int, default=None, help="stop after this many inputs")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--engine", choices=["auto", "atheris", "mutate"], default="auto")
    parser.add_argument("--corpus", type=Path, default=None, help="seed corpus directory")
    parser.add_argument("--work", type=Path, default=None, help="keep the inputs found here")
    parser.add_argument("--timeout", type=int, default=20, help="seconds one input may take")
    parser.add_argument("--rss-limit-mb", type=int, default=2048)
    parser.add_argument("--extra", action="append", default=[], help="a libFuzzer flag")
    parser.add_argument("--verbose", action="store_true", help="show the engine's output")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--artifacts", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        if args.engine == "atheris":
            _atheris_child(args)
        return _mutate_child(args)
    from tests.fuzz.targets import TARGETS

    if args.target not in TARGETS:
        parser.error(f"no target {args.target!r}; there are {', '.join(TARGETS)}")
    result = fuzz(
        args.target,
        seconds=args.time,
        runs=args.runs,
        seed=args.seed,
        engine=args.engine,
        corpus=args.corpus,
        work=args.work,
        timeout_s=args.timeout,
        rss_limit_mb=args.rss_limit_mb,
        extra=args.extra,
        echo=print if args.verbose else None,
    )
    print(result.line())
    return 1 if result.finding else 0


if __name__ == "__main__":
    raise SystemExit(main())
