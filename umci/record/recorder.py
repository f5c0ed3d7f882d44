"""``umci record``'s Zenoh side: subscribe to a swarm's keys and liveliness, enqueue,
and write on a thread of its own.

A Zenoh callback runs on Zenoh's threads and holds up the delivery of what follows,
so it only stamps the sample (wall clock, ns) and enqueues it; the writer thread
drains the queue into :class:`~umci.record.mcap_file.RecordWriter`. The queue is
bounded (:data:`MAX_QUEUED`): a disk that cannot keep up loses samples, counted as
``dropped``, rather than the recorder's memory growing without end.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass

import zenoh

from umci.record.mcap_file import RecordWriter, Sample

log = logging.getLogger(__name__)

#: Samples waiting for the writer before new ones are dropped (counted).
MAX_QUEUED = 200_000
#: How long the writer waits for a sample before it looks at the clock.
IDLE_S = 0.2


@dataclass
class Counts:
    """What the recorder did, for its last word and its progress line."""

    received: int = 0
    dropped: int = 0


class Recorder:
    """Everything on ``key_expr`` (and its liveliness tokens) into ``writer``."""

    def __init__(self, session: zenoh.Session, key_expr: str, writer: RecordWriter):
        self.writer = writer
        self.counts = Counts()
        self._lock = threading.Lock()
        self._queue: queue.Queue[Sample | None] = queue.Queue(MAX_QUEUED)
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()
        self._subscriber = session.declare_subscriber(key_expr, self._on_sample)
        self._liveliness = session.liveliness().declare_subscriber(
            key_expr, self._on_token, history=True
        )

    def _enqueue(self, sample: Sample) -> None:
        try:
            self._queue.put_nowait(sample)
        except queue.Full:
            with self._lock:
                self.counts.dropped += 1
        else:
            with self._lock:  # Zenoh calls back from several threads
                self.counts.received += 1

    def _on_sample(self, sample: zenoh.Sample) -> None:
        attachment = sample.attachment
        self._enqueue(
            Sample(
                str(sample.key_expr),
                sample.payload.to_bytes(),
                str(sample.encoding),
                "put" if sample.kind == zenoh.SampleKind.PUT else "delete",
                None if attachment is None else attachment.to_bytes(),
                time.time_ns(),
            )
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        state = b"put" if sample.kind == zenoh.SampleKind.PUT else b"delete"
        self._enqueue(Sample(str(sample.key_expr), state, "text/plain", "liveliness", None,
                             time.time_ns()))  # fmt: skip

    def _drain(self) -> None:
        """The writer thread, until :meth:`close` enqueues None."""
        while True:
            sample: Sample | bool | None
            try:
                sample = self._queue.get(timeout=IDLE_S)
            except queue.Empty:
                sample = False  # nothing came: only the clock's work
            if sample is None:
                return
            try:
                if isinstance(sample, Sample):
                    self.writer.write(sample)
                self.writer.tick()
            except OSError as exc:  # a full disk: the sample is lost, the others are tried
                with self._lock:
                    self.counts.dropped += 1
                log.error("could not write to %s: %s", self.writer.files[-1], exc)

    def close(self) -> None:
        """Stop listening, write what is queued, and finish the file."""
        self._subscriber.undeclare()
        self._liveliness.undeclare()
        self._queue.put(None)
        self._thread.join()
        self.writer.close()
