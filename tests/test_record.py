"""``umci record`` as a real process on a real router: nothing lost, kill -9 readable,
rotation, and a real swarm's samples and commands in the file.

The files are read back with the ``mcap`` package's own readers (its seeking reader
needs the summary a clean stop writes; a killed recorder's file is read as a stream).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
import zenoh
from mcap.exceptions import McapError
from mcap.reader import make_reader

from tests.conftest import free_port
from tests.helpers import ROOT, wait_for, wait_for_images
from umci import keys
from umci.record.mcap_file import ATTACHMENT_SUFFIX, read
from umci.runtime import messages
from umci.runtime.zsession import open_session

pytestmark = pytest.mark.realtime

UMCI = [sys.executable, "-m", "umci"]
SWARM = "rec"


def start_recorder(endpoint: str, out: Path, *extra: str) -> subprocess.Popen[str]:
    """``umci record`` on ``endpoint``, once it listens."""
    proc = subprocess.Popen(
        [*UMCI, "record", "--connect", endpoint, "-o", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("umci record:"), line + (proc.stderr.read() if proc.stderr else "")
    return proc


def stop(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return out


def put_samples(session: zenoh.Session, count: int) -> dict[str, list[bytes]]:
    """``count`` samples over four keys of the kinds a swarm publishes, each awaited
    (CongestionControl.BLOCK), so none is dropped on the way; what was put, by key."""
    status, tx = keys.rov_status(SWARM, 1), keys.gpli_tx(SWARM, "operator", "rf0")
    pose, events = keys.nav_pose(SWARM, "bluerov"), keys.rov_events(SWARM, 1)
    put: dict[str, list[bytes]] = defaultdict(list)
    block = zenoh.CongestionControl.BLOCK
    for i in range(count):
        key = (status, tx, pose, events)[i % 4]
        if key == tx:
            payload = bytes([0x55, i % 256]) + os.urandom(40)
            session.put(key, payload, attachment=b"operator", congestion_control=block)
        else:
            payload = messages.pack({"i": i, "pad": "x" * 80})
            session.put(key, payload, encoding=zenoh.Encoding(messages.MSGPACK),
                        congestion_control=block)  # fmt: skip
        put[key].append(payload)
    return put


def test_every_sample_put_is_in_the_file_in_order(zenoh_router: str, tmp_path: Path) -> None:
    out = tmp_path / "mission.mcap"
    recorder = start_recorder(zenoh_router, out, "--swarm", SWARM)
    session = open_session(connect=[zenoh_router])
    try:
        token = session.liveliness().declare_token(keys.alive(SWARM, "bluerov"))
        put = put_samples(session, 4000)
        token.undeclare()
        time.sleep(1.0)  # the last samples reach the recorder
    finally:
        session.close()
    assert "4002 samples written (0 dropped)" in stop(recorder)  # and the token's two
    got: dict[str, list[bytes]] = defaultdict(list)
    encodings: dict[str, str] = {}
    with out.open("rb") as f:
        reader = make_reader(f)  # the summary is there: a clean stop
        for _, channel, message in reader.iter_messages(log_time_order=False):
            got[channel.topic].append(message.data)
            encodings[channel.topic] = channel.message_encoding
    for key, payloads in put.items():
        assert got[key] == payloads, key
    tx = keys.gpli_tx(SWARM, "operator", "rf0")
    assert got[tx + ATTACHMENT_SUFFIX] == [b"operator"] * len(put[tx])
    assert encodings[tx] == "application/octet-stream"
    assert encodings[keys.rov_status(SWARM, 1)] == "msgpack"
    alive = keys.alive(SWARM, "bluerov")
    assert got[alive] == [b"put", b"delete"]  # the token came and went


def test_a_recorder_killed_with_sigkill_leaves_what_it_had_a_second_before(
    zenoh_router: str, tmp_path: Path
) -> None:
    out = tmp_path / "killed.mcap"
    recorder = start_recorder(zenoh_router, out, "--swarm", SWARM)
    session = open_session(connect=[zenoh_router])
    try:
        put = put_samples(session, 1000)
        time.sleep(2.0)  # more than the second a chunk may stay open
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        session.close()
    # No summary: the seeking reader cannot use the file; read() streams it.
    with out.open("rb") as f, pytest.raises(McapError):
        list(make_reader(f).iter_messages())
    got: dict[str, list[bytes]] = defaultdict(list)
    for message in read(out):
        got[message.topic].append(message.data)
    for key, payloads in put.items():
        assert got[key] == payloads, key


def test_split_size_rotates_into_files_that_each_read_whole(
    zenoh_router: str, tmp_path: Path
) -> None:
    out = tmp_path / "long.mcap"
    recorder = start_recorder(zenoh_router, out, "--swarm", SWARM, "--split-size", "0.1")
    session = open_session(connect=[zenoh_router])
    try:
        put = put_samples(session, 6000)  # about 0.7 MB before compression
        time.sleep(1.0)
    finally:
        session.close()
    stop(recorder)
    files = sorted(tmp_path.glob("long-*.mcap"))
    assert len(files) >= 2, files
    got: dict[str, list[bytes]] = defaultdict(list)
    for path in files:
        with path.open("rb") as f:
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
                got[channel.topic].append(message.data)
    for key, payloads in put.items():
        assert got[key] == payloads, key


def test_a_swarms_samples_and_commands_are_recorded(tmp_path: Path) -> None:
    """``umci swarm --record`` on MERBOTS in real time: every status a client saw is in
    the file, and a command (a query, which no subscriber sees) is there with its reply."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out, logs = tmp_path / "merbots.mcap", tmp_path / "logs"
    swarm = subprocess.Popen(
        [*UMCI, "swarm", str(ROOT / "deploy" / "merbots.yaml"), "--no-console",
         "--record", str(out), "--listen", endpoint, "--duration", "120", "--logs", str(logs)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    seen: list[tuple[float, bytes]] = []
    lock = threading.Lock()
    status = keys.rov_status("merbots", 1)
    try:
        session = open_session(connect=[endpoint])  # waits for the swarm's router

        def on_status(sample: zenoh.Sample) -> None:
            with lock:
                seen.append((time.monotonic(), sample.payload.to_bytes()))

        session.declare_subscriber(status, on_status)
        recorder_log = logs / "recorder.log"

        def listening_said() -> bool:
            return recorder_log.exists() and "umci record:" in recorder_log.read_text()

        assert wait_for(listening_said, timeout=30)
        listening = time.monotonic() + 0.5  # its subscription reaches the router
        assert wait_for_images(endpoint, "merbots", {1}, timeout=60)
        out_of_range = messages.pack({"x_m": 999.0, "y_m": 0.0, "z_m": 1.0})
        goto = keys.rov_cmd("merbots", 1, keys.Command.GOTO)
        bad = list(session.get(goto, payload=out_of_range, timeout=10))
        assert len(bad) == 1
        time.sleep(1.0)  # the reply's record reaches the recorder
        session.close()
        swarm.send_signal(signal.SIGINT)  # the recorder finishes its file with the rest
        assert swarm.wait(timeout=60) == 0
    finally:
        if swarm.poll() is None:
            swarm.kill()
    recorded: dict[str, list[Any]] = defaultdict(list)
    with out.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            recorded[channel.topic].append(message.data)
    # Every status the test's own subscriber saw once the recorder listened is in the
    # file, in the same order.
    with lock:
        expected = [payload for t, payload in seen if t > listening]
    assert len(expected) >= 5
    in_file = recorded[status]
    first = in_file.index(expected[0])  # the file goes on after the test stopped looking
    assert in_file[first : first + len(expected)] == expected
    assert recorded[keys.rov_image("merbots", 1)]
    (command,) = [messages.unpack(d) for d in recorded[keys.rov_commands("merbots", 1)]]
    assert command["command"] == "goto"
    assert command["reply"]["ok"] is False
    assert "x_m" in command["reply"]["error"]
    assert messages.unpack(command["payload"]) == {"x_m": 999.0, "y_m": 0.0, "z_m": 1.0}


def _record_paced(endpoint: str, out: Path) -> list[tuple[str, bytes]]:
    """A record of 20 samples put 0.1 s apart (2 s), a frame with an attachment among
    them, and a liveliness token; what was put, in order."""
    recorder = start_recorder(endpoint, out, "--swarm", SWARM)
    session = open_session(connect=[endpoint])
    put = []
    try:
        token = session.liveliness().declare_token(keys.alive(SWARM, "operator"))
        for i in range(20):
            key = keys.rov_status(SWARM, 1) if i % 2 else keys.gpli_tx(SWARM, "operator", "rf0")
            payload = messages.pack({"i": i})
            session.put(key, payload, attachment=b"op" if i % 2 == 0 else None)
            put.append((key, payload))
            time.sleep(0.1)
        token.undeclare()
        time.sleep(1.0)
    finally:
        session.close()
    stop(recorder)
    return put


def test_a_replay_publishes_the_record_at_its_pace_under_another_name(
    zenoh_router: str, tmp_path: Path
) -> None:
    out = tmp_path / "paced.mcap"
    put = _record_paced(zenoh_router, out)
    session = open_session(connect=[zenoh_router])
    heard: list[tuple[float, str, bytes, bytes | None]] = []
    tokens: list[str] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        with lock:
            heard.append((time.monotonic(), str(sample.key_expr), sample.payload.to_bytes(),
                          attachment))  # fmt: skip

    try:
        session.declare_subscriber("umci/other/**", on_sample)
        session.liveliness().declare_subscriber(
            "umci/other/**", lambda s: tokens.append(f"{s.kind}")
        )
        result = subprocess.run(
            [*UMCI, "replay", str(out), "--rate", "2", "--swarm", "other",
             "--connect", zenoh_router],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        time.sleep(0.5)
    finally:
        session.close()
    assert result.returncode == 0, result.stderr
    assert "20 samples published" in result.stdout
    with lock:
        got = [(key, payload) for _, key, payload, _ in heard]
        span = heard[-1][0] - heard[0][0]
        attachments = [a for _, key, _, a in heard if key.endswith("/gpli/rf0/tx")]
    assert got == [(key.replace(f"umci/{SWARM}/", "umci/other/"), p) for key, p in put]
    assert attachments == [b"op"] * 10
    # 1.9 s recorded between the first and the last, at twice the pace.
    assert 0.7 < span < 1.5, span
    assert len(tokens) == 2  # the operator's token came and went, renamed


def test_a_replay_refuses_to_publish_into_a_live_swarm(zenoh_router: str, tmp_path: Path) -> None:
    out = tmp_path / "paced.mcap"
    _record_paced(zenoh_router, out)
    session = open_session(connect=[zenoh_router])
    try:
        token = session.liveliness().declare_token(keys.alive(SWARM, "operator"))
        time.sleep(0.3)
        refused = subprocess.run(
            [*UMCI, "replay", str(out), "--rate", "0", "--connect", zenoh_router],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        elsewhere = subprocess.run(
            [*UMCI, "replay", str(out), "--rate", "0", "--swarm", "other",
             "--connect", zenoh_router],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        token.undeclare()
    finally:
        session.close()
    assert refused.returncode == 2
    assert f"swarm {SWARM} is live" in refused.stderr
    assert elsewhere.returncode == 0, elsewhere.stderr


def _protobuf_class(schema: Any) -> Any:
    """The message class an MCAP protobuf schema (a FileDescriptorSet) describes."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = list(descriptor_pb2.FileDescriptorSet.FromString(schema.data).file)
    pool = descriptor_pool.DescriptorPool()
    while files:  # dependencies first, whatever order the set lists them in
        for proto in list(files):
            if all(pool_has(pool, dep) for dep in proto.dependency):
                pool.Add(proto)
                files.remove(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def pool_has(pool: Any, name: str) -> bool:
    try:
        pool.FindFileByName(name)
    except KeyError:
        return False
    return True


def test_the_foxglove_channels_validate_against_their_schemas(
    zenoh_router: str, tmp_path: Path
) -> None:
    import cv2
    import numpy as np

    out = tmp_path / "foxglove.mcap"
    recorder = start_recorder(zenoh_router, out, "--swarm", SWARM)
    ok, png = cv2.imencode(".png", np.full((24, 32), 128, np.uint8))
    assert ok
    msgpack_ = zenoh.Encoding(messages.MSGPACK)
    image = {"sequence": 3, "complete": True, "debt": b"x", "png": bytes(png)}
    true_pose = {"north_m": 2.0, "east_m": -1.0, "down_m": 3.0, "yaw_deg": 90.0}
    status = {"x_m": 2.1, "y_m": -0.9, "z_m": 2.9, "heading_deg": 90, "armed": True}
    samples = [
        (keys.rov_image(SWARM, 1), image),
        (keys.nav_pose(SWARM, "bluerov"), true_pose),
        (keys.rov_status(SWARM, 1), status),
        (keys.rov_orders(SWARM, 1), {"ticket": 4, "order": {"type": "goto"}, "state": "failed",
                                     "reason": "timed out", "t": 1.0}),
        (keys.rov_events(SWARM, 1), {"event": "link_lost", "silent_s": 9.5, "t": 2.0}),
    ]  # fmt: skip
    session = open_session(connect=[zenoh_router])
    try:
        for key, value in samples:
            session.put(key, messages.pack(value), encoding=msgpack_,
                        congestion_control=zenoh.CongestionControl.BLOCK)  # fmt: skip
        time.sleep(1.0)
    finally:
        session.close()
    stop(recorder)
    decoded: dict[str, list[Any]] = defaultdict(list)
    with out.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if not channel.topic.startswith("foxglove/"):
                continue
            if channel.message_encoding == "json":
                assert schema is None
                decoded[channel.topic].append(json.loads(message.data))
            else:
                assert channel.message_encoding == "protobuf"
                assert schema is not None
                assert schema.name.startswith("foxglove.")
                decoded[channel.topic].append(_protobuf_class(schema).FromString(message.data))
    (shown,) = decoded["foxglove/rov/1/image"]
    assert (shown.format, shown.data, shown.frame_id) == ("png", bytes(png), "rov1")
    (pose,) = decoded["foxglove/bluerov/pose"]
    assert pose.frame_id == "ned"
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (2.0, -1.0, 3.0)
    assert pose.pose.orientation.z == pytest.approx(2**-0.5)  # 90 degrees about down
    (said,) = decoded["foxglove/rov/1/pose"]
    assert said.pose.position.x == pytest.approx(2.1)
    assert {t.child_frame_id for t in decoded["foxglove/tf"]} == {"bluerov", "rov1"}
    assert decoded["foxglove/rov/1/status"][0]["armed"] is True
    assert decoded["foxglove/rov/1/orders"][0]["state"] == "failed"
    logs = {entry.message.split()[0]: entry for entry in decoded["foxglove/log"]}
    assert "timed out" in logs["order"].message
    assert "link_lost" in logs
    assert logs["link_lost"].name == "rov1"
