"""``umci link sim``: a node's modem on a simulated link, through the channel service.

The plugin stands where a modem plugin would: what the node puts on its GPLI ``tx``
key goes on the air (``simnet/<link>/<node>/air``), and what the channel service says
the modem heard comes back up on ``rx``. Its ``state`` key says whether the channel
service is there (watched through its liveliness token); while it is not, frames the
node sends are dropped and counted, as a modem with its cable pulled would lose
them, and everything resumes when the service returns, with no restart of anything.

Neither side is trusted: a transmission that is empty or larger than the modem
takes at once (:func:`~umci.runtime.untrusted.max_transmission_bytes`) is refused
and counted under ``refused`` on the state key (``tx_empty``, ``tx_too_large``), so
no client can hold the simulated medium longer than one legitimate transmission,
and so is a ``heard`` sample larger than that (``heard_too_large``), which nothing
on the water could have sent.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Any

import zenoh

from umci import keys
from umci.config import ModemModel
from umci.links.attachment import Attachment
from umci.runtime import messages
from umci.runtime.untrusted import Refusals, max_air_bytes, max_transmission_bytes

log = logging.getLogger(__name__)
#: How often the state key is published.
STATE_INTERVAL_S = 1.0


class SimLink:
    """Relays one node's GPLI of one link to and from the simulated water."""

    def __init__(self, at: Attachment, model: ModemModel):
        """``at``: the node and link whose GPLI keys and water the plugin relays between."""
        self.node, self.link = at.node, at.link
        self.counts: Counter[str] = Counter()
        self.refused = Refusals(log)
        #: The largest transmission the modem takes.
        self.max_bytes = max_transmission_bytes(model)
        #: The largest packet it can hear: a transmission behind a simulated modem's header.
        self.max_heard = max_air_bytes(model)
        self._water_up = False
        self._lock = threading.Lock()
        self._air = at.air()
        self._rx = at.rx()
        self._state = at.state()
        self._subscribers = [at.tx(self._on_tx), at.heard(self._on_heard)]
        self._liveliness = at.session.liveliness().declare_subscriber(
            keys.simnet_alive(at.swarm), self._on_service, history=True
        )

    @property
    def water_up(self) -> bool:
        """Whether the channel service is running."""
        return self._water_up

    def _on_service(self, sample: zenoh.Sample) -> None:
        up = sample.kind == zenoh.SampleKind.PUT  # zenoh makes a new enum object each time
        with self._lock:
            if up != self._water_up:
                self.counts["service_up" if up else "service_down"] += 1
            self._water_up = up
        self.publish_state()

    def _on_tx(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if not self.refused.within("tx", size, self.max_bytes, f"a {size}-byte tx"):
            return
        if not self._water_up:
            with self._lock:
                self.counts["tx_dropped"] += 1
            return
        self._air.put(sample.payload.to_bytes())
        with self._lock:
            self.counts["tx_frames"] += 1

    def _on_heard(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if size > self.max_heard:
            self.refused.refuse("heard_too_large", f"a {size}-byte reception")
            return
        self._rx.put(sample.payload.to_bytes())
        with self._lock:
            self.counts["rx_frames"] += 1

    def state(self) -> dict[str, Any]:
        """What the ``state`` key says."""
        with self._lock:
            counts = dict(self.counts)
        return {
            "device": "sim",
            "link": self.link,
            "state": "up" if self._water_up else "waiting for the channel service",
            **counts,
            "refused": self.refused.counts(),
        }

    def publish_state(self) -> None:
        self._state.put(messages.pack(self.state()))

    def run(self, stop: threading.Event) -> None:
        """Publish the state every second until ``stop`` is set, then close (the frames
        themselves move in Zenoh's callbacks)."""
        try:
            self.publish_state()
            while not stop.wait(STATE_INTERVAL_S):
                self.publish_state()
        finally:
            self.close()

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._liveliness.undeclare()
        for publisher in (self._air, self._rx, self._state):
            publisher.undeclare()
