"""What several test modules share: running ``umci`` as a user does, and common vectors."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def run_umci(*args: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    """``umci ARGS`` in a real process from the repository root, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "umci", *args],
        cwd=ROOT,
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def pids_with(*words: str) -> list[int]:
    """Processes whose command line holds every one of ``words``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if all(word in cmdline for word in words):
                pids.append(int(entry.name))
    return pids


def wait_for(check: Callable[[], object], timeout: float = 20.0, every: float = 0.05) -> bool:
    """Whether ``check()`` came true within ``timeout`` seconds, asked every ``every``
    seconds and once more at the end (a hang guard for real processes, not a timing)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(every)
    return bool(check())


#: The reference's Move order (X=10, Y=-20, Z=0, R=5, ARM, STABILIZE, OID=1) as JSON.
MOVE_ORDER_JSON: dict[str, Any] = {
    "type": "move",
    "x": 10,
    "y": -20,
    "z": 0,
    "r": 5,
    "arm": True,
    "disarm": False,
    "mode": "stabilize",
}
MOVE_PDU_JSON: dict[str, Any] = {
    "eisn": 0,
    "ic": 0,
    "rit": 0,
    "oid": 1,
    "clo": 0,
    "pp": 0,
    "order": MOVE_ORDER_JSON,
}


def wait_for_images(endpoint: str, swarm: str, addresses: set[int], timeout: float) -> bool:
    """Whether every ROV of ``addresses`` had a whole image published by the operator
    within ``timeout`` seconds: a swarm test stops its swarm once it has what it checks,
    rather than after a duration guessed for the slowest machine."""
    import threading

    from umci import keys
    from umci.runtime import messages
    from umci.runtime.zsession import open_session

    seen: set[int] = set()
    lock = threading.Lock()

    def on_image(sample: Any) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and messages.unpack(sample.payload.to_bytes()).get("complete"):
            with lock:
                seen.add(parsed.addr or 0)

    session = open_session(connect=[endpoint])
    try:
        session.declare_subscriber(f"{keys.swarm_prefix(swarm)}/rov/*/image", on_image)
        return wait_for(lambda: addresses <= seen, timeout=timeout, every=0.5)
    finally:
        session.close()
