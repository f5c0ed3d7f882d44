"""What every node process has: its stack on the wall clock, its links as GPLI keys.

The node's :class:`~umci.stack.node.NodeStack` runs on the asyncio loop
(:class:`~umci.runtime.clock.RealTimeClock`); each of its links is the pair of GPLI
keys its link plugin serves: the stack's transmissions go out on
``<node>/gpli/<link>/tx``, and what the plugin hands up on ``…/rx`` goes into the
stack, moved from Zenoh's thread to the loop. A liveliness token says the node runs.
"""

from __future__ import annotations

import asyncio

import zenoh

from umci import keys
from umci.config import Scenario
from umci.runtime.clock import RealTimeClock
from umci.stack.node import NodeStack
from umci.stack.plan import Plan


class NodeLinks:
    """A node stack wired to its GPLI keys."""

    def __init__(
        self,
        scenario: Scenario,
        plan: Plan,
        name: str,
        session: zenoh.Session,
        loop: asyncio.AbstractEventLoop,
        *,
        repair: bool,
    ):
        self.swarm = scenario.swarm
        self.name = name
        self.session = session
        self.clock = RealTimeClock(loop)
        links = [link.name for link in scenario.links_of(name)]
        self._tx = {
            link: session.declare_publisher(keys.gpli_tx(self.swarm, name, link)) for link in links
        }
        self.stack = NodeStack(plan, name, self.clock, self._transmit, repair=repair)
        self._subscribers = [
            session.declare_subscriber(
                keys.gpli_rx(self.swarm, name, link),
                lambda sample, link=link: self.clock.call_soon(
                    self.stack.receive, link, sample.payload.to_bytes()
                ),
            )
            for link in links
        ]
        self._token = session.liveliness().declare_token(keys.alive(self.swarm, name))

    def _transmit(self, link: str, packet: bytes) -> None:
        self._tx[link].put(packet)

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._token.undeclare()
        for publisher in self._tx.values():
            publisher.undeclare()
