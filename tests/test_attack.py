"""An attacker on the water (umci/models/attacker.py, umci/simnet/attack.py): in virtual
time it is refused by an authenticated swarm and taken by a plain one, its frames are
accounted for at every receiver, and in real time the channel service runs it against
an authenticated MERBOTS pair that keeps working."""

from __future__ import annotations

import json
import random
import secrets
import signal
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import ROOT, run_umci, wait_for
from tests.test_runtime import Listener, Processes, procs  # noqa: F401 (a fixture)
from umci import config, keys
from umci.config.security import write_key_file
from umci.models.attacker import COPIES, AttackParams, Kind, one_bit_copy
from umci.runtime import messages
from umci.simnet.attack import balance
from umci.simnet.world import SimOptions, World, simulate
from umci.stack.frame import Frame, Framing, encode_frame, split_packet
from umci.stack.frame_auth import AuthParams, FrameAuth, Verdict
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.orders import GoTo

MERBOTS = ROOT / "deploy" / "merbots.yaml"
DURATION_S = 300.0
#: Below the full rate on MERBOTS' S100, whose half-duplex link a full-rate attacker
#: jams: there its frames collide with nearly everything, and few reach anyone.
MERBOTS_ATTACK = AttackParams(rate=0.3, late_s=DURATION_S / 2)


def secured(tmp_path: Path, name: str) -> config.Scenario:
    """The packaged ``name`` with a ``security:`` block and a fresh key file beside it."""
    write_key_file(tmp_path / "swarm.key", secrets.token_bytes(32))
    path = tmp_path / f"{name}.yaml"
    path.write_text(config.packaged_text(name) + "\nsecurity: {key_file: swarm.key}\n")
    return config.load_scenario(path)


def attacked(scenario: config.Scenario, link: str, params: AttackParams | None) -> dict[str, Any]:
    options = SimOptions(duration_s=DURATION_S, attack=(link,), attack_params=params)
    report = simulate(scenario, options)
    section: dict[str, Any] = report["attack"][link]
    return section


def assert_accounted(section: dict[str, Any]) -> None:
    """Every frame injected became something at every receiver (the module's identity),
    and only the last seconds' are still in flight."""
    for receiver, figures in section["receivers"].items():
        assert figures["injected"] == section["injected"], receiver
        assert balance(figures) == 0, receiver
        for kind, row in figures["by_kind"].items():
            assert balance(row) == 0, (receiver, kind)
        assert figures["in_flight"] <= 5, receiver
    assert sum(row["injected"] for row in section["by_kind"].values()) == (
        section["injected"] * section["receivers_count"]
    )


def assert_refused(section: dict[str, Any]) -> None:
    """Nothing forged, altered or replayed was accepted (a master's own frames sent back
    to it included); copies of genuine frames were taken only as the first copy a
    receiver had."""
    for kind, row in section["by_kind"].items():
        assert row["reflected"] == 0, kind
        if Kind(kind) not in COPIES:
            assert row["accepted"] == 0, kind
            assert row["late_originals"] == 0, kind


@pytest.mark.parametrize(
    ("name", "link", "params"), [("merbots", "rf0", MERBOTS_ATTACK), ("twinbot", "ac0", None)]
)
def test_an_authenticated_swarm_accepts_nothing_the_attacker_made_or_replayed(
    tmp_path: Path, name: str, link: str, params: AttackParams | None
) -> None:
    section = attacked(secured(tmp_path, name), link, params)
    assert_accounted(section)
    assert_refused(section)
    kinds = section["by_kind"]
    assert all(kinds[k.value]["injected"] > 0 for k in Kind), kinds  # every kind was tried
    # The attack reached the receivers' checks: tags failed, replays were recognised,
    # and the lockout then refused the rest unchecked.
    rejected = section["rejected"]
    assert min(rejected["tag"], rejected["replay"], rejected["locked"]) > 0, rejected


def test_a_master_refuses_its_own_frame_reflected_back(tmp_path: Path) -> None:
    """A link's master hears every frame on the link, its own too: a copy of one sent
    back is refused as its own, whatever counter it lands on."""
    world = World(secured(tmp_path, "twinbot"), SimOptions(duration_s=1.0))
    operator = world.stacks["operator"]
    assert operator.auth is not None
    sealed = operator.auth.seal(Frame(b"", 0, 1))  # a bare poll of the relay
    operator.receive("ac0", encode_frame(sealed))  # an attacker sent it back
    assert operator.verdicts["ac0"][Verdict.ACCEPTED] == 0
    assert operator.verdicts["ac0"][Verdict.OWN] == 1


def test_a_plain_swarm_takes_the_attackers_frames() -> None:
    """Without --secure the receivers take forged GoTo orders and replays: the attack is
    real, and the accounting is the same."""
    section = attacked(config.load_packaged("merbots"), "rf0", MERBOTS_ATTACK)
    assert_accounted(section)
    kinds = section["by_kind"]
    assert kinds["forged"]["accepted"] > 0
    assert kinds["replay"]["accepted"] > 0
    assert sum(sum(k["rejected"].values()) - k["rejected"]["crc"] for k in kinds.values()) == 0


