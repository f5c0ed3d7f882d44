"""The TWINBOT swarm in real time, and how it takes two faults.

    python bench/swarm_faults.py [--duration 200] [--modems sim|emulated]

Runs ``umci swarm`` on the embedded TWINBOT (every node, link plugin, simulated
vehicle and the channel service as processes) and watches every ROV's status from
a client session. A third of the way in it kills the relay node with SIGKILL; two
thirds in, the channel service. For each fault it prints how long after the kill
each ROV's next status reached the operator's client key, counting only statuses
that crossed the restarted process. For the channel service, those arriving once
its liveliness token is back (it holds whatever is on the water). For the relay,
those the new relay process sent: the bench watches the relay's transmissions on
its upstream link and the packets the operator receives from it, and a status
counts once a packet with a frame from that ROV, sent after the relay's token is
back, has reached the operator (one in flight on the acoustic link from before the
kill can still arrive seconds later). At the end: the swarm's report per ROV
(status interval, images), the restarts and the children's CPU share.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import zenoh
from processes import free_port, pids_with

from umci import config, keys
from umci.stack.frame import split_packet

SWARM = "twinbot"


class Statuses:
    """When each ROV's statuses arrived (monotonic seconds)."""

    def __init__(self, endpoint: str, rovs: dict[int, str], relay: str, operator: str, link: str):
        """``relay``: the node whose packets on ``link`` to ``operator`` are watched."""
        from umci.runtime.zsession import open_session

        self.rovs = rovs
        self.times: dict[str, list[float]] = {name: [] for name in rovs.values()}
        self._lock = threading.Lock()
        self.session = open_session(connect=[endpoint])
        self._sub = self.session.declare_subscriber(
            f"{keys.swarm_prefix(SWARM)}/rov/*/status", self._on_status
        )
        #: The relay's transmissions and what the operator received, (time, bytes).
        self.sent: list[tuple[float, bytes]] = []
        self.received: list[tuple[float, bytes]] = []
        self._packets = [
            self.session.declare_subscriber(
                keys.gpli_tx(SWARM, relay, link),
                lambda sample: self._on_packet(self.sent, sample),
            ),
            self.session.declare_subscriber(
                keys.gpli_rx(SWARM, operator, link),
                lambda sample: self._on_packet(self.received, sample),
            ),
        ]
        #: When each liveliness token (node name, or "simnet") appeared.
        self.alive: dict[str, list[float]] = {}
        self._alive = self.session.liveliness().declare_subscriber(
            f"{keys.swarm_prefix(SWARM)}/*/alive", self._on_alive
        )

    def _on_packet(self, into: list[tuple[float, bytes]], sample: Any) -> None:
        with self._lock:
            into.append((time.monotonic(), sample.payload.to_bytes()))

    def crossed(self, t: float) -> dict[str, float]:
        """For each ROV, when a packet the relay sent after ``t`` with a frame from that
        ROV reached the operator (the first such)."""
        with self._lock:
            new = {raw for x, raw in self.sent if x > t}
            arrivals = [(x, raw) for x, raw in self.received if x > t and raw in new]
        out: dict[str, float] = {}
        for x, raw in arrivals:
            for frame in split_packet(raw)[0]:
                name = self.rovs.get(frame.src if frame.src is not None else -1)
                if frame.payload and name is not None:
                    out.setdefault(name, x)
        return out

    def _on_alive(self, sample: Any) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed.node and sample.kind == zenoh.SampleKind.PUT:
            with self._lock:
                self.alive.setdefault(parsed.node, []).append(time.monotonic())

    def back_after(self, name: str, t: float) -> float | None:
        """When ``name``'s token reappeared after ``t``."""
        with self._lock:
            return next((x for x in self.alive.get(name, []) if x > t), None)

    def _on_status(self, sample: Any) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed.addr in self.rovs:
            with self._lock:
                self.times[self.rovs[parsed.addr]].append(time.monotonic())

    def first_after(self, since: dict[str, float]) -> dict[str, float | None]:
        """For each ROV, its first status at or after ``since[rov]`` (None: none)."""
        with self._lock:
            return {
                name: next((x for x in times if name in since and x >= since[name]), None)
                for name, times in self.times.items()
            }

    def close(self) -> None:
        self.session.close()


def kill(name: str, *words: str) -> float:
    """SIGKILL the one process matching ``words``; when it was killed."""
    (pid,) = pids_with(*words)
    os.kill(pid, signal.SIGKILL)
    print(f"killed {name} (pid {pid})", flush=True)
    return time.monotonic()


def report_fault(
    name: str, statuses: Statuses, killed: float, process: str, below: list[str], *, relay: bool
) -> None:
    back = statuses.back_after(process, killed)
    if back is None:
        print(f"\n{name}: {process} never came back")
        return
    since = statuses.crossed(back) if relay else dict.fromkeys(statuses.times, back)
    after = statuses.first_after(since)
    print(f"\n{name}: back {back - killed:.1f} s after the kill; next status, per ROV")
    print("| ROV | cut off by it | next status after the kill |")
    print("|---|---|---|")
    for rov, at in after.items():
        shown = "none" if at is None else f"{at - killed:.1f} s"
        print(f"| {rov} | {'yes' if rov in below else 'no'} | {shown} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=200.0, help="seconds of the run")
    parser.add_argument("--modems", choices=("sim", "emulated"), default="sim")
    args = parser.parse_args()
    scenario = config.load_default()
    relay = next(r.name for r in scenario.rovs if r.relay and scenario.hops(r.name) == 1)
    below = [r.name for r in scenario.rovs if relay in scenario.path_to(r.name)]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [sys.executable, "-m", "umci", "swarm", "--duration", str(args.duration), "--json",
         "--listen", endpoint, "--modems", args.modems],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    up = scenario.parent(relay)
    assert up is not None  # the relay is a ROV: it has a parent
    rovs = {r.address: r.name for r in scenario.rovs}
    statuses = Statuses(endpoint, rovs, relay, up[0], up[1])
    started = time.monotonic()
    try:
        time.sleep(args.duration / 3)
        relay_killed = kill(f"the relay node {relay}", "umci", "node", "--name", relay, endpoint)
        time.sleep(args.duration / 3)
        water_killed = kill("the channel service", "umci", "simnet", endpoint)
        out, _ = swarm.communicate(timeout=args.duration + 120)
    finally:
        statuses.close()
        if swarm.poll() is None:
            swarm.terminate()
    report = json.loads(out)
    print(f"\nTWINBOT, {args.modems} modems, {time.monotonic() - started:.0f} s")
    report_fault(
        f"kill -9 of the relay node {relay}", statuses, relay_killed, relay, below, relay=True
    )
    everyone = list(statuses.times)
    report_fault(
        "kill -9 of the channel service", statuses, water_killed, "simnet", everyone, relay=False
    )
    print("\n| ROV | hops | status every (mean) | max | images |")
    print("|---|---|---|---|---|")
    for name, rov in report["rovs"].items():
        print(f"| {name} | {rov['hops']} | {rov['status_interval_s_mean']:.2f} s | "
              f"{rov['status_interval_s_max']:.2f} s | {rov['images_delivered']} |")  # fmt: skip
    print(f"\nrestarts: {report['restarts']}; children's CPU: {report['cpu_fraction']:.1%} "
          "of the machine's cores")  # fmt: skip


if __name__ == "__main__":
    main()
