"""The operator agent: one RCP session per ROV, and the client keys.

The sessions are self-clocked over the node stack on a multi-hop scenario
(:class:`~umci.stack.poller.OperatorPoller`) and polled in turn on the fixed cycle of
a one-link one (:class:`~umci.stack.cycle.OperatorCycle`), as in virtual time.

Statuses go out on ``rov/<addr>/status``, images on ``rov/<addr>/image`` (every newly
contiguous prefix, then the whole image, as DEBT bytes and a PNG rendering), and
``rov/<addr>/cmd/<command>`` queries are carried out (:mod:`umci.agents.commands`)
and answered.
"""

from __future__ import annotations

import logging

import cv2
import zenoh

from umci import keys
from umci.agents.commands import CommandError, apply, parse_payload
from umci.agents.node import NodeLinks
from umci.codecs import debt
from umci.errors import DecodeError
from umci.frame_json import status_to_json
from umci.runtime import messages
from umci.stack.cycle import OperatorCycle
from umci.stack.operator_session import (
    ImageDelivered,
    ImageProgress,
    OperatorEvent,
    OperatorParams,
    OperatorSession,
    OrderUpdate,
    StatusReceived,
)
from umci.stack.plan import Plan
from umci.stack.poller import OperatorPoller
from umci.stack.profile import Profile

log = logging.getLogger(__name__)


class OperatorAgent:
    """The operator's sessions on its links, served to clients over Zenoh."""

    def __init__(self, plan: Plan, profile: Profile, session: zenoh.Session, links: NodeLinks):
        debt.warm_up()
        scenario = plan.scenario
        self.swarm = scenario.swarm
        self.session = session
        self.clock = clock = links.clock
        self.address = {rov.name: rov.address for rov in scenario.rovs}
        self.by_address = {rov.address: rov.name for rov in scenario.rovs}
        self.poller: OperatorPoller | None = None
        self.driver: OperatorPoller | OperatorCycle
        if links.one_link is not None:
            one_link, link = links.one_link, links.names[0]
            params = one_link.operator_params()
            self.sessions = {rov.name: OperatorSession(params) for rov in scenario.rovs}
            cycle = OperatorCycle(
                one_link,
                clock,
                self.sessions,
                self.address,
                lambda packet: links.transmit(link, packet),
                self._events,
            )
            links.receive = lambda _link, packet: cycle.receive(packet)
            self.driver = cycle
        else:
            assert links.stack is not None
            self.sessions = {
                rov.name: OperatorSession(
                    OperatorParams(
                        trunk_len=plan.trunk[rov.name],
                        compact_sticks=profile.compact_sticks,
                        accept_timeout_s=plan.accept_timeout_s(
                            rov.name, OperatorParams().accept_timeout_s
                        ),
                    )
                )
                for rov in scenario.rovs
            }
            self.driver = self.poller = OperatorPoller(
                plan, clock, links.stack, self.sessions, self._events
            )
        self._last_order: dict[str, dict[str, object]] = {}
        self._queryable = session.declare_queryable(keys.rov_cmd_all(self.swarm), self._on_query)
        # The ROVs each node's restart cuts off: itself and every ROV below it.
        self._below = {
            node.name: [r.name for r in scenario.rovs if node.name in scenario.path_to(r.name)]
            for node in scenario.rovs
        }
        links.restarted = self._restarted

    def start(self) -> None:
        self.driver.start()

    def close(self) -> None:
        self._queryable.undeclare()

    def _restarted(self, node: str) -> None:
        """A node (re)started: what it held is gone, so poll its subtree at once rather
        than after the overdue time."""
        if self.poller is None:
            return  # the fixed cycle polls every ROV every few cycles anyway
        for name in self._below.get(node, []):
            log.info("%s is back: polling %s now", node, name)
            self.poller.resend(name)

    # --- what the sessions report -------------------------------------------------------

    def _events(self, name: str, events: list[OperatorEvent]) -> None:
        addr = self.address[name]
        for event in events:
            if isinstance(event, StatusReceived):
                status = {
                    **status_to_json(event.status),
                    "recovered": event.recovered,
                    "t": event.time,
                    "last_order": self._last_order.get(name),
                }
                self.session.put(
                    keys.rov_status(self.swarm, addr),
                    messages.pack(status),
                    encoding=zenoh.Encoding(messages.MSGPACK),
                )
            elif isinstance(event, OrderUpdate):
                self._last_order[name] = {
                    "ticket": event.ticket,
                    "order": event.order.TYPE.label,
                    "state": event.state.value,
                    "reason": event.reason,
                }
                log.info("%s: order %d (%s) %s %s", name, event.ticket,
                         event.order.TYPE.label, event.state.value, event.reason)  # fmt: skip
            elif isinstance(event, ImageProgress | ImageDelivered):
                data = event.prefix if isinstance(event, ImageProgress) else event.image
                self._image(addr, event.sequence, data, isinstance(event, ImageDelivered))

    def _image(self, addr: int, sequence: int, data: bytes, complete: bool) -> None:
        try:
            ok, png = cv2.imencode(".png", debt.decode(data))
        except (DecodeError, ValueError, IndexError):
            ok, png = False, b""  # a prefix too short to decode yet
        payload = {
            "sequence": sequence,
            "complete": complete,
            "debt": data,
            "png": bytes(png) if ok else None,
        }
        self.session.put(
            keys.rov_image(self.swarm, addr),
            messages.pack(payload),
            encoding=zenoh.Encoding(messages.MSGPACK),
        )

    # --- what clients ask ----------------------------------------------------------------

    def _on_query(self, query: zenoh.Query) -> None:
        parsed = keys.parse(str(query.key_expr))
        payload = query.payload.to_bytes() if query.payload is not None else b""
        self.clock.call_soon(self._command, query, parsed, payload)

    def _command(self, query: zenoh.Query, parsed: keys.ParsedKey | None, payload: bytes) -> None:
        try:
            if parsed is None or parsed.command is None or parsed.addr is None:
                raise CommandError(f"{query.key_expr} is not a command key")
            name = self.by_address.get(parsed.addr)
            if name is None:
                raise CommandError(f"no ROV with address {parsed.addr} in {self.swarm}")
            reply = apply(
                self.sessions[name], parsed.command, parse_payload(payload), self.clock.now
            )
        except CommandError as exc:
            query.reply_err(messages.pack({"error": str(exc)}))
        else:
            query.reply(query.key_expr, messages.pack(reply))
        finally:
            query.drop()  # the client's get() ends once the query is finalized
