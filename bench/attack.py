"""An hour of TWINBOT under attack, with and without frame authentication.

    python bench/attack.py [--scenario twinbot] [--link ac0] [--duration 3600] [--seed 1]
                           [--rate 1.0]

Runs the scenario's mission four times with the same seed: plain and authenticated
(a fresh random key, as ``umci sim --secure``), each without and with an attacker on
the link (``umci sim --attack LINK``: random frames, frames forged with a wrong key,
bit-flipped copies, one-bit copies that repair mends, replays at once and, in a run
shorter than two hours, half the run later). It prints:

* what the attacker's frames became at the link's receivers, by kind (the report's
  ``attack`` section): accepted (``of them own``: the receiver's own frames reflected
  back to it), first copies of genuine frames the receiver had lost (``late``), refused
  by cause, never checked (another node's), lost on the air;
* what the legitimate traffic lost to it, beside the run without the attacker: the
  attacked link's frames received and lost to collisions, the images and orders the
  operator got, the status interval (mean of the ROVs, and the longest silence).

The target is 0 forged or replayed frames accepted by the authenticated swarm; the
plain swarm's row says what it took instead.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from umci import config
from umci.config.security import new_key, write_key_file
from umci.models.attacker import Kind
from umci.simnet.world import SimOptions, simulate


def legitimate(report: dict[str, Any], link: str) -> dict[str, float]:
    """What the operator got, and what the attacked link carried, in one run."""
    directions = [d for d in report["links"].values() if d.get("link", link) == link]
    rovs = report.get("rovs", {})
    intervals = [r["status_interval_s_mean"] for r in rovs.values()]
    return {
        "received": sum(d["frames_received"] for d in directions),
        "collisions": sum(d["lost"]["collision"] for d in directions),
        "images": sum(i["delivered"] for i in report["images"].values()),
        "orders_done": sum(o["done"] for o in report["orders"].values()),
        "status_mean_s": sum(intervals) / len(intervals) if intervals else 0.0,
        "status_max_s": max((r["status_interval_s_max"] for r in rovs.values()), default=0.0),
    }


def attack_table(title: str, section: dict[str, Any]) -> None:
    print(f"{title}: {section['injected']} frames injected ({section['airtime_share']:.0%} "
          f"of the air), {section['heard']} heard, {section['replays_dropped']} replays "
          f"dropped; each frame counted at each of its {section['receivers_count']} "
          "receivers:")  # fmt: skip
    causes = list(section["rejected"])
    print(
        "| kind | injected | accepted | of them own | late | "
        + " | ".join(causes)
        + " | ignored | lost |"
    )
    print("|---" * (7 + len(causes)) + "|")
    for kind in Kind:
        row = section["by_kind"][kind.value]
        lost = sum(row["lost"].values()) + row["in_flight"]
        print(
            f"| {kind.value} | {row['injected']} | {row['accepted']} | {row['reflected']} | "
            f"{row['late_originals']} | "
            + " | ".join(str(row["rejected"][c]) for c in causes)
            + f" | {row['ignored']} | {lost} |"
        )
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="twinbot", help="a packaged scenario (twinbot)")
    parser.add_argument("--link", default="ac0", help="the link attacked (ac0)")
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds per run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=1.0, help="the attack's share of the rate")
    args = parser.parse_args()
    from umci.models.attacker import AttackParams

    params = AttackParams(rate=args.rate, late_s=min(3600.0, args.duration / 2))
    plain_scenario = config.load_packaged(args.scenario)
    results: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="umci-bench-key-") as directory:
        key_file = Path(directory) / "frames.key"
        write_key_file(key_file, new_key())
        secure_scenario = config.with_security(plain_scenario, key_file)
        for name, scenario in (("plain", plain_scenario), ("authenticated", secure_scenario)):
            for attacked in (False, True):
                options = SimOptions(
                    duration_s=args.duration,
                    seed=args.seed,
                    attack=(args.link,) if attacked else (),
                    attack_params=params if attacked else None,
                )
                results[f"{name}{' attacked' if attacked else ''}"] = simulate(scenario, options)
    print(f"{args.scenario}, {args.duration:g} s, seed {args.seed}, attacker on {args.link} at "
          f"{args.rate:g} of its bit rate, late replays {params.late_s:g} s later\n")  # fmt: skip
    for name in ("plain", "authenticated"):
        attack_table(name, results[f"{name} attacked"]["attack"][args.link])
    print(f"| run | {args.link} frames received | collisions | images | orders done | "
          "status interval mean | longest |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name, report in results.items():
        f = legitimate(report, args.link)
        print(
            f"| {name} | {f['received']:g} | {f['collisions']:g} | {f['images']:g} | "
            f"{f['orders_done']:g} | {f['status_mean_s']:.2f} s | {f['status_max_s']:.1f} s |"
        )


if __name__ == "__main__":
    main()
