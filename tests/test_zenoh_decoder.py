"""The ``umci`` decoder plugin, run inside the real ``zenoh`` CLI against a real router."""

from __future__ import annotations

import json
import queue
import struct
import subprocess
import sys
import threading
import time
from importlib.metadata import entry_points
from pathlib import Path

import msgpack
import pytest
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


#: 40 nested arrays as shown: cut after 33 levels.
DEEP_JSON: object = {"error": "nested deeper than 32"}
for _ in range(33):
    DEEP_JSON = [DEEP_JSON]
TIMESTAMP_JSON = {
    "timestamp": {"seconds": 1, "nanoseconds": 2, "utc": "1970-01-01T00:00:01.000000002Z"}
}


@pytest.mark.parametrize(
    ("payload", "shown"),
    [
        (msgpack.packb(msgpack.Timestamp(1, 2)), TIMESTAMP_JSON),
        # a 96-bit timestamp beyond any date
        (
            b"\xc7\x0c\xff" + struct.pack(">Iq", 5, 2**62),
            {"timestamp": {"seconds": 2**62, "nanoseconds": 5, "utc": None}},
        ),
        (msgpack.packb(msgpack.ExtType(5, b"ab")), {"ext": 5, "hex": "6162"}),
        (msgpack.packb([float("nan"), float("-inf")]), ["nan", "-inf"]),
        (b"\x81\x92\x01\x02\x03", {"[1,2]": 3}),  # an array as a map key
        (b"\xa2\xff\x41", "\ufffdA"),  # a string that is not UTF-8
        (b"\x91" * 40 + b"\x01", DEEP_JSON),
    ],
    ids=["timestamp", "timestamp-96", "ext", "nan", "array-key", "not-utf8", "deep"],
)
def test_any_msgpack_is_one_line_of_strict_json(payload: bytes, shown: object) -> None:
    """Timestamps and other extensions raised TypeError, NaN printed non-JSON, an array
    as a map key was "not msgpack", and deep nesting raised RecursionError."""
    line = decode(keys.rov_status("twinbot", 3), payload)
    assert json.loads(line, parse_constant=lambda name: pytest.fail(f"{name} in {line}")) == shown
    deep = decode(keys.rov_status("twinbot", 3), b"\x91" * 1000 + b"\x01")
    assert "nested deeper than 32" in deep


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


@pytest.mark.realtime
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

        # A msgpack Timestamp made the decoder raise inside the CLI; now it is a line.
        zenoh_client.put(status, msgpack.packb({"t": msgpack.Timestamp(1, 2)}))
        line = reader.get(timeout=10)
        assert line is not None
        assert json.loads(line) == {"t": TIMESTAMP_JSON}
    finally:
        proc.terminate()
        proc.wait(timeout=10)
