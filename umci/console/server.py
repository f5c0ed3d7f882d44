"""The console's process: Zenoh on one side, browsers over HTTP and a WebSocket on the
other (docs/console.md).

Zenoh's callbacks run on its threads and only hand each sample to the asyncio loop,
which updates the :class:`~umci.console.fleet.Fleet` and queues the resulting
messages for every browser; each browser has its own bounded queue and sender, so a
slow one is dropped (it reconnects and gets the whole fleet again) instead of
holding up the others. Commands become the operator agent's
``rov/<addr>/cmd/<command>`` queries, run off the loop; their one reply goes back to
the browser that asked, verbatim.

Two guards face the network: a page from another site cannot use the console from
the operator's own browser (a WebSocket or API request whose ``Origin`` is not the
console's own is refused: browsers let any page open a WebSocket to 127.0.0.1), and
on anything but loopback every request but the static assets needs the access
token printed at start.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import zenoh
from aiohttp import WSMsgType, web

from umci import keys
from umci.agents.commands import CommandError
from umci.console.address import ConsoleAddress
from umci.console.fleet import Fleet, number, plain
from umci.console.teleop import DEFAULT_INTERVAL_S, NEUTRAL, Pacer, Sticks
from umci.errors import DecodeError
from umci.runtime import messages

log = logging.getLogger(__name__)

STATIC = Path(str(resources.files("umci.console") / "static"))
#: How long a command waits for the operator agent's reply.
COMMAND_TIMEOUT_S = 10.0
#: How often the channel service's figures are asked for while it runs.
STATS_INTERVAL_S = 3.0
#: Messages waiting for one browser before it is dropped as too slow.
CLIENT_QUEUE = 2000
#: The largest message a browser may send (a command is under 200 bytes).
MAX_CLIENT_MESSAGE = 16 << 10


@dataclass
class Client:
    """One browser tab's WebSocket."""

    id: str
    ws: web.WebSocketResponse
    queue: asyncio.Queue[str] = field(default_factory=lambda: asyncio.Queue(CLIENT_QUEUE))


