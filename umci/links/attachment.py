"""Where a modem plugin or emulator stands: one node on one link of a swarm, and its keys.

A link plugin (``umci link``) stands between the node's GPLI keys of one link
(``tx``, ``rx``, ``state``) and its modem; a simulated modem (``umci link sim``,
``umci modem-emu``) has the channel service's keys of that node on that link
(``air``, ``heard``) on its other side. Each of them declares its keys here, so that
they all name and encode them alike (the names themselves are :mod:`umci.keys`'s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from umci import keys
from umci.runtime import messages


@dataclass(frozen=True)
class Attachment:
    """One node on one link of ``swarm``, on a Zenoh session."""

    session: zenoh.Session
    swarm: str
    node: str
    link: str

    def rx(self) -> zenoh.Publisher:
        """The GPLI ``rx`` key: what the modem received, for the node."""
        return self.session.declare_publisher(keys.gpli_rx(self.swarm, self.node, self.link))

    def state(self) -> zenoh.Publisher:
        """The GPLI ``state`` key: the plugin's state and counters, msgpack maps."""
        return self.session.declare_publisher(
            keys.gpli_state(self.swarm, self.node, self.link),
            encoding=zenoh.Encoding(messages.MSGPACK),
        )

    def tx(self, on_tx: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber[None]:
        """The GPLI ``tx`` key: what the node hands the modem to send."""
        return self.session.declare_subscriber(
            keys.gpli_tx(self.swarm, self.node, self.link), on_tx
        )

    def air(self) -> zenoh.Publisher:
        """What a simulated modem puts on the water, for the channel service."""
        return self.session.declare_publisher(keys.simnet_air(self.swarm, self.link, self.node))

    def heard(self, on_heard: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber[None]:
        """What the channel service says a simulated modem heard."""
        return self.session.declare_subscriber(
            keys.simnet_heard(self.swarm, self.link, self.node), on_heard
        )
