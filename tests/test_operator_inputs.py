"""The operator agent against hostile clients and streams, through a real Zenoh router:
every query one reply, no refused command on the link, no image on the loop."""

from __future__ import annotations

import logging
import os
import random
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import msgpack
import numpy as np
import pytest
import zenoh

from tests.conftest import free_port, zenoh_config
from tests.helpers import wait_for
from umci import keys
from umci.agents.image_worker import WORKER_START_S, Image, ImageRenderer
from umci.codecs import debt
from umci.runtime import messages
from umci.runtime.untrusted import Refusals
from umci.stack.frame import Frame, Framing, encode_frame, split_packet
from umci.stack.operator_pdu import decode_operator_pdu
from umci.stack.orders import ImageSettings
from umci.stack.rov_pdu import RovPdu, encode_rov_pdu
from umci.stack.status import RovStatus

ROOT = Path(__file__).resolve().parent.parent
MERBOTS = ROOT / "deploy" / "merbots.yaml"
#: The default profile's trunk on MERBOTS' S100 (docs/protocol.md).
TRUNK = 82
TIMEOUT_S = 10.0
#: How long the first image may take to come out: the worker may still be loading
#: DEBT's kernels (compiling them, if another test left the cache cold) when it comes.
FIRST_IMAGE_S = WORKER_START_S + 30


class Operator:
    """``umci node --name operator`` on a router of the test's own, and a client."""

    def __init__(self, scenario: Path):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = zenoh.open(zenoh_config("router", listen=self.endpoint))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "umci", "node", "--config", str(scenario), "--name",
             "operator", "--connect", self.endpoint],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        self.client = zenoh.open(zenoh_config("client", connect=self.endpoint))
        self.output: str | None = None
        up = keys.rov_cmd("merbots", 1, keys.Command.VELOCITY)
        # It answers once it is up.
        if not wait_for(lambda: bool(self.replies(up, b"", 1.0)), 60, every=0.02):
            raise AssertionError(f"the operator node did not answer: {self.close()}")

    def replies(self, key: str, payload: bytes, timeout: float = TIMEOUT_S) -> list[Any]:
        """Every reply to one query, each as ("ok" | "err", map)."""
        return collect(self.client.get(key, payload=payload, timeout=timeout))

    def close(self) -> str:
        """Stop the node (once; again just gives its output) and say what it printed."""
        if self.output is None:
            self.client.close()
            self.proc.send_signal(signal.SIGTERM)
            self.output, _ = self.proc.communicate(timeout=30)
            self.router.close()
        return self.output


def collect(handler: Any) -> list[tuple[str, dict[str, Any]]]:
    out = []
    for reply in handler:
        if reply.ok is not None:
            out.append(("ok", messages.unpack(reply.ok.payload.to_bytes())))
        else:
            out.append(("err", messages.unpack(reply.err.payload.to_bytes())))
    return out


@pytest.fixture(scope="module")
def operator() -> Iterator[Operator]:
    node = Operator(MERBOTS)
    try:
        yield node
    finally:
        node.close()


def cmd(command: keys.Command, addr: int = 1) -> str:
    return keys.rov_cmd("merbots", addr, command)


def one_error(replies: list[tuple[str, dict[str, Any]]]) -> str:
    assert len(replies) == 1, replies
    ((kind, body),) = replies
    assert kind == "err", body
    return str(body["error"])


def test_the_negative_roi_is_refused_and_nothing_of_it_reaches_the_link(
    operator: Operator,
) -> None:
    """The issue's stopper: accepted, it made the encoder raise in the cycle."""
    sent: list[object] = []
    lock = threading.Lock()

    def heard(sample: zenoh.Sample) -> None:
        frames, _ = split_packet(sample.payload.to_bytes(), Framing.UMCI)
        with lock:
            sent.extend(decode_operator_pdu(f.payload).order for f in frames)

    tx = operator.client.declare_subscriber(keys.gpli_tx("merbots", "operator", "rf0"), heard)
    try:
        bad = msgpack.packb({"size_bytes": 398, "roi": [-5, -5, 10, 10]})
        error = one_error(operator.replies(cmd(keys.Command.IMAGE_SETTINGS), bad))
        assert "roi.x0: -5 is out of range 0..1023" in error
        good = msgpack.packb({"size_bytes": 777, "roi": [0, 0, 10, 10]})
        ((kind, body),) = operator.replies(cmd(keys.Command.IMAGE_SETTINGS), good)
        assert kind == "ok"
        assert body["ticket"] == 1  # the refused one never took a ticket

        def settings() -> list[ImageSettings]:
            with lock:
                return [o for o in sent if isinstance(o, ImageSettings)]

        def later() -> int:  # PDUs the cycle sent after the first image settings
            with lock:
                kinds = [isinstance(o, ImageSettings) for o in sent]
            return len(kinds) - kinds.index(True) - 1 if True in kinds else 0

        assert wait_for(lambda: later() >= 3, 30, every=0.02)  # the cycle sends it and goes on
        assert {o.size_bytes for o in settings()} == {777}
    finally:
        tx.undeclare()