class Console:
    """The fleet served to browsers; commands and sticks sent to the operator agent."""

    def __init__(self, fleet: Fleet, token: str | None = None):
        self.fleet = fleet
        self.swarm = fleet.swarm
        self.token = token
        self.session: zenoh.Session | None = None
        self.clients: dict[str, Client] = {}
        self.pacers = {name: Pacer() for name in fleet.rovs}
        self._timers: dict[str, asyncio.TimerHandle] = {}
        self._velocity_locks = {name: asyncio.Lock() for name in fleet.rovs}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._simnet_alive = False
        self._declared: list[Any] = []
        self._tasks: set[asyncio.Future[Any]] = set()

    def _spawn(self, work: Any) -> None:
        """Run ``work`` (a coroutine) on the loop, held until it ends (the loop keeps only
        weak references to its tasks)."""
        task = asyncio.ensure_future(work)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    # --- HTTP ------------------------------------------------------------------------------

    def app(self) -> web.Application:
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_CLIENT_MESSAGE)
        app.router.add_get("/", self._index)
        app.router.add_get("/api/fleet", self._api_fleet)
        app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", STATIC)
        return app

    @web.middleware
    async def _guard(self, request: web.Request, handler: Callable[..., Any]) -> web.StreamResponse:
        """The token (off loopback) and the same-origin rule (see the module)."""
        if request.path.startswith("/static/"):
            response: web.StreamResponse = await handler(request)
            return response
        if self.token is not None:
            given = request.query.get("token", "")
            if not secrets.compare_digest(given.encode(), self.token.encode()):
                raise web.HTTPForbidden(text="this console needs its access token (?token=...)")
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            raise web.HTTPForbidden(text=f"requests from {origin[:100]} are not accepted")
        return await handler(request)  # type: ignore[no-any-return]

    async def _index(self, _request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def _api_fleet(self, _request: web.Request) -> web.Response:
        return web.json_response(self.fleet.snapshot(time.time()))

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=MAX_CLIENT_MESSAGE)
        await ws.prepare(request)
        client = Client(secrets.token_hex(4), ws)
        self.clients[client.id] = client
        log.info(
            "browser %s connected from %s (%d open)", client.id, request.remote, len(self.clients)
        )
        self._send(client, {"type": "hello", "client": client.id})
        self._send(client, {"type": "fleet", **self.fleet.snapshot(time.time())})
        sender = asyncio.create_task(self._sender(client))
        try:
            async for message in ws:
                if message.type == WSMsgType.TEXT:
                    self._from_browser(client, message.data)
        finally:
            self.clients.pop(client.id, None)
            sender.cancel()
            self._gone(client)
            log.info("browser %s went away (%d open)", client.id, len(self.clients))
        return ws

    async def _sender(self, client: Client) -> None:
        while True:
            text = await client.queue.get()
            await client.ws.send_str(text)

    def _send(self, client: Client, message: dict[str, Any]) -> None:
        self._queue(client, json.dumps(message))

    def _queue(self, client: Client, text: str) -> None:
        try:
            client.queue.put_nowait(text)
        except asyncio.QueueFull:
            log.warning("browser %s is too slow: dropped (it reconnects)", client.id)
            self.clients.pop(client.id, None)
            self._spawn(client.ws.close(code=1013, message=b"too slow"))

    def broadcast(self, out: list[dict[str, Any]]) -> None:
        """Messages for every browser, each encoded once."""
        if not self.clients:
            return
        for message in out:
            text = json.dumps(message)
            for client in list(self.clients.values()):
                self._queue(client, text)

    # --- what browsers send ----------------------------------------------------------------

    def _from_browser(self, client: Client, text: str) -> None:
        try:
            message = json.loads(text)
        except (ValueError, RecursionError):
            message = None
        if not isinstance(message, dict):
            self._refuse(client, None, "a message must be a JSON object")
            return
        kind, rov = message.get("type"), message.get("rov")
        ident = message.get("id") if isinstance(message.get("id"), int | str) else None
        if not isinstance(rov, str) or rov not in self.fleet.rovs:
            self._refuse(client, ident, f"no ROV called {str(rov)[:40]!r} in {self.swarm}")
            return
        if kind == "command":
            self._command(client, ident, rov, message.get("command"), message.get("args"))
        elif kind == "sticks":
            self._sticks(client, rov, message)
        elif kind == "take_control":
            self._take_control(client, rov)
        else:
            self._refuse(client, ident, f"unknown message type {str(kind)[:40]!r}")

    def _refuse(self, client: Client, ident: object, error: str) -> None:
        self._send(client, {"type": "reply", "id": ident, "ok": False, "error": error})

    def _command(self, client: Client, ident: object, rov: str, name: object, args: object) -> None:
        commands = {c.value for c in keys.Command}
        if name == keys.Command.VELOCITY.value:
            self._refuse(client, ident, "sticks go through take_control and sticks messages")
            return
        if not isinstance(name, str) or name not in commands:
            self._refuse(client, ident, f"unknown command {str(name)[:40]!r}")
            return
        if args is None:
            args = {}
        if not isinstance(args, dict):
            self._refuse(client, ident, "args must be a JSON object")
            return

        async def run() -> None:
            reply = await self._ask(rov, keys.Command(name), args)
            if not reply["ok"]:
                log.info("%s %s refused: %s", rov, name, reply["error"])
            if client.id in self.clients:
                self._send(
                    client, {"type": "reply", "id": ident, "command": name, "rov": rov, **reply}
                )

        self._spawn(run())

    async def _ask(self, rov: str, command: keys.Command, args: dict[str, Any]) -> dict[str, Any]:
        """The operator agent's one reply to a command, off the loop."""
        session = self.session
        if session is None:
            return {"ok": False, "error": "not connected to the site's Zenoh router yet"}
        key = keys.rov_cmd(self.swarm, self.fleet.rovs[rov].address, command)
        payload = messages.pack(args)
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(None, _query, session, key, payload)

    def _take_control(self, client: Client, rov: str) -> None:
        if self.fleet.rovs[rov].owner == client.id:
            return
        self._neutral(rov)  # the new pilot starts from neutral, not the other's sticks
        self.broadcast(self.fleet.set_owner(rov, client.id))

    def _sticks(self, client: Client, rov: str, message: dict[str, Any]) -> None:
        if self.fleet.rovs[rov].owner != client.id:
            self._refuse(client, None, f"this console does not control {rov}: take control first")
            return
        try:
            sticks = Sticks.from_message(message)
        except CommandError as exc:
            self._refuse(client, None, f"sticks: {exc}")
            return
        interval = self._interval(rov)
        sent = self.pacers[rov].offer(sticks, time.monotonic(), interval)
        if sent is not None:
            self._velocity(rov, sent)
        self._schedule(rov)

    def _gone(self, client: Client) -> None:
        """A browser went away: the ROVs it flew get neutral sticks at once."""
        for name, rov in self.fleet.rovs.items():
            if rov.owner == client.id:
                self._neutral(name)
                self.broadcast(self.fleet.set_owner(name, None))

    def _neutral(self, rov: str) -> None:
        sent = self.pacers[rov].offer(NEUTRAL, time.monotonic(), self._interval(rov))
        if sent is not None:
            self._velocity(rov, sent)
        self._schedule(rov)

    def _interval(self, rov: str) -> float:
        status = self.fleet.rovs[rov].status or {}
        interval = number(status.get("interval_typical_s"))
        return interval if interval is not None and interval > 0 else DEFAULT_INTERVAL_S

    def _schedule(self, rov: str) -> None:
        """Wake up when the sticks waiting for ``rov`` may go."""
        timer = self._timers.pop(rov, None)
        if timer is not None:
            timer.cancel()
        due_at = self.pacers[rov].due_at(self._interval(rov))
        if due_at is not None:
            loop = asyncio.get_running_loop()
            delay = max(0.0, due_at - time.monotonic())
            self._timers[rov] = loop.call_later(delay, self._due, rov)

    def _due(self, rov: str) -> None:
        self._timers.pop(rov, None)
        sent = self.pacers[rov].due(time.monotonic(), self._interval(rov))
        if sent is not None:
            self._velocity(rov, sent)
        self._schedule(rov)

    def _velocity(self, rov: str, sticks: Sticks) -> None:
        """Send ``sticks`` to the operator agent, after the ones before (per ROV, in
        order: neutral must not overtake the sticks it stops)."""
        self.broadcast(self.fleet.sticks_sent(rov, sticks.to_json(), time.time()))

        async def run() -> None:
            async with self._velocity_locks[rov]:
                reply = await self._ask(rov, keys.Command.VELOCITY, sticks.to_json())
            owner = self.clients.get(self.fleet.rovs[rov].owner or "")
            if not reply["ok"] and owner is not None:
                self._send(
                    owner, {"type": "reply", "id": None, "command": "velocity", "rov": rov, **reply}
                )

        self._spawn(run())

    # --- Zenoh -------------------------------------------------------------------------------

    def attach(self, session: zenoh.Session, loop: asyncio.AbstractEventLoop) -> None:
        """Listen to the swarm's keys on ``session`` (its callbacks hand over to ``loop``)."""
        self.session, self._loop = session, loop
        prefix = keys.swarm_prefix(self.swarm)
        for expr in (f"{prefix}/rov/*/*", f"{prefix}/*/gpli/*/state"):
            self._declared.append(session.declare_subscriber(expr, self._on_sample))
        liveliness = session.liveliness()
        operator = keys.alive(self.swarm, self.fleet.scenario.operator.name)
        for expr in (operator, keys.simnet_alive(self.swarm)):
            self._declared.append(liveliness.declare_subscriber(expr, self._on_alive, history=True))

    def detach(self) -> None:
        for declared in self._declared:
            declared.undeclare()
        self._declared.clear()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """On a Zenoh thread: hand the sample to the loop."""
        assert self._loop is not None
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        self._loop.call_soon_threadsafe(self._ingest, key, data)

    def _ingest(self, key: str, data: bytes) -> None:
        self.broadcast(self.fleet.on_sample(key, data, time.time()))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        assert self._loop is not None
        key, up = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
        self._loop.call_soon_threadsafe(self._alive, key, up)

    def _alive(self, key: str, up: bool) -> None:
        if key == keys.simnet_alive(self.swarm):
            self._simnet_alive = up
            return
        self.broadcast(self.fleet.on_operator(up, time.time()))

    async def poll_stats(self, stop: asyncio.Event) -> None:
        """Ask the channel service for its figures while it runs."""
        loop = asyncio.get_running_loop()
        while not stop.is_set():
            if self._simnet_alive and self.session is not None:
                key = keys.simnet_stats(self.swarm)
                report = await loop.run_in_executor(None, _stats, self.session, key)
                if report is not None:
                    self.broadcast(self.fleet.on_stats(report))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), STATS_INTERVAL_S)


