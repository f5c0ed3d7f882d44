"""The operator's image rendering, in a worker process of its own.

An image's bytes come from the link before any CRC is checked (a growing prefix),
and DEBT's work grows with the image's size, so the operator never decodes on the
loop that answers polls: :class:`ImageRenderer` hands each image to a worker process
(:func:`serve_images`) and publishes its PNG when it comes back. The work is bounded
in size (the largest camera of the scenario: the decoder refuses a larger header),
in time (:data:`IMAGE_BUDGET_S`: past it the worker is killed and another started)
and in backlog (one prefix and one whole image per ROV). A process rather than a
thread, because DEBT's kernels hold the GIL, and because a stream that corrupted
the worker's memory would kill the worker, not the operator.
"""

from __future__ import annotations

import os
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO

from umci import config
from umci.runtime.untrusted import Refusals

#: The longest one image may keep the worker: a 320x240 image decodes and renders in
#: tens of milliseconds, so an image that takes seconds is hostile (or the machine is
#: swapping); the worker is killed and started again, and the image has no PNG.
IMAGE_BUDGET_S = 5.0
#: How long a new worker may take to load DEBT's kernels (numba compiles them when
#: its cache is cold, which can take tens of seconds).
WORKER_START_S = 120.0
#: The largest DEBT stream sent to the worker: an image object is at most 64 trunks
#: of at most 255 bytes.
MAX_IMAGE_BYTES = 64 * 255


def largest_camera(scenario: config.Scenario) -> tuple[int, int]:
    """The largest image (width, height) any ROV of ``scenario`` can send: the decoder
    refuses a header beyond it, whatever the stream asks for."""
    cameras = [rov.camera or config.Camera() for rov in scenario.rovs]
    return max(c.width for c in cameras), max(c.height for c in cameras)


@dataclass(frozen=True)
class Image:
    """An image (or the contiguous prefix of one) that a session reported."""

    addr: int
    sequence: int
    data: bytes
    complete: bool


Publish = Callable[[Image, "bytes | None"], None]
"""``publish(image, png)``: put an image and its rendering (None: none) for clients."""


class ImageRenderer:
    """Decodes DEBT images and renders them as PNG in a worker process.

    The loop only queues (:meth:`submit`); a thread of this class feeds the worker one
    image at a time and publishes each result. A process rather than a thread: DEBT's
    kernels hold the GIL, and a stream that corrupts the worker's memory kills the
    worker, not the operator. What waits is bounded: per ROV the newest prefix (an
    older one is superseded unseen) and one whole image; whole images go first, and a
    whole image that finds another still waiting publishes that one at once without a
    PNG (``image_behind``). Every whole image is published, rendered or not.
    """

    def __init__(
        self,
        publish: Publish,
        max_size: tuple[int, int],
        refused: Refusals,
        *,
        budget_s: float = IMAGE_BUDGET_S,
    ):
        self.publish = publish
        self.max_size = max_size
        self.refused = refused
        self.budget_s = budget_s
        # Per ROV, what waits and when it arrived (a count: the longest waiting goes first).
        self._whole: dict[int, tuple[int, Image]] = {}
        self._prefix: dict[int, tuple[int, Image]] = {}
        self._arrivals = 0
        self._wake = threading.Condition()
        self._closing = False
        self._worker: _Worker | None = None
        self._thread = threading.Thread(target=self._serve, name="images", daemon=True)
        self._thread.start()

    def submit(self, image: Image) -> None:
        """Queue ``image`` for rendering; returns at once (called on the loop)."""
        with self._wake:
            self._arrivals += 1
            waiting = (self._arrivals, image)
            if image.complete:
                self._prefix.pop(image.addr, None)  # the whole image supersedes it
                _, behind = self._whole.pop(image.addr, (0, None))
                self._whole[image.addr] = waiting
            else:
                behind = None  # an older prefix is superseded unseen
                self._prefix[image.addr] = waiting
            self._wake.notify()
        if behind is not None:
            self.refused.refuse("image_behind", f"ROV {behind.addr}: an image waited for "
                                "the next, published without a PNG")  # fmt: skip
            self._publish(behind, None)

    def close(self) -> None:
        """Stop the thread and the worker (what still waits is not published)."""
        with self._wake:
            self._closing = True
            self._wake.notify()
            worker = self._worker
        if worker is not None:
            worker.stop()  # an image in progress ends at once: its thread reads EOF
        self._thread.join(timeout=5)
        if worker is not None:
            worker.kill()

    def _next(self) -> Image | None:
        """The longest-waiting whole image, else the longest-waiting prefix; None once
        closing."""
        with self._wake:
            while not self._closing and not (self._whole or self._prefix):
                self._wake.wait()
            if self._closing:
                return None
            waiting = self._whole or self._prefix
            addr = min(waiting, key=lambda a: waiting[a][0])
            return waiting.pop(addr)[1]

    def _serve(self) -> None:
        try:
            self._start_worker()  # loading DEBT takes a while: before the first image comes
        except Exception as exc:  # no worker now: the first image tries again
            self.refused.refuse("image_failed", f"{type(exc).__name__}: {exc}", error=exc)
        while (image := self._next()) is not None:
            png = self._render(image)
            if not self._closing:
                self._publish(image, png)

    def _start_worker(self) -> _Worker | None:
        """The worker, started if it is not running; None once closing."""
        with self._wake:  # close() kills the worker it sees here, so none outlives it
            if self._closing:
                return None
            if self._worker is None or not self._worker.alive:
                self._worker = _Worker(self.max_size)
            return self._worker

    def _lost(self, worker: _Worker | None) -> None:
        if worker is None:
            return
        worker.kill()
        with self._wake:
            if self._worker is worker:
                self._worker = None

    def _render(self, image: Image) -> bytes | None:
        """The PNG of ``image``, or None (refused by kind) if there is none."""
        if len(image.data) > MAX_IMAGE_BYTES:
            self.refused.refuse("image_too_large", f"ROV {image.addr}: {len(image.data)} bytes")
            return None
        worker = None
        try:
            worker = self._start_worker()
            if worker is None:
                return None
            ok, body = worker.render(image.data, self.budget_s)
        except _WorkerLostError as exc:
            if not self._closing:
                self.refused.refuse("image_worker", f"ROV {image.addr}: {exc}; starting another")
            self._lost(worker)
            return None
        except Exception as exc:  # the pipe, the process table: log it, keep serving
            self.refused.refuse("image_failed", f"{type(exc).__name__}: {exc}", error=exc)
            self._lost(worker)
            return None
        if not ok:
            why = body.decode(errors="replace")
            self.refused.refuse("image_undecodable", f"ROV {image.addr}: {why}")
            return None
        return body

    def _publish(self, image: Image, png: bytes | None) -> None:
        try:
            self.publish(image, png)
        except Exception as exc:  # the session is closing
            self.refused.refuse("image_publish", f"{type(exc).__name__}: {exc}")


