"""Generic Link Layer queues: what waits for a link, bounded per flow.

A relay's link carries the traffic of several ROVs at once. Each flow (a destination
going down, a source going up) gets its own FIFO of a few frames, so one talkative
ROV cannot crowd out the others, and frames leave round-robin between flows, one or
as many as fit in a transmission (:meth:`FlowQueues.pop_fitting`). When a
flow's FIFO is full the oldest frame is dropped and counted: a stale teleoperation
order or status is worth less than the fresh one behind it.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Container, Iterator
from itertools import chain

#: Frames one flow may have waiting for a link.
DEFAULT_PER_FLOW = 8


class FlowQueues:
    """The frames waiting for one link, one bounded FIFO per flow."""

    def __init__(self, per_flow: int = DEFAULT_PER_FLOW, *, first_frames_alone: int | None = None):
        if per_flow < 1:
            raise ValueError(f"per_flow must be at least 1, not {per_flow}")
        self.per_flow = per_flow
        #: A relay's own flow (its address): a transmission that carries never-served
        #: flows' first frames carries only those and one of this flow's (see
        #: :meth:`pop_fitting`). None: no such rule.
        self.first_frames_alone = first_frames_alone
        #: Frames dropped because their flow's FIFO was full (the oldest go first).
        self.dropped = 0
        #: Frames replaced by a newer one of the same flow (see supersede).
        self.superseded = 0
        # Flows in round-robin order, the one served longest ago first. A flow never
        # served goes before them all (in the order the flows came): a relay hears a
        # ROV's first frame, its first status, while the ROVs heard before fill its
        # replies, and behind them that status could miss a slow parent's poll or two,
        # seconds each on an acoustic trunk.
        self._unserved: OrderedDict[int, deque[bytes]] = OrderedDict()
        self._flows: OrderedDict[int, deque[bytes]] = OrderedDict()

    def __len__(self) -> int:
        return sum(len(q) for _, q in self._in_turn())

    def _in_turn(self) -> Iterator[tuple[int, deque[bytes]]]:
        """Every flow and its FIFO, the next to serve first."""
        return chain(self._unserved.items(), self._flows.items())

    def _queue_of(self, flow: int) -> deque[bytes]:
        queue = self._flows.get(flow)
        if queue is None:
            queue = self._unserved.setdefault(flow, deque())
        return queue

    def _served(self, flow: int) -> None:
        """``flow`` was served: the others go first."""
        queue = self._unserved.pop(flow, None)
        if queue is not None:
            self._flows[flow] = queue
        else:
            self._flows.move_to_end(flow)

    def push(self, flow: int, frame: bytes) -> bool:
        """Queue a frame; False when that dropped the flow's oldest frame."""
        queue = self._queue_of(flow)
        queue.append(frame)
        if len(queue) > self.per_flow:
            queue.popleft()
            self.dropped += 1
            return False
        return True

    def supersede(self, flow: int, frame: bytes) -> int:
        """Queue ``frame`` in place of what its flow still holds (frames it makes stale);
        how many it replaced."""
        queue = self._queue_of(flow)
        replaced = len(queue)
        queue.clear()
        queue.append(frame)
        self.superseded += replaced
        return replaced

    def has(self, flows: Container[int] | None = None) -> bool:
        """Whether a frame of one of ``flows`` (None: any) is waiting (a loop, not
        ``any()`` over a generator: every poll asks it of every slave)."""
        for turn in (self._unserved, self._flows):
            for flow, queue in turn.items():
                if queue and (flows is None or flow in flows):
                    return True
        return False

    def _fresh_turn(self, own: int | None) -> Iterator[tuple[int, deque[bytes]]]:
        """The never-served flows, then the relay's own (``own``, None once taken)."""
        yield from self._unserved.items()
        if own is not None and own in self._flows:
            yield own, self._flows[own]

    def _has_unserved(self, flows: Container[int] | None) -> bool:
        return any(
            queue and (flows is None or flow in flows) for flow, queue in self._unserved.items()
        )

    def pop(self, flows: Container[int] | None = None) -> bytes | None:
        """The next frame of the first flow in turn among ``flows`` (None: any)."""
        for flow, queue in self._in_turn():
            if queue and (flows is None or flow in flows):
                frame = queue.popleft()
                self._served(flow)
                return frame
        return None

    def pop_fitting(self, budget: int, flows: Container[int] | None = None) -> list[bytes]:
        """Frames for one transmission of at most ``budget`` bytes: the next frame of each
        flow in turn among ``flows`` (None: any), round after round, while they fit.

        The first frame is taken even if it alone exceeds ``budget``, so no frame waits
        forever; a flow whose next frame does not fit is passed over for this one.

        With ``first_frames_alone`` (a relay's up-link, which names its own flow), when
        a never-served flow has a frame the transmission carries only never-served
        flows' first frames and the relay's own next one. A modem delivers a packet
        whole, so a ROV's first status packed with a trunk's worth of other ROVs' image
        data reaches the operator only once all of it has crossed (3.6 s for 727 bytes
        on FLEET14's acoustic trunk, where its 133 bytes of first statuses take 0.7 s).
        It costs the other ROVs one reply, once per flow in the relay's life; the
        relay's own status keeps its pace.
        """
        out: list[bytes] = []
        left = budget
        own = self.first_frames_alone
        fresh_only = own is not None and self._has_unserved(flows)
        while True:
            for flow, queue in self._fresh_turn(own) if fresh_only else self._in_turn():
                wanted = queue and (flows is None or flow in flows)
                if wanted and (not out or len(queue[0]) <= left):
                    frame = queue.popleft()
                    self._served(flow)
                    out.append(frame)
                    left -= len(frame)
                    if flow == own:
                        own = None  # one of its frames, not a trunk's worth
                    break
            else:
                return out
