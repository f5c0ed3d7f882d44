"""The TWINBOT mission in the multi-hop world, at reduced duration, with its targets."""

from __future__ import annotations

from typing import Any

import pytest

from umci import config
from umci.simnet.world import SimOptions, simulate

TWINBOT = config.load_packaged("twinbot")


@pytest.fixture(scope="module")
def mission() -> dict[str, Any]:
    return simulate(TWINBOT, SimOptions(duration_s=900, seed=1))


def test_every_rov_reports_and_sends_images_within_the_bound(mission: dict[str, Any]) -> None:
    rovs = mission["rovs"]
    assert {name: r["hops"] for name, r in rovs.items()} == {
        "relay": 1, "iv1": 2, "iv2": 3, "inspector": 2, "scout": 3,
    }  # fmt: skip
    for name, rov in rovs.items():
        assert rov["status_interval_s_max"] <= 1.5 * rov["status_interval_bound_s"], name
        assert rov["images_delivered"] > 0, name
        assert rov["command_delay_ms_mean"] > 0, name


def test_no_collision_on_any_link_without_bit_errors(mission: dict[str, Any]) -> None:
    links = mission["links"]
    assert {entry["link"] for entry in links.values()} == {"ac0", "rf1", "vlc1", "rf2"}
    for name, entry in links.items():
        assert entry["collisions"] == 0, name
        assert entry["lost"] == {"ber": 0, "collision": 0, "range": 0, "overflow": 0}, name
        assert 0 < entry["utilization"] < 1, name
    assert all(drops == 0 for drops in mission["queue_drops"].values())


def test_the_formation_orders_are_all_done(mission: dict[str, Any]) -> None:
    orders = mission["orders"]
    assert orders["iv1"]["done"] == orders["iv2"]["done"] >= 5  # settings and GoTo legs
    for name, entry in orders.items():
        assert entry["failed"] == 0, name
        assert entry["accepted"] == entry["done"], name
    assert all(r["losses"] == 0 for r in mission["recovery"].values())


def test_a_relay_that_loses_its_link_takes_its_subtree_down_and_back() -> None:
    report = simulate(TWINBOT, SimOptions(duration_s=300, seed=1, script="relay-loss"))
    recovery = report["recovery"]
    for name in ("inspector", "scout"):  # the relay that drove off and the ROV below it
        assert recovery[name]["losses"] >= 1, name
        assert recovery[name]["recovered"] == recovery[name]["losses"], name
    for name in ("relay", "iv1", "iv2"):  # the other branch never noticed
        assert recovery[name]["losses"] == 0, name
    assert report["links"]["relay->inspector"]["lost"]["range"] > 0
    # Both came back: the operator hears them after the drive.
    assert report["rovs"]["scout"]["images_delivered"] > 0


def test_same_seed_same_multi_hop_report() -> None:
    runs = [simulate(TWINBOT, SimOptions(duration_s=120, seed=4)) for _ in range(2)]
    for run in runs:
        run.pop("wall_seconds")
    assert runs[0] == runs[1]
