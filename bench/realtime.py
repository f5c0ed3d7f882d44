"""Real time against virtual time on MERBOTS: Table 4's figures from both runtimes.

    python bench/realtime.py [--duration 120]

Runs ``umci swarm deploy/merbots.yaml`` (router, channel service, two link plugins
and two nodes as real processes, on the wall clock) for ``--duration`` seconds,
with a console client doing what the simulator's ``teleop`` script does: flight
mode stabilize, image settings of 398 bytes, then sticks swaying on a 60 s cosine,
updated every second over ``rov/1/cmd/*``. Then runs ``umci sim`` on the same
scenario and script for as long, and prints every Table 4 figure of both, with
the real one's difference from the virtual one. Target: all within 10 %.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from processes import free_port

from umci import config, keys
from umci.runtime import messages
from umci.runtime.zsession import open_session
from umci.simnet.world import SimOptions, simulate

SCENARIO = Path(__file__).resolve().parents[1] / "deploy" / "merbots.yaml"
FIGURES = ("throughput_bps", "delay_ms_mean", "jitter_ms", "iat_ms_mean", "iat_ms_std")
DIRECTIONS = ("operator->bluerov", "bluerov->operator")
ROV = 1


def command(session: Any, name: keys.Command, payload: dict[str, Any]) -> None:
    """One command to the operator agent; raise if it is refused."""
    key = keys.rov_cmd("merbots", ROV, name)
    for reply in session.get(key, payload=messages.pack(payload), timeout=10):
        if reply.ok is None:
            raise RuntimeError(f"{name.value}: {messages.unpack(reply.err.payload.to_bytes())}")


def real_time(duration: float) -> dict[str, Any]:
    """``umci swarm`` driven like the teleop script; its JSON report."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [sys.executable, "-m", "umci", "swarm", str(SCENARIO), "--duration", str(duration),
         "--json", "--listen", endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    session = open_session(connect=[endpoint])
    try:
        started = time.monotonic()
        while True:  # the operator node answers once it is up
            try:
                command(session, keys.Command.MODE, {"mode": "stabilize"})
                break
            except RuntimeError:
                time.sleep(0.5)
        command(session, keys.Command.IMAGE_SETTINGS, {"size_bytes": 398})
        while swarm.poll() is None and time.monotonic() - started < duration:
            t = time.monotonic() - started
            sway = round(40 * math.cos(2 * math.pi * t / 60)) / 127
            command(session, keys.Command.VELOCITY, {"y": sway})
            time.sleep(1.0)
        out, _ = swarm.communicate(timeout=duration + 60)
    finally:
        session.close()
        if swarm.poll() is None:
            swarm.terminate()
    report: dict[str, Any] = json.loads(out)
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="seconds per run")
    args = parser.parse_args()
    real = real_time(args.duration)
    options = SimOptions(duration_s=args.duration, script="teleop")
    virtual = simulate(config.load_scenario(SCENARIO), options)
    print(f"MERBOTS, default profile, {args.duration:g} s; real time: "
          f"{real['traffic_seconds']:g} s of traffic, CPU {real['cpu_fraction']:.1%}")  # fmt: skip
    print("| direction | figure | virtual time | real time | diff |")
    print("|---|---|---|---|---|")
    worst = 0.0
    for direction in DIRECTIONS:
        for figure in FIGURES:
            v, r = virtual["links"][direction][figure], real["links"][direction][figure]
            diff = (r - v) / v if v else math.inf
            worst = max(worst, abs(diff))
            print(f"| {direction} | {figure} | {v:g} | {r:g} | {diff:+.1%} |")
    images_v = virtual["images"]["bluerov"]["goodput_bps"]
    images_r = real["rovs"]["bluerov"]["image_goodput_bps"]
    print(f"| images | goodput_bps | {images_v:g} | {images_r:g} | "
          f"{(images_r - images_v) / images_v:+.1%} |")  # fmt: skip
    print(f"largest Table 4 difference: {worst:.1%} (target 10 %)")


if __name__ == "__main__":
    main()
