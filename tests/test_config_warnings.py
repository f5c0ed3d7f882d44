"""``umci config check`` (and ``umci sim``) warn about a ROV its start poses leave silent.

A scenario can be valid and still carry nothing on a hop from the first second: in
virtual time nothing then moves the ROV, which stays silent for the whole run. Each
test writes a shipped scenario with one thing changed and runs the real command.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import ROOT, run_umci
from umci import config

MERBOTS_POSE = "pose: {north_m: 2, east_m: 0, down_m: 1"
INSPECTOR_POSE = "pose: {north_m: 148, east_m: 3, down_m: 27"


def variant(tmp_path: Path, shipped: str, old: str, new: str) -> Path:
    """``deploy/<shipped>.yaml`` with ``old`` replaced by ``new``, written to tmp_path."""
    text = (ROOT / "deploy" / f"{shipped}.yaml").read_text(encoding="utf-8")
    assert text.count(old) == 1, f"{old!r} is not in deploy/{shipped}.yaml once"
    path = tmp_path / f"{shipped}-variant.yaml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def warnings_of(path: Path) -> list[str]:
    """``umci config check PATH``: it must succeed; its stderr lines, file prefix removed."""
    result = run_umci("config", "check", str(path))
    assert result.returncode == 0, result.stderr
    assert "swarm:" in result.stdout  # the resolved scenario is still printed
    prefix = f"{path}: warning: "
    lines = result.stderr.splitlines()
    assert all(line.startswith(prefix) for line in lines), result.stderr
    return [line.removeprefix(prefix) for line in lines]


@pytest.mark.parametrize("path", sorted((ROOT / "deploy").glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_give_no_warning(path: Path) -> None:
    assert warnings_of(path) == []


@pytest.mark.parametrize("name", config.PACKAGED_SCENARIOS)
def test_embedded_scenarios_give_no_warning(name: str) -> None:
    assert config.scenario_warnings(config.load_packaged(name)) == []


def test_a_rov_beyond_its_links_range_is_named_and_never_heard(tmp_path: Path) -> None:
    far = variant(tmp_path, "merbots", MERBOTS_POSE, "pose: {north_m: 9, east_m: 0, down_m: 1")
    assert warnings_of(far) == [
        "link rf0: bluerov starts 9.06 m from operator, beyond the s100 modem's range of 5 m",
        "ROV bluerov can never be heard: its path to the operator crosses rf0, which carries "
        "nothing at the start poses",
    ]


def test_a_rov_closer_than_the_minimum_range_is_named(tmp_path: Path) -> None:
    near = variant(tmp_path, "merbots", MERBOTS_POSE, "pose: {north_m: 0.3, east_m: 0, down_m: 0")
    (hop, rov) = warnings_of(near)
    assert hop == (
        "link rf0: bluerov starts 0.3 m from operator, closer than the s100 modem's minimum "
        "range of 0.5 m"
    )
    assert rov.startswith("ROV bluerov can never be heard")


def test_a_bit_error_rate_no_frame_survives_is_named(tmp_path: Path) -> None:
    noisy = variant(
        tmp_path, "merbots", "s100: {jitter_ms: 11.3}", "s100: {jitter_ms: 11.3, ber: 1}"
    )
    (hop, rov) = warnings_of(noisy)
    assert hop == (
        "link rf0: bluerov starts 2.24 m from operator, where the s100 modem's bit error rate "
        "is 1: no frame gets through"
    )
    assert rov.startswith("ROV bluerov can never be heard")


def test_a_relay_out_of_range_silences_the_rovs_below_it(tmp_path: Path) -> None:
    # The inspector 5.8 m from the relay (rf1 reaches 5 m), still 2.2 m from the scout.
    moved = variant(
        tmp_path, "twinbot", INSPECTOR_POSE, "pose: {north_m: 145, east_m: 3, down_m: 27"
    )
    assert warnings_of(moved) == [
        "link rf1: inspector starts 5.83 m from relay, beyond the s100 modem's range of 5 m",
        "ROV inspector can never be heard: its path to the operator crosses rf1, which carries "
        "nothing at the start poses",
        "ROV scout can never be heard: its path to the operator crosses rf1, which carries "
        "nothing at the start poses",
    ]


def test_turbid_water_shortens_an_optical_hop_below_its_length(tmp_path: Path) -> None:
    # 20 m in clear water, 20 x 0.05 / (0.05 + 0.2 x 5) = 0.952 m at 5 NTU; iv2 is 2 m off.
    murky = variant(tmp_path, "twinbot", "modems: {}", "modems: {vlc: {turbidity_ntu: 5}}")
    (hop, rov) = warnings_of(murky)
    assert hop == (
        "link vlc1: iv2 starts 2 m from iv1, beyond the vlc modem's range of 0.952 m at 5 NTU"
    )
    assert rov.startswith("ROV iv2 can never be heard: its path to the operator crosses vlc1")


def test_umci_sim_warns_too_and_the_rov_stays_silent(tmp_path: Path) -> None:
    far = variant(tmp_path, "merbots", MERBOTS_POSE, "pose: {north_m: 9, east_m: 0, down_m: 1")
    result = run_umci("sim", str(far), "--duration", "20", "--json")
    assert result.returncode == 0, result.stderr
    assert f"{far}: warning: link rf0: bluerov starts 9.06 m from operator" in result.stderr
    report = json.loads(result.stdout)
    assert report["links"]["bluerov->operator"]["frames_received"] == 0
