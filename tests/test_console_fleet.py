"""The console's model of the fleet and its sticks pacing, without any I/O."""

from __future__ import annotations

import json
from typing import Any

import pytest

from umci import config, keys
from umci.agents.commands import CommandError
from umci.codecs import debt
from umci.console.fleet import Fleet
from umci.console.teleop import NEUTRAL, Pacer, Sticks
from umci.runtime import messages

SCENARIO = config.load_default()  # TWINBOT: five ROVs, four links


def _fleet() -> Fleet:
    return Fleet(SCENARIO)


def _status(**fields: Any) -> bytes:
    base = {"x_m": 1.0, "y_m": 2.0, "z_m": 3.0, "heading_deg": 90, "armed": False,
            "mode": "manual", "interval_typical_s": 2.9, "interval_bound_s": 9.0}  # fmt: skip
    return messages.pack({**base, **fields})


def test_a_status_updates_its_rov_and_its_track() -> None:
    fleet = _fleet()
    iv2 = SCENARIO.node("iv2").address
    out = fleet.on_sample(keys.rov_status("twinbot", iv2), _status(), 10.0)
    assert out == [{"type": "status", "rov": "iv2", "status": messages.unpack(_status()),
                    "received": 10.0}]  # fmt: skip
    fleet.on_sample(keys.rov_status("twinbot", iv2), _status(x_m=1.01), 11.0)  # < 5 cm
    fleet.on_sample(keys.rov_status("twinbot", iv2), _status(x_m=2.0), 12.0)
    rov = fleet.snapshot(12.0)["rovs"]["iv2"]
    assert rov["track"] == [[1.0, 2.0], [2.0, 2.0]]
    assert rov["received"] == 12.0
    assert rov["hops"] == SCENARIO.hops("iv2")
    assert rov["parent"] == "iv1"
    json.dumps(fleet.snapshot(12.0))  # the page gets all of it as JSON


def test_an_image_carries_its_png_and_the_settings_its_header_says() -> None:
    fleet = _fleet()
    stream = debt.WARM_UP_STREAM
    info = debt.read_header(stream)
    png = b"\x89PNG\r\n\x1a\n" + b"\0" * 10
    payload = messages.pack({"sequence": 4, "complete": True, "debt": stream, "png": png})
    (message,) = fleet.on_sample(keys.rov_image("twinbot", 1), payload, 5.0)
    image = message["image"]
    assert image["png"].startswith("data:image/png;base64,")
    assert image["bytes"] == len(stream)
    assert image["coded"] == {
        "width": info.width, "height": info.height, "colour": info.colour,
        "roi": [list(r) for r in info.roi], "roi_shift": info.roi_shift,
    }  # fmt: skip
    assert fleet.snapshot(5.0)["rovs"]["relay"]["strip"] == [{"sequence": 4, "png": image["png"]}]
    # A prefix without a PNG (the worker failed on it) is still shown as bytes received.
    payload = messages.pack({"sequence": 5, "complete": False, "debt": stream[:20], "png": None})
    (message,) = fleet.on_sample(keys.rov_image("twinbot", 1), payload, 6.0)
    assert message["image"]["png"] is None
    assert message["image"]["bytes"] == 20


def test_orders_set_the_budget_and_failures_are_alerts() -> None:
    fleet = _fleet()
    key = keys.rov_orders("twinbot", 1)
    settings = {"type": "image_settings", "roi": [0, 0, 0, 0], "shift": 0, "mono": True,
                "size_bytes": 1200}  # fmt: skip
    fleet.on_sample(key, messages.pack({"ticket": 3, "order": settings, "state": "accepted",
                                        "reason": "", "t": 1.0}), 1.0)  # fmt: skip
    out = fleet.on_sample(key, messages.pack({"ticket": 4, "order": {"type": "goto"},
                                              "state": "failed", "reason": "timed out",
                                              "t": 2.0}), 2.0)  # fmt: skip
    assert [m["type"] for m in out] == ["order", "alert"]
    assert out[1]["alert"]["level"] == "error"
    assert "timed out" in out[1]["alert"]["text"]
    rov = fleet.snapshot(2.0)["rovs"]["relay"]
    assert rov["budget_bytes"] == 1200
    assert [o["ticket"] for o in rov["orders"]] == [4, 3]  # newest first


def test_events_count_losses_restarts_and_recoveries() -> None:
    fleet = _fleet()
    key = keys.rov_events("twinbot", SCENARIO.node("scout").address)
    for event in ({"event": "link_lost", "silent_s": 20.0, "bound_s": 18.0},
                  {"event": "link_restored", "silent_s": 25.0},
                  {"event": "node_up", "node": "scout", "cuts_off": ["scout"]},
                  {"event": "recovered"}):  # fmt: skip
        (alert,) = fleet.on_sample(key, messages.pack({**event, "t": 0.0}), 1.0)
        assert alert["alert"]["rov"] == "scout"
    rov = fleet.snapshot(1.0)["rovs"]["scout"]
    assert (rov["link_losses"], rov["restarts"], rov["recoveries"]) == (1, 1, 1)
    assert len(fleet.alerts) == 4


