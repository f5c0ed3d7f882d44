"""The paper's Table 4 beside both profiles on the simulated S100 link, and the sim's speed.

    python bench/table4.py [--duration 3600] [--seed 1]

For BER 0 and 0.07 %, runs MERBOTS (one operator, one BlueROV, one S100 link) with
the teleop script (the paper's conditions) under the ``paper`` and ``default``
profiles, and prints each Table 4 figure: the paper's value, the paper profile's
(with its difference) and the default profile's; then image goodput and how many
times faster than real time each run was; then target 2 of the protocol-core issue
at BER 0.07 % (default against paper: goodput, cycle, operator->ROV delay) and the
bulk script (image bursts) as a fraction of the link's bit rate.
"""

from __future__ import annotations

import argparse
from typing import Any

from umci import config
from umci.simnet.world import SimOptions, simulate

#: Table 4 of the paper (Centelles et al., 2020): (BER, direction, figure) -> value.
PAPER = {
    (0.0, "rov", "throughput_bps"): 720.0,
    (0.0, "rov", "delay_ms_mean"): 333.0,
    (0.0, "rov", "jitter_ms"): 12.8,
    (0.0, "rov", "iat_ms_mean"): 640.0,
    (0.0, "rov", "iat_ms_std"): 16.0,
    (0.0, "op", "throughput_bps"): 200.0,
    (0.0, "op", "delay_ms_mean"): 159.0,
    (0.0, "op", "jitter_ms"): 10.0,
    (0.0007, "rov", "throughput_bps"): 410.0,
    (0.0007, "rov", "iat_ms_mean"): 727.0,
    (0.0007, "rov", "iat_ms_std"): 158.0,
    (0.0007, "op", "throughput_bps"): 180.0,
}
LINKS = {"rov": "bluerov->operator", "op": "operator->bluerov"}


def run(
    profile: str, ber: float, duration: float, seed: int, script: str = "teleop"
) -> dict[str, Any]:
    scenario = config.load_packaged("merbots")
    options = SimOptions(duration_s=duration, seed=seed, profile=profile, ber=ber, script=script)
    return simulate(scenario, options)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds per run")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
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
