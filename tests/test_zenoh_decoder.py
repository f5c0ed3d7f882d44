"""The ``umci`` decoder plugin, run inside the real ``zenoh`` CLI against a real router."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from importlib.metadata import entry_points
from pathlib import Path

import msgpack
import zenoh

from tests.helpers import MOVE_PDU_JSON
from umci import keys
from umci.stack.frame import Frame, encode_frame
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.orders import Move, NavMode
from umci.zenoh_decoder import decode

MOVE = OperatorPdu(order=Move(10, -20, 0, 5, arm=True, mode=NavMode.STABILIZE), oid=1)
FRAME = encode_frame(Frame(encode_operator_pdu(MOVE), src=0, dst=3))
EXPECTED = {
    "framing": "umci",
    "src": 0,
    "dst": 3,
    "length": 7,
    "crc_ok": True,
    "direction": "op2rov",
    "pdu": MOVE_PDU_JSON,
}


def test_entry_point_is_registered() -> None:
    (ep,) = [e for e in entry_points(group="zenoh_cli.codecs.decoders") if e.name == "umci"]
    assert ep.load() is decode


def test_decoder_function_frames_and_msgpack() -> None:
    tx = keys.gpli_tx("twinbot", "operator", "ac0")
    assert json.loads(decode(tx, FRAME)) == EXPECTED
    status = msgpack.packb({"x_m": 1.5, "image": b"\x01\x02"})
    assert json.loads(decode(keys.rov_status("twinbot", 3), status)) == {
        "x_m": 1.5,
        "image": "0102",
    }
    # Garbage on a frame key and on a structured key is shown, not raised.
    assert "error" in json.loads(decode(tx, b"\x00\x01"))
    assert "error" in json.loads(decode(keys.rov_status("twinbot", 3), b"\xc1"))


class LineReader:
    """Collects a subprocess's stdout lines on a thread, so the test can time out."""

    def __init__(self, proc: subprocess.Popen[str]):
        self.lines: queue.Queue[str] = queue.Queue()
        assert proc.stdout is not None
        stream = proc.stdout
        threading.Thread(target=lambda: [self.lines.put(x) for x in stream], daemon=True).start()

    def get(self, timeout: float) -> str | None:
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return None


def test_zenoh_cli_subscribe_prints_decoded_frames(
    zenoh_router: str, zenoh_client: zenoh.Session
) -> None:
    cli = Path(sys.executable).with_name("zenoh")
    proc = subprocess.Popen(
        [
            str(cli),
            "--mode",
            "client",
            "--connect",
            zenoh_router,
            "--cfg",
            "scouting/multicast/enabled:false",
            "subscribe",
            "-k",
            "umci/**",
            "--decoder",
            "umci",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        reader = LineReader(proc)
        tx = keys.gpli_tx("twinbot", "operator", "ac0")
        line = None
        deadline = time.monotonic() + 30
        # The subscriber is ready some time after the process starts: publish until seen.
        while line is None and time.monotonic() < deadline and proc.poll() is None:
            zenoh_client.put(tx, FRAME)
            line = reader.get(timeout=0.5)
        assert line is not None, f"no output; stderr: {proc.stderr.read() if proc.poll() else ''}"
        assert json.loads(line) == EXPECTED

        status = keys.rov_status("twinbot", 3)
        zenoh_client.put(status, msgpack.packb({"armed": True, "x_m": -2.5}))
        for _ in range(20):  # skip repeats of the frame still in flight
            line = reader.get(timeout=5)
            assert line is not None
            if json.loads(line) != EXPECTED:
                break
        assert json.loads(line) == {"armed": True, "x_m": -2.5}
    finally:
        proc.terminate()
        proc.wait(timeout=10)
