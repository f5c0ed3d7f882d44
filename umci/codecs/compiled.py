"""DEBT's numba kernels compiled once per cache, never by two processes at the same time.

The kernels of :mod:`umci.codecs.bitplane` and :mod:`umci.codecs.wavelet` are
``@njit(cache=True)``: the first process compiles them (about 13 s alone on one core
of a 2-core laptop) and writes numba's cache, later ones load it in a fraction of a
second. Six processes that start together on a fresh install each found the cache
empty and compiled in parallel (105 s on two cores before the first status of a
swarm). So whoever warms the coder up goes through :func:`once`: an exclusive
``flock`` on a file beside numba's cache while it compiles, a shared one while it
loads a warm cache (loads run in parallel, and never read a half-written cache). A
process that finds someone else compiling waits, says so, and then loads.

This is the codecs' only I/O, and it is numba's own: where the cache lives is
numba's choice (the package's ``__pycache__``, ``NUMBA_CACHE_DIR`` when set, or a
user-wide directory when neither is writable), read from the kernels themselves.

``python -m umci.codecs.warm_up`` warms the coder up and prints what it does as
JSON lines (``umci swarm`` starts it first, and shows the progress).
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import IO

from numba.core.registry import CPUDispatcher

from umci.codecs import bitplane, wavelet

#: The lock's file name, beside numba's index files.
LOCK_NAME = "umci-debt.lock"
#: What a cold compile takes alone on one core of this project's 2-core laptop
#: (measured 2026-12-17: 13.1 s, plus the interpreter); said before it starts.
COLD_COMPILE_S = 15
#: How often a process that must not compile looks whether the cache is warm yet.
WAIT_POLL_S = 0.5

log = logging.getLogger(__name__)


class Phase(Enum):
    """What :func:`once` is doing, for whoever shows it."""

    #: Another process holds the lock (it compiles): wait for it.
    WAITING = "waiting"
    #: The cache is cold: compiling, the lock held exclusively.
    COMPILING = "compiling"
    #: The cache is warm: loading it, the lock shared.
    LOADING = "loading"


@dataclass(frozen=True)
class Cache:
    """Where numba keeps the kernels, and the index file of each (one per kernel)."""

    directory: Path
    indexes: tuple[Path, ...]

    @property
    def lock(self) -> Path:
        return self.directory / LOCK_NAME


def kernels() -> list[CPUDispatcher]:
    """The kernels numba compiles and caches on their own: every ``@njit`` of the
    coder's modules but those inlined into their callers (which get no cache entry)."""
    return [
        value
        for module in (bitplane, wavelet)
        for value in vars(module).values()
        if isinstance(value, CPUDispatcher) and value.targetoptions.get("inline") != "always"
    ]


def cache() -> Cache | None:
    """numba's cache of the coder: the directory its locator chose (the first writable
    one), and the index file each kernel reads first. None if numba's cache objects
    (private API, read here because numba has no public one) are not as this knows
    them: the lock then goes to the user's cache directory and a warm cache looks cold,
    which costs a process only the exclusive lock's wait, never a wrong result."""
    try:
        caches = [kernel._cache for kernel in kernels()]  # type: ignore[attr-defined]
        return Cache(
            Path(caches[0]._cache_path), tuple(Path(c._cache_file._index_path) for c in caches)
        )
    except (AttributeError, IndexError, TypeError):
        return None


def is_warm() -> bool:
    """Whether every kernel has a cache entry numba would load: its index exists, was
    written by this numba, for the source file as it is now (a changed source or
    another numba version is a cold cache, which numba would compile again)."""
    try:
        return all(
            kernel._cache._cache_file._load_index()  # type: ignore[attr-defined]
            for kernel in kernels()
        )
    except AttributeError:  # numba's private cache API changed: see cache()
        return False


