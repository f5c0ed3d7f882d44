"""The child that compiles (or loads) DEBT's kernels before a swarm's nodes need them.

``umci swarm`` starts it first, at a lower priority, and tells the nodes never to
compile (``--wait-for-coder``): they run their stacks meanwhile and send images once
it is done. It says what it does as JSON lines on stdout, which
:meth:`CoderWarmUp.follow` turns into lines for the terminal (how far a cold compile
is, counted from numba's index files).
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from umci.errors import UmciError
from umci.runtime.processes import read_from, shorten

#: The child that compiles (or loads) DEBT's kernels, started before any node; it says
#: what it does as JSON lines on stdout (:func:`umci.codecs.compiled.main`).
WARM_UP = [sys.executable, "-m", "umci.codecs.warm_up"]
#: How much lower the warm-up child's priority is than the nodes' (``nice``).
WARM_UP_NICE = 10
#: How often the terminal hears how far a cold compile is.
PROGRESS_INTERVAL_S = 2.0


class CoderWarmUp:
    """The warm-up child of one swarm, while it runs, and what it said."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.proc: subprocess.Popen[bytes] | None = None
        self.events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.started = 0.0
        #: How long the warm-up took (None: not done), and whether it compiled.
        self.seconds: float | None = None
        self.compiled = False

    def begin(self, preexec: Callable[[], None]) -> None:
        """Start the child (``preexec``: what it runs before its program); its log:
        compile.log."""
        self.seconds = None
        with (self.log_dir / "compile.log").open("ab") as out:
            self.proc = subprocess.Popen(
                WARM_UP,
                stdout=subprocess.PIPE,
                stderr=out,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
                # The nodes run while it compiles: their slots come first.
                preexec_fn=preexec,
            )
        self.started = time.monotonic()
        self.events = queue.Queue()
        threading.Thread(target=_read_events, args=(self.proc, self.events), daemon=True).start()

    def follow(self, say: Callable[[str], None], stopped: Callable[[], bool]) -> None:
        """Say what the child says until it ends, and how it went (a failure too, unless
        ``stopped()``: the swarm's own stop killed it)."""
        self._watch(say)
        try:
            self._done(say)
        except UmciError as exc:
            if not stopped():
                say(f"{exc}: no node can send images")

    def _watch(self, say: Callable[[str], None]) -> None:
        """Say what the warm-up child says (and how far a cold compile is) until it ends."""
        path = self.log_dir / "compile.log"
        # A cold compile's numba index files, when it began (wall clock), and how many
        # of them were last said to be written.
        indexes: list[str] | None = None
        since, shown = 0.0, -1
        while True:
            try:
                event = self.events.get(timeout=PROGRESS_INTERVAL_S)
            except queue.Empty:
                event = {}
            if event is None:
                return
            phase = event.get("phase")
            if phase == "waiting":
                say(f"waiting for another process compiling the image coder (see {path})")
            elif phase == "compiling":
                indexes, since, shown = event.get("indexes", []), event.get("since", 0), 0
                say(
                    f"compiling the image coder, first run only: ~{event.get('estimate_s')} s "
                    f"({len(indexes)} kernels); the nodes run meanwhile and send "
                    "images once it is done"
                )
            elif phase == "done":
                self.compiled = bool(event.get("compiled"))
            if indexes is not None and phase != "done":
                done = _fresh(indexes, since)
                if done != shown:
                    shown = done
                    elapsed = time.monotonic() - self.started
                    say(
                        f"compiling the image coder: {done}/{len(indexes)} kernels, {elapsed:.0f} s"
                    )

    def _done(self, say: Callable[[str], None]) -> None:
        """The warm-up child has said all: reap it, say how it went, raise if it failed."""
        proc = self.proc
        if proc is None:
            return
        proc.wait()
        self.proc = None
        self.seconds = time.monotonic() - self.started
        if proc.returncode != 0:
            path = self.log_dir / "compile.log"
            last = read_from(path, 0).strip().splitlines()[-1:] or ["(nothing in its log)"]
            raise UmciError(
                f"the image coder did not compile (exit {proc.returncode}): "
                f"{shorten(last[0])}; see {path}"
            )
        if self.compiled:
            say(f"image coder compiled in {self.seconds:.0f} s; the nodes load it now")


def _read_events(proc: subprocess.Popen[bytes], events: queue.Queue[dict[str, Any] | None]) -> None:
    """Put each JSON line of the warm-up child's stdout on ``events``, then None."""
    assert proc.stdout is not None
    with proc.stdout:
        for line in proc.stdout:
            with contextlib.suppress(ValueError):
                event = json.loads(line)
                if isinstance(event, dict):
                    events.put(event)
    events.put(None)


def _fresh(indexes: list[str], since: float) -> int:
    """How many of numba's index files were written since ``since`` (wall clock): the
    kernels compiled so far (numba writes a kernel's index once it is compiled)."""
    done = 0
    for index in indexes:
        with contextlib.suppress(OSError):
            done += os.stat(index).st_mtime >= since
    return done