@pytest.mark.parametrize(
    ("command", "payload"),
    [
        (keys.Command.ARM, {"arm": "yes"}),
        (keys.Command.ARM, {"arm": 1}),
        (keys.Command.VELOCITY, {"x": True}),
    ],
)
def test_values_of_the_wrong_type_are_refused(
    operator: Operator, command: keys.Command, payload: dict[str, Any]
) -> None:
    error = one_error(operator.replies(cmd(command), msgpack.packb(payload)))
    assert next(iter(payload)) in error


def test_a_json_nested_100_000_deep_gets_one_error_reply(operator: Operator) -> None:
    key = cmd(keys.Command.VELOCITY)
    deep = b"[" * 100_000 + b"]" * 100_000
    assert "at most" in one_error(operator.replies(key, deep))
    nested = b'{"x": ' + b"[" * 30_000 + b"]" * 30_000 + b"}"  # within the size limit
    assert "nested too deeply" in one_error(operator.replies(key, nested))


@pytest.mark.parametrize(
    "chunk",
    ["\u00b2", "5" * 5000, "\u0661", "\u0663", "+3", "01", "0", "15"],
    ids=["superscript", "5000-digits", "arabic-indic-1", "arabic-indic-3", "+3", "01", "0", "15"],
)
def test_a_key_with_a_bad_address_gets_one_error_reply(operator: Operator, chunk: str) -> None:
    """``int()`` raised inside the Zenoh callback (no reply) or took another script's
    digit, or a leading zero, for ROV 1."""
    key = f"umci/merbots/rov/{chunk}/cmd/velocity"
    error = one_error(operator.replies(key, msgpack.packb({})))
    assert "is not a command key" in error


def test_a_burst_of_queries_gets_one_reply_each(operator: Operator) -> None:
    rng = random.Random(7)
    cases: list[tuple[str, bytes, str]] = []
    for k in range(300):
        choice = k % 6
        if choice == 0:
            cases.append((cmd(keys.Command.VELOCITY), msgpack.packb({"x": rng.random()}), "ok"))
        elif choice == 1:
            cases.append((cmd(keys.Command.ARM), msgpack.packb({"arm": "yes"}), "err"))
        elif choice == 2:
            cases.append(("umci/merbots/rov/\u00b2/cmd/arm", b"", "err"))
        elif choice == 3:
            cases.append((cmd(keys.Command.GOTO), b"[" * 5000 + b"]" * 5000, "err"))
        elif choice == 4:
            cases.append((cmd(keys.Command.MODE), rng.randbytes(rng.randrange(1, 200)), "err"))
        else:
            cases.append((cmd(keys.Command.GOTO, 9), msgpack.packb({}), "err"))
    handlers = [
        operator.client.get(key, payload=payload, timeout=TIMEOUT_S) for key, payload, _ in cases
    ]
    for (key, _, expected), handler in zip(cases, handlers, strict=True):
        replies = collect(handler)
        assert len(replies) == 1, (key, replies)
        assert replies[0][0] == expected, (key, replies)


# --- images off the loop ----------------------------------------------------------------


def slow_prefix(side: int, size: int) -> bytes:
    """The first trunk of a colour image ``side`` pixels square: random coefficients,
    which DEBT must decode over the whole image (most of a second at 2048²)."""
    head = debt.HEADER.pack(
        {"version": 1, "colour": True, "transform": 0, "levels": 9, "width_m1": side - 1,
         "height_m1": side - 1, "top": 20, "roi_shift": 0, "roi_count": 0}
    )  # fmt: skip
    return head + random.Random(1).randbytes(size - len(head))


