"""A relay chain across three "hosts": network namespaces joined by veth pairs.

The operator, a relay ROV and an end ROV each run in a namespace of their own with
their own Zenoh router; the routers join over TCP across the veth links (operator's
router → relay's → end's), as on a vessel where each computer has its router. The
channel service runs beside the relay. The end ROV's status must reach a client on
the operator's host. Skipped where namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

CHAIN = """
swarm: chain
nodes:
  - {name: operator, address: 0, role: operator, pose: {north_m: 0, east_m: 0, down_m: 0}}
  - {name: relay, address: 1, role: rov, relay: true, pose: {north_m: 3, east_m: 0, down_m: 1}}
  - {name: endrov, address: 2, role: rov, pose: {north_m: 6, east_m: 0, down_m: 1}}
links:
  - {name: rf1, modem: s100, master: operator, nodes: [operator, relay]}
  - {name: rf2, modem: s100, master: relay, nodes: [relay, endrov]}
"""

#: The three hosts; the relay has a veth link to each of the others.
HOSTS = ("op", "relay", "end")
PORT = 7447

pytestmark = pytest.mark.realtime


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


def _can_make_namespaces() -> str | None:
    if shutil.which("ip") is None:
        return "no 'ip' command"
    if os.geteuid() != 0:
        return "making network namespaces needs root"
    probe = f"umci-probe-{uuid.uuid4().hex[:6]}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"ip netns not permitted here: {exc.stderr.decode().strip()}"
    _ip("netns", "del", probe)
    return None


@pytest.fixture
def namespaces() -> Iterator[dict[str, str]]:
    reason = _can_make_namespaces()
    if reason is not None:
        pytest.skip(reason)
    tag = uuid.uuid4().hex[:5]
    ns = {host: f"umci-{host}-{tag}" for host in HOSTS}
    for name in ns.values():
        _ip("netns", "add", name)
    try:
        # op <-> relay on 10.77.1.0/24, relay <-> end on 10.77.2.0/24
        for k, (a, b) in enumerate((("op", "relay"), ("relay", "end")), start=1):
            va, vb = f"u{k}a{tag}", f"u{k}b{tag}"
            _ip("link", "add", va, "type", "veth", "peer", "name", vb)
            _ip("link", "set", va, "netns", ns[a])
            _ip("link", "set", vb, "netns", ns[b])
            _ip("-n", ns[a], "addr", "add", f"10.77.{k}.1/24", "dev", va)
            _ip("-n", ns[b], "addr", "add", f"10.77.{k}.2/24", "dev", vb)
            _ip("-n", ns[a], "link", "set", va, "up")
            _ip("-n", ns[b], "link", "set", vb, "up")
        for name in ns.values():
            _ip("-n", name, "link", "set", "lo", "up")
        yield ns
    finally:
        for name in ns.values():
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_a_relay_chain_across_three_hosts(namespaces: dict[str, str], tmp_path: Path) -> None:
    scenario = tmp_path / "chain.yaml"
    scenario.write_text(CHAIN)
    umci = [sys.executable, "-m", "umci"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs: list[subprocess.Popen[bytes]] = []

    def run(host: str, *args: str) -> None:
        log = (tmp_path / f"{host}-{len(procs)}.log").open("wb")
        command = ["ip", "netns", "exec", namespaces[host], *umci, *args]
        procs.append(subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env))

    local = f"tcp/127.0.0.1:{PORT}"
    common = ["--config", str(scenario), "--connect", local]
    # One router per host; each joins the next one down the chain over the veth links.
    run("end", "router", "--listen", f"tcp/0.0.0.0:{PORT}")
    run("relay", "router", "--listen", f"tcp/0.0.0.0:{PORT}", "--connect", f"tcp/10.77.2.2:{PORT}")
    run("op", "router", "--listen", f"tcp/0.0.0.0:{PORT}", "--connect", f"tcp/10.77.1.2:{PORT}")
    run("relay", "simnet", *common)
    for host, node, links in (("op", "operator", ["rf1"]), ("relay", "relay", ["rf1", "rf2"]),
                              ("end", "endrov", ["rf2"])):  # fmt: skip
        for link in links:
            run(host, "link", "sim", *common, "--node", node, "--link", link)
        run(host, "node", *common, "--name", node)
    client = f"""
import sys, time
from umci import keys
from umci.runtime import messages
from umci.runtime.zsession import open_session
session = open_session(connect=["{local}"])
seen = []
session.declare_subscriber(keys.rov_status("chain", 2), lambda s: seen.append(s))
deadline = time.monotonic() + 90
while len(seen) < 3 and time.monotonic() < deadline:
    time.sleep(0.2)
print(len(seen))
if seen:
    print(messages.unpack(seen[-1].payload.to_bytes())["x_m"])
session.close()
"""
    try:
        out = subprocess.run(
            ["ip", "netns", "exec", namespaces["op"], sys.executable, "-c", client],
            capture_output=True, text=True, timeout=150, env=env, cwd=ROOT,
        )  # fmt: skip
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
    lines = out.stdout.split()
    logs = "\n".join(f"--- {p.name}\n{p.read_text()[-800:]}" for p in tmp_path.glob("*.log"))
    assert lines, f"{out.stdout}{out.stderr}\n{logs}"
    assert int(lines[0]) >= 3, f"{out.stdout}{out.stderr}\n{logs}"
    assert float(lines[1]) == pytest.approx(6.0, abs=1.0)  # the end ROV, where it is
