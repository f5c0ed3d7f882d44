"""The virtual-time simulator on the MERBOTS scenario: determinism, losses, orders, recovery.

The command runs the embedded TWINBOT when given no scenario, so the tests of MERBOTS name
deploy/merbots.yaml.
"""

from __future__ import annotations

import json

import pytest

from tests.helpers import run_umci
from umci import config
from umci.assembly.rov_core import ModelPilot, RovCore
from umci.errors import ConfigError
from umci.models.vehicle import Vehicle
from umci.simnet.scheduler import Scheduler
from umci.simnet.world import SimOptions, simulate
from umci.stack.cycle import OneLink
from umci.stack.operator_session import OperatorSession
from umci.stack.profile import DEFAULT
from umci.stack.rov_pdu import decode_rov_pdu

MERBOTS = config.load_packaged("merbots")


def without_wall_time(report: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in report.items() if k != "wall_seconds"}


@pytest.fixture(scope="module")
def mission() -> dict[str, object]:
    """Five minutes of the scripted mission, default profile, BER 0."""
    return simulate(MERBOTS, SimOptions(duration_s=300, seed=1))


def test_same_seed_same_report() -> None:
    a = simulate(MERBOTS, SimOptions(duration_s=120, seed=5, ber=0.0007))
    b = simulate(MERBOTS, SimOptions(duration_s=120, seed=5, ber=0.0007))
    c = simulate(MERBOTS, SimOptions(duration_s=120, seed=6, ber=0.0007))
    assert json.dumps(without_wall_time(a)) == json.dumps(without_wall_time(b))
    assert json.dumps(without_wall_time(a)) != json.dumps(without_wall_time(c))


def test_report_schema(mission: dict[str, object]) -> None:
    assert set(mission) >= {
        "scenario", "profile", "seed", "sim_seconds", "wall_seconds",
        "links", "images", "orders", "recovery",
    }  # fmt: skip
    links = mission["links"]
    assert isinstance(links, dict)
    assert set(links) == {"operator->bluerov", "bluerov->operator"}
    for link in links.values():
        assert set(link) >= {
            "throughput_bps", "delay_ms_mean", "jitter_ms", "iat_ms_mean", "iat_ms_std",
            "frames_sent", "frames_received", "lost",
        }  # fmt: skip
        assert set(link["lost"]) == {"ber", "collision", "range", "overflow"}


def test_mission_orders_are_accepted_done_or_cancelled(mission: dict[str, object]) -> None:
    orders = mission["orders"]["bluerov"]  # type: ignore[index]
    assert orders["failed"] == 0
    assert orders["cancelled"] == 1
    assert orders["accepted"] >= 6
    assert orders["done"] == orders["accepted"] - orders["cancelled"]
    assert mission["images"]["bluerov"]["delivered"] > 10  # type: ignore[index]


def test_driving_out_of_range_loses_the_link_and_recovery_brings_it_back(
    mission: dict[str, object],
) -> None:
    recovery = mission["recovery"]["bluerov"]  # type: ignore[index]
    assert recovery["losses"] >= 1
    assert recovery["recovered"] == recovery["losses"]
    assert 0 < recovery["time_lost_s"] / recovery["losses"] < 15
    assert mission["links"]["operator->bluerov"]["lost"]["range"] > 0  # type: ignore[index]


def test_bit_errors_are_counted_and_cost_throughput() -> None:
    clean = simulate(MERBOTS, SimOptions(duration_s=120, seed=2, ber=0.0))
    noisy = simulate(MERBOTS, SimOptions(duration_s=120, seed=2, ber=0.002))
    up_clean, up_noisy = clean["links"]["bluerov->operator"], noisy["links"]["bluerov->operator"]
    assert up_clean["lost"]["ber"] == 0
    assert up_noisy["lost"]["ber"] > 10
    assert up_noisy["throughput_bps"] < up_clean["throughput_bps"]


def test_the_paper_profile_cannot_relay() -> None:
    with pytest.raises(ConfigError, match="carry no addresses"):
        simulate(config.load_default(), SimOptions(duration_s=1, profile="paper"))