def rov_frame(x_cm: int, trunk: bytes = b"") -> bytes:
    status = RovStatus(x_m=x_cm / 100)
    pdu = RovPdu(status=status, ft=bool(trunk), itsn=0, isn=0, trunk=trunk)
    return encode_frame(Frame(encode_rov_pdu(pdu), 1, 0))


@pytest.mark.realtime
def test_statuses_keep_coming_while_a_big_image_decodes(tmp_path: Path) -> None:
    """A 2048² camera makes a one-trunk prefix cost most of a second to decode and
    render. Statuses that arrive after the prefix are published before its image:
    the decode does not hold the loop. (On the loop, every one of them came after.)"""
    scenario = tmp_path / "big-camera.yaml"
    scenario.write_text(
        MERBOTS.read_text().replace(
            "camera: {source: sim}", "camera: {source: sim, width: 2048, height: 2048}"
        )
    )
    node = Operator(scenario)
    seen: list[tuple[str, Any]] = []
    lock = threading.Lock()

    def status(sample: zenoh.Sample) -> None:
        with lock:
            seen.append(("status", messages.unpack(sample.payload.to_bytes())["x_m"]))

    def image(sample: zenoh.Sample) -> None:
        with lock:
            seen.append(("image", messages.unpack(sample.payload.to_bytes())))

    subs = [
        node.client.declare_subscriber(keys.rov_status("merbots", 1), status),
        node.client.declare_subscriber(keys.rov_image("merbots", 1), image),
    ]
    rx = keys.gpli_rx("merbots", "operator", "rf0")
    try:
        assert wait_for(lambda: (node.client.put(rx, rov_frame(0)), bool(seen))[1], 30, every=0.02)
        with lock:
            seen.clear()
        node.client.put(rx, rov_frame(0, slow_prefix(2048, TRUNK)))
        x_cm = 0

        def imaged() -> bool:
            nonlocal x_cm
            x_cm += 1
            node.client.put(rx, rov_frame(x_cm))
            with lock:
                return any(kind == "image" for kind, _ in seen)

        if not wait_for(imaged, FIRST_IMAGE_S, every=0.02):
            raise AssertionError(f"no image; the operator node said:\n{node.close()[-3000:]}")
        with lock:
            kinds = [kind for kind, _ in seen]
            before = [x for kind, x in seen[: kinds.index("image")] if kind == "status"]
        assert any(x > 0 for x in before), seen[:5]
    finally:
        for sub in subs:
            sub.undeclare()
        node.close()


HARDENING = ROOT.parent / "shared" / "hardening"


def test_a_forged_image_that_aborted_the_decoder_leaves_the_operator_running() -> None:
    """The 35-byte stream that corrupted DEBT's heap (forged as a one-trunk image on
    the operator's GPLI rx it killed the operator with SIGABRT, or, as here, padded to
    the trunk, rendered a PNG of stray memory) now gives an image without a PNG, and
    the operator goes on publishing statuses."""
    stream = HARDENING / "heap_1x3_colour.debt"
    if not stream.exists():
        pytest.skip(f"the shared hardening inputs are not at {HARDENING}")
    trunk = stream.read_bytes().ljust(TRUNK, b"\0")
    node = Operator(MERBOTS)
    seen: list[tuple[str, Any]] = []
    lock = threading.Lock()

    def sample(kind: str) -> Callable[[zenoh.Sample], None]:
        def record(s: zenoh.Sample) -> None:
            with lock:
                seen.append((kind, messages.unpack(s.payload.to_bytes())))

        return record

    subs = [
        node.client.declare_subscriber(keys.rov_status("merbots", 1), sample("status")),
        node.client.declare_subscriber(keys.rov_image("merbots", 1), sample("image")),
    ]
    rx = keys.gpli_rx("merbots", "operator", "rf0")
    try:
        assert wait_for(lambda: (node.client.put(rx, rov_frame(0)), bool(seen))[1], 30, every=0.02)
        node.client.put(rx, rov_frame(0, trunk))

        def image_then_status() -> bool:
            node.client.put(rx, rov_frame(7))
            with lock:
                kinds = [kind for kind, _ in seen]
                return "image" in kinds and "status" in kinds[kinds.index("image") :]

        if not wait_for(image_then_status, FIRST_IMAGE_S, every=0.02):
            raise AssertionError(f"{seen[-5:]}; the node said:\n{node.close()[-3000:]}")
        with lock:
            images = [body for kind, body in seen if kind == "image"]
        assert images[0]["png"] is None
        assert images[0]["debt"].startswith(stream.read_bytes())
        assert node.proc.poll() is None, "the operator node died"
    finally:
        for sub in subs:
            sub.undeclare()
        out = node.close()
    assert "image_undecodable" in out, out[-2000:]