class _WorkerLostError(Exception):
    """The worker died, or overran its budget and was killed."""


# The worker's protocol on its stdin and stdout: a request is a 4-byte big-endian
# length and a DEBT stream; a reply is a status byte (0: a PNG follows, 1: why not),
# a 4-byte length and the bytes. The worker says it is ready with one byte.
_REQUEST = struct.Struct(">I")
_REPLY = struct.Struct(">BI")
_READY = b"R"


class _Worker:
    """One worker process (:func:`serve_images`) and its pipes."""

    def __init__(self, max_size: tuple[int, int]):
        width, height = max_size
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from umci.agents.image_worker import serve_images; "
             "serve_images()", str(width), str(height)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        )  # fmt: skip
        assert self.proc.stdin is not None
        assert self.proc.stdout is not None
        self._to: IO[bytes] = self.proc.stdin
        self._from = self.proc.stdout.fileno()
        self._ready = False

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def render(self, data: bytes, budget_s: float) -> tuple[bool, bytes]:
        """(True, PNG) or (False, why); _WorkerLostError if it dies or overruns
        ``budget_s``."""
        if not self._ready:
            started = time.monotonic() + WORKER_START_S
            if self._read(len(_READY), started, f"{WORKER_START_S:g} s to start") != _READY:
                raise _WorkerLostError("the worker did not start")
            self._ready = True
        try:
            self._to.write(_REQUEST.pack(len(data)) + data)
            self._to.flush()
        except OSError as exc:
            raise _WorkerLostError(f"the worker is gone ({exc})") from None
        deadline = time.monotonic() + budget_s
        status, size = _REPLY.unpack(self._read(_REPLY.size, deadline, f"{budget_s:g} s"))
        return status == 0, self._read(size, deadline, f"{budget_s:g} s")

    def _read(self, size: int, deadline: float, limit: str) -> bytes:
        """``size`` bytes from the worker before ``deadline`` (``limit`` says it)."""
        poller = select.poll()
        poller.register(self._from, select.POLLIN)
        got = bytearray()
        while len(got) < size:
            left = deadline - time.monotonic()
            if left <= 0 or not poller.poll(left * 1000):
                raise _WorkerLostError(f"no answer within its {limit}")
            chunk = os.read(self._from, size - len(got))
            if not chunk:
                raise _WorkerLostError(f"the worker exited ({self.proc.poll()})")
            got += chunk
        return bytes(got)

    def stop(self) -> None:
        """Kill the process; callable from any thread (its pipes stay open)."""
        if self.alive:
            self.proc.kill()

    def kill(self) -> None:
        """Kill the process and close its pipes (by the thread that reads them)."""
        self.stop()
        self.proc.wait()
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()


def serve_images() -> None:
    """The worker process: decode each DEBT stream read on stdin and answer its PNG
    (or why not) on stdout, until stdin closes (the operator stopped or died).

    argv holds the largest image size accepted (width, height). Its own imports:
    the operator process never loads DEBT's kernels.
    """
    import cv2

    from umci.codecs import debt

    max_size = (int(sys.argv[1]), int(sys.argv[2]))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the operator stops it, not Ctrl-C
    requests = sys.stdin.buffer
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # stray prints go to the log
    debt.warm_up()
    replies.write(_READY)
    replies.flush()
    while len(head := requests.read(_REQUEST.size)) == _REQUEST.size:
        (size,) = _REQUEST.unpack(head)
        data = requests.read(size)
        try:
            ok, png = cv2.imencode(".png", debt.decode(data, max_size=max_size))
            status, body = (0, bytes(png)) if ok else (1, b"the PNG encoder refused it")
        except Exception as exc:  # DecodeError, or a bug a stream found: say which
            status, body = 1, f"{type(exc).__name__}: {exc}"[:500].encode()
        try:
            replies.write(_REPLY.pack(status, len(body)) + body)
            replies.flush()
        except BrokenPipeError:
            return