def test_umci_sim_command(tmp_path) -> None:  # type: ignore[no-untyped-def]
    trace = tmp_path / "trace.jsonl"
    result = run_umci(
        "sim", "deploy/merbots.yaml", "--duration", "60", "--profile", "paper", "--json",
        "--trace", str(trace),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["profile"] == "paper"
    assert report["links"]["operator->bluerov"]["iat_ms_mean"] == pytest.approx(640, abs=1)
    events = [json.loads(line) for line in trace.read_text().splitlines()]
    assert {"tx", "rx"} <= {e["event"] for e in events}
    text = run_umci("sim", "deploy/merbots.yaml", "--duration", "30")
    assert text.returncode == 0
    assert "bluerov->operator" in text.stdout


def test_umci_sim_runs_the_embedded_twinbot_with_no_scenario() -> None:
    """Like umci swarm and umci config show: no file means the embedded TWINBOT."""
    default = run_umci("sim", "--duration", "30", "--json")
    named = run_umci("sim", "deploy/twinbot.yaml", "--duration", "30", "--json")
    assert default.returncode == named.returncode == 0, default.stderr + named.stderr
    assert default.stderr == ""  # the embedded scenario warns of nothing
    report = json.loads(default.stdout)
    assert report["scenario"] == "twinbot"
    assert without_wall_time(report) == without_wall_time(json.loads(named.stdout))
    assert "TWINBOT" in run_umci("sim", "--help").stdout


def test_default_profile_beats_the_paper_at_the_papers_bit_error_rate() -> None:
    # The benchmark (bench/table4.py) measures an hour; ten minutes keep the test quick.
    runs = {
        p: simulate(
            MERBOTS, SimOptions(duration_s=600, seed=3, profile=p, ber=0.0007, script="teleop")
        )
        for p in ("paper", "default")
    }
    paper, default = runs["paper"], runs["default"]
    ratio = default["images"]["bluerov"]["goodput_bps"] / paper["images"]["bluerov"]["goodput_bps"]
    assert ratio >= 2.5  # the target (docs/simulator.md); 2.55x over an hour
    assert default["cycle_ms"] <= paper["cycle_ms"] == 640
    assert default["frames_repaired"] > 0


def test_an_order_to_an_unreachable_rov_fails_by_timeout() -> None:
    text = config.packaged_text("merbots").replace(
        "pose: {north_m: 2, east_m: 0, down_m: 1", "pose: {north_m: 9, east_m: 0, down_m: 1"
    )
    far = config.parse_scenario(text)
    report = simulate(far, SimOptions(duration_s=120, seed=1))
    orders = report["orders"]["bluerov"]
    assert orders["accepted"] == 0
    assert orders["failed"] >= 1
    assert report["links"]["operator->bluerov"]["lost"]["range"] > 0


def test_bulk_mode_gives_images_most_of_the_bit_rate_at_the_papers_bit_error_rate() -> None:
    # The benchmark measures an hour (bench/table4.py); twenty minutes keep it quick.
    report = simulate(
        MERBOTS, SimOptions(duration_s=1200, seed=1, profile="default", ber=0.0007, script="bulk")
    )
    bit_rate = MERBOTS.modem_of("rf0").bit_rate_bps
    assert report["images"]["bluerov"]["goodput_bps"] >= 0.6 * bit_rate
    assert report["recovery"]["bluerov"]["losses"] == 0


def test_bulk_bursts_never_collide_without_bit_errors() -> None:
    report = simulate(MERBOTS, SimOptions(duration_s=600, seed=2, ber=0.0, script="bulk"))
    assert all(link["lost"]["collision"] == 0 for link in report["links"].values())
    assert report["images"]["bluerov"]["delivered"] >= 20


def test_the_first_reply_carries_a_trunk_before_the_autopilot_knows_the_position() -> None:
    """In real time the autopilot reports its first position a while after the ROV
    starts, and the operator may poll before that: the reply must carry a trunk as in
    virtual time, not a bare status (a 21-byte frame whose short delay doubled the ROV's
    delay jitter in bench/realtime.py)."""

    class NoPositionYet(ModelPilot):
        position_known = False

    node = MERBOTS.node("bluerov")
    link = OneLink(DEFAULT, MERBOTS.modem_of("rf0").link_model())
    scheduler = Scheduler()
    sent: list[list[bytes]] = []
    rov = RovCore(
        scheduler, node, link.rov_params(), seed=1, send=sent.append, log=lambda _: None,
        pilot=NoPositionYet(Vehicle(node.pose.position(), node.pose.yaw_deg)),
    )  # fmt: skip
    scheduler.run(0.5)  # the ROV has been up for a few vehicle steps: no poll yet
    poll = OperatorSession(link.operator_params()).next_pdu(scheduler.now)
    assert poll is not None
    rov.receive([poll])
    (reply,) = sent[-1]
    assert decode_rov_pdu(reply).trunk
