"""The real-time runtime's processes against each other: ``umci router``, ``umci simnet``
and ``umci link sim`` as real processes on a loopback Zenoh network."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from tests.conftest import free_port
from tests.helpers import pids_with, wait_for, wait_for_images
from umci import config, keys
from umci.runtime import messages
from umci.runtime.children import FIRST_BACKOFF_S, Child
from umci.runtime.swarm import HEALTHY_S, Swarm
from umci.runtime.zsession import open_session
from umci.stack.frame import Frame, encode_frame
from umci.stack.recovery import Position

ROOT = Path(__file__).resolve().parent.parent
MERBOTS = ROOT / "deploy" / "merbots.yaml"
UMCI = [sys.executable, "-m", "umci"]

pytestmark = pytest.mark.realtime


class Processes:
    """Child processes started by a test, all stopped at its end."""

    def __init__(self, endpoint: str):
        self.endpoint = endpoint
        self.children: dict[str, subprocess.Popen[str]] = {}

    def start(self, name: str, *args: str) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            [*UMCI, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.children[name] = proc
        return proc

    def stop(self, name: str, sig: int = signal.SIGTERM) -> str:
        proc = self.children.pop(name)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
        return out

    def stop_all(self) -> None:
        for name in list(self.children):
            self.stop(name, signal.SIGKILL)


@pytest.fixture
def procs() -> Iterator[Processes]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    processes = Processes(endpoint)
    processes.start("router", "router", "--listen", endpoint)
    try:
        yield processes
    finally:
        processes.stop_all()


def start_water(procs: Processes) -> None:
    """The channel service and both ends of MERBOTS' S100 link."""
    procs.start("simnet", "simnet", "--config", str(MERBOTS), "--connect", procs.endpoint)
    for node in ("operator", "bluerov"):
        procs.start(
            node, "link", "sim", "--config", str(MERBOTS), "--node", node, "--link", "rf0",
            "--connect", procs.endpoint,
        )  # fmt: skip


class Listener:
    """A client session recording what arrives on a few keys."""

    def __init__(self, endpoint: str, *watch: str):
        self.session = open_session(connect=[endpoint])
        self.got: dict[str, list[tuple[float, bytes]]] = {key: [] for key in watch}
        self._lock = threading.Lock()
        self._subs = [self.session.declare_subscriber(key, self._on(key)) for key in watch]

    def _on(self, key: str) -> Callable[[zenoh.Sample], None]:
        def record(sample: zenoh.Sample) -> None:
            with self._lock:
                self.got[key].append((time.monotonic(), sample.payload.to_bytes()))

        return record

    def last_state(self, key: str) -> dict[str, Any] | None:
        with self._lock:
            items = list(self.got[key])
        return messages.unpack(items[-1][1]) if items else None

    def close(self) -> None:
        self.session.close()


STATE = keys.gpli_state("merbots", "operator", "rf0")
TX = keys.gpli_tx("merbots", "operator", "rf0")
RX = keys.gpli_rx("merbots", "bluerov", "rf0")
EVENTS = keys.simnet_events("merbots")
FRAME = encode_frame(Frame(b"hello, rov", 0, 1))


def test_a_frame_crosses_the_simulated_s100_with_its_modem_delay(procs: Processes) -> None:
    start_water(procs)
    watch = Listener(procs.endpoint, STATE, RX, EVENTS)
    try:
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up")
        sent = []
        for _ in range(8):
            sent.append(time.monotonic())
            watch.session.put(TX, FRAME)
            time.sleep(0.4)  # one frame on the air at a time: no queueing in the modem
        assert wait_for(lambda: len(watch.got[RX]) == 8, timeout=5)
        assert all(data == FRAME for _, data in watch.got[RX])
        delays = [t - s for (t, _), s in zip(watch.got[RX], sent, strict=True)]
        # 85.28 ms of modem latency and 17 + 2 bytes at 1.9 kbit/s, jitter at most 4 x 11.3 ms.
        nominal = 0.08528 + (len(FRAME) + 2) * 8 / 1900
        assert all(nominal - 0.046 < d < nominal + 0.046 + 0.05 for d in delays), delays
        events = [messages.unpack(data)["event"] for _, data in watch.got[EVENTS]]
        assert events.count("tx") == 8
        assert events.count("rx") >= 8
    finally:
        watch.close()