@pytest.mark.parametrize(
    "payload",
    [b"", b"\xc1", messages.pack({"x_m": b"\x00" * 10, "mode": float("nan")}),
     b"\x91\x01", messages.pack({"event": "reboot"}), messages.pack({"ticket": "one"})],
)  # fmt: skip
def test_anything_anyone_puts_on_the_keys_is_dropped_or_made_safe(payload: bytes) -> None:
    fleet = _fleet()
    for key in (keys.rov_status("twinbot", 1), keys.rov_image("twinbot", 1),
                keys.rov_orders("twinbot", 1), keys.rov_events("twinbot", 1),
                keys.gpli_state("twinbot", "relay", "ac0")):  # fmt: skip
        out = fleet.on_sample(key, payload, 1.0)
        json.dumps(out, allow_nan=False)
    json.dumps(fleet.snapshot(1.0), allow_nan=False)
    # A ROV address the scenario does not have, another swarm's key: nothing.
    assert fleet.on_sample(keys.rov_status("twinbot", 14), _status(), 1.0) == []
    assert fleet.on_sample(keys.rov_status("other", 1), _status(), 1.0) == []


def test_the_channel_figures_go_to_their_link() -> None:
    fleet = _fleet()
    report = {"links": {"operator->relay": {"link": "ac0", "utilization": 0.5,
                                            "lost": {"ber": 2, "collision": 0}},
                        "nobody->nowhere": {"utilization": 1.0}}}  # fmt: skip
    (message,) = fleet.on_stats(report)
    links = {link["name"]: link for link in message["links"]}
    assert links["ac0"]["stats"] == [{"direction": "operator->relay", "utilization": 0.5,
                                      "lost_ber": 2.0, "lost_collision": 0.0}]  # fmt: skip
    assert all(link["stats"] is None for name, link in links.items() if name != "ac0")


def test_sticks_go_once_per_interval_the_latest_winning_and_neutral_at_once() -> None:
    pacer = Pacer()
    ahead, left, right = Sticks(x=1.0), Sticks(y=-1.0), Sticks(y=1.0)
    assert pacer.offer(ahead, 0.0, 2.0) == ahead  # the first goes at once
    assert pacer.offer(left, 0.5, 2.0) is None  # waits for the next slot...
    assert pacer.offer(right, 1.0, 2.0) is None  # ...where the latest replaces it
    assert pacer.due_at(2.0) == 2.0
    assert pacer.due(1.9, 2.0) is None
    assert pacer.due(2.0, 2.0) == right
    assert pacer.offer(right, 2.5, 2.0) is None  # the same sticks again: nothing
    assert pacer.offer(NEUTRAL, 2.6, 2.0) == NEUTRAL  # stopping never waits
    assert pacer.due_at(2.0) is None


@pytest.mark.parametrize("bad", [{"x": True}, {"x": "1"}, {"x": 1.5}, {"r": float("nan")}])
def test_sticks_are_checked_as_the_velocity_command_is(bad: dict[str, object]) -> None:
    with pytest.raises(CommandError, match=next(iter(bad))):
        Sticks.from_message(bad)


def test_a_status_before_the_autopilots_position_draws_no_track() -> None:
    fleet = _fleet()
    fleet.on_sample(keys.rov_status("twinbot", 1), _status(x_m=0, y_m=0, z_m=0), 1.0)
    fleet.on_sample(keys.rov_status("twinbot", 1), _status(x_m=150.0, y_m=0.0, z_m=25.0), 2.0)
    assert fleet.snapshot(2.0)["rovs"]["relay"]["track"] == [[150.0, 0.0]]


@pytest.mark.parametrize(
    "text",
    ['{"type": "command", "rov": [], "command": "goto"}',
     '{"type": "command", "rov": "relay", "command": {"a": 1}}',
     '{"type": "sticks", "rov": {"x": 1}}', "[" * 5000, "not json", '"a string"',
     '{"type": "command", "rov": "relay", "command": "velocity", "args": {"x": 1}}',
     '{"type": "sticks", "rov": "relay", "x": 0.5}', '{"type": "dance", "rov": "relay"}'],
)  # fmt: skip
def test_a_browsers_bad_message_gets_a_refusal_and_nothing_else(text: str) -> None:
    """Each is answered with one error reply; none raises (which would drop the
    browser's connection) or reaches the operator."""
    from umci.console.server import Client, Console

    console = Console(_fleet())
    client = Client("c1", None)  # type: ignore[arg-type]  # replies only go to its queue
    console.clients[client.id] = client
    console._from_browser(client, text)
    (reply,) = [json.loads(client.queue.get_nowait()) for _ in range(client.queue.qsize())]
    assert reply["type"] == "reply"
    assert reply["ok"] is False
    assert reply["error"]
