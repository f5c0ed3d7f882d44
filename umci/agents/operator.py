"""The operator agent: one RCP session per ROV, and the client keys.

The operator node (its sessions and their medium: self-clocked over the node stack
on a multi-hop scenario, polled in turn on the fixed cycle of a one-link one) is the
assembly's (:func:`umci.assembly.node.operator_node`), as in virtual time; this
module is its adapter to Zenoh.

Statuses go out on ``rov/<addr>/status`` (with the ROV's typical status interval and
its bound from the plan, so that a client can judge a status's age), images on
``rov/<addr>/image`` (newly contiguous prefixes, then the whole image, as DEBT bytes
and a PNG rendering), each change of an order's state on ``rov/<addr>/orders``, and
what happened to the ROV's link, node and images on ``rov/<addr>/events``
(``link_lost`` once no status came for the bound, ``link_restored`` with the next
one, ``node_up`` when its node's liveliness token appears on a multi-hop scenario,
whose masters watch them, ``recovered`` when a status says the ROV came back by its
own recovery, ``image_dropped``), and each command answered with its reply on
``rov/<addr>/commands``. Those payloads are built by
:mod:`umci.runtime.operator_feed`, which the simulator's record uses too; this
module does their I/O.
``rov/<addr>/cmd/<command>`` queries are carried out (:mod:`umci.agents.commands`)
and answered.

Two things here face what anyone on the site's Zenoh network can send:

* **Queries**: every query gets exactly one reply, whatever its key or payload. A
  payload over :data:`~umci.agents.commands.MAX_PAYLOAD_BYTES`, a key that is not a
  command key, a backlog of :data:`~umci.runtime.untrusted.BACKLOG` queries already
  waiting for the loop, or an exception nobody expected (logged with its traceback,
  at most once per kind every few seconds) each get an error reply.
* **Images**: decoding and the PNG run in a worker process, never on the loop that
  answers polls, bounded in size, time and backlog
  (:class:`~umci.agents.image_worker.ImageRenderer`). A stream that fails, or kills
  the worker, yields ``png: None``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import zenoh

from umci import keys
from umci.agents.commands import MAX_PAYLOAD_BYTES, CommandError, apply, parse_payload
from umci.agents.image_worker import Image, ImageRenderer, largest_camera
from umci.agents.node import LinkTx, NodeLinks, counter_file
from umci.assembly.node import operator_node
from umci.config import Scenario
from umci.runtime import messages
from umci.runtime.clock import RealTimeClock
from umci.runtime.operator_feed import (
    LINK_WATCH_S,
    OperatorFeed,
    Publication,
    image_payload,
)
from umci.runtime.untrusted import Handoff, Refusals
from umci.stack.clock import Cancellable
from umci.stack.operator_session import (
    ImageDelivered,
    ImageProgress,
    OperatorEvent,
    OrderUpdate,
)
from umci.stack.plan import Plan

log = logging.getLogger(__name__)


class OperatorAgent:
    """The operator's sessions on its links, served to clients over Zenoh."""

    def __init__(
        self,
        scenario: Scenario,
        plan: Plan,
        session: zenoh.Session,
        clock: RealTimeClock,
        *,
        state_dir: Path | None = None,
    ):
        """``scenario``: the swarm ``plan`` is of, for its ROVs' cameras. ``state_dir``:
        where the frame counters are kept across restarts, when the swarm authenticates
        its frames (None: not kept)."""
        self.swarm = scenario.swarm
        self.session = session
        self.clock = clock
        self.address = {rov.name: rov.address for rov in scenario.rovs}
        self.by_address = {rov.address: rov.name for rov in scenario.rovs}
        self.tx = LinkTx(scenario, scenario.operator.name, session)
        self.node = operator_node(
            plan,
            clock,
            self.tx.transmit,
            self._events,
            counters=counter_file(state_dir, plan, scenario.operator.name),
        )
        self.sessions = self.node.sessions
        #: Queries and images refused or failed, by kind (see the module).
        self.refused = Refusals(log)
        self.images = ImageRenderer(self._put_image, largest_camera(scenario), self.refused)
        self._queries = Handoff(clock.call_soon, self.refused)
        self._queryable = session.declare_queryable(keys.rov_cmd_all(self.swarm), self._on_query)
        # The ROVs each node's restart cuts off: itself and every ROV below it.
        self._below = {
            node.name: [r.name for r in scenario.rovs if node.name in scenario.path_to(r.name)]
            for node in scenario.rovs
        }
        self.links = NodeLinks(
            scenario,
            scenario.operator.name,
            session,
            clock,
            self.node.medium,
            restarted=self._restarted,
        )
        #: The payloads of the client keys, and when each ROV was last heard.
        self.feed = OperatorFeed(
            self.swarm,
            self.address,
            {rov.name: plan.typical_interval_s(rov.name) for rov in scenario.rovs},
            {rov.name: plan.status_bound_s(rov.name) for rov in scenario.rovs},
        )
        self._watch: Cancellable | None = None

    def start(self) -> None:
        """Poll the ROVs, then start the medium and say the node runs."""
        self.node.start()
        self.feed.start(self.clock.now)
        self._watch = self.clock.after(LINK_WATCH_S, self._watch_links)
        self.links.start()

    def close(self) -> None:
        if self._watch is not None:
            self._watch.cancel()
        self._queryable.undeclare()
        self.images.close()
        self.links.close()
        self.tx.close()

    def _restarted(self, node: str) -> None:
        """A node (re)started: what it held is gone, so poll its subtree at once rather
        than after the overdue time."""
        below = self._below.get(node, [])
        if node in self.address:
            self._put(self.feed.event(node, "node_up", self.clock.now, node=node, cuts_off=below))
        poller = self.node.poller
        if poller is None:
            return  # the fixed cycle polls every ROV every few cycles anyway
        if below:
            log.info("%s is up: polling %s now", node, ", ".join(below))
        for name in below:
            poller.resend(name)

    def _watch_links(self) -> None:
        """Say ``link_lost`` for each ROV not heard for longer than its bound."""
        try:
            for lost in self.feed.overdue(self.clock.now):
                log.warning("%s: no status for %.1f s (bound %.1f s): link lost", lost.rov,
                            lost.payload["silent_s"], lost.payload["bound_s"])  # fmt: skip
                self._put(lost)
        finally:
            self._watch = self.clock.after(LINK_WATCH_S, self._watch_links)

    def _put(self, publication: Publication) -> None:
        """Publish one payload of the client keys (see the module)."""
        self.session.put(
            publication.key,
            messages.pack(publication.payload),
            encoding=zenoh.Encoding(messages.MSGPACK),
        )

    # --- what the sessions report -------------------------------------------------------

    def _events(self, name: str, events: list[OperatorEvent]) -> None:
        for publication in self.feed.received(name, events, self.clock.now):
            if publication.payload.get("event") == "link_restored":
                log.info("%s: a status after %.1f s: link restored", name,
                         publication.payload["silent_s"])  # fmt: skip
            self._put(publication)
        addr = self.address[name]
        for event in events:
            if isinstance(event, OrderUpdate):
                log.info("%s: order %d (%s) %s %s", name, event.ticket,
                         event.order.TYPE.label, event.state.value, event.reason)  # fmt: skip
            elif isinstance(event, ImageProgress | ImageDelivered):
                data = event.prefix if isinstance(event, ImageProgress) else event.image
                complete = isinstance(event, ImageDelivered)
                self.images.submit(Image(addr, event.sequence, data, complete))

    def _put_image(self, image: Image, png: bytes | None) -> None:
        """Publish ``image`` (from the loop or the renderer's thread: a Zenoh session is
        thread-safe). Blocking, not dropping, under congestion: a PNG is up to megabytes
        in many fragments, and with Zenoh's default (drop) a 2 MB one put while
        statuses flowed on a loaded machine never reached its subscriber, in 2 of 6 tries."""
        self.session.put(
            keys.rov_image(self.swarm, image.addr),
            messages.pack(image_payload(image.sequence, image.complete, image.data, png)),
            encoding=zenoh.Encoding(messages.MSGPACK),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    # --- what clients ask ----------------------------------------------------------------

    def _on_query(self, query: zenoh.Query) -> None:
        """On a Zenoh thread: hand the query to the loop, or answer it here if it cannot
        go there. Nothing may escape, or the client would wait out its timeout."""
        try:
            size = len(query.payload) if query.payload is not None else 0
            if size > MAX_PAYLOAD_BYTES:
                self.refused.refuse("query_too_large", f"a {size}-byte command payload")
                self._reply_error(query, f"the payload has {size} bytes; at most "
                                  f"{MAX_PAYLOAD_BYTES}")  # fmt: skip
                return
            payload = query.payload.to_bytes() if query.payload is not None else b""
            key = str(query.key_expr)
            if not self._queries.submit("query", self._command, query, key, payload):
                self._reply_error(query, "the operator has too many queries waiting; try again")
        except Exception as exc:
            self.refused.refuse("query_failed", f"{type(exc).__name__}: {exc}", error=exc)
            self._reply_error(query, f"internal error ({type(exc).__name__})")

    def _command(self, query: zenoh.Query, key: str, payload: bytes) -> None:
        """On the loop: carry out the command, give its one reply, and say both on the
        ROV's ``commands`` key."""
        try:
            reply = self._carry_out(key, payload)
        except CommandError as exc:
            self._reply_error(query, str(exc))
            self._log_command(key, payload, {"ok": False, "error": str(exc)})
        except Exception as exc:  # a bug a payload found: the client still gets its answer
            self.refused.refuse("command_failed", f"{type(exc).__name__}: {exc}", error=exc)
            error = f"internal error ({type(exc).__name__})"
            self._reply_error(query, error)
            self._log_command(key, payload, {"ok": False, "error": error})
        else:
            self._reply(query, lambda: query.reply(query.key_expr, messages.pack(reply)))
            self._log_command(key, payload, reply)

    def _log_command(self, key: str, payload: bytes, reply: dict[str, object]) -> None:
        """``rov/<addr>/commands``: the command, its payload and the reply, for recorders
        (queries never reach subscribers). A key with no address of this swarm's has no
        ROV to file it under, and is not said."""
        entry = self.feed.command(key, payload, reply, self.clock.now)
        if entry is not None:
            self._put(entry)

    def _carry_out(self, key: str, payload: bytes) -> dict[str, object]:
        parsed = keys.parse(key)
        if parsed is None or parsed.command is None or parsed.addr is None:
            raise CommandError(f"{key[:200]} is not a command key")
        name = self.by_address.get(parsed.addr)
        if name is None:
            raise CommandError(f"no ROV with address {parsed.addr} in {self.swarm}")
        return apply(self.sessions[name], parsed.command, parse_payload(payload), self.clock.now)

    def _reply_error(self, query: zenoh.Query, message: str) -> None:
        self._reply(query, lambda: query.reply_err(messages.pack({"error": message})))

    def _reply(self, query: zenoh.Query, send: Callable[[], None]) -> None:
        """Send the one reply and finalise the query (the client's get() ends then); a
        client gone meanwhile makes Zenoh raise, which is no fault of ours."""
        try:
            send()
        except Exception as exc:
            self.refused.refuse("reply_failed", f"{type(exc).__name__}: {exc}")
        finally:
            query.drop()