def lock_path() -> Path:
    """The lock beside numba's cache; a user cache directory when that one cannot hold
    it (numba fell back to a directory the lock cannot be written to)."""
    found = cache()
    try:
        if found is None:
            raise OSError("numba's cache directory is unknown")
        path = found.lock
        path.touch()
    except OSError:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "umci"
        base.mkdir(parents=True, exist_ok=True)
        path = base / LOCK_NAME
    return path


def being_compiled() -> bool:
    """Whether another process holds the compile lock exclusively: it compiles now, and
    the cache will be warm once it is done (``umci swarm``'s warm-up child)."""
    with lock_path().open("ab") as file:
        try:
            fcntl.flock(file, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(file, fcntl.LOCK_UN)
    return False


@contextlib.contextmanager
def _locked(file: IO[bytes], mode: int, on_wait: Callable[[], None]) -> Iterator[None]:
    """Hold ``flock(mode)`` on ``file``; ``on_wait`` first if another process has it."""
    try:
        fcntl.flock(file, mode | fcntl.LOCK_NB)
    except BlockingIOError:
        on_wait()
        fcntl.flock(file, mode)
    try:
        yield
    finally:
        fcntl.flock(file, fcntl.LOCK_UN)


def once(
    work: Callable[[], None],
    report: Callable[[Phase], None] = lambda phase: None,
    *,
    cold: Callable[[], None] | None = None,
    compile: bool = True,
) -> bool:
    """Run ``work`` (the first calls of the kernels) so that it compiles only when no
    other process does; True when this process compiled.

    A warm cache is loaded under a shared lock; a cold one is compiled under an
    exclusive lock, and checked again once the lock is held: a process that waited
    for another's compile finds the cache warm and loads it. ``cold``, when given, runs
    first on a cold cache, under the lock (:func:`compile_in_parallel`). ``compile``
    False: never compile, wait (checking every :data:`WAIT_POLL_S`) until another
    process has (``umci swarm``'s nodes, whose supervisor compiles).
    """
    path = lock_path()
    started = time.monotonic()

    def waiting() -> None:
        log.warning(
            "waiting for another process to finish compiling DEBT's kernels (lock %s)", path
        )
        report(Phase.WAITING)

    with path.open("ab") as file:
        said = False
        while True:
            with _locked(file, fcntl.LOCK_SH, waiting):
                warm = is_warm()
                if warm:
                    report(Phase.LOADING)
                    work()
            if warm or compile:
                break
            if not said:
                said = True
                waiting()
            time.sleep(WAIT_POLL_S)
        if not warm:
            with _locked(file, fcntl.LOCK_EX, waiting):
                warm = is_warm()
                if warm:
                    report(Phase.LOADING)
                else:
                    found = cache()
                    log.info(
                        "compiling DEBT's kernels into %s (a cold cache, first run only: "
                        "about %d s)",
                        "numba's cache" if found is None else found.directory,
                        COLD_COMPILE_S,
                    )
                    report(Phase.COMPILING)
                    if cold is not None:
                        cold()
                work()
    log.info(
        "DEBT's kernels %s in %.1f s", "loaded" if warm else "compiled", time.monotonic() - started
    )
    return not warm


#: The halves of the coder :func:`compile_in_parallel` compiles, one per process.
PARTS = ("encoder", "decoder")


def compile_in_parallel() -> None:
    """Compile the encoder's kernels and the decoder's in two processes at once (by
    ``python -m umci.codecs.warm_up --part``), for the holder of the exclusive lock.

    They share a few kernels, and numba writes an index whole but as read before the
    compile, so one half may drop the other's entry for a shared kernel: the caller
    then runs every kernel itself, in a process that has not compiled any, which
    loads what the halves cached and compiles (and caches) anything missing."""
    command = [sys.executable, "-m", "umci.codecs.warm_up", "--part"]
    helpers = [subprocess.Popen([*command, part]) for part in PARTS]
    failed = [part for part, helper in zip(PARTS, helpers, strict=True) if helper.wait() != 0]
    if failed:  # the caller's own run compiles what is missing, and raises what fails
        log.warning("the %s half of the parallel compile failed", " and ".join(failed))
