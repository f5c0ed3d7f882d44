"""The Zenoh path's own cost: node -> plugin -> channel service -> plugin -> node.

    python bench/zenoh_path.py [--frames 20000]

Starts a router, the channel service and two ``umci link sim`` plugins as real
processes on loopback, for a scenario whose one link is ideal (no modem latency or
jitter, 1 Gbit/s, a TX FIFO that never overflows), then measures from a client
session: the latency of single frames (median and 99th percentile), and how many
frames per second get through when sent back to back.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from processes import free_port

from umci import keys
from umci.runtime import messages
from umci.runtime.processes import cpu_seconds
from umci.runtime.zsession import open_session
from umci.stack.frame import Frame, encode_frame

SCENARIO = """
swarm: bench
modems:
  ideal: {base: vlc, bit_rate_bps: 1000000000, intrinsic_delay_ms: 0, jitter_ms: 0,
          tx_fifo_bytes: 100000000}
nodes:
  - {name: operator, address: 0, role: operator, pose: {north_m: 0, east_m: 0, down_m: 0}}
  - {name: rov1, address: 1, role: rov, pose: {north_m: 1, east_m: 0, down_m: 0}}
links:
  - {name: l0, modem: ideal, master: operator, nodes: [operator, rov1]}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20000, help="frames for the throughput")
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / "bench.yaml"
        scenario.write_text(SCENARIO)
        umci = [sys.executable, "-m", "umci"]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
        children = [subprocess.Popen([*umci, "router", "--listen", endpoint], **quiet)]
        common = ["--config", str(scenario), "--connect", endpoint]
        children.append(subprocess.Popen([*umci, "simnet", *common], **quiet))
        for node in ("operator", "rov1"):
            children.append(
                subprocess.Popen(
                    [*umci, "link", "sim", *common, "--node", node, "--link", "l0"], **quiet
                )
            )
        try:
            measure(endpoint, args.frames, children)
        finally:
            for child in children:
                child.terminate()
            for child in children:
                child.wait(timeout=20)


def measure(endpoint: str, frames: int, children: list[subprocess.Popen[bytes]]) -> None:
    session = open_session(connect=[endpoint])
    arrived: list[float] = []
    lock = threading.Lock()
    up = threading.Event()

    def on_rx(_sample: object) -> None:
        with lock:
            arrived.append(time.perf_counter())

    def on_state(sample: object) -> None:
        if messages.unpack(sample.payload.to_bytes()).get("state") == "up":  # type: ignore[attr-defined]
            up.set()

    session.declare_subscriber(keys.gpli_rx("bench", "rov1", "l0"), on_rx)
    session.declare_subscriber(keys.gpli_state("bench", "operator", "l0"), on_state)
    if not up.wait(60):
        raise SystemExit("the plugins never saw the channel service")
    time.sleep(1.0)  # let the rov1 plugin's subscriptions settle too
    tx = session.declare_publisher(keys.gpli_tx("bench", "operator", "l0"))
    frame = encode_frame(Frame(bytes(20), 0, 1))
    latencies = []
    for _ in range(500):
        with lock:
            before = len(arrived)
        sent = time.perf_counter()
        tx.put(frame)
        deadline = sent + 1.0
        while time.perf_counter() < deadline:
            with lock:
                if len(arrived) > before:
                    latencies.append(arrived[before] - sent)
                    break
            time.sleep(0.0001)
        time.sleep(0.002)
    with lock:
        arrived.clear()
    cpu_before = [cpu_seconds(c.pid) for c in children]
    start = time.perf_counter()
    for _ in range(frames):
        tx.put(frame)
    deadline = time.perf_counter() + 60
    while time.perf_counter() < deadline:
        with lock:
            if len(arrived) >= frames:
                break
        time.sleep(0.01)
    with lock:
        got, last = len(arrived), (arrived[-1] if arrived else start)
    cpu = sum(cpu_seconds(c.pid) - b for c, b in zip(children, cpu_before, strict=True))
    session.close()
    latencies.sort()
    print(f"latency over {len(latencies)} single frames: median "
          f"{statistics.median(latencies) * 1000:.2f} ms, 99th percentile "
          f"{latencies[int(0.99 * len(latencies))] * 1000:.2f} ms")  # fmt: skip
    rate = got / (last - start) if last > start else 0.0
    print(f"throughput: {got} of {frames} frames in {last - start:.2f} s = {rate:.0f} frames/s "
          f"(the four processes used {cpu:.1f} s of CPU)")  # fmt: skip


if __name__ == "__main__":
    main()
