"""One node of a swarm on Zenoh in this thread: the body of ``umci node`` and of each
member of a pack (``umci pack``), and the loop it runs on."""

from __future__ import annotations

import asyncio
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from umci import config

if TYPE_CHECKING:  # a node imports only the agent of its role
    from umci.agents.operator import OperatorAgent
    from umci.agents.rov import RovAgent

#: What a frame spends between a node and the air in real time, each way, that the
#: TDMA slots allow for: the Zenoh hops to the plugin (about 1 ms each, 2.2 ms at the
#: 99th percentile), a serial line and a modem emulator's or the channel service's
#: handling, with room for a loaded machine's scheduling. Every node of a swarm must
#: use the same value: it sets the slots and, through them, the timeouts.
IO_LATENCY_S = 0.025


@dataclass(frozen=True)
class NodeOptions:
    """What ``umci node`` takes beyond the scenario and the node's name."""

    seed: int = 1
    builtin_vehicle: bool = False
    state_dir: Path | None = None
    #: False: never compile the image coder, wait for the process that does.
    compile_coder: bool = True


def serve_node(
    scenario: config.Scenario,
    name: str,
    session: Any,
    stop: threading.Event,
    options: NodeOptions,
) -> None:
    """Run the node ``name`` on ``session`` in this thread until ``stop`` is set: the body
    of ``umci node``, and of each node of a pack."""
    from umci.runtime.clock import RealTimeClock
    from umci.stack.plan import Plan
    from umci.stack.profile import DEFAULT

    spec = scenario.node(name)
    plan = Plan(scenario.topology(), DEFAULT, io_latency_s=IO_LATENCY_S)

    async def serve(loop: asyncio.AbstractEventLoop, done: asyncio.Event) -> None:
        clock = RealTimeClock(loop)
        agent: OperatorAgent | RovAgent
        if spec.role.value == "operator":
            from umci.agents.operator import OperatorAgent

            agent = OperatorAgent(scenario, plan, session, clock, state_dir=options.state_dir)
        else:
            from umci.agents.rov import RovAgent

            agent = RovAgent(
                scenario, plan, spec, session, clock, seed=options.seed,
                builtin_vehicle=options.builtin_vehicle, state_dir=options.state_dir,
                compile_coder=options.compile_coder,
            )  # fmt: skip
        agent.start()
        stack = agent.links.stack
        if stack is None:
            medium = f"the operator's fixed cycle on {agent.tx.names[0]}"
        else:
            downlinks = ", ".join(stack.links) or "none"
            medium = f"masters {downlinks}, upstream {stack.up or 'none'}"
        auth = plan.topology.auth
        if auth is not None:
            medium += f", frames authenticated ({auth.tag_bytes}-byte tag, "
            medium += f"{auth.counter_bytes}-byte counter)"
        announce(f"umci node: {spec.name} ({spec.role.value}), {medium}")
        try:
            await done.wait()
        finally:
            agent.close()

    serve_on_loop(serve, stop)


def serve_on_loop(
    body: Callable[[asyncio.AbstractEventLoop, asyncio.Event], Any], stop: threading.Event
) -> None:
    """Run the coroutine ``body(loop, done)`` on a new asyncio loop in this thread; ``done``
    is set once ``stop`` is. ``stop`` is set when ``body`` ends, however it ends, so that
    the members of a pack (``umci pack``) end together.

    The loop is the thread's own: a pack runs one per node, each in its thread, the
    same code as a node in its own process."""

    async def main() -> None:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        waiter = loop.run_in_executor(None, stop.wait)
        waiter.add_done_callback(lambda _: done.set())
        try:
            await body(loop, done)
        finally:
            stop.set()  # the waiter returns, and the loop's executor can shut down
            await waiter

    asyncio.run(main())


def announce(line: str) -> None:
    """Print ``line`` and its end in one write: the members of a pack print from their
    threads, and ``print`` writes a text and its newline apart."""
    sys.stdout.write(f"{line}\n")
    sys.stdout.flush()