# --- the renderer -----------------------------------------------------------------------


class Published:
    """What a renderer published, in order."""

    def __init__(self) -> None:
        self.items: list[tuple[Image, bytes | None]] = []
        self._lock = threading.Lock()

    def __call__(self, image: Image, png: bytes | None) -> None:
        with self._lock:
            self.items.append((image, png))

    def count(self) -> int:
        with self._lock:
            return len(self.items)


def texture(width: int, height: int) -> np.ndarray:
    return np.add.outer(np.arange(height), 3 * np.arange(width)).astype(np.uint8)


def test_the_renderer_draws_a_png_and_refuses_what_the_cameras_cannot_send() -> None:
    published = Published()
    r = ImageRenderer(published, (320, 240), Refusals(logging.getLogger("t")), budget_s=30)
    try:
        _draws_and_refuses(r, published)
    finally:
        r.close()


def _draws_and_refuses(r: ImageRenderer, published: Published) -> None:
    r.submit(Image(1, 0, debt.encode(texture(320, 240), 600), True))
    assert wait_for(lambda: published.count() == 1, 120, every=0.02)
    r.submit(Image(1, 1, slow_prefix(2048, TRUNK), False))  # beyond 320x240
    assert wait_for(lambda: published.count() == 2, 60, every=0.02)
    (_, png), (_, none) = published.items
    assert png is not None
    assert cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED).shape == (240, 320)
    assert none is None
    assert r.refused["image_undecodable"] == 1


def test_an_image_over_its_budget_is_published_without_png_and_the_next_renders() -> None:
    published = Published()
    r = ImageRenderer(published, (2048, 2048), Refusals(logging.getLogger("t")), budget_s=0.05)
    try:
        r.submit(Image(1, 0, slow_prefix(2048, TRUNK), False))
        assert wait_for(lambda: published.count() == 1, 120, every=0.02)
        assert published.items[0][1] is None
        assert r.refused["image_worker"] == 1  # killed, and started again for the next
        r.budget_s = 30
        r.submit(Image(1, 0, debt.encode(texture(64, 48), 300), True))
        assert wait_for(lambda: published.count() == 2, 120, every=0.02)
        assert published.items[1][1] is not None
    finally:
        r.close()


def test_while_the_worker_is_busy_the_newest_prefix_wins_and_whole_images_all_come() -> None:
    published = Published()
    r = ImageRenderer(published, (2048, 2048), Refusals(logging.getLogger("t")), budget_s=60)
    try:
        whole = debt.encode(texture(320, 240), 1500)
        r.submit(Image(1, 0, whole, True))
        assert wait_for(lambda: published.count() == 1, 120, every=0.02)  # the worker is up
        r.submit(Image(4, 0, slow_prefix(2048, TRUNK), False))
        assert wait_for(lambda: not r._prefix, 10, every=0.02)  # taken: the worker is busy with it
        prefixes = [whole[:n] for n in (100, 200, 300)]
        for k, prefix in enumerate(prefixes):
            r.submit(Image(2, 1, prefix, False))
            r.submit(Image(3, k, whole, True))
        assert wait_for(lambda: published.count() == 6, 120, every=0.02)
        order = [(i.addr, i.sequence, i.data, png is not None) for i, png in published.items]
        # The two superseded whole images went out at once, without a PNG; then the
        # slow prefix; then the last whole image before the last prefix.
        assert [(a, s) for a, s, _, _ in order[1:]] == [(3, 0), (3, 1), (4, 0), (3, 2), (2, 1)]
        assert [png for *_, png in order[1:]] == [False, False, True, True, True]
        assert order[-1][2] == prefixes[-1]  # the older prefixes were never drawn
        assert r.refused["image_behind"] == 2
    finally:
        r.close()
