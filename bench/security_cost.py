"""What frame authentication costs the default profile: image goodput and command delay.

    python bench/security_cost.py [--duration 3600] [--seed 1]

Runs MERBOTS (one S100 link, the fixed cycle) and TWINBOT (five ROVs over acoustic,
RF and optical links) with the mission script, without and with authentication (a
fresh random key, the default 3-byte tag and 1-byte counter, as ``umci sim
--secure``), and prints per ROV the image goodput and the command delay of both
runs beside the bounds the security issue allows:

* goodput within ``(tag + counter) / frame bytes`` of the plain run, ``frame bytes``
  being the ROV frame that carries a full trunk (the literal bound), and, since every
  exchange carries one authenticated frame each way and only the ROV's holds image
  bytes, within the trailers' share of the exchange's bytes (operator frame and ROV
  frame);
* command delay within the air time of ``tag + counter`` bytes: once on one link, and
  once per hop of the ROV's path on a multi-hop one (each hop carries the trailer).

On the fixed cycle a command waits for nothing but its own frame, so its delay grows
by its own trailer's air time. In a multi-hop TDMA it waits for the exchange under
way, and every frame of that exchange carries a trailer too (up to one per ROV of the
slave's subtree): its delay grows by those trailers' air time as well, which the
per-command bound does not count.

MERBOTS' command delay is the operator->ROV link delay (as bench/table4.py reads it),
TWINBOT's the report's ``command_delay_ms_mean`` (as bench/twinbot.py reads it).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from umci import config
from umci.simnet.world import SimOptions, simulate
from umci.stack.plan import Plan
from umci.stack.profile import DEFAULT
from umci.stack.topology import airtime_s

TRAILER_BYTES = 4  # the default tag (3) and counter (1)


def figures(name: str, report: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """Per ROV: (image goodput in bit/s, command delay in ms)."""
    if "rovs" not in report:  # one link: the fixed cycle sends each command at once
        delay = report["links"]["operator->bluerov"]["delay_ms_mean"]
        return {rov: (img["goodput_bps"], delay) for rov, img in report["images"].items()}
    return {
        rov: (entry["image_goodput_bps"], entry["command_delay_ms_mean"])
        for rov, entry in report["rovs"].items()
    }


def bounds(scenario: config.Scenario, rov: str, trunk: int) -> tuple[float, float, float]:
    """(goodput loss per frame, per exchange; delay allowed in ms) for ``rov``."""
    plan = Plan(scenario.topology(), DEFAULT)
    rov_frame = DEFAULT.rov_frame_max(trunk)
    per_frame = TRAILER_BYTES / rov_frame
    per_exchange = 2 * TRAILER_BYTES / (rov_frame + DEFAULT.operator_frame_max())
    delay = sum(
        airtime_s(plan.models[hop.link], TRAILER_BYTES, packets=0) for hop in plan.hops(rov)
    )
    return per_frame, per_exchange, delay * 1000


def compare(name: str, duration: float, seed: int, keys: Path) -> None:
    scenario = config.load_packaged(name)
    options = SimOptions(duration_s=duration, seed=seed)
    plain = simulate(scenario, options)
    secure = simulate(config.with_fresh_key(scenario, keys), options)
    rejected = sum(sum(n["rejected"].values()) for n in secure["auth"].values())
    print(f"{name}, {plain['sim_seconds']:g} s, seed {seed}: trunk {plain['trunk_bytes']} B "
          f"plain, {secure['trunk_bytes']} B authenticated; frames refused on the clean "
          f"channel: {rejected}")  # fmt: skip
    if "cycle_ms" in plain:
        print(f"cycle {plain['cycle_ms']:g} ms plain, {secure['cycle_ms']:g} ms authenticated")
    print()
    print("| ROV | goodput plain | authenticated | loss | bound frame / exchange | holds | "
          "command delay plain | authenticated | added | bound | holds |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    before, after = figures(name, plain), figures(name, secure)
    trunk = plain["trunk_bytes"]
    for rov, (goodput, delay) in before.items():
        goodput_auth, delay_auth = after[rov]
        per_frame, per_exchange, allowed = bounds(scenario, rov, trunk)
        loss = 1 - goodput_auth / goodput if goodput else 0.0
        added = delay_auth - delay
        holds = "yes" if loss <= per_frame else "exchange only" if loss <= per_exchange else "no"
        print(
            f"| {rov} | {goodput:g} bit/s | {goodput_auth:g} bit/s | {loss:.1%} | "
            f"{per_frame:.1%} / {per_exchange:.1%} | {holds} | {delay:g} ms | {delay_auth:g} ms "
            f"| {added:+.1f} ms | {allowed:.1f} ms | {'yes' if added <= allowed else 'no'} |"
        )
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="virtual seconds per run")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="umci-bench-key-") as directory:
        for name in ("merbots", "twinbot"):
            keys = Path(directory) / name  # a key file is never overwritten: one each
            keys.mkdir()
            compare(name, args.duration, args.seed, keys)


if __name__ == "__main__":
    main()