def test_out_of_range_the_frame_is_lost_with_its_cause(procs: Processes) -> None:
    start_water(procs)
    watch = Listener(procs.endpoint, STATE, RX, EVENTS)
    try:
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up")
        far = messages.encode_pose(Position(40.0, 0.0, 1.0))  # the S100 reaches 5 m
        watch.session.put(keys.nav_pose("merbots", "bluerov"), far)
        time.sleep(0.5)
        watch.session.put(TX, FRAME)
        lost = lambda: [  # noqa: E731
            e for _, d in watch.got[EVENTS] if (e := messages.unpack(d))["event"] == "lost"
        ]
        assert wait_for(lambda: bool(lost()), timeout=5)
        assert lost()[0]["cause"] == "range"
        assert watch.got[RX] == []
    finally:
        watch.close()


def test_the_plugin_waits_for_the_channel_service_and_resumes(procs: Processes) -> None:
    start_water(procs)
    watch = Listener(procs.endpoint, STATE, RX)
    try:
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up")
        out = procs.stop("simnet", signal.SIGKILL)
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") != "up"), out
        watch.session.put(TX, FRAME)  # no water: dropped and counted, not queued
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("tx_dropped") == 1)
        procs.start("simnet", "simnet", "--config", str(MERBOTS), "--connect", procs.endpoint)
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up")
        watch.session.put(TX, FRAME)
        assert wait_for(lambda: len(watch.got[RX]) == 1, timeout=5)
        assert (watch.last_state(STATE) or {}).get("service_up") == 2
    finally:
        watch.close()


def test_processes_stop_cleanly_on_sigterm(procs: Processes) -> None:
    start_water(procs)
    watch = Listener(procs.endpoint, STATE)
    try:
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up")
    finally:
        watch.close()
    for name in ("operator", "bluerov", "simnet", "router"):
        proc = procs.children[name]
        out = procs.stop(name)
        assert proc.returncode == 0, (name, out)
    assert "listening on" in out


