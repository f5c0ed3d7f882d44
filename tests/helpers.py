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
