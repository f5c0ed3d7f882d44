"""``umci sim``: run a scenario in virtual time and print what the links carried."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from umci import config
from umci.errors import UmciError
from umci.models.attacker import DEFAULT_MIX, AttackParams, Kind, parse_mix
from umci.simnet import SCRIPTS
from umci.stack.profile import PROFILES


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci sim``."""
    parser = subparsers.add_parser(
        "sim",
        help="run a scenario in virtual time (fast, reproducible) and report",
        description=(
            "Run the operator, its ROVs, their modems, vehicles and cameras in one process "
            "on a virtual clock: an hour of a 1.9 kbit/s link takes seconds, and the same "
            "scenario and seed give the same report. A scenario with relays and several "
            "hops (TWINBOT) runs over its routes and the TDMA of every link. The operator "
            "follows a script (sticks, image settings, GoTo orders, a cancel, a drive out "
            "of range that link-loss recovery must undo). Prints a summary, or one JSON "
            "object with --json."
        ),
    )
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?",
        type=Path,
        help=(
            "scenario file (default: the embedded TWINBOT, as for every other command; "
            "deploy/merbots.yaml is the paper's one ROV on an S100 link)"
        ),
    )
    parser.add_argument(
        "--duration", type=float, default=600.0, help="virtual seconds to run (600)"
    )
    parser.add_argument("--seed", type=int, default=1, help="random seed (1)")
    parser.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        default="default",
        help="paper: the original protocol (to reproduce the paper); default: UMCI's",
    )
    parser.add_argument(
        "--ber",
        type=float,
        help="bit error rate for every link (e.g. 0.0007), instead of the scenario's: the "
        "long-run rate, whether a modem's errors are independent or come in bursts",
    )
    parser.add_argument(
        "--script",
        choices=list(SCRIPTS),
        default="mission",
        help="mission: orders, images and a drive out of range; teleop: sticks and images "
        "only, no orders; paper: the same with an order (image settings, now and then a "
        "GoTo) in every operator PDU, the conditions of the paper's Table 4 "
        "(deploy/merbots-paper.yaml --profile paper); bulk: the largest images in "
        "bulk-image mode (image bursts), the channel given to images; multi-hop "
        "scenarios run mission (TWINBOT: formation GoTo, heading hold, images from all) "
        "or relay-loss (a relay drives out of its upstream link's range)",
    )
    parser.add_argument(
        "--secure",
        action="store_true",
        help="authenticate every frame (a truncated MAC and a counter, docs/security.md) with "
        "a fresh random key, when the scenario has no security: block of its own (one that "
        "has runs authenticated anyway); the report then counts each node's frames refused",
    )
    parser.add_argument(
        "--attack",
        action="append",
        default=[],
        metavar="LINK",
        help="put an attacker's modem on LINK (repeatable): it hears every frame there and "
        "injects random frames, frames forged with a wrong key, bit-flipped copies and "
        "replays; the report's attack section follows each to every receiver's verdict",
    )
    parser.add_argument(
        "--attack-rate",
        type=float,
        default=1.0,
        metavar="FRACTION",
        help="the share of the link's bit rate the attacker offers its modem (1: all of it)",
    )
    parser.add_argument(
        "--attack-mix",
        metavar="KIND=W,...",
        help="the weights of the attack's kinds (those not named: 0); kinds: "
        + ", ".join(k.value for k in Kind)
        + " (default: all, equally)",
    )
    parser.add_argument(
        "--attack-late",
        type=float,
        metavar="SECONDS",
        help="how long after hearing a frame the attacker replays it again (default: an "
        "hour, or half the run when it is shorter)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")
    parser.add_argument(
        "--trace", type=Path, metavar="FILE", help="write every event as a JSON line to FILE"
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE.mcap",
        help="also write the run as an MCAP record, as umci swarm --record would (the "
        "operator's statuses, images, orders and events, the channel's events, the "
        "vehicles' poses, Foxglove's channels), timed by the virtual clock: it opens in "
        "Foxglove, replays with umci replay and makes a report with umci report",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the scenario, run it, print the report."""
    from umci.simnet.world import SimOptions, simulate  # numba kernels load here, not at startup

    scenario = config.load_scenario(args.scenario) if args.scenario else config.load_default()
    source = args.scenario or f"built-in {config.DEFAULT_SCENARIO}"
    for warning in config.scenario_warnings(scenario):  # what umci config check says
        print(f"{source}: warning: {warning}", file=sys.stderr)
    if args.record is not None and args.record.suffix != ".mcap":
        raise UmciError(f"--record {args.record}: an MCAP file's name ends in .mcap")
    if args.record is not None and args.record.exists():
        raise UmciError(f"--record {args.record}: the file exists (a record is never overwritten)")
    trace_file: TextIO | None = args.trace.open("w") if args.trace else None
    keys = tempfile.TemporaryDirectory(prefix="umci-sim-key-")
    try:
        if args.secure and scenario.security is None:
            scenario = config.with_fresh_key(scenario, Path(keys.name))
        trace = _trace_writer(trace_file) if trace_file else None
        report = simulate(
            scenario,
            SimOptions(
                duration_s=args.duration,
                seed=args.seed,
                profile=args.profile,
                ber=args.ber,
                trace=trace,
                script=args.script,
                record=args.record,
                attack=tuple(args.attack),
                attack_params=_attack_params(args),
            ),
        )
    finally:
        keys.cleanup()
        if trace_file is not None:
            trace_file.close()
    print(json.dumps(report) if args.json else summary(report))
    if args.record is not None:
        print(f"umci sim: the run's record is {args.record}", file=sys.stderr)
    return 0


def _attack_params(args: argparse.Namespace) -> AttackParams | None:
    """The attack's options (None: the world's defaults for this run's duration)."""
    if args.attack_rate == 1.0 and args.attack_mix is None and args.attack_late is None:
        return None
    late = args.attack_late if args.attack_late is not None else min(3600.0, args.duration / 2)
    mix = parse_mix(args.attack_mix) if args.attack_mix is not None else DEFAULT_MIX
    return AttackParams(rate=args.attack_rate, mix=mix, late_s=late)


def _trace_writer(file: TextIO) -> Callable[[dict[str, Any]], None]:
    """``--trace``: each event of the run as a JSON line in ``file``."""

    def write(event: dict[str, Any]) -> None:
        file.write(json.dumps(event) + "\n")

    return write


def summary(report: dict[str, Any]) -> str:
    """The report as a few readable lines."""
    cycle = f", cycle {report['cycle_ms']:g} ms" if "cycle_ms" in report else ""
    lines = [
        f"{report['scenario']} ({report['profile']} profile, seed {report['seed']}): "
        f"{report['sim_seconds']:g} s simulated in {report['wall_seconds']:g} s{cycle}"
    ]
    for name, link in report["links"].items():
        lost = ", ".join(f"{k} {v}" for k, v in link["lost"].items() if v) or "none lost"
        lines.append(
            f"  {name}: {link['throughput_bps'] / 1000:.2f} kbit/s, delay "
            f"{link['delay_ms_mean']:.0f} ms (jitter {link['jitter_ms']:.1f}), IAT "
            f"{link['iat_ms_mean']:.0f} ms (sd {link['iat_ms_std']:.0f}), "
            f"{link['frames_received']}/{link['frames_sent']} frames, {lost}"
        )
    for name in report["images"]:
        img, orders, rec = report["images"][name], report["orders"][name], report["recovery"][name]
        lines.append(
            f"  {name}: {img['delivered']} images ({img['goodput_bps']:.0f} bit/s), orders "
            f"{orders['done']} done / {orders['accepted']} accepted / {orders['failed']} "
            f"failed, link lost {rec['losses']}x ({rec['time_lost_s']:g} s), recovered "
            f"{rec['recovered']}x"
        )
    for name, rov in report.get("rovs", {}).items():
        lines.append(
            f"  {name} ({rov['hops']} hops): status every {rov['status_interval_s_mean']:g} s "
            f"(max {rov['status_interval_s_max']:g}, bound {rov['status_interval_bound_s']:g}), "
            f"commands in {rov['command_delay_ms_mean']:g} ms"
        )
    for link, attack in report.get("attack", {}).items():
        rejected = ", ".join(f"{k} {v}" for k, v in attack["rejected"].items() if v) or "none"
        lines.append(
            f"  attack on {link}: {attack['injected']} frames injected "
            f"({attack['airtime_share']:.0%} of the air), at {attack['receivers_count']} "
            f"receivers {attack['accepted']} accepted, {attack['late_originals']} late "
            f"originals, rejected {rejected}, {attack['ignored']} ignored"
        )
    return "\n".join(lines)
