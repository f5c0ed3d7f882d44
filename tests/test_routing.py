"""Routing tables from the scenario's tree, forwarding, broadcast, drops."""

from __future__ import annotations

import pytest

from umci import config
from umci.stack.frame import BROADCAST_ADDRESS
from umci.stack.routing import Hop, Route, RoutingTable

TWINBOT = config.load_packaged("twinbot")
ADDRESS = {node.name: node.address for node in TWINBOT.nodes}
TABLES = {
    node.name: RoutingTable.from_topology(TWINBOT.topology(), node.name) for node in TWINBOT.nodes
}
BY_ADDRESS = {ADDRESS[name]: table for name, table in TABLES.items()}


def test_tables_follow_the_tree() -> None:
    op, relay, iv1 = TABLES["operator"], TABLES["relay"], TABLES["iv1"]
    assert op.upstream is None
    assert op.downstream == {a: Hop("ac0", ADDRESS["relay"]) for a in (1, 2, 3, 4, 5)}
    assert relay.upstream == Hop("ac0", 0)
    assert relay.next_hop(ADDRESS["iv2"]) == Hop("rf1", ADDRESS["iv1"])
    assert relay.next_hop(ADDRESS["scout"]) == Hop("rf1", ADDRESS["inspector"])
    # iv1 sends everything that is not below it up, even to its RF neighbour.
    assert iv1.next_hop(ADDRESS["inspector"]) == Hop("rf1", ADDRESS["relay"])
    assert iv1.next_hop(0) == Hop("rf1", ADDRESS["relay"])
    assert iv1.next_hop(ADDRESS["iv2"]) == Hop("vlc1", ADDRESS["iv2"])
    assert TABLES["iv2"].downlinks == ()
    assert relay.downlinks == ("rf1",)


def carry(src: str, dst: int) -> list[str]:
    """Follow a frame hop by hop; the names of the nodes that deliver it."""
    delivered: list[str] = []
    pending: list[tuple[int, str | None]] = [(ADDRESS[src], None)]
    steps = 0
    while pending:
        at, arrived_on = pending.pop()
        table = BY_ADDRESS[at]
        route = table.route(dst, arrived_on)
        if route.deliver:
            delivered.append(next(n for n, a in ADDRESS.items() if a == at))
        for hop in route.forward:
            link = TWINBOT.link(hop.link)
            for name in link.nodes:
                address = ADDRESS[name]
                if address != at and hop.neighbour in (address, BROADCAST_ADDRESS):
                    pending.append((address, hop.link))
        steps += 1
        assert steps < 50, "the frame loops"
    return delivered


@pytest.mark.parametrize(
    ("src", "dst"),
    [("operator", "scout"), ("operator", "iv2"), ("scout", "operator"), ("iv2", "operator")],
)
def test_a_frame_reaches_its_destination_over_every_hop(src: str, dst: str) -> None:
    assert carry(src, ADDRESS[dst]) == [dst]


def test_the_operators_broadcast_reaches_every_rov_once() -> None:
    assert sorted(carry("operator", BROADCAST_ADDRESS)) == sorted(r.name for r in TWINBOT.rovs)


def test_unknown_destinations_and_bounces_are_dropped_and_counted() -> None:
    relay = RoutingTable.from_topology(TWINBOT.topology(), "relay")
    assert relay.route(9, "ac0") == Route(deliver=False, dropped="unknown")
    # A frame for the operator that came down the acoustic link would bounce.
    assert relay.route(0, "ac0") == Route(deliver=False, dropped="bounce")
    # A broadcast coming up from a child goes no further.
    assert relay.route(BROADCAST_ADDRESS, "rf1") == Route(deliver=False, dropped="bounce")
    assert relay.route(ADDRESS["scout"], "ac0").forward == (Hop("rf1", ADDRESS["inspector"]),)
    assert relay.counts == {"unknown": 1, "bounce": 2, "forwarded": 1}
    operator = RoutingTable.from_topology(TWINBOT.topology(), "operator")
    assert operator.route(BROADCAST_ADDRESS, "ac0").dropped == "bounce"
