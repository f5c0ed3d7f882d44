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
from umci.errors import ConfigError
from umci.models.attacker import DEFAULT_MIX, AttackParams, Kind, parse_mix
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
    simnet.add_argument(
        "--attack",
        action="append",
        default=[],
        metavar="LINK",
        help="put an attacker's modem on LINK (repeatable), as umci sim --attack does; what "
        "it injected is logged and under attack in the simnet/stats answer",
    )
    simnet.add_argument(
        "--attack-rate",
        type=float,
        default=1.0,
        metavar="FRACTION",
        help="the share of the link's bit rate the attacker offers its modem (1)",
    )
    simnet.add_argument(
        "--attack-mix",
        metavar="KIND=W,...",
        help="the weights of the attack's kinds (those not named: 0): "
        + ", ".join(k.value for k in Kind),
    )
    simnet.add_argument(
        "--attack-late",
        type=float,
        default=3600.0,
        metavar="SECONDS",
        help="how long after hearing a frame the attacker replays it again (3600)",
    )
    session_arguments(simnet)
    simnet.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the channel service until stopped."""
    from umci.runtime.channel_service import ChannelService

    setup_logging()
    scenario = scenario_from_args(args)
    mix = parse_mix(args.attack_mix) if args.attack_mix is not None else DEFAULT_MIX
    params = AttackParams(rate=args.attack_rate, mix=mix, late_s=args.attack_late)
    links = [link.name for link in scenario.links]
    for link in args.attack:  # before the session: a typo is said at once, not after it
        if link not in links:
            raise ConfigError(f"--attack {link}: no such link ({', '.join(links)})")
    session = client_session(args)

    async def serve(loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        service = ChannelService(
            scenario,
            session,
            loop,
            seed=args.seed,
            ber=args.ber,
            attack=args.attack,
            attack_params=params,
        )
        links = ", ".join(service.channels)
        print(f"umci simnet: {scenario.swarm}: simulating {links}", flush=True)
        for link in service.attackers:
            print(f"umci simnet: an attacker on {link} at {params.rate:g} of its bit rate")
        try:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(stop.wait(), SIMNET_REPORT_S)
                except TimeoutError:
                    _log_traffic(service.stats())
                    _log_attacks(service.report().get("attack", {}))
        finally:
            service.close()

    try:
        serve_on_loop(serve, stop_on_signals())
    finally:
        session.close()
    return 0


def _log_attacks(attacks: dict[str, Any]) -> None:
    for link, counts in attacks.items():
        kinds = {k: n for k, n in counts["injected_by_kind"].items() if n}
        log.info(
            "attacker on %s: %d frames injected %s, %d heard",
            link, counts["injected"], kinds or "", counts["heard"],
        )  # fmt: skip


def _log_traffic(stats: dict[str, Any]) -> None:
    busy = {k: v for k, v in stats.items() if v["sent"]}
    for key, entry in busy.items():
        lost = {cause: n for cause, n in entry["lost"].items() if n}
        log.info(
            "%s: %d sent, %d received, lost %s", key, entry["sent"], entry["received"], lost or 0
        )
