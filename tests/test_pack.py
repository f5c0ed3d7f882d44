"""``umci pack`` and ``umci swarm --pack``: several simulated members in one process.

The members of a pack run the code of their own commands on one Zenoh session: a
packed swarm must carry the same traffic as one process per member, with a handful of
processes, and a pack refuses what its scenario does not have before anything starts.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import free_port
from tests.helpers import ROOT, run_umci, wait_for_images
from umci import config, keys
from umci.runtime import messages
from umci.runtime.children import SwarmOptions
from umci.runtime.swarm import Swarm
from umci.runtime.zsession import open_session

TWINBOT = config.load_packaged("twinbot")


def test_pack_processes_needs_pack_and_a_positive_count() -> None:
    for args in (["--pack-processes", "2"], ["--pack", "--pack-processes", "0"]):
        result = run_umci("swarm", *args, "--duration", "1", "--no-console")
        assert result.returncode == 2, result.stderr
        assert "--pack-processes" in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.parametrize(
    ("args", "says"),
    [
        ([], "nothing to run"),
        (["--link", "rf9/iv1"], "rf9"),
        (["--link", "rf1"], "expected LINK/NODE"),
        (["--link", "vlc1/scout"], "not on link"),
        (["--vehicle", "operator"], "no simulated vehicle"),
        (["--node", "nobody"], "nobody"),
        (["--node", "iv1", "--node", "iv1"], "given twice: node iv1"),
    ],
)
def test_a_pack_refuses_what_its_scenario_does_not_have(args: list[str], says: str) -> None:
    # A port nobody listens on: the pack must refuse before it opens a session.
    result = run_umci("pack", *args, "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert result.returncode == 2, result.stderr
    assert says in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_a_packed_swarm_has_a_process_per_kind_and_the_nodes_dealt_among_n(
    tmp_path: Path,
) -> None:
    swarm = Swarm(TWINBOT, tmp_path / "s.yaml", "tcp/127.0.0.1:1", tmp_path, SwarmOptions(pack=2))
    names = [child.name for child in swarm.children]
    assert names == ["router", "simnet", "links", "vehicles", "nodes 1", "nodes 2"]
    by_name = {child.name: child.args for child in swarm.children}
    packed_nodes = [
        arg
        for name in ("nodes 1", "nodes 2")
        for option, arg in zip(by_name[name], by_name[name][1:], strict=False)
        if option == "--node"
    ]
    assert sorted(packed_nodes) == sorted(node.name for node in TWINBOT.nodes)
    links = by_name["links"]
    assert links.count("--link") == sum(len(link.nodes) for link in TWINBOT.links)
    assert by_name["vehicles"].count("--vehicle") == len(TWINBOT.rovs)
    # Only the nodes use the image coder, and they leave its compile to the swarm.
    waiting = [c.name for c in swarm.children if "--wait-for-coder" in c.args]
    assert waiting == ["nodes 1", "nodes 2"]


@pytest.mark.realtime
def test_a_packed_twinbot_swarm_carries_every_rovs_statuses_and_images(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [sys.executable, "-m", "umci", "swarm", "--pack", "--pack-processes", "2", "--no-console",
         "--duration", "150", "--json",
         "--listen", endpoint, "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    # The operator's events: a ROV node that comes up after the operator watches the
    # tokens is said up, with the ROVs its start cut off (itself and those below it).
    events: list[dict[str, Any]] = []
    session = open_session(connect=[endpoint])  # waits for the swarm's router
    subscriber = session.declare_subscriber(
        f"{keys.swarm_prefix('twinbot')}/rov/*/events",
        lambda sample: events.append(messages.unpack(sample.payload.to_bytes())),
    )
    try:
        # Stopped by Ctrl-C once every ROV's image came, as a user would.
        addresses = {rov.address for rov in TWINBOT.rovs}
        assert wait_for_images(endpoint, "twinbot", addresses, timeout=140)
        swarm.send_signal(signal.SIGINT)
        out, err = swarm.communicate(timeout=60)
    finally:
        subscriber.undeclare()
        session.close()
        if swarm.poll() is None:
            swarm.kill()
    assert swarm.returncode == 0, err
    report = json.loads(out)
    up = [e for e in events if e["event"] == "node_up"]
    assert up, events
    below = {
        "relay": ["relay", "iv1", "iv2", "inspector", "scout"],
        "iv1": ["iv1", "iv2"],
        "iv2": ["iv2"],
        "inspector": ["inspector", "scout"],
        "scout": ["scout"],
    }
    for event in up:
        assert event["cuts_off"] == below[event["node"]], event
    assert report["restarts"] == {}
    for name, rov in report["rovs"].items():
        assert rov["first_status_s"] is not None, name
        assert rov["images_delivered"] >= 1, name
    assert all(plugin["state"] == "up" for plugin in report["plugins"].values())
    assert len(report["plugins"]) == sum(len(link.nodes) for link in TWINBOT.links)
    # Each member logs under its own name, and printed its line whole.
    nodes_log = (tmp_path / "nodes-1.log").read_text() + (tmp_path / "nodes-2.log").read_text()
    for node in TWINBOT.nodes:
        assert f"umci node: {node.name} ({node.role.value})" in nodes_log, node.name
    for line in nodes_log.splitlines():
        assert line.count("umci node:") <= 1, line
    vehicles_log = (tmp_path / "vehicles.log").read_text()
    for rov in TWINBOT.rovs:
        assert f"vehicle {rov.name} " in vehicles_log, rov.name  # the thread's name
