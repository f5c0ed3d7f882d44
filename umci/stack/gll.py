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
from collections.abc import Container

#: Frames one flow may have waiting for a link.
DEFAULT_PER_FLOW = 8


class FlowQueues:
    """The frames waiting for one link, one bounded FIFO per flow."""

    def __init__(self, per_flow: int = DEFAULT_PER_FLOW):
        if per_flow < 1:
            raise ValueError(f"per_flow must be at least 1, not {per_flow}")
        self.per_flow = per_flow
        #: Frames dropped because their flow's FIFO was full (the oldest go first).
        self.dropped = 0
        #: Frames replaced by a newer one of the same flow (see supersede).
        self.superseded = 0
        # Flows in round-robin order: the next to serve first.
        self._flows: OrderedDict[int, deque[bytes]] = OrderedDict()

    def __len__(self) -> int:
        return sum(len(q) for q in self._flows.values())

    def push(self, flow: int, frame: bytes) -> bool:
        """Queue a frame; False when that dropped the flow's oldest frame."""
        queue = self._flows.setdefault(flow, deque())
        queue.append(frame)
        if len(queue) > self.per_flow:
            queue.popleft()
            self.dropped += 1
            return False
        return True

    def supersede(self, flow: int, frame: bytes) -> int:
        """Queue ``frame`` in place of what its flow still holds (frames it makes stale);
        how many it replaced."""
        queue = self._flows.setdefault(flow, deque())
        replaced = len(queue)
        queue.clear()
        queue.append(frame)
        self.superseded += replaced
        return replaced

    def has(self, flows: Container[int] | None = None) -> bool:
        """Whether a frame of one of ``flows`` (None: any) is waiting (a loop, not
        ``any()`` over a generator: every poll asks it of every slave)."""
        for flow, queue in self._flows.items():
            if queue and (flows is None or flow in flows):
                return True
        return False

    def pop(self, flows: Container[int] | None = None) -> bytes | None:
        """The next frame of the first flow in turn among ``flows`` (None: any)."""
        for flow, queue in self._flows.items():
            if queue and (flows is None or flow in flows):
                frame = queue.popleft()
                self._flows.move_to_end(flow)  # it was served: the others go first
                return frame
        return None

    def pop_fitting(self, budget: int, flows: Container[int] | None = None) -> list[bytes]:
        """Frames for one transmission of at most ``budget`` bytes: the next frame of each
        flow in turn among ``flows`` (None: any), round after round, while they fit.

        The first frame is taken even if it alone exceeds ``budget``, so no frame waits
        forever; a flow whose next frame does not fit is passed over for this one.
        """
        out: list[bytes] = []
        left = budget
        while True:
            for flow, queue in self._flows.items():
                wanted = queue and (flows is None or flow in flows)
                if wanted and (not out or len(queue[0]) <= left):
                    frame = queue.popleft()
                    self._flows.move_to_end(flow)
                    out.append(frame)
                    left -= len(frame)
                    break
            else:
                return out