def test_single_bit_repair_mends_a_forged_frame_into_a_forgery_that_is_refused() -> None:
    """A frame sealed with another key, one bit of it flipped and its CRC left: repair
    mends it, and the tag refuses what it mended."""
    swarm = FrameAuth(AuthParams(key=secrets.token_bytes(32), max_bad_tags=0))  # check all
    other = FrameAuth(AuthParams(key=secrets.token_bytes(32)))
    rng = random.Random(1)
    goto = encode_operator_pdu(OperatorPdu(order=GoTo(x_m=5, y_m=-3, z_m=2, heading_deg=90)))
    for _ in range(50):
        forged = encode_frame(other.seal(Frame(goto, 0, 1)))
        copy = one_bit_copy(forged, rng)
        assert copy != forged
        frames, repaired = split_packet(copy, Framing.UMCI, repair=True)
        assert repaired == 1
        assert [encode_frame(f) for f in frames] == [forged]
        assert swarm.open(frames[0], 0.0) == (None, Verdict.TAG)


def test_one_bit_copies_of_forged_frames_in_a_run_are_mended_and_refused(tmp_path: Path) -> None:
    section = attacked(secured(tmp_path, "twinbot"), "ac0", None)
    row = section["by_kind"]["onebit_forged"]
    assert row["rejected"]["crc"] == 0  # every one mended by repair, none dropped
    assert row["accepted"] == 0
    assert row["rejected"]["tag"] > 0


def test_umci_sim_attack_refuses_a_link_it_does_not_have() -> None:
    done = run_umci("sim", str(MERBOTS), "--duration", "5", "--attack", "ac9")
    assert done.returncode == 2
    assert "--attack ac9: ac9 is no link of the scenario (attack one of: rf0)" in done.stderr


def test_umci_sim_attack_reports_the_attack_and_keeps_the_rest_of_the_report() -> None:
    args = ("sim", str(MERBOTS), "--duration", "20", "--json")
    plain = json.loads(run_umci(*args).stdout)
    done = run_umci(*args, "--attack", "rf0", "--attack-rate", "0.5", "--attack-mix", "random")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert set(report) == set(plain) | {"attack"}
    assert set(report["links"]) == set(plain["links"])  # the attacker's directions are its own
    section = report["attack"]["rf0"]
    assert section["injected"] == section["injected_by_kind"]["random"] > 0
    assert section["rate"] == 0.5


@pytest.mark.realtime
def test_the_channel_services_attacker_is_refused_by_an_authenticated_pair(
    procs: Processes,  # noqa: F811 (the fixture)
    tmp_path: Path,
) -> None:
    """MERBOTS on Zenoh, authenticated, with ``umci simnet --attack rf0``: statuses keep
    coming while the attacker's frames reach the operator, the attacker's counts are in
    simnet/stats, and the operator logs what it refused.

    The S100 here does its own medium access (as the S2CR's D-MAC does): on MERBOTS'
    half-duplex link, whose cycle leaves no air free, every attacker's frame collides
    with the pair's (the simulator shows 34 of 36 lost at the operator at 0.15 of the
    bit rate), which jams the link without testing a tag. Mostly late replays (one
    inside the window spends none of the lockout's budget), 2 s late, and a few
    forgeries."""
    write_key_file(tmp_path / "swarm.key", secrets.token_bytes(32))
    scenario = tmp_path / "merbots.yaml"
    text = MERBOTS.read_text()
    assert "  s100: {jitter_ms: 11.3}\n" in text
    text = text.replace("  s100: {jitter_ms: 11.3}\n", "  s100: {jitter_ms: 11.3, own_mac: true}\n")
    scenario.write_text(text + "\nsecurity: {key_file: swarm.key}\n")
    common = ["--config", str(scenario), "--connect", procs.endpoint]
    mix = ["--attack-mix", "replay_late=4,forged=1", "--attack-late", "2"]
    procs.start("simnet", "simnet", *common, "--attack", "rf0", "--attack-rate", "0.3", *mix)
    for node in ("operator", "bluerov"):
        procs.start(f"link-{node}", "link", "sim", *common, "--node", node, "--link", "rf0")
    for node in ("operator", "bluerov"):
        procs.start(
            f"node-{node}", "node", *common, "--name", node, "--builtin-vehicle",
            "--state-dir", str(tmp_path / "state"),
        )  # fmt: skip
    status_key = keys.rov_status("merbots", 1)
    watch = Listener(procs.endpoint, status_key)

    def reached() -> int:
        """Frames of the attacker's that reached the operator's modem."""
        replies = list(watch.session.get(keys.simnet_stats("merbots"), timeout=10))
        assert len(replies) == 1, replies
        assert replies[0].ok is not None, replies
        answer = messages.unpack(replies[0].ok.payload.to_bytes())
        attack = answer["attack"]["rf0"]
        assert (
            attack["injected"]
            == attack["injected_by_kind"]["replay_late"] + (attack["injected_by_kind"]["forged"])
        )
        return int(answer["links"]["attacker-rf0->operator"]["frames_received"])

    try:
        assert wait_for(lambda: len(watch.got[status_key]) >= 3, timeout=90)
        heard, start = len(watch.got[status_key]), reached()
        assert wait_for(lambda: reached() >= start + 8, timeout=60, every=1.0)
        assert wait_for(lambda: len(watch.got[status_key]) >= heard + 5, timeout=30)
    finally:
        watch.close()
    log = procs.stop("node-operator", signal.SIGINT)
    assert "refused (auth_replay): rf0" in log
    simnet = procs.stop("simnet", signal.SIGINT)
    assert "an attacker on rf0 at 0.3 of its bit rate" in simnet
