"""What several test modules share: running ``umci`` as a user does, and common vectors."""

from __future__ import annotations

import subprocess
import sys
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
