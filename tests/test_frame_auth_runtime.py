"""Frame authentication in both runtimes: ``umci sim --secure`` and a scenario's
``security:`` block in virtual time, a relay that forwards only what it can check, and a
``umci node`` pair on Zenoh that refuses a frame forged without the key.

The cost the issue allows: a trailer of ``tag + counter`` bytes per frame. One cycle
(one exchange) carries an operator frame and a ROV frame, each with its trailer, and
only the ROV's carries image bytes; the images may lose that share of the exchange's
bytes, and one image of quantisation in a 300 s run.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import ROOT, run_umci, wait_for
from tests.test_runtime import Listener, Processes, procs  # noqa: F401 (a fixture)
from umci import config, keys
from umci.config.security import write_key_file
from umci.runtime import messages
from umci.simnet.world import SimOptions, World, simulate
from umci.stack.frame import Frame, encode_frame
from umci.stack.frame_auth import Verdict
from umci.stack.profile import DEFAULT
from umci.stack.rov_pdu import RovPdu, encode_rov_pdu
from umci.stack.status import RovStatus

MERBOTS = ROOT / "deploy" / "merbots.yaml"
DURATION_S = 300.0


def secured(tmp_path: Path, name: str) -> config.Scenario:
    """The packaged ``name`` with a ``security:`` block and a fresh key file beside it."""
    write_key_file(tmp_path / "swarm.key", secrets.token_bytes(32))
    path = tmp_path / f"{name}.yaml"
    path.write_text(config.packaged_text(name) + "\nsecurity: {key_file: swarm.key}\n")
    return config.load_scenario(path)


def exchange_share(trunk: int) -> float:
    """The trailers' share of one exchange's bytes (see the module)."""
    trailer = 4  # the default 3-byte tag and 1-byte counter
    frames = DEFAULT.operator_frame_max() + DEFAULT.rov_frame_max(trunk)
    return 2 * trailer / frames


def assert_no_rejects(report: dict[str, Any], nodes: set[str]) -> None:
    assert set(report["auth"]) == nodes
    for counts in report["auth"].values():
        assert counts["accepted"] > 0
        assert counts["rejected"] == {v.value: 0 for v in Verdict if v is not Verdict.ACCEPTED}


def test_umci_sim_secure_on_merbots_costs_the_images_no_more_than_the_trailers() -> None:
    """Teleoperation, so that both runs stay in range: the mission's drive out of range
    lasts a cycle longer or shorter as the cycles fall, which is not the trailers' cost."""
    options = SimOptions(duration_s=DURATION_S, script="teleop")
    plain = simulate(config.load_packaged("merbots"), options)
    done = run_umci(
        "sim", str(MERBOTS), "--secure", "--duration", f"{DURATION_S}", "--script", "teleop",
        "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    secure = json.loads(done.stdout)
    assert "auth" not in plain
    assert_no_rejects(secure, {"operator", "bluerov"})
    share = exchange_share(plain["trunk_bytes"])
    images = plain["images"]["bluerov"]["delivered"]
    assert secure["images"]["bluerov"]["delivered"] >= images * (1 - share) - 1
    statuses = plain["links"]["bluerov->operator"]["frames_received"]
    assert secure["links"]["bluerov->operator"]["frames_received"] >= statuses * (1 - share)
    # The key is a temporary file's, never printed.
    assert "key" not in done.stderr


def test_a_secured_twinbot_delivers_statuses_and_images_through_its_relays(
    tmp_path: Path,
) -> None:
    options = SimOptions(duration_s=DURATION_S)
    plain = simulate(config.load_packaged("twinbot"), options)
    secure = simulate(secured(tmp_path, "twinbot"), options)
    assert_no_rejects(secure, {"operator", "relay", "iv1", "iv2", "inspector", "scout"})
    share = exchange_share(plain["trunk_bytes"])
    for name, rov in plain["rovs"].items():
        got = secure["rovs"][name]
        assert got["images_delivered"] >= rov["images_delivered"] * (1 - share) - 1, name
        slower = got["status_interval_s_mean"] / rov["status_interval_s_mean"]
        assert slower <= 1 + share, name
        assert got["undecodable_pdus"] == {"operator": 0, "rov": 0}


def test_a_relay_forwards_a_checked_frame_sealed_as_it_came_and_drops_a_forged_one(
    tmp_path: Path,
) -> None:
    world = World(secured(tmp_path, "twinbot"), SimOptions(duration_s=1.0))
    operator = world.operator.medium.auth
    assert operator is not None
    relay = world.stacks["relay"]
    down = relay.links["rf1"].queue
    pdu = bytes(range(10))
    forged = Frame(pdu + secrets.token_bytes(4), 0, 2)  # for iv1, below the relay
    relay.receive("ac0", encode_frame(forged))
    assert relay.verdicts["ac0"][Verdict.TAG] == 1
    assert not down.has()
    sealed = operator.seal(Frame(pdu, 0, 2))
    relay.receive("ac0", encode_frame(sealed))
    assert relay.verdicts["ac0"][Verdict.ACCEPTED] == 1
    assert down.pop() == encode_frame(sealed)  # end to end: iv1 checks the operator's tag
    relay.receive("ac0", encode_frame(sealed))  # the same frame again: a replay
    assert relay.verdicts["ac0"][Verdict.REPLAY] == 1
    assert not down.has()


@pytest.mark.realtime
def test_an_authenticated_node_pair_refuses_a_frame_forged_without_the_key(
    procs: Processes,  # noqa: F811 (the fixture)
    tmp_path: Path,
) -> None:
    """Operator and BlueROV of MERBOTS on Zenoh, authenticated: statuses flow; a
    well-formed frame with a good CRC and a random trailer put on the operator's rx is
    refused and counted, and its status never reaches the client key; a genuine frame
    put again is refused as a replay."""
    write_key_file(tmp_path / "swarm.key", secrets.token_bytes(32))
    scenario = tmp_path / "merbots.yaml"
    scenario.write_text(MERBOTS.read_text() + "\nsecurity: {key_file: swarm.key}\n")
    common = ["--config", str(scenario), "--connect", procs.endpoint]
    procs.start("simnet", "simnet", *common)
    for node in ("operator", "bluerov"):
        procs.start(f"link-{node}", "link", "sim", *common, "--node", node, "--link", "rf0")
    for node in ("operator", "bluerov"):
        procs.start(
            f"node-{node}", "node", *common, "--name", node, "--builtin-vehicle",
            "--state-dir", str(tmp_path / "state"),
        )  # fmt: skip
    status_key = keys.rov_status("merbots", 1)
    rx = keys.gpli_rx("merbots", "operator", "rf0")
    watch = Listener(procs.endpoint, status_key, rx)
    try:
        assert wait_for(lambda: len(watch.got[status_key]) >= 3, timeout=90)
        # Far from where the BlueROV is (2 m out): a status that could only be forged.
        lie = encode_rov_pdu(RovPdu(RovStatus(x_m=123.0, y_m=-45.0, z_m=6.0)))
        forged = encode_frame(Frame(lie + secrets.token_bytes(4), 1, 0))
        genuine = watch.got[rx][-1][1]
        for packet in (forged, genuine):
            watch.session.put(rx, packet)
        heard = len(watch.got[status_key])
        assert wait_for(lambda: len(watch.got[status_key]) >= heard + 3, timeout=30)
        xs = {messages.unpack(raw)["x_m"] for _, raw in watch.got[status_key]}
        assert 123.0 not in xs
    finally:
        watch.close()
    log = procs.stop("node-operator", signal.SIGINT)
    assert "frames authenticated (3-byte tag, 1-byte counter)" in log
    assert "refused (auth_tag): rf0" in log
    assert "refused (auth_replay): rf0" in log
    assert any(p.suffix == ".ctr" for p in (tmp_path / "state").iterdir()), os.listdir(tmp_path)
