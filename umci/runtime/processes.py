"""The operating system's side of supervising a swarm's children (Linux's /proc, process
groups, the parent-death signal, a free port), for :mod:`umci.runtime.swarm`.

Each function is one question to the system or one thing a child does before its
program; none knows of a swarm.
"""

from __future__ import annotations

import ctypes
import errno
import os
import re
import signal
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

from umci.errors import UmciError

#: The keeper (see :mod:`umci.runtime.swarm`): reads its standard input, the pipe from
#: the supervisor, until it closes, then kills its own process group.
KEEPER = ["/bin/sh", "-c", "read line; kill -s KILL 0"]
#: Linux's prctl option that asks for a signal when the parent thread exits.
PR_SET_PDEATHSIG = 1


def in_group(group: int, supervisor: int, nice: int = 0) -> Callable[[], None]:
    """What a child runs before its program: join ``group``, and on Linux ask to be
    killed when the supervisor goes; ``nice``: lower its priority by that much.

    The signal comes when the thread that started the child exits: the swarm starts
    and restarts its children from its main thread only. A supervisor that died
    before the request (a child's parent is then no longer ``supervisor``) means the
    child kills itself at once.
    """
    prctl = _prctl()

    def setup() -> None:
        os.setpgid(0, group)
        if nice:
            os.nice(nice)
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
            if os.getppid() != supervisor:
                os.kill(os.getpid(), signal.SIGKILL)

    return setup


def _prctl() -> Callable[[int, int], int] | None:
    """libc's prctl on Linux, looked up before a fork (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        function: Callable[[int, int], int] = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return function


#: A Zenoh TCP or UDP endpoint, ``tcp/HOST:PORT`` (an IPv6 host in brackets).
_ENDPOINT = re.compile(r"^(?P<proto>tcp|udp)/\[?(?P<host>[^\]]*?)\]?:(?P<port>\d{1,5})$")


def check_endpoint_free(endpoint: str) -> None:
    """Raise :class:`UmciError` if nothing can listen on ``endpoint`` (someone does).

    Binds a socket there for a moment, as a listener would (address reuse on, so the
    connections a previous run left in TIME_WAIT do not count). Endpoints of other
    kinds are left to the router, whose early exit :meth:`Swarm.start` reports.
    """
    match = _ENDPOINT.match(endpoint.split("#", 1)[0])
    if match is None:
        return
    kind = socket.SOCK_STREAM if match["proto"] == "tcp" else socket.SOCK_DGRAM
    try:
        family, _, _, _, address = socket.getaddrinfo(match["host"], int(match["port"]), type=kind)[
            0
        ]
        with socket.socket(family, kind) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind(address)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise UmciError(
                f"cannot start the router: {endpoint} is in use (another swarm or router "
                f"listens there); stop it or choose another --listen"
            ) from None
        raise UmciError(f"cannot start the router on {endpoint}: {exc.strerror or exc}") from None


def read_from(path: Path, offset: int) -> str:
    try:
        with path.open("rb") as log:
            log.seek(offset)
            return log.read().decode("utf-8", errors="replace")
    except OSError:
        return ""


def shorten(line: str, limit: int = 300) -> str:
    return line if len(line) <= limit else line[: limit - 3] + "..."


def group_rss_mb(groups: list[int]) -> float:
    """Resident memory of every process in the process ``groups`` (Linux /proc; 0
    elsewhere): the children and whatever they started (the operator's image worker)."""
    wanted = set(groups)
    page = os.sysconf("SC_PAGE_SIZE")
    total = 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            group = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[2])
            if group in wanted:
                total += int((entry / "statm").read_text().split()[1]) * page
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile, or not ours to read
    return total / 2**20


def cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of a running process (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def process_started() -> float:
    """When this process started, on the monotonic clock: what a user counts from
    (the interpreter's start and the imports included). Linux's /proc gives it in
    clock ticks since boot; elsewhere, now."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return time.monotonic()
    return time.monotonic() - max(0.0, age)
