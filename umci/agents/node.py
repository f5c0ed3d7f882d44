"""What every node process has: its links as GPLI keys, wired to its medium.

Each of the node's links is the pair of GPLI keys its link plugin serves:
transmissions go out on ``<node>/gpli/<link>/tx`` (:class:`LinkTx`, whose
``transmit`` the node's medium is built with), and what the plugin hands up on
``…/rx`` is moved from Zenoh's thread to the asyncio loop
(:class:`~umci.runtime.clock.RealTimeClock`) and into the medium
(:class:`NodeLinks`). The medium is the assembly's
(:mod:`umci.assembly.medium`): the node's :class:`~umci.stack.node.NodeStack` on a
multi-hop scenario, the operator's fixed cycle on a one-link one (MERBOTS), as in
virtual time. A liveliness token says the node runs, once it is ready to answer.

An ``rx`` sample is anyone's on the site's Zenoh network: one that is empty or
larger than the link's modem can have received at once is refused, and so is one
that comes while :data:`~umci.runtime.untrusted.BACKLOG` others still wait for the
loop, or whose handling raises (the stack and the agents decode untrusted bytes);
each is counted by kind in :attr:`NodeLinks.refused` (``rx_empty``,
``rx_too_large``, ``backlog``, ``failed``) and logged once per kind every few seconds.
When the swarm authenticates its frames, each frame of a sample that frame
authentication refuses (the medium's :attr:`~umci.assembly.medium.Medium.verdicts`)
is counted there too, as ``auth_<cause>`` (``auth_tag``, ``auth_replay``, ...), and
:meth:`NodeLinks.auth_counts` says every verdict per link.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from umci import keys
from umci.agents.frame_counters import CounterFile
from umci.assembly.medium import Medium, auth_figures
from umci.config import Scenario
from umci.runtime.clock import RealTimeClock
from umci.runtime.untrusted import Handoff, Refusals, max_air_bytes
from umci.stack.frame_auth import Verdict
from umci.stack.plan import Plan

log = logging.getLogger(__name__)

Restarted = Callable[[str], None]
"""``restarted(node)``: another node (re)started (see :class:`NodeLinks`)."""


def counter_file(state_dir: Path | None, plan: Plan, name: str) -> CounterFile | None:
    """Where node ``name`` keeps its frame counters across restarts, when the swarm
    authenticates its frames and the node has a state directory (None otherwise)."""
    auth = plan.topology.auth
    if state_dir is None or auth is None:
        return None
    return CounterFile(state_dir, plan.topology.swarm, name, auth.key_id)


class LinkTx:
    """The ``tx`` keys of a node's links: what its medium transmits goes to the plugins."""

    def __init__(self, scenario: Scenario, name: str, session: zenoh.Session):
        swarm = scenario.swarm
        self._tx = {
            link.name: session.declare_publisher(keys.gpli_tx(swarm, name, link.name))
            for link in scenario.links_of(name)
        }

    @property
    def names(self) -> list[str]:
        """The node's links."""
        return list(self._tx)

    def transmit(self, link: str, frames: Sequence[bytes]) -> None:
        """One transmission on ``link``, its frames in one packet (handed to its plugin)."""
        self._tx[link].put(b"".join(frames))

    def close(self) -> None:
        for publisher in self._tx.values():
            publisher.undeclare()


class NodeLinks:
    """A node's medium wired to its GPLI ``rx`` keys and to the swarm's liveliness."""

    def __init__(
        self,
        scenario: Scenario,
        name: str,
        session: zenoh.Session,
        clock: RealTimeClock,
        medium: Medium,
        *,
        restarted: Restarted = lambda node: None,
    ):
        """``restarted(node)``: what the agent does when another node (re)starts, run on
        the loop before the stack gives up the poll that node may have missed, so the
        next poll already carries what the agent sends it again."""
        self.swarm = scenario.swarm
        self.name = name
        self.session = session
        self.clock = clock
        self.medium = medium
        self.stack = medium.stack
        self.restarted = restarted
        #: Samples refused, by kind (see the module).
        self.refused = Refusals(log)
        self._handoff = Handoff(self.clock.call_soon, self.refused)
        links = [link.name for link in scenario.links_of(name)]
        #: Per link, the largest packet its modem can have received.
        self._max_rx = {link: max_air_bytes(scenario.modem_of(link)) for link in links}
        self._subscribers = [
            session.declare_subscriber(
                keys.gpli_rx(self.swarm, name, link),
                functools.partial(self._on_rx, link),
            )
            for link in links
        ]
        self._token: zenoh.LivelinessToken | None = None
        # When a node or the channel service restarts, a master gives up sooner the
        # poll that may have been lost (NodeStack.slave_restarted, medium_restarted).
        self._addresses = {node.name: node.address for node in scenario.nodes}
        self._restarts = (
            session.liveliness().declare_subscriber(keys.alive(self.swarm), self._on_alive)
            if self.stack is not None and self.stack.links
            else None
        )

    def start(self) -> None:
        """Start the medium, then say the node runs: the operator polls a restarted
        node's subtree when its token appears, and a poll that came while the agent
        was still starting (loading DEBT, finding its autopilot) would be lost and
        waited for until overdue, two status intervals."""
        self.medium.start()
        self._token = self.session.liveliness().declare_token(keys.alive(self.swarm, self.name))

    def _on_rx(self, link: str, sample: zenoh.Sample) -> None:
        size, most = len(sample.payload), self._max_rx[link]
        if not self.refused.within(
            "rx", size, most, f"{link}: a {size}-byte rx", bound="a modem hears"
        ):
            return
        self._handoff.submit(f"rx on {link}", self._received, link, sample.payload.to_bytes())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        parsed = keys.parse(key)  # None for a key not of ours, whatever its chunks
        if sample.kind != zenoh.SampleKind.PUT or parsed is None or parsed.node is None:
            return
        if key == keys.simnet_alive(self.swarm) and self.stack is not None:
            self._handoff.submit(key, self.stack.medium_restarted)
            return
        address = self._addresses.get(parsed.node)
        if address is not None and parsed.node != self.name:
            self._handoff.submit(key, self._restarted, parsed.node, address)

    def _restarted(self, node: str, address: int) -> None:
        self.restarted(node)
        if self.stack is not None:
            self.stack.slave_restarted(address)

    def _received(self, link: str, packet: bytes) -> None:
        if self.medium.auth is None:
            self.medium.receive(link, packet)
            return
        before = dict(self.medium.verdicts.get(link, {}))
        self.medium.receive(link, packet)
        for verdict, count in self.medium.verdicts.get(link, {}).items():
            if verdict is not Verdict.ACCEPTED:
                for _ in range(count - before.get(verdict, 0)):
                    self.refused.refuse(
                        f"auth_{verdict.value}", f"{link}: a frame refused ({verdict.value})"
                    )

    def auth_counts(self) -> Mapping[str, dict[str, Any]] | None:
        """Frame authentication's verdicts per link, as the simulator's report has them
        per node (:func:`~umci.assembly.medium.auth_figures`); None when the swarm's frames
        are not authenticated."""
        if self.medium.auth is None:
            return None
        return {link: auth_figures(counts) for link, counts in self.medium.verdicts.items()}

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        if self._token is not None:
            self._token.undeclare()
        if self._restarts is not None:
            self._restarts.undeclare()
