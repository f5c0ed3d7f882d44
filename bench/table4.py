"""The paper's Table 4 beside both profiles on the simulated S100 link, and the sim's speed.

    python bench/table4.py [--duration 3600] [--seed 1]

First the paper's experiment as the table measured it: ``deploy/merbots-paper.yaml``
(the S100's bit errors in bursts, its latency drifting) with the paper script (an
order in every operator PDU) in the ``paper`` profile, at BER 0 and 0.07 %: each
Table 4 figure, the paper's value, ours and the difference, and beside them the
same with independent bit errors and jitters (``deploy/merbots.yaml``, whose modem
is the same but for the bursts and the drift).
Then, for BER 0 and 0.07 %, MERBOTS (one operator, one BlueROV, one S100 link) with
the teleop script (sticks, no orders) under the ``paper`` and ``default`` profiles:
each figure, the paper profile's (with its difference) and the default profile's;
then image goodput and how many times faster than real time each run was; then
target 2 of the protocol-core issue at BER 0.07 % (default against paper: goodput,
cycle, operator->ROV delay) and the bulk script (image bursts) as a fraction of the
link's bit rate.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from umci import config
from umci.report.paper import TABLE4
from umci.simnet.world import SimOptions, simulate

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"

#: Table 4 of the paper (Centelles et al., 2020): (BER, direction, figure) -> value.
PAPER = TABLE4
LINKS = {"rov": "bluerov->operator", "op": "operator->bluerov"}
#: How close to the paper's a figure must be (issue 15).
TOLERANCE = 0.15


def run(
    profile: str,
    ber: float,
    duration: float,
    seed: int,
    script: str = "teleop",
    scenario: str = "merbots.yaml",
) -> dict[str, Any]:
    options = SimOptions(duration_s=duration, seed=seed, profile=profile, ber=ber, script=script)
    return simulate(config.load_scenario(DEPLOY / scenario), options)


def paper_experiment(duration: float, seed: int) -> None:
    """Table 4 against deploy/merbots-paper.yaml and the paper script, side by side."""
    runs = {
        (name, ber): run("paper", ber, duration, seed, "paper", name)
        for name in ("merbots-paper.yaml", "merbots.yaml")
        for ber in (0.0, 0.0007)
    }
    print("Paper profile, paper script: deploy/merbots-paper.yaml (bursts, a drifting latency)")
    print("and, for comparison, deploy/merbots.yaml (the same S100 with independent bit errors")
    print("and jitters)")
    print()
    print("| BER | figure | paper (Table 4) | ours | diff | independent errors, jitters | diff |")
    print("|---|---|---|---|---|---|---|")
    within = 0
    for (ber, side, figure), expected in PAPER.items():
        link = LINKS[side]
        ours = runs["merbots-paper.yaml", ber]["links"][link][figure]
        iid = runs["merbots.yaml", ber]["links"][link][figure]
        diff = (ours - expected) / expected
        within += abs(diff) <= TOLERANCE
        print(
            f"| {ber:.2%} | {link} {figure} | {expected:g} | {ours:g} | {diff:+.1%} | "
            f"{iid:g} | {(iid - expected) / expected:+.1%} |"
        )
    print()
    print(f"{within} of {len(PAPER)} figures within {TOLERANCE:.0%} of the paper's")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds per run")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    paper_experiment(args.duration, args.seed)
    reports = {
        (p, ber): run(p, ber, args.duration, args.seed)
        for p in ("paper", "default")
        for ber in (0.0, 0.0007)
    }
    print("| BER | figure | paper (Table 4) | paper profile | diff | default profile |")
    print("|---|---|---|---|---|---|")
    for (ber, side, figure), expected in PAPER.items():
        link = LINKS[side]
        ours = reports["paper", ber]["links"][link][figure]
        default = reports["default", ber]["links"][link][figure]
        print(
            f"| {ber:.2%} | {link} {figure} | {expected:g} | {ours:g} | "
            f"{(ours - expected) / expected:+.0%} | {default:g} |"
        )
    print()
    print("| BER | profile | cycle ms | trunk B | image goodput bit/s | speed (x real time) |")
    print("|---|---|---|---|---|---|")
    for (profile, ber), report in reports.items():
        goodput = report["images"]["bluerov"]["goodput_bps"]
        speed = report["sim_seconds"] / report["wall_seconds"]
        print(
            f"| {ber:.2%} | {profile} | {report['cycle_ms']:g} | {report['trunk_bytes']} | "
            f"{goodput:g} | {speed:.0f} |"
        )
    print()
    paper, default = reports["paper", 0.0007], reports["default", 0.0007]
    goodput = {n: r["images"]["bluerov"]["goodput_bps"] for n, r in (("p", paper), ("d", default))}
    delay = {n: r["links"][LINKS["op"]]["delay_ms_mean"] for n, r in (("p", paper), ("d", default))}
    print("At BER 0.07 %, default against paper profile:")
    ratio = goodput["d"] / goodput["p"]
    print(f"- image goodput {goodput['d']:g} / {goodput['p']:g} bit/s = {ratio:.2f}x")
    print(f"- cycle {default['cycle_ms']:g} ms (paper {paper['cycle_ms']:g} ms)")
    print(f"- operator->ROV delay {delay['d']:g} ms (paper {delay['p']:g} ms)")
    print()
    bit_rate = config.MODEM_CATALOGUE["s100"].bit_rate_bps
    print("| BER | profile | bulk image goodput bit/s | of the bit rate | images | link losses |")
    print("|---|---|---|---|---|---|")
    for profile in ("paper", "default"):
        for ber in (0.0, 0.0007):
            report = run(profile, ber, args.duration, args.seed, script="bulk")
            images = report["images"]["bluerov"]
            print(
                f"| {ber:.2%} | {profile} | {images['goodput_bps']:g} | "
                f"{images['goodput_bps'] / bit_rate:.1%} | {images['delivered']} | "
                f"{report['recovery']['bluerov']['losses']} |"
            )


if __name__ == "__main__":
    main()