def _query(session: zenoh.Session, key: str, payload: bytes) -> dict[str, Any]:
    """One command's reply, as the browser gets it."""
    try:
        for reply in session.get(key, payload=payload, timeout=COMMAND_TIMEOUT_S):
            if reply.ok is not None:
                return {"ok": True, "reply": plain(messages.unpack(reply.ok.payload.to_bytes()))}
            error = messages.unpack(reply.err.payload.to_bytes()).get("error")
            return {"ok": False, "error": str(error)[:1000]}
    except DecodeError as exc:
        return {"ok": False, "error": f"the operator's reply does not decode: {exc}"}
    return {
        "ok": False,
        "error": "no reply from the operator agent (is the operator node running?)",
    }


def _stats(session: zenoh.Session, key: str) -> dict[str, Any] | None:
    for reply in session.get(key, timeout=STATS_INTERVAL_S):
        if reply.ok is not None:
            try:
                return messages.unpack(reply.ok.payload.to_bytes())
            except DecodeError:
                return None
    return None


async def serve(
    console: Console,
    address: ConsoleAddress,
    open_session: Callable[[], zenoh.Session],
    stop: asyncio.Event,
    ready: Callable[[str], None],
) -> None:
    """Serve the console until ``stop``: HTTP first (a console started before the swarm
    shows "waiting for the operator"), then the Zenoh session once the router answers.
    ``ready(url)`` is called once the HTTP server listens."""
    loop = asyncio.get_running_loop()
    runner = web.AppRunner(console.app(), access_log=None)
    await runner.setup()
    try:
        site = web.TCPSite(runner, address.host, address.port)
        try:
            await site.start()
        except OSError as exc:
            where = f"{address.host}:{address.port}"
            raise OSError(f"cannot listen on {where}: {exc.strerror or exc}") from None
        ready(address.url)
        # zenoh.open waits until the router answers: in a daemon thread, so that a
        # console stopped before the router ever came does not wait for it at exit.
        connected: asyncio.Future[zenoh.Session] = loop.create_future()

        def connect() -> None:
            try:
                session = open_session()
            except Exception as exc:
                loop.call_soon_threadsafe(_settle, connected, None, exc)
            else:
                loop.call_soon_threadsafe(_settle, connected, session, None)

        threading.Thread(target=connect, name="zenoh-connect", daemon=True).start()
        waiter: asyncio.Future[Any] = asyncio.ensure_future(stop.wait())
        await asyncio.wait([connected, waiter], return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        if not connected.done():
            return
        session = connected.result()
        try:
            console.attach(session, loop)
            log.info("connected to the router: listening to %s", keys.everything(console.swarm))
            stats = asyncio.create_task(console.poll_stats(stop))
            await stop.wait()
            stats.cancel()
        finally:
            console.detach()
            session.close()
    finally:
        await runner.cleanup()


def _settle(
    future: asyncio.Future[zenoh.Session], session: zenoh.Session | None, error: Exception | None
) -> None:
    if future.done():  # stopped meanwhile: nobody will close it
        if session is not None:
            session.close()
        return
    if error is not None:
        future.set_exception(error)
    else:
        assert session is not None
        future.set_result(session)
