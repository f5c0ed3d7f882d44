"""``umci record``'s throughput: how many 100-byte samples per second it keeps, none lost;
and its cost on a TWINBOT swarm.

    python bench/record.py [--samples 100000] [--rate 10000]
    python bench/record.py --swarm 300

A Zenoh router on loopback, ``umci record`` as a process, and this script putting
``--samples`` msgpack payloads of 100 bytes over 10 keys at ``--rate`` per second
(CongestionControl.BLOCK: Zenoh itself drops none). Then the recorder is stopped and
the file read back with the ``mcap`` reader: it prints samples put, recorded, lost,
the rate reached, the recorder's CPU over the run (share of the two cores) and the
file's size. Target (issue 15): >= 10,000 samples/s, none lost.

With ``--swarm S``: ``umci swarm --record`` (TWINBOT, no console) for S seconds; it
prints the recorder's share of the two cores (target <= 3 %), the file's size and
that size per hour, and how long ``umci replay --rate 0`` of the file takes into a
router with nobody listening, with the hour's replay time that implies (target
<= 60 s for an hour).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh
from mcap.reader import make_reader
from processes import free_port, pids_with

from umci.runtime import messages
from umci.runtime.zsession import open_session

ROOT = Path(__file__).resolve().parent.parent


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def swarm(seconds: float) -> None:
    """The recorder on a TWINBOT swarm, then the replay of what it wrote."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    workdir = Path(tempfile.mkdtemp(prefix="umci-record-"))
    out = workdir / "twinbot.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "umci", "swarm", "--no-console", "--record", str(out),
         "--duration", str(seconds), "--listen", endpoint, "--logs", str(workdir / "logs")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    time.sleep(5.0)
    (recorder,) = pids_with("umci record", str(out))
    cpu0, wall0 = cpu_seconds(recorder), time.monotonic()
    while proc.poll() is None:
        try:
            cpu1, wall1 = cpu_seconds(recorder), time.monotonic()
        except FileNotFoundError:
            break
        time.sleep(1.0)
    proc.wait()
    share = (cpu1 - cpu0) / ((wall1 - wall0) * 2)
    size = out.stat().st_size
    replay_endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session("router", listen=[replay_endpoint])
    started = time.monotonic()
    subprocess.run(
        [sys.executable, "-m", "umci", "replay", str(out), "--rate", "0",
         "--connect", replay_endpoint],
        check=True, capture_output=True, cwd=ROOT,
    )  # fmt: skip
    replay_s = time.monotonic() - started
    router.close()
    hours = seconds / 3600
    print("| swarm | recorder CPU | file | per hour | replay --rate 0 | per hour |")
    print("|---|---|---|---|---|---|")
    mb = size / 1e6
    print(f"| TWINBOT {seconds:g} s | {share:.1%} of 2 cores | {mb:.1f} MB | "
          f"{mb / hours:.0f} MB | {replay_s:.1f} s | {replay_s / hours:.0f} s |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--rate", type=float, default=10_000.0, help="samples per second put")
    parser.add_argument("--swarm", type=float, metavar="S", help="a TWINBOT swarm for S s")
    args = parser.parse_args()
    if args.swarm:
        swarm(args.swarm)
        return
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session("router", listen=[endpoint])
    out = Path(tempfile.mkdtemp(prefix="umci-record-")) / "bench.mcap"
    recorder = subprocess.Popen(
        [sys.executable, "-m", "umci", "record", "--swarm", "bench", "--connect", endpoint,
         "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    assert recorder.stdout is not None
    recorder.stdout.readline()  # it listens
    try:
        session = open_session(connect=[endpoint])
        publishers = [
            session.declare_publisher(f"umci/bench/rov/{k + 1}/status",
                                      encoding=zenoh.Encoding(messages.MSGPACK),
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            for k in range(10)
        ]  # fmt: skip
        payload = messages.pack({"pad": "x" * 93})
        assert len(payload) == 100
        cpu0 = cpu_seconds(recorder.pid)
        started = time.monotonic()
        for i in range(args.samples):
            due = started + i / args.rate
            if (wait := due - time.monotonic()) > 0:
                time.sleep(wait)
            publishers[i % 10].put(payload)
        sent_s = time.monotonic() - started
        time.sleep(2.0)
        cpu = (cpu_seconds(recorder.pid) - cpu0) / ((time.monotonic() - started) * 2)
        session.close()
        recorder.send_signal(signal.SIGINT)
        recorder.communicate(timeout=60)
        router.close()
    finally:
        if recorder.poll() is None:  # this script failed: the recorder must not outlive it
            recorder.kill()
    with out.open("rb") as f:
        recorded = sum(  # the samples' own channels, not those written for Foxglove
            1
            for _, channel, _ in make_reader(f).iter_messages(log_time_order=False)
            if channel.metadata.get("kind") != "foxglove"
        )
    print("| samples put | rate put | recorded | lost | recorder CPU | file |")
    print("|---|---|---|---|---|---|")
    print(f"| {args.samples} | {args.samples / sent_s:,.0f}/s | {recorded} | "
          f"{args.samples - recorded} | {cpu:.0%} of 2 cores | "
          f"{out.stat().st_size / 1e6:.1f} MB |")  # fmt: skip


if __name__ == "__main__":
    main()
