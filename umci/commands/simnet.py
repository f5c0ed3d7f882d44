"""``umci simnet``: the channel service, the simulator's media in real time on Zenoh."""

from __future__ import annotations

import argparse
import asyncio
import logging
from typing import Any

from umci.commands.common import (
    client_session,
    scenario_argument,
    scenario_from_args,
    session_arguments,
    setup_logging,
    stop_on_signals,
)
from umci.runtime.node_host import serve_on_loop

log = logging.getLogger("umci")

#: How often ``umci simnet`` logs what it carried.
SIMNET_REPORT_S = 10.0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci simnet``."""
    simnet = subparsers.add_parser(
        "simnet",
        help="run the simulated media of a scenario in real time",
        description=(
            "The channel service: the simulator's channel models (airtime, modem delay "
            "and jitter, propagation, range, bit errors, collisions) on the wall clock. "
            "Simulated modems (umci link sim, umci modem-emu) transmit on "
            "umci/<swarm>/simnet/<link>/<node>/air and hear on .../heard; node positions "
            "come from <node>/nav/pose, else from the scenario; every event goes to "
            "simnet/events."
        ),
    )
    scenario_argument(simnet)
    simnet.add_argument("--seed", type=int, default=1, help="random seed (1)")
    simnet.add_argument("--ber", type=float, help="bit error rate for every link")
    session_arguments(simnet)
    simnet.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the channel service until stopped."""
    from umci.runtime.channel_service import ChannelService

    setup_logging()
    scenario = scenario_from_args(args)
    session = client_session(args)

    async def serve(loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        service = ChannelService(scenario, session, loop, seed=args.seed, ber=args.ber)
        links = ", ".join(service.channels)
        print(f"umci simnet: {scenario.swarm}: simulating {links}", flush=True)
        try:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(stop.wait(), SIMNET_REPORT_S)
                except TimeoutError:
                    _log_traffic(service.stats())
        finally:
            service.close()

    try:
        serve_on_loop(serve, stop_on_signals())
    finally:
        session.close()
    return 0


def _log_traffic(stats: dict[str, Any]) -> None:
    busy = {k: v for k, v in stats.items() if v["sent"]}
    for key, entry in busy.items():
        lost = {cause: n for cause, n in entry["lost"].items() if n}
        log.info(
            "%s: %d sent, %d received, lost %s", key, entry["sent"], entry["received"], lost or 0
        )
