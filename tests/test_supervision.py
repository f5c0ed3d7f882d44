"""``umci swarm`` supervision: children die with their supervisor, a busy router port
stops the swarm before it starts anything else, and the report counts the silence
after the last status.

Real processes throughout: ``umci swarm`` on MERBOTS (eight children, its console
included), killed with SIGKILL as an operator's ``kill -9`` or the OOM killer would;
a supervisor whose child starts a process of its own; a port held by a listening
socket.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import free_port
from tests.helpers import ROOT, wait_for
from umci import config
from umci.console.address import ConsoleAddress
from umci.errors import UmciError
from umci.runtime import swarm as swarm_module
from umci.runtime.children import SwarmOptions
from umci.runtime.swarm import Swarm
from umci.simnet.report import status_intervals

MERBOTS = ROOT / "deploy" / "merbots.yaml"
UMCI = [sys.executable, "-m", "umci"]


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for whoever adopted it does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def children_of(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def cmdline(pid: int) -> str:
    try:
        return (Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")).decode()
    except OSError:
        return ""


@pytest.fixture
def leftovers() -> Iterator[list[int]]:
    """Pids a test expects gone; whatever still runs at the end is killed, pass or fail."""
    pids: list[int] = []
    try:
        yield pids
    finally:
        for pid in pids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(
        not sys.platform.startswith("linux"), reason="reads /proc to find the children"
    ),
]


def test_every_child_of_a_killed_swarm_dies_with_it(tmp_path: Path, leftovers: list[int]) -> None:
    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    console = ConsoleAddress.for_listen("127.0.0.1", port)
    scenario = config.load_scenario(MERBOTS)
    expected = len(
        Swarm(scenario, MERBOTS, endpoint, tmp_path, SwarmOptions(console=console)).children
    )
    supervisor = subprocess.Popen(
        [*UMCI, "swarm", str(MERBOTS), "--duration", "120", "--listen", endpoint,
         "--console", console.listen, "--logs", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    try:

        def umci_children() -> list[int]:
            return [p for p in children_of(supervisor.pid) if "-m umci" in cmdline(p)]

        assert wait_for(lambda: len(umci_children()) == expected, timeout=60)
        children = children_of(supervisor.pid)  # the umci ones, and any helper
        leftovers.extend(children)
        assert all(alive(pid) for pid in children)
    finally:
        supervisor.send_signal(signal.SIGKILL)
        supervisor.wait()
    assert wait_for(lambda: not any(alive(pid) for pid in children), timeout=15), [
        cmdline(pid) for pid in children if alive(pid)
    ]


#: A child that starts a process of its own (as a vehicle driver might start MAVProxy)
#: and writes that process's pid to its log.
SPAWNER = """
import subprocess, sys, time
grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
print(grandchild.pid, flush=True)
time.sleep(120)
"""

#: A supervisor with that one child: argv[1] is its log directory.
SUPERVISOR = f"""
import sys, time
from pathlib import Path
from umci import config
from umci.console.address import ConsoleAddress
from umci.runtime.children import Child
from umci.runtime.swarm import Swarm
logs = Path(sys.argv[1])
swarm = Swarm(config.load_packaged("merbots"), logs / "s.yaml", "tcp/127.0.0.1:1", logs)
child = Child("spawner", [sys.executable, "-c", {SPAWNER!r}], logs / "spawner.log")
swarm.children = [child]
swarm._spawn(child)
print(child.proc.pid, flush=True)
time.sleep(120)
"""


def test_a_process_a_child_started_dies_with_the_supervisor_too(
    tmp_path: Path, leftovers: list[int]
) -> None:
    supervisor = subprocess.Popen(
        [sys.executable, "-c", SUPERVISOR, str(tmp_path)],
        stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert supervisor.stdout is not None
        child = int(supervisor.stdout.readline())
        leftovers.append(child)
        log = tmp_path / "spawner.log"
        assert wait_for(lambda: log.exists() and log.read_text().strip() != "", timeout=30)
        grandchild = int(log.read_text().split()[0])
        leftovers.append(grandchild)
        assert alive(child)
        assert alive(grandchild)
    finally:
        supervisor.send_signal(signal.SIGKILL)
        supervisor.wait()
    assert wait_for(lambda: not alive(child) and not alive(grandchild), timeout=15)


@pytest.fixture
def busy_endpoint() -> Iterator[str]:
    """An endpoint whose port something else listens on (another swarm's router, say)."""
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        yield f"tcp/127.0.0.1:{holder.getsockname()[1]}"


def test_a_swarm_whose_router_port_is_in_use_stops_with_one_line(
    tmp_path: Path, busy_endpoint: str
) -> None:
    supervisor = subprocess.Popen(
        [*UMCI, "swarm", str(MERBOTS), "--duration", "20", "--no-console",
         "--listen", busy_endpoint, "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        out, err = supervisor.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        for pid in [*children_of(supervisor.pid), supervisor.pid]:
            os.kill(pid, signal.SIGKILL)  # a swarm that waits for a router it will never have
        supervisor.communicate()
        raise
    assert supervisor.returncode == 2
    assert out == ""
    assert err.splitlines() == [
        f"umci swarm: error: cannot start the router: {busy_endpoint} is in use (another "
        f"swarm or router listens there); stop it or choose another --listen"
    ]
    # Nothing was started: no child could join the swarm already on that port.
    assert sorted(path.name for path in tmp_path.iterdir()) == []


def test_a_router_that_exits_before_listening_stops_the_start(
    tmp_path: Path, busy_endpoint: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The port check can miss (a race, an endpoint it cannot read): the router's own
    exit is then what stops the swarm, before any other child."""
    monkeypatch.setattr(swarm_module, "check_endpoint_free", lambda endpoint: None)
    swarm = Swarm(config.load_scenario(MERBOTS), MERBOTS, busy_endpoint, tmp_path)
    raised: list[BaseException] = []

    def start() -> None:
        try:
            swarm.start()
        except BaseException as exc:
            raised.append(exc)

    # In a thread: a start that does not notice waits for ever for a router.
    starting = threading.Thread(target=start, daemon=True)
    starting.start()
    starting.join(timeout=60)
    if starting.is_alive():
        for child in swarm.children:
            if child.proc is not None:
                child.proc.kill()
        pytest.fail("the swarm is still starting, on a port its router could not listen on")
    assert len(raised) == 1
    assert isinstance(raised[0], UmciError)
    assert re.search(r"the router exited .* instead of listening on .*in use", str(raised[0]))
    router, *others = swarm.children
    assert router.proc is not None
    assert router.proc.poll() is not None
    assert all(child.proc is None for child in others)
    swarm.stop()


def test_the_longest_silence_includes_the_one_after_the_last_status() -> None:
    figures = status_intervals([10.0, 12.0, 14.0], start=0.0, end=100.0)
    assert figures == {"status_interval_s_mean": 2.0, "status_interval_s_max": 86.0}
    # A ROV never heard was silent the whole run.
    assert status_intervals([], start=5.0, end=65.0) == {
        "status_interval_s_mean": 0.0,
        "status_interval_s_max": 60.0,
    }
    # A status at the very end leaves the gaps between statuses as the longest.
    assert status_intervals([1.0, 9.0, 10.0], start=0.0, end=10.0)["status_interval_s_max"] == 8.0


def test_the_real_time_report_counts_the_silence_until_the_swarm_stopped(tmp_path: Path) -> None:
    swarm = Swarm(config.load_scenario(MERBOTS), MERBOTS, "tcp/127.0.0.1:1", tmp_path)
    swarm.started, swarm.stopped = 1000.0, 1100.0
    for t in (1010.0, 1012.0, 1014.0):  # then 86 s of nothing
        swarm.rovs[1].statuses.add(t)
    rov = swarm.report()["rovs"]["bluerov"]
    assert rov["status_interval_s_mean"] == 2.0
    assert rov["status_interval_s_max"] == 86.0


def test_the_swarm_drops_garbage_on_the_keys_it_reads(zenoh_router: str, tmp_path: Path) -> None:
    """Anyone on the router can put on the status, image and state keys the swarm reads:
    garbage is refused and counted, and the table and report still come out right."""
    import msgpack
    import zenoh

    from tests.conftest import zenoh_config
    from umci import keys
    from umci.runtime import messages

    scenario = config.load_scenario(MERBOTS)
    swarm = Swarm(scenario, MERBOTS, zenoh_router, tmp_path)
    swarm.listen()
    status, image = keys.rov_status("merbots", 1), keys.rov_image("merbots", 1)
    state = keys.gpli_state("merbots", "bluerov", "rf0")
    garbage = [
        (status, b"\xc1 not msgpack"),
        (status, msgpack.packb([1, 2, 3])),
        (status, messages.pack({"x_m": "north", "y_m": 1.0, "z_m": 2.0})),
        (status, b"\x00" * (2 << 20)),
        (image, messages.pack({"complete": True, "debt": 12345})),
        (image, msgpack.packb("complete")),
        (state, b"\xff\xfe"),
        (keys.gpli_state("merbots", "nobody", "rf0"), messages.pack({"state": "up"})),
    ]
    client = zenoh.open(zenoh_config("client", connect=zenoh_router))
    try:
        time.sleep(0.5)  # the swarm's subscribers reach the router
        # Blocking, not Zenoh's default of dropping when the queue is full: the 2 MiB
        # sample fills it, and on a loaded machine the samples after it were lost.
        block = zenoh.CongestionControl.BLOCK
        for key, payload in garbage:
            client.put(key, payload, congestion_control=block)
        good = messages.pack({"x_m": 1.5, "y_m": -2.0, "z_m": 3.0})
        client.put(status, good, congestion_control=block)
        client.put(state, messages.pack({"state": "up"}), congestion_control=block)
        # Each key has its own subscriber, so wait for every outcome, not just the last put's.
        everything = wait_for(
            lambda: (
                swarm.rows()[0]["position"]
                and swarm.rows()[0]["images"]
                and swarm.plugins
                and sum(swarm.refused.counts().values()) == 6
            ),
            timeout=20,
        )
    finally:
        client.close()
        assert swarm._session is not None
        swarm._session.close()
    (row,) = swarm.rows()
    assert everything, (row, swarm.refused.counts())
    # Two statuses decoded as maps (the one with a string position, and the good one);
    # the position is the good one's.
    assert row["statuses"] == 2
    assert row["position"] == (1.5, -2.0, 3.0)
    assert row["images"] == 1  # a whole image whose DEBT field is not bytes counts no bytes
    assert swarm.plugins == {"rf0/bluerov": {"state": "up"}}
    assert swarm.refused.counts() == {
        "status_invalid": 2,
        "status_too_large": 1,
        "image_invalid": 1,
        "state_invalid": 1,
        "state_unknown": 1,
    }
    assert swarm.report()["rovs"]["bluerov"]["images_delivered"] == 1


def test_the_memory_of_a_process_group_is_summed_from_proc() -> None:
    """The report's children_rss_mb sums every process of the children's groups: here
    a group of two processes holding 64 MB between them."""
    from umci.runtime.processes import group_rss_mb

    hold = "import sys, time; block = bytearray(32 << 20); print(1, flush=True); time.sleep(60)"
    leader = subprocess.Popen(
        [sys.executable, "-c", hold], stdout=subprocess.PIPE, preexec_fn=os.setpgrp
    )
    member = subprocess.Popen(
        [sys.executable, "-c", hold],
        stdout=subprocess.PIPE,
        preexec_fn=lambda: os.setpgid(0, leader.pid),
    )
    try:
        for proc in (leader, member):
            assert proc.stdout is not None
            assert proc.stdout.readline() == b"1\n"  # its 32 MB are resident now
        assert 64 < group_rss_mb([leader.pid]) < 64 + 2 * 64  # plus two interpreters
        assert group_rss_mb([member.pid]) == 0  # no group of that number
    finally:
        for proc in (leader, member):
            proc.kill()
            proc.wait()