def test_a_node_that_is_not_on_the_link_is_refused() -> None:
    result = subprocess.run(
        [*UMCI, "link", "sim", "--config", str(MERBOTS), "--node", "operator", "--link", "ac9"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "no link 'ac9'" in result.stderr


def query(session: zenoh.Session, key: str, payload: dict[str, Any]) -> dict[str, Any]:
    """One command query and its one reply (ok or error), as a map."""
    replies = list(session.get(key, payload=messages.pack(payload), timeout=20))
    assert len(replies) == 1, replies
    reply = replies[0]
    data = reply.ok.payload if reply.ok is not None else reply.err.payload
    return messages.unpack(data.to_bytes())


def test_an_operator_and_a_rov_node_talk_over_the_simulated_link(procs: Processes) -> None:
    """Client -> operator -> link -> ROV agent -> MAVLink -> umci vehicle-sim, and back."""
    start_water(procs)
    procs.start("vehicle", "vehicle-sim", "--config", str(MERBOTS), "--name", "bluerov",
                "--connect", procs.endpoint)  # fmt: skip
    for node in ("operator", "bluerov"):
        procs.start(
            f"node-{node}", "node", "--config", str(MERBOTS), "--name", node,
            "--connect", procs.endpoint,
        )  # fmt: skip
    status_key, image_key = keys.rov_status("merbots", 1), keys.rov_image("merbots", 1)
    orders_key, events_key = keys.rov_orders("merbots", 1), keys.rov_events("merbots", 1)
    watch = Listener(procs.endpoint, status_key, image_key, orders_key, events_key)
    try:
        # Statuses and images of the ROV reach the operator's client keys.
        assert wait_for(lambda: len(watch.got[status_key]) >= 3, timeout=60)
        status = watch.last_state(status_key)
        assert status is not None
        # The simulated BlueROV starts disarmed in MANUAL, as ArduSub does.
        assert status["mode"] == "manual"
        assert status["armed"] is False
        # What a client judges the status's age by: the plan's figures for this ROV.
        assert 0 < status["interval_typical_s"] < status["interval_bound_s"]
        assert wait_for(lambda: len(watch.got[image_key]) >= 1, timeout=30)
        image = watch.last_state(image_key)
        assert image is not None
        assert image["debt"]
        cmd = keys.rov_cmd("merbots", 1, keys.Command.GOTO)
        bad = query(watch.session, cmd, {"x_m": 999.0, "y_m": 0.0, "z_m": 1.0})
        assert "x_m" in bad["error"]
        assert "out of range -327.68..327.67" in bad["error"]
        unknown = query(watch.session, keys.rov_cmd("merbots", 7, keys.Command.GOTO), {})
        assert "no ROV with address 7" in unknown["error"]
        for command, payload in ((keys.Command.MODE, {"mode": "depth_hold"}),
                                 (keys.Command.ARM, {"arm": True})):  # fmt: skip
            assert query(watch.session, keys.rov_cmd("merbots", 1, command), payload)["ok"]

        def armed() -> bool:
            last = watch.last_state(status_key) or {}
            return bool(last.get("armed")) and last.get("mode") == "depth_hold"

        assert wait_for(armed, timeout=30)  # the heartbeat says so, and the status carries it
        ok = query(watch.session, cmd, {"x_m": 3.0, "y_m": 0.0, "z_m": 1.0, "heading_deg": 0})
        assert ok["ok"] is True
        ticket = ok["ticket"]

        def done() -> bool:
            last = (watch.last_state(status_key) or {}).get("last_order") or {}
            return last.get("ticket") == ticket and last.get("state") == "done"

        assert wait_for(done, timeout=60)
        assert (watch.last_state(status_key) or {})["x_m"] == pytest.approx(3.0, abs=0.5)
        # The GoTo's life on the orders key, with its fields.
        updates = [messages.unpack(raw) for _, raw in watch.got[orders_key]]
        goto = [u for u in updates if u["ticket"] == ticket]
        assert goto[0]["state"] == "queued"
        assert {"sent", "accepted", "done"} <= {u["state"] for u in goto}
        assert goto[-1]["state"] == "done"
        assert goto[0]["order"] == {"type": "goto", "x_m": 3.0, "y_m": 0.0, "z_m": 1.0,
                                    "heading_deg": 0}  # fmt: skip
        # The ROV's node dies: the link is said lost once its bound has passed without
        # a status, and restored by the first status of the node started again.
        procs.stop("node-bluerov", signal.SIGKILL)

        def events(kind: str) -> list[dict[str, Any]]:
            got = [messages.unpack(raw) for _, raw in watch.got[events_key]]
            return [e for e in got if e["event"] == kind]

        assert wait_for(lambda: events("link_lost"), timeout=30)
        (lost,) = events("link_lost")
        assert lost["silent_s"] > lost["bound_s"] == status["interval_bound_s"]
        procs.start("node-bluerov", "node", "--config", str(MERBOTS), "--name", "bluerov",
                    "--connect", procs.endpoint)  # fmt: skip
        assert wait_for(lambda: events("link_restored"), timeout=60)
        assert events("link_restored")[0]["silent_s"] > lost["silent_s"]
    finally:
        watch.close()


def test_heartbeat_loss_makes_the_rov_backtrack_through_mavlink(procs: Processes) -> None:
    """The operator dies while the ROV drives away: the ROV's recovery flies it back to
    where the operator was last heard, through the autopilot and umci vehicle-sim."""
    start_water(procs)
    procs.start("vehicle", "vehicle-sim", "--config", str(MERBOTS), "--name", "bluerov",
                "--connect", procs.endpoint)  # fmt: skip
    for node in ("operator", "bluerov"):
        procs.start(f"node-{node}", "node", "--config", str(MERBOTS), "--name", node,
                    "--connect", procs.endpoint)  # fmt: skip
    status_key, pose_key = keys.rov_status("merbots", 1), keys.nav_pose("merbots", "bluerov")
    watch = Listener(procs.endpoint, status_key, pose_key)

    def north() -> float:
        pose = watch.last_state(pose_key)
        return float(pose["north_m"]) if pose else math.nan

    try:
        assert wait_for(lambda: len(watch.got[status_key]) >= 2, timeout=60)
        for command, payload in ((keys.Command.MODE, {"mode": "depth_hold"}),
                                 (keys.Command.ARM, {"arm": True})):  # fmt: skip
            assert query(watch.session, keys.rov_cmd("merbots", 1, command), payload)["ok"]
        assert wait_for(lambda: bool((watch.last_state(status_key) or {}).get("armed")), 30)
        start = north()
        drive = keys.rov_cmd("merbots", 1, keys.Command.VELOCITY)
        assert query(watch.session, drive, {"x": 0.5})["ok"]
        assert wait_for(lambda: north() > start + 1.0, timeout=20)
        procs.stop("node-operator", signal.SIGKILL)  # no PDU, no heartbeat any more
        left = north()
        # It keeps the last sticks until the heartbeat times out, then retraces the
        # breadcrumbs back to the oldest, laid where it started.
        assert wait_for(lambda: north() > left + 0.5, timeout=20)
        farthest = north()
        assert wait_for(lambda: north() < start + 0.5, timeout=60)
        assert farthest > start + 1.5
    finally:
        watch.close()


def test_umci_swarm_runs_supervises_and_leaves_nothing_behind(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [*UMCI, "swarm", str(MERBOTS), "--duration", "40", "--json", "--no-console",
         "--listen", endpoint,
         "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    status_key = keys.rov_status("merbots", 1)
    watch = Listener(endpoint, status_key)
    try:
        assert wait_for(lambda: len(watch.got[status_key]) >= 3, timeout=30)
        (node,) = pids_with("umci", "node", "--name", "bluerov", endpoint)
        os.kill(node, signal.SIGKILL)
        time.sleep(1.0)  # statuses already on their way do not count
        seen = len(watch.got[status_key])
        # How soon it comes back is bench/swarm_faults.py's figure, not a test's.
        assert wait_for(lambda: len(watch.got[status_key]) > seen, timeout=30)
        # Stopped by Ctrl-C once an image came, as a user would.
        assert wait_for_images(endpoint, "merbots", {1}, timeout=40)
        swarm.send_signal(signal.SIGINT)
    finally:
        watch.close()
    out, err = swarm.communicate(timeout=90)
    assert swarm.returncode == 0, err
    report = json.loads(out)
    rov = report["rovs"]["bluerov"]
    assert rov["images_delivered"] > 0
    assert rov["status_interval_s_mean"] > 0
    assert report["restarts"] == {"node bluerov": 1}
    assert pids_with(endpoint) == []  # every child is gone
    assert (tmp_path / "node-bluerov.log").read_text()


def test_a_child_that_had_run_a_while_restarts_at_once_a_crash_loop_backs_off(
    tmp_path: Path,
) -> None:
    """A relay node killed after a minute of work is started again in the same pass of
    the supervisor (its children wait for it); one dying again at once waits 0.2 s."""
    swarm = Swarm(config.load_default(), tmp_path / "s.yaml", "tcp/127.0.0.1:1", tmp_path)
    child = Child("node relay", [sys.executable, "-c", "raise SystemExit(3)"],
                  tmp_path / "child.log")  # fmt: skip
    swarm.children = [child]
    swarm._spawn(child)
    assert child.proc is not None
    child.proc.wait()
    child.started -= HEALTHY_S + 1  # as if it had run for a minute
    notes = swarm.supervise()
    assert notes == ["node relay exited (3); restarting in 0 s", "node relay restarted"]
    assert child.proc is not None
    child.proc.wait()
    notes = swarm.supervise()
    assert notes == [f"node relay exited (3); restarting in {FIRST_BACKOFF_S:g} s"]
    assert child.proc is None
    time.sleep(FIRST_BACKOFF_S)
    assert swarm.supervise() == ["node relay restarted"]
    assert child.restarts == 2
    child.proc.wait()


def test_the_s100_plugin_runs_unchanged_against_emulated_modems(
    procs: Processes, tmp_path: Path
) -> None:
    """The HIL swap: the real serial plugin on a pty whose far side is a simulated S100."""
    procs.start("simnet", "simnet", "--config", str(MERBOTS), "--connect", procs.endpoint)
    ptys = {node: tmp_path / f"s100-{node}" for node in ("operator", "bluerov")}
    for node, pty in ptys.items():
        procs.start(f"emu-{node}", "modem-emu", "s100", "--config", str(MERBOTS), "--node", node,
                    "--link", "rf0", "--pty", str(pty), "--connect", procs.endpoint)  # fmt: skip
        procs.start(f"s100-{node}", "link", "s100", "--config", str(MERBOTS), "--node", node,
                    "--link", "rf0", "--port", str(pty), "--connect", procs.endpoint)  # fmt: skip
    watch = Listener(procs.endpoint, STATE, RX)
    try:
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up", timeout=30)
        # The emulator's notifications are filtered out, not taken for data.
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("last_notification", "")
                        .startswith("S100 "))  # fmt: skip
        frames = [FRAME, encode_frame(Frame(b"with \r\n inside and 0x55 \x55", 0, 1))]
        for frame in frames:
            watch.session.put(TX, frame)
            time.sleep(0.5)
        assert wait_for(lambda: len(watch.got[RX]) == 2, timeout=10)
        assert [data for _, data in watch.got[RX]] == frames
        # A packet of several frames (a poll for a whole subtree) is handed up whole:
        # a slave answers each sample, so split it would answer twice.
        packet = FRAME + encode_frame(Frame(b"for the ROV below", 0, 2))
        watch.session.put(TX, packet)
        assert wait_for(lambda: len(watch.got[RX]) == 3, timeout=10)
        time.sleep(0.5)
        assert [data for _, data in watch.got[RX][2:]] == [packet]
        # Pull the modem's cable: the plugin says so, and resumes when it is back.
        procs.stop("emu-operator", signal.SIGKILL)
        assert wait_for(lambda: "lost" in (watch.last_state(STATE) or {}).get("state", ""))
        procs.start("emu-operator", "modem-emu", "s100", "--config", str(MERBOTS), "--node",
                    "operator", "--link", "rf0", "--pty", str(ptys["operator"]),
                    "--connect", procs.endpoint)  # fmt: skip
        assert wait_for(lambda: (watch.last_state(STATE) or {}).get("state") == "up", timeout=30)
        time.sleep(1.0)
        watch.session.put(TX, FRAME)
        assert wait_for(lambda: len(watch.got[RX]) == 4, timeout=10)
        assert watch.got[RX][-1][1] == FRAME
    finally:
        watch.close()


TWINBOT = ROOT / "deploy" / "twinbot.yaml"


def test_the_s2cr_plugin_runs_unchanged_against_emulated_modems(
    procs: Processes, tmp_path: Path
) -> None:
    """TWINBOT's acoustic link through two real S2CR plugins and emulated modems."""
    procs.start("simnet", "simnet", "--config", str(TWINBOT), "--connect", procs.endpoint)
    for node in ("operator", "relay"):
        pty = str(tmp_path / f"s2cr-{node}")
        procs.start(f"emu-{node}", "modem-emu", "s2cr", "--config", str(TWINBOT), "--node", node,
                    "--link", "ac0", "--pty", pty, "--connect", procs.endpoint)  # fmt: skip
        procs.start(f"s2cr-{node}", "link", "s2cr", "--config", str(TWINBOT), "--node", node,
                    "--link", "ac0", "--port", pty, "--connect", procs.endpoint)  # fmt: skip
    state = keys.gpli_state("twinbot", "operator", "ac0")
    tx = keys.gpli_tx("twinbot", "operator", "ac0")
    rx = keys.gpli_rx("twinbot", "relay", "ac0")
    watch = Listener(procs.endpoint, state, rx)
    try:
        assert wait_for(lambda: (watch.last_state(state) or {}).get("state") == "up", timeout=30)
        small = encode_frame(Frame(b"poll \r\n", 0, 1))  # an instant message
        large = encode_frame(Frame(bytes(range(90)), 0, 1))  # burst data
        for frame in (small, large):
            watch.session.put(tx, frame)
            time.sleep(2.0)  # one at a time on the acoustic channel
        assert wait_for(lambda: len(watch.got[rx]) == 2, timeout=20)
        assert [data for _, data in watch.got[rx]] == [small, large]
        # The instant message was acknowledged over the water.
        assert wait_for(lambda: (watch.last_state(state) or {}).get("deliveredim") == 1)
        assert (watch.last_state(state) or {}).get("tx_frames") == 2
    finally:
        watch.close()


def test_umci_swarm_with_emulated_modems_drives_the_real_serial_plugins(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [*UMCI, "swarm", str(MERBOTS), "--modems", "emulated", "--duration", "60", "--json",
         "--no-console", "--listen", endpoint, "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        # An image crossed the emulated modems: stopped by Ctrl-C, as a user would.
        assert wait_for_images(endpoint, "merbots", {1}, timeout=50)
        swarm.send_signal(signal.SIGINT)
        out, err = swarm.communicate(timeout=60)
    finally:
        if swarm.poll() is None:
            swarm.kill()
    assert swarm.returncode == 0, err
    report = json.loads(out)
    assert report["rovs"]["bluerov"]["status_interval_s_mean"] > 0
    assert {p["device"] for p in report["plugins"].values()} == {"s100"}
    assert all(p["state"] == "up" for p in report["plugins"].values())
    assert (tmp_path / "modem-rf0-bluerov.log").exists()


def test_the_main_job_runs_the_embedded_five_rov_swarm(tmp_path: Path) -> None:
    """The README's main command, on free ports: every ROV's status and images arrive,
    and its console shows the five ROVs in a real browser (the README's screenshot:
    ``UMCI_SCREENSHOT=docs/console-twinbot.png`` writes it there). Stopped by Ctrl-C
    once every ROV's image came, as a user would."""
    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    swarm = subprocess.Popen(
        [*UMCI, "swarm", "--duration", "150", "--json", "--listen", endpoint,
         "--console", f"127.0.0.1:{port}", "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    names = {"relay", "iv1", "iv2", "inspector", "scout"}
    addresses = {node.address for node in config.load_default().rovs}
    try:
        _screenshot_console(f"http://127.0.0.1:{port}/", names, tmp_path / "console.png")
        assert wait_for_images(endpoint, "twinbot", addresses, timeout=120)
        swarm.send_signal(signal.SIGINT)
        out, err = swarm.communicate(timeout=60)
    finally:
        if swarm.poll() is None:
            swarm.kill()
            swarm.communicate()
    assert swarm.returncode == 0, err
    assert "operator console: http://127.0.0.1:" in err
    report = json.loads(out)
    assert report["scenario"] == "twinbot"
    assert set(report["rovs"]) == names
    for name, rov in report["rovs"].items():
        assert rov["status_interval_s_mean"] > 0, name
        assert rov["images_delivered"] >= 1, name
        # Each ROV flew a umci vehicle-sim, which heard its agent's GCS heartbeats.
        assert "GCS heartbeat" in (tmp_path / f"vehicle-{name}.log").read_text(), name
    # Its CPU share is reported, and measured against its target by bench/realtime.py.
    assert 0 < report["cpu_fraction"] < 1


def _screenshot_console(url: str, names: set[str], path: Path) -> None:
    """The swarm's console in Chromium: a marker and a card for every ROV once each is
    heard, the selected one's image; a screenshot of it all."""
    from tests.browser import chromium, console_fleet, open_console

    def every_rov_heard() -> bool:
        rovs = console_fleet(url).get("rovs", {})
        return bool(rovs) and all((rov["status"] or {}).get("ready") for rov in rovs.values())

    # A hang guard, not a speed figure (bench/fleet_realtime.py times it): the deep
    # ROVs are first heard 10-20 s in on an idle machine, later beside other work.
    assert wait_for(every_rov_heard, timeout=120, every=0.5)
    with chromium() as browser:
        page = open_console(browser, url)
        for name in names:
            assert page.locator(f"#map [data-rov='{name}']").count() == 1, name
            assert page.locator(f".card[data-rov='{name}']").count() == 1, name
        page.locator(".card[data-rov='iv1']").click()
        page.wait_for_selector("#image[data-complete='1']", timeout=60_000)
        page.screenshot(path=str(path))
        assert page.errors == []
    wanted = os.environ.get("UMCI_SCREENSHOT")
    if wanted:
        shutil.copyfile(path, ROOT / wanted)
