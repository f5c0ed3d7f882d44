"""The TWINBOT mission in the multi-hop world, at reduced duration, with its targets."""

from __future__ import annotations

import itertools
from collections.abc import Callable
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
        assert rov["status_interval_s_max"] <= rov["status_interval_bound_s"], name
        assert rov["images_delivered"] > 0, name
        assert rov["command_delay_ms_mean"] > 0, name
        assert rov["undecodable_pdus"] == {"operator": 0, "rov": 0}, name


def test_a_pdu_that_does_not_decode_is_counted_in_its_rovs_report() -> None:
    """The operator broadcasts a payload no session decodes: every ROV's session drops
    it and the report says so, on the ROV's side of each section."""
    from umci.simnet.world import World
    from umci.stack.frame import BROADCAST_ADDRESS, Frame

    world = World(TWINBOT, SimOptions(duration_s=60, seed=1))
    stack = world.operator.medium.stack
    assert stack is not None
    stack.send(Frame(b"\xff", 0, BROADCAST_ADDRESS))
    rovs = world.run()["rovs"]
    assert {name: rov["undecodable_pdus"] for name, rov in rovs.items()} == {
        r.name: {"operator": 0, "rov": 1} for r in TWINBOT.rovs
    }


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


def test_no_two_transmissions_of_a_link_overlap() -> None:
    events: list[dict[str, Any]] = []
    simulate(TWINBOT, SimOptions(duration_s=300, seed=2, trace=events.append))
    by_link: dict[str, list[tuple[float, float]]] = {}
    for e in events:
        if e["event"] == "tx":
            model = TWINBOT.modem_of(e["link"])
            end = e["t"] + e["bytes"] * 8 / model.bit_rate_bps
            by_link.setdefault(e["link"], []).append((e["t"], end))
    assert set(by_link) == {"ac0", "rf1", "vlc1", "rf2"}
    for link, spans in by_link.items():
        spans.sort()
        overlaps = [(a, b) for a, b in itertools.pairwise(spans) if b[0] < a[1]]
        assert overlaps == [], link


def test_the_operators_broadcast_reaches_every_rov_once() -> None:
    from umci.simnet.world import World
    from umci.stack.frame import BROADCAST_ADDRESS, Frame
    from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu

    world = World(TWINBOT, SimOptions(duration_s=60, seed=1))
    heard: dict[str, int] = {}
    pdu = encode_operator_pdu(OperatorPdu(rit=33))  # a PDU no session sends now
    for name, rov in world.rovs.items():

        def counting(
            payloads: list[bytes],
            name: str = name,
            receive: Callable[[list[bytes]], None] = rov.receive,
        ) -> None:
            heard[name] = heard.get(name, 0) + payloads.count(pdu)
            receive(payloads)

        rov.receive = counting  # type: ignore[method-assign]
    stack = world.operator.medium.stack
    assert stack is not None
    stack.send(Frame(pdu, 0, BROADCAST_ADDRESS))
    world.run()
    assert heard == {r.name: 1 for r in TWINBOT.rovs}


def test_turbid_water_shortens_the_optical_link() -> None:
    vlc = config.MODEM_CATALOGUE["vlc"]
    assert vlc.effective_max_range_m == vlc.max_range_m
    murky = vlc.model_copy(update={"turbidity_ntu": 2.25})
    assert murky.effective_max_range_m == pytest.approx(vlc.max_range_m / 10)
    text = config.packaged_text("twinbot").replace(
        "modems: {}", "modems:\n  vlc: {turbidity_ntu: 2.25}"
    )
    report = simulate(config.parse_scenario(text), SimOptions(duration_s=120, seed=1))
    # iv1 and iv2 are 2 m apart: out of a 2 m range once they move, so frames are lost.
    assert report["links"]["iv1->iv2"]["lost"]["range"] > 0


def test_messages_on_acknowledgements_shrink_the_trunk_to_the_modems_64_bytes() -> None:
    text = config.packaged_text("twinbot").replace("modem: s2cr-burst", "modem: s2cr-ack")
    report = simulate(config.parse_scenario(text), SimOptions(duration_s=300, seed=1))
    assert report["trunk_bytes"] == 64 - 14
    assert all(entry["collisions"] == 0 for entry in report["links"].values())
    assert report["rovs"]["relay"]["status_interval_s_mean"] > 20  # 100 bit/s is slow
