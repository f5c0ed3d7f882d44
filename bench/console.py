"""The operator console's targets on a running TWINBOT swarm, in a real Chromium.

    python bench/console.py [--duration 120] [--rov relay] [--loads 10]

Starts ``umci swarm`` (TWINBOT, its console on a free port) and, once every ROV is
heard, opens the console in Debian's headless Chromium with the ROV ``--rov``
selected, then prints:

* **image latency**: from the operator agent's ``put`` of an image (prefix or whole:
  this script's own Zenoh subscriber stamps it, on loopback) to the browser having
  decoded and shown it (the page's ``#image`` changed and ``img.decode()`` resolved),
  matched by sequence and bytes; median and worst (target: median <= 200 ms);
* **console CPU**: the console process's CPU time over the run with the browser
  attached, as a share of the two cores (target <= 5 %);
* **page ready**: from navigation to the first fleet drawn (``body[data-ready]``),
  over ``--loads`` fresh loads; median and worst (target <= 1 s).

Needs ``chromium`` and the ``playwright`` package (the test extra). Run it on an
otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from processes import free_port, pids_with

from umci import keys
from umci.runtime import messages
from umci.runtime.zsession import open_session

ROOT = Path(__file__).resolve().parent.parent
LATENCY_TARGET_MS = 200.0
CPU_TARGET = 0.05
READY_TARGET_S = 1.0

#: Stamps each shown image with the wall clock, once the browser has decoded it.
WATCH_IMAGES = """
window.__shown = [];
const img = document.querySelector('#image');
new MutationObserver(() => {
  const sequence = img.dataset.sequence, bytes = img.dataset.bytes;
  img.decode().then(() => window.__shown.push(
      {sequence, bytes, t: (performance.timeOrigin + performance.now()) / 1000}))
    .catch(() => {});
}).observe(img, {attributes: true, attributeFilter: ['src', 'data-bytes']});
"""


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def fleet(url: str) -> dict[str, Any]:
    try:
        with urllib.request.urlopen(f"{url}api/fleet", timeout=5) as response:
            value: dict[str, Any] = json.load(response)
    except OSError:
        return {}
    return value


def wait(check: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise SystemExit(f"gave up waiting for {what}")
        time.sleep(0.25)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=120.0, help="seconds of images (120)")
    parser.add_argument("--rov", default="relay", help="the ROV whose images are timed")
    parser.add_argument("--loads", type=int, default=10, help="page loads timed (10)")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("Debian's chromium is needed (apt-get install chromium)")
    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    url = f"http://127.0.0.1:{port}/"
    logs = tempfile.mkdtemp(prefix="umci-console-")
    swarm = subprocess.Popen(
        [sys.executable, "-m", "umci", "swarm", "--duration", str(args.duration + 120),
         "--listen", endpoint, "--console", f"127.0.0.1:{port}", "--logs", logs],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    session = None
    put: dict[tuple[str, int], float] = {}
    lock = threading.Lock()
    addr = None
    try:
        wait(lambda: fleet(url).get("rovs"), 60, "the console")
        addr = fleet(url)["rovs"][args.rov]["address"]
        session = open_session(connect=[endpoint])

        def stamp(sample: Any) -> None:
            value = messages.unpack(sample.payload.to_bytes())
            with lock:
                put[(str(value["sequence"]), len(value["debt"]))] = time.time()

        session.declare_subscriber(keys.rov_image(fleet(url)["swarm"], addr), stamp)
        rovs = lambda: fleet(url).get("rovs", {}).values()  # noqa: E731
        wait(lambda: all((r["status"] or {}).get("ready") for r in rovs()), 90, "every ROV")
        (console_pid,) = pids_with("umci console", f"127.0.0.1:{port}")
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=chromium, headless=True, args=["--no-sandbox"]
            )
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            ready = []
            for _ in range(args.loads):
                started = time.monotonic()
                page.goto(url)
                page.wait_for_selector("body[data-ready='1']")
                ready.append(time.monotonic() - started)
            page.locator(f".card[data-rov='{args.rov}']").click()
            page.evaluate(WATCH_IMAGES)
            cpu0, wall0 = cpu_seconds(console_pid), time.monotonic()
            print(f"watching {args.rov}'s images for {args.duration:g} s ...", file=sys.stderr)
            time.sleep(args.duration)
            cpu = (cpu_seconds(console_pid) - cpu0) / ((time.monotonic() - wall0) * 2)
            shown = page.evaluate("window.__shown")
            browser.close()
    finally:
        if session is not None:
            session.close()
        swarm.terminate()
        swarm.wait(timeout=60)
    latencies = []
    with lock:
        for item in shown:
            sent = put.get((str(item["sequence"]), int(item["bytes"])))
            if sent is not None:
                latencies.append((item["t"] - sent) * 1000)
    print("| figure | median | worst | target |")
    print("|---|---|---|---|")
    if latencies:
        print(f"| image put to pixels ({len(latencies)} images of {args.rov}) | "
              f"{statistics.median(latencies):.0f} ms | {max(latencies):.0f} ms | "
              f"<= {LATENCY_TARGET_MS:.0f} ms median |")  # fmt: skip
    else:
        print(f"| image put to pixels | no image of {args.rov} shown | | |")
    print(f"| page ready ({args.loads} loads) | {statistics.median(ready):.2f} s | "
          f"{max(ready):.2f} s | <= {READY_TARGET_S:g} s |")  # fmt: skip
    print(f"| console CPU, one browser attached | {cpu:.1%} of 2 cores | | "
          f"<= {CPU_TARGET:.0%} |")  # fmt: skip


if __name__ == "__main__":
    main()
