"""The TWINBOT mission for an hour in virtual time: per-ROV figures, per-link figures, speed.

    python bench/twinbot.py [--duration 3600] [--seed 1] [--ber 0]

Runs the packaged TWINBOT scenario (an operator and five ROVs over acoustic, RF and
optical links, two of them three hops away) with the mission script, then the
relay-loss script, and prints Markdown tables: per ROV its hops, status interval
(mean, max, the bound the MAC guarantees and the ratio to it), command delay and
image goodput; per link its utilization and collisions; and the wall time.
"""

from __future__ import annotations

import argparse
from typing import Any

from umci import config
from umci.simnet.world import SimOptions, simulate


def run(script: str, duration: float, seed: int, ber: float) -> dict[str, Any]:
    options = SimOptions(duration_s=duration, seed=seed, ber=ber, script=script)
    return simulate(config.load_packaged("twinbot"), options)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds per run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--ber", type=float, default=0.0, help="bit error rate on every link")
    args = parser.parse_args()
    report = run("mission", args.duration, args.seed, args.ber)
    print(f"TWINBOT mission, {report['sim_seconds']:g} s, seed {args.seed}, BER {args.ber:g}:")
    print()
    print("| ROV | hops | status every (mean) | max | bound | max / bound | "
          "command delay | images | image goodput |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rov in report["rovs"].items():
        ratio = rov["status_interval_s_max"] / rov["status_interval_bound_s"]
        print(
            f"| {name} | {rov['hops']} | {rov['status_interval_s_mean']:.2f} s | "
            f"{rov['status_interval_s_max']:.2f} s | {rov['status_interval_bound_s']:.1f} s | "
            f"{ratio:.2f} | {rov['command_delay_ms_mean'] / 1000:.2f} s | "
            f"{rov['images_delivered']} | {rov['image_goodput_bps']:g} bit/s |"
        )
    print()
    print("| link | utilization | collisions | frames lost (ber, range) |")
    print("|---|---|---|---|")
    seen: dict[str, list[int]] = {}
    for entry in report["links"].values():
        lost = seen.setdefault(entry["link"], [0, 0, entry["utilization"], entry["collisions"]])
        lost[0] += entry["lost"]["ber"]
        lost[1] += entry["lost"]["range"]
    for link, (ber, out, utilization, collisions) in seen.items():
        print(f"| {link} | {utilization:.1%} | {collisions} | {ber}, {out} |")
    orders = report["orders"]
    done = sum(o["done"] for o in orders.values())
    failed = sum(o["failed"] for o in orders.values())
    speed = report["sim_seconds"] / report["wall_seconds"]
    print()
    print(f"Orders: {done} done, {failed} failed. Wall time {report['wall_seconds']:.1f} s "
          f"({speed:.0f}x real time).")  # fmt: skip
    loss = run("relay-loss", args.duration, args.seed, args.ber)
    print()
    print("Relay loss (the inspector drives out of its upstream link's range once per 300 s):")
    print()
    print("| ROV | link losses | recovered | time lost |")
    print("|---|---|---|---|")
    for name, rec in loss["recovery"].items():
        print(f"| {name} | {rec['losses']} | {rec['recovered']} | {rec['time_lost_s']:g} s |")


if __name__ == "__main__":
    main()
