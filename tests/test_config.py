"""Scenario files: the shipped ones, the resolved dump, every rejection, ``umci config``.

Rejections are checked the way a user meets them: a real file in ``tmp_path``, one
line per problem that starts with ``FILE:LINE:`` and names the problem.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import ROOT, run_umci
from umci import config
from umci.config import Medium, Role, Scenario
from umci.errors import ConfigError
from umci.stack.recovery import Position

#: A small valid scenario: operator -acoustic-> rov1 (relay) -RF-> rov2.
BASE = """\
swarm: test
nodes:
  - name: operator
    address: 0
    role: operator
  - name: rov1
    address: 1
    role: rov
    relay: true
    pose: {north_m: 100, down_m: 20}
    vehicle: {mavlink: "udpin:127.0.0.1:14551"}
    camera: {source: sim}
  - name: rov2
    address: 2
    role: rov
    pose: {north_m: 102, down_m: 20}
links:
  - name: ac0
    modem: s2cr-burst
    master: operator
    nodes: [operator, rov1]
  - name: rf1
    modem: s100
    master: rov1
    nodes: [rov1, rov2]
"""

#: Extra ROVs for the topology cases, appended to BASE's node list.
ROV3_ROV4 = """\
  - name: rov3
    address: 3
    role: rov
    relay: true
  - name: rov4
    address: 4
    role: rov
    relay: true
links:"""


def edit(old: str, new: str, text: str = BASE) -> str:
    """``text`` with ``old`` (which must occur exactly once) replaced by ``new``."""
    assert text.count(old) == 1, old
    return text.replace(old, new)


def line_of(text: str, marker: str) -> int:
    """The 1-based line holding ``marker``."""
    return next(n for n, line in enumerate(text.splitlines(), 1) if marker in line)


def rejection(tmp_path: Path, text: str) -> tuple[Path, list[str]]:
    """Load ``text`` from a real file; return the file and the error's lines."""
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        config.load_scenario(path)
    return path, str(caught.value).splitlines()


def assert_one_problem(tmp_path: Path, text: str, line: int, *needles: str) -> str:
    """Exactly one problem line, at ``FILE:line:``, containing every needle."""
    path, lines = rejection(tmp_path, text)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{path}:{line}: "), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------------------------
# The shipped scenarios


@pytest.fixture(scope="module")
def twinbot() -> Scenario:
    return config.load_scenario(ROOT / "deploy" / "twinbot.yaml")


@pytest.mark.parametrize("name", config.PACKAGED_SCENARIOS)
def test_shipped_scenarios_load_from_deploy_and_from_the_package(name: str) -> None:
    from_deploy = config.load_scenario(ROOT / "deploy" / f"{name}.yaml")
    assert from_deploy == config.load_packaged(name)
    assert from_deploy.swarm == name


@pytest.mark.parametrize("name", config.PACKAGED_SCENARIOS)
def test_deploy_files_are_relative_symlinks_to_the_package(name: str) -> None:
    link = ROOT / "deploy" / f"{name}.yaml"
    assert link.is_symlink()
    assert os.readlink(link) == f"../umci/scenarios/{name}.yaml"


def test_default_is_twinbot(twinbot: Scenario) -> None:
    assert config.load_default() == twinbot
    assert config.packaged_text() == (ROOT / "umci" / "scenarios" / "twinbot.yaml").read_text()


def test_twinbot_has_a_rov_three_hops_away_over_acoustic_rf_and_optical(
    twinbot: Scenario,
) -> None:
    assert twinbot.hops("iv2") == 3
    assert twinbot.path_to("iv2") == ("operator", "relay", "iv1", "iv2")
    media = []
    for child in twinbot.path_to("iv2")[1:]:
        step = twinbot.parent(child)
        assert step is not None
        media.append(twinbot.modem_of(step[1]).medium)
    assert media == [Medium.ACOUSTIC, Medium.RF, Medium.OPTICAL]
    assert twinbot.hops("scout") == 3


def test_twinbot_topology_helpers(twinbot: Scenario) -> None:
    assert twinbot.operator.name == "operator"
    assert [rov.name for rov in twinbot.rovs] == ["relay", "iv1", "iv2", "inspector", "scout"]
    assert twinbot.parent("operator") is None
    assert twinbot.parent("iv2") == ("iv1", "vlc1")
    assert twinbot.parent("scout") == ("inspector", "rf2")
    assert twinbot.children("operator") == ("relay",)
    assert twinbot.children("relay") == ("iv1", "inspector")
    assert twinbot.children("scout") == ()
    assert twinbot.hops("operator") == 0
    assert twinbot.hops("relay") == 1
    assert [link.name for link in twinbot.links_of("iv1")] == ["rf1", "vlc1"]
    assert twinbot.modem_of("ac0").own_mac is True
    assert twinbot.modem_of("rf1").tx_fifo_bytes == 500
    node = twinbot.node_by_address(4)
    assert node is not None
    assert node.name == "inspector"
    assert twinbot.node_by_address(9) is None
    assert all(rov.relay for rov in twinbot.rovs if twinbot.children(rov.name))


def test_lookups_of_unknown_names_say_what_exists(twinbot: Scenario) -> None:
    with pytest.raises(ConfigError, match=r"no node 'rov9' \(nodes: operator, relay, iv1"):
        twinbot.node("rov9")
    with pytest.raises(ConfigError, match="no link 'rf9'"):
        twinbot.modem_of("rf9")


def test_twinbot_equipment(twinbot: Scenario) -> None:
    ports = set()
    for rov in twinbot.rovs:
        assert rov.vehicle is not None
        assert rov.vehicle.simulated
        assert rov.camera is not None
        assert rov.camera.source == "sim"
        assert (rov.camera.width, rov.camera.height) == (320, 240)
        ports.add(rov.vehicle.mavlink)
    assert len(ports) == len(twinbot.rovs)
    assert twinbot.operator.vehicle is None


@pytest.mark.parametrize("name", config.PACKAGED_SCENARIOS)
def test_every_pair_on_a_shipped_link_is_within_its_modem_range(name: str) -> None:
    scenario = config.load_packaged(name)
    for link in scenario.links:
        modem = scenario.modem_of(link.name)
        for a, b in itertools.combinations(link.nodes, 2):
            distance = scenario.node(a).pose.distance_to(scenario.node(b).pose)
            assert modem.min_range_m <= distance <= modem.max_range_m, (link.name, a, b)


def test_catalogue_values() -> None:
    s100 = config.MODEM_CATALOGUE["s100"]
    assert (s100.bit_rate_bps, s100.intrinsic_delay_ms, s100.jitter_ms) == (1900, 85.28, 13.2)
    # Light: 1 / 3e8 m/s in ms per metre, not the design table's 3.3e-9 (s per metre).
    assert s100.propagation_ms_per_m == pytest.approx(1e3 / 3e8, rel=1e-3)
    assert (s100.min_range_m, s100.max_range_m, s100.tx_fifo_bytes) == (0.5, 5, 500)
    assert config.MODEM_CATALOGUE["s2cr-ack"].mtu_bytes == 64
    assert config.MODEM_CATALOGUE["s2cr-burst"].own_mac
    assert config.MODEM_CATALOGUE["vlc"].medium is Medium.OPTICAL


# ---------------------------------------------------------------------------------------
# The resolved dump


@pytest.mark.parametrize("name", config.PACKAGED_SCENARIOS)
def test_dump_parses_back_to_an_equal_scenario(name: str) -> None:
    scenario = config.load_packaged(name)
    dumped = config.dump_scenario(scenario)
    assert config.parse_scenario(dumped) == scenario
    assert config.dump_scenario(config.parse_scenario(dumped)) == dumped


def test_dump_holds_only_used_modems_and_every_default(twinbot: Scenario) -> None:
    dumped = config.dump_scenario(twinbot)
    assert list(twinbot.modems) == ["s2cr-burst", "s100", "vlc"]
    assert "s2cr-ack" not in dumped
    assert "medium: optical" in dumped  # the link's medium, resolved from its modem
    assert "width: 320" in dumped
    assert "relay: false" in dumped


def test_dump_of_a_customised_scenario_round_trips() -> None:
    text = edit(
        "swarm: test\n",
        "swarm: test\nmodems:\n"
        "  s100: {ber: '1e-6 + 2e-8*m'}\n"
        "  modem-x: {medium: rf, bit_rate_bps: 9600, intrinsic_delay_ms: 5,"
        " propagation_ms_per_m: 0, max_range_m: 30}\n",
    )
    text = edit(
        "camera: {source: sim}", "camera: {source: 0, width: 640, height: 480, fps: 2}", text
    )
    scenario = config.parse_scenario(text)
    assert scenario.modems["s100"].ber_function()(100) == pytest.approx(3e-6)
    assert config.parse_scenario(config.dump_scenario(scenario)) == scenario


@settings(max_examples=30, deadline=None)
@given(
    # Any pose of the site: the wire's int16 centimetres bound it (config.POSITION_MAX_M).
    north=st.floats(config.POSITION_MIN_M, config.POSITION_MAX_M, allow_nan=False),
    down=st.floats(0, config.POSITION_MAX_M, allow_nan=False),
    ber=st.floats(0, 1, allow_nan=False),
    fps=st.floats(0.01, 60, allow_nan=False),
)
def test_dump_round_trips_any_pose_and_rate(
    north: float, down: float, ber: float, fps: float
) -> None:
    text = edit("swarm: test\n", f"swarm: test\nmodems:\n  s100: {{ber: {ber!r}}}\n")
    text = edit(
        "pose: {north_m: 102, down_m: 20}", f"pose: {{north_m: {north!r}, down_m: {down!r}}}", text
    )
    text = edit("camera: {source: sim}", f"camera: {{source: sim, fps: {fps!r}}}", text)
    scenario = config.parse_scenario(text)
    assert config.parse_scenario(config.dump_scenario(scenario)) == scenario


# ---------------------------------------------------------------------------------------
# Modems: the catalogue and overrides


def test_base_overrides_only_the_fields_given() -> None:
    text = edit(
        "swarm: test\n", "swarm: test\nmodems:\n  s100-long: {base: s100, max_range_m: 15}\n"
    )
    scenario = config.parse_scenario(edit("modem: s100", "modem: s100-long", text))
    modem = scenario.modem_of("rf1")
    assert modem.max_range_m == 15
    assert modem.bit_rate_bps == 1900
    assert modem.intrinsic_delay_ms == 85.28
    assert scenario.link("rf1").medium is Medium.RF
    assert set(scenario.modems) == {"s100-long", "s2cr-burst"}


def test_an_entry_named_like_a_built_in_overrides_it() -> None:
    text = edit("swarm: test\n", "swarm: test\nmodems:\n  s100: {max_range_m: 15, jitter_ms: 0}\n")
    modem = config.parse_scenario(text).modem_of("rf1")
    assert (modem.max_range_m, modem.jitter_ms, modem.tx_fifo_bytes) == (15, 0, 500)
    assert config.MODEM_CATALOGUE["s100"].max_range_m == 5  # the catalogue is untouched


def test_a_new_modem_needs_its_physics(tmp_path: Path) -> None:
    text = edit("swarm: test\n", "swarm: test\nmodems:\n  home-made: {medium: rf}  # here\n")
    _, lines = rejection(tmp_path, edit("modem: s100", "modem: home-made", text))
    missing = {line.split(": ")[1] for line in lines}
    assert missing == {
        f"modems.home-made.{field}"
        for field in ("bit_rate_bps", "intrinsic_delay_ms", "propagation_ms_per_m", "max_range_m")
    }
    assert all("required field is missing" in line for line in lines)


def test_unknown_base(tmp_path: Path) -> None:
    text = edit("swarm: test\n", "swarm: test\nmodems:\n  x:\n    base: s200  # here\n")
    assert_one_problem(
        tmp_path, text, line_of(text, "# here"), "modems.x.base", "unknown base modem", '"s200"'
    )


def test_ber_expression_is_a_probability_over_the_range() -> None:
    text = edit("swarm: test\n", "swarm: test\nmodems:\n  s100: {ber: 'min(1, 0.01*m)'}\n")
    ber = config.parse_scenario(text).modem_of("rf1").ber_function()
    assert ber(2.0) == pytest.approx(0.02)


# ---------------------------------------------------------------------------------------
# Rejections: one line each, FILE:LINE: PATH: MESSAGE (got VALUE)


def with_modem(entry: str) -> str:
    """BASE with a ``modems:`` entry whose line is marked ``# here``."""
    return edit("swarm: test\n", f"swarm: test\nmodems:\n  s100: {entry}  # here\n")


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        pytest.param(
            edit("address: 2\n", "address: 1  # here\n"),
            ["nodes[2] (rov2).address: address 1 is already used by nodes[1] (rov1)", "(got 1)"],
            id="duplicate-address",
        ),
        pytest.param(
            edit("address: 2\n", "address: 15  # here\n"),
            ["nodes[2] (rov2).address", "15 is the broadcast address", "(got 15)"],
            id="address-15",
        ),
        pytest.param(
            edit("address: 2\n", "address: 16  # here\n"),
            ["nodes[2] (rov2).address", "0..14"],
            id="address-too-big",
        ),
        pytest.param(
            edit("name: rov2\n", "name: rov1  # here\n"),
            ["nodes[2] (rov1).name: name rov1 is already used by nodes[1]"],
            id="duplicate-node-name",
        ),
        pytest.param(
            edit("name: rov2\n", "name: Rov2  # here\n"),
            ["nodes[2] (Rov2).name", "lower-case"],
            id="bad-node-name",
        ),
        pytest.param(
            edit("address: 0\n    role: operator\n", "address: 0  # here\n    role: rov\n"),
            ["nodes[0] (operator).address: address 0 is the operator's"],
            id="no-operator",
        ),
        pytest.param(
            edit("address: 2\n    role: rov\n", "address: 2  # here\n    role: operator\n"),
            ["nodes[2] (rov2).address: the operator's address must be 0"],
            id="operator-not-at-0",
        ),
        pytest.param(
            edit("  - name: rf1\n", "  - name: ac0  # here\n"),
            ["links[1] (ac0).name: name ac0 is already used by links[0]"],
            id="duplicate-link-name",
        ),
        pytest.param(
            edit("nodes: [rov1, rov2]", "nodes: [rov1, rov9]  # here"),
            ["links[1] (rf1).nodes[1]: unknown node rov9", "operator, rov1, rov2", '(got "rov9")'],
            id="unknown-node",
        ),
        pytest.param(
            edit("modem: s100", "modem: s999  # here"),
            ["links[1] (rf1).modem: unknown modem s999", "s2cr-ack", '(got "s999")'],
            id="unknown-modem",
        ),
        pytest.param(
            edit("master: rov1", "master: operator  # here"),
            ["links[1] (rf1).master: master operator is not one of the link's nodes (rov1, rov2)"],
            id="master-not-member",
        ),
        pytest.param(
            edit("nodes: [rov1, rov2]", "nodes: [rov1]  # here"),
            ["links[1] (rf1).nodes: a link joins at least two nodes"],
            id="one-node-link",
        ),
        pytest.param(
            edit("nodes: [rov1, rov2]", "nodes: [rov1, rov2, rov1]  # here"),
            ["links[1] (rf1).nodes[2]: rov1 is listed twice"],
            id="repeated-node",
        ),
        pytest.param(
            edit("    modem: s100\n", "    modem: s100\n    medium: optical  # here\n"),
            ["links[1] (rf1).medium: medium does not match modem s100, which is rf"],
            id="medium-mismatch",
        ),
        pytest.param(
            with_modem("{bit_rate_bps: 0}"),
            ["modems.s100.bit_rate_bps", "greater than 0", "(got 0)"],
            id="zero-bit-rate",
        ),
        pytest.param(
            with_modem("{intrinsic_delay_ms: -5}"),
            ["modems.s100.intrinsic_delay_ms", "greater than or equal to 0", "(got -5)"],
            id="negative-delay",
        ),
        pytest.param(
            with_modem("{tx_fifo_bytes: 0}"),
            ["modems.s100.tx_fifo_bytes", "greater than 0"],
            id="zero-fifo",
        ),
        pytest.param(
            with_modem("{mtu_bytes: 256}"),
            ["modems.s100.mtu_bytes", "less than or equal to 255"],
            id="mtu-over-a-length-byte",
        ),
        pytest.param(
            with_modem("{min_range_m: 10}"),
            ["modems.s100.max_range_m: max_range_m must not be below min_range_m"],
            id="range-window-inverted",
        ),
        pytest.param(
            with_modem("""{ber: "__import__('os').system('true')"}"""),
            ["modems.s100.ber", "is not allowed", "__import__"],
            id="ber-code-injection",
        ),
        pytest.param(
            with_modem("{ber: 'distance * 2'}"),
            ["modems.s100.ber", "unknown name 'distance'"],
            id="ber-unknown-name",
        ),
        pytest.param(
            with_modem("{ber: '0.5 * m'}"),
            ["modems.s100.ber", "must be in [0, 1]", "1.25 at m = 2.5"],
            id="ber-above-one",
        ),
        pytest.param(
            with_modem("{ber: 'log(m)'}"),
            ["modems.s100.ber", "cannot be evaluated at m = 0"],
            id="ber-domain-error",
        ),
        pytest.param(
            with_modem("{ber: 2}"),
            ["modems.s100.ber", "must be in [0, 1]"],
            id="ber-constant-above-one",
        ),
        pytest.param(
            with_modem("{medium: radio}"),
            ["modems.s100.medium", "'acoustic', 'rf' or 'optical'"],
            id="unknown-medium",
        ),
        pytest.param(
            edit("udpin:127.0.0.1:14551", "udpin:127.0.0.1"),
            ["nodes[1] (rov1).vehicle.mavlink: mavlink must be udpin:HOST:PORT"],
            id="mavlink-without-port",
        ),
        pytest.param(
            edit("udpin:127.0.0.1:14551", "udpin:127.0.0.1:70000"),
            ["nodes[1] (rov1).vehicle.mavlink", "port 1..65535"],
            id="mavlink-port-too-big",
        ),
        pytest.param(
            edit("udpin:127.0.0.1:14551", "serial0"),
            ["nodes[1] (rov1).vehicle.mavlink", "/dev/ttyACM0"],
            id="mavlink-not-a-device",
        ),
        pytest.param(
            edit(
                "    role: operator\n",
                "    role: operator\n    vehicle: {mavlink: 'udp:h:1'}  # here\n",
            ),
            ["nodes[0] (operator).vehicle: the operator has no vehicle"],
            id="vehicle-on-operator",
        ),
        pytest.param(
            edit("    role: operator\n", "    role: operator\n    camera: {source: sim}  # here\n"),
            ["nodes[0] (operator).camera: the operator has no camera"],
            id="camera-on-operator",
        ),
        pytest.param(
            edit("    relay: true\n", "    relay: false  # here\n"),
            ["nodes[1] (rov1).relay: rov1 is master of link rf1 but relay is false", "(got false)"],
            id="children-without-relay",
        ),
        pytest.param(
            edit("    relay: true\n    pose", "    pose"),
            ["nodes[1] (rov1).relay: rov1 is master of link rf1 but relay is false"],
            id="children-without-relay-default",
        ),
        pytest.param(
            edit("camera: {source: sim}", "camera: {source: -1}  # here"),
            ["nodes[1] (rov1).camera.source", "camera index"],
            id="negative-camera-index",
        ),
        pytest.param(
            edit("pose: {north_m: 102, down_m: 20}", "pose: {north_m: .nan, down_m: 20}  # here"),
            ["nodes[2] (rov2).pose.north_m", "finite"],
            id="nan-position",
        ),
        pytest.param(
            edit(
                "    role: rov\n    pose: {north_m: 102",
                "    role: rov\n    colour: red  # here\n    pose: {north_m: 102",
            ),
            [
                "nodes[2] (rov2).colour: unknown field",
                "the fields are name, address",
                '(got "red")',
            ],
            id="unknown-field",
        ),
        pytest.param(
            edit("swarm: test\n", "swarm: test\nlnks: []  # here\n"),
            ["lnks: unknown field (did you mean 'links'?)"],
            id="misspelt-top-level-field",
        ),
        pytest.param(
            edit("nodes: [operator, rov1]", "nodes: [rov1, operator]  # here").replace(
                "master: operator", "master: rov1"
            ),
            ["links[0] (ac0).nodes[1]: the operator is the root of the tree"],
            id="operator-polled",
        ),
    ],
)
def test_rejected_with_one_readable_line(tmp_path: Path, text: str, needles: list[str]) -> None:
    line = line_of(text, "# here") if "# here" in text else None
    path, lines = rejection(tmp_path, text)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{path}:"), lines[0]
    if line is not None:
        assert lines[0].startswith(f"{path}:{line}: "), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_misspelt_field_is_reported_with_the_field_it_leaves_missing(tmp_path: Path) -> None:
    text = edit("    address: 2\n", "    adress: 2\n")
    path, lines = rejection(tmp_path, text)
    assert lines == [
        f"{path}:{line_of(text, 'name: rov2')}: nodes[2] (rov2).address: required field is missing",
        f"{path}:{line_of(text, 'adress')}: nodes[2] (rov2).adress: unknown field "
        "(did you mean 'address'?) (got 2)",
    ]


@pytest.mark.parametrize(
    "mavlink",
    [
        "udpin:0.0.0.0:14550",
        "udpout:192.168.2.1:14550",
        "udp:localhost:14550",
        "tcp:127.0.0.1:5760",
        "tcpin:0.0.0.0:5760",
        "/dev/ttyACM0",
        "/dev/ttyUSB1,57600",
        "/dev/serial/by-id/usb-ArduPilot_Pixhawk1_1F0031-if00,115200",
    ],
)
def test_accepted_mavlink_connections(mavlink: str) -> None:
    assert config.Vehicle(mavlink=mavlink).simulated is True


@pytest.mark.parametrize("source", [0, 2, "sim", "/data/dive.mp4", "rtsp://192.168.2.2:8554/cam"])
def test_accepted_camera_sources(source: int | str) -> None:
    assert config.Camera(source=source).source == source


def test_two_parents(tmp_path: Path) -> None:
    text = edit("nodes: [operator, rov1]", "nodes: [operator, rov1, rov2]")
    text = edit("nodes: [rov1, rov2]", "nodes: [rov1, rov2]  # here", text)
    assert_one_problem(
        tmp_path,
        text,
        line_of(text, "# here"),
        "links[1] (rf1).nodes[1]: rov2 has two parents: operator on link ac0 and rov1 on link rf1",
    )


def test_cycle(tmp_path: Path) -> None:
    text = edit("links:", ROV3_ROV4) + (
        "  - name: x1\n    modem: s100\n    master: rov3\n    nodes: [rov3, rov4]\n"
        "  - name: x2\n    modem: s100\n    master: rov4\n    nodes: [rov4, rov3]\n"
    )
    assert_one_problem(
        tmp_path, text, line_of(text, "name: rov3"), "nodes[3] (rov3): cycle: rov3 -> rov4 -> rov3"
    )


def test_disconnected_rov(tmp_path: Path) -> None:
    text = edit("links:", ROV3_ROV4)
    assert_one_problem(
        tmp_path,
        text,
        line_of(text, "name: rov3"),
        "nodes[3] (rov3): rov3 is not connected to the operator",
    )


def test_subtree_cut_off_from_the_operator(tmp_path: Path) -> None:
    text = edit("links:", ROV3_ROV4) + (
        "  - name: x1\n    modem: s100\n    master: rov3\n    nodes: [rov3, rov4]\n"
    )
    assert_one_problem(tmp_path, text, line_of(text, "name: rov3"), "rov3 is not connected")


def test_all_field_errors_are_reported_at_once(tmp_path: Path) -> None:
    text = edit("address: 2\n", "address: 15\n")
    text = edit("udpin:127.0.0.1:14551", "udpin:nowhere", text)
    text = edit("    role: operator\n", "    role: boss\n", text)
    path, lines = rejection(tmp_path, text)
    assert len(lines) == 3, lines
    assert [line.split(": ")[1] for line in lines] == [
        "nodes[0] (operator).role",
        "nodes[1] (rov1).vehicle.mavlink",
        "nodes[2] (rov2).address",
    ]
    assert lines[0].startswith(f"{path}:{line_of(text, 'role: boss')}: ")


def test_yaml_syntax_error_gives_line_and_column(tmp_path: Path) -> None:
    text = edit("nodes: [rov1, rov2]", "nodes: [rov1, rov2")
    path, lines = rejection(tmp_path, text)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{path}:{line_of(text, 'nodes: [rov1, rov2') + 1}:")
    assert "YAML syntax error" in lines[0]
    assert "expected ',' or ']'" in lines[0]


def test_unsafe_yaml_tag_is_refused(tmp_path: Path) -> None:
    text = edit("swarm: test", "swarm: !!python/object/apply:os.system ['true']")
    _, lines = rejection(tmp_path, text)
    assert "YAML syntax error" in lines[0]
    assert "python/object/apply" in lines[0]


@pytest.mark.parametrize(
    ("text", "needle"),
    [("", "an empty file"), ("- a\n- b\n", "list"), ("just text\n", "str")],
    ids=["empty", "list", "scalar"],
)
def test_a_scenario_must_be_a_mapping(tmp_path: Path, text: str, needle: str) -> None:
    path, lines = rejection(tmp_path, text)
    assert lines == [
        f"{path}:1: a scenario must be a mapping with swarm, modems, nodes and links (got {needle})"
    ]


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(ConfigError, match=f"^{path}: no such scenario file$"):
        config.load_scenario(path)


def test_directory_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is a directory"):
        config.load_scenario(tmp_path)


def test_unknown_packaged_scenario() -> None:
    with pytest.raises(ConfigError, match="no packaged scenario 'atlantis'"):
        config.load_packaged("atlantis")


def test_base_is_valid_and_roles_resolve() -> None:
    scenario = config.parse_scenario(BASE)
    assert scenario.node("rov2").role is Role.ROV
    assert scenario.node("rov2").vehicle is None
    assert scenario.link("ac0").medium is Medium.ACOUSTIC


# ---------------------------------------------------------------------------------------
# The command, as a real process


def test_check_prints_the_tree_and_the_resolved_scenario() -> None:
    result = run_umci("config", "check", "deploy/twinbot.yaml")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    comments = [line for line in result.stdout.splitlines() if line.startswith("#")]
    assert "# operator (0)" in comments
    assert "# └─ ac0 [s2cr-burst] relay (1, relay, 1 hop)" in comments
    assert "#    │  └─ vlc1 [vlc] iv2 (3, 3 hops)" in comments
    assert "#       └─ rf2 [s100] scout (5, 3 hops)" in comments
    assert config.parse_scenario(result.stdout) == config.load_default()


def test_check_reports_each_problem_on_one_line(tmp_path: Path) -> None:
    text = edit("address: 2\n", "address: 15\n")
    text = edit("udpin:127.0.0.1:14551", "udpin:nowhere", text)
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    result = run_umci("config", "check", str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith(f"umci config: error: {path}:{line_of(text, 'udpin:nowhere')}: ")
    assert lines[1].startswith(f"{path}:{line_of(text, 'address: 15')}: nodes[2] (rov2).address")


def test_check_of_a_missing_file() -> None:
    result = run_umci("config", "check", "deploy/nowhere.yaml")
    assert result.returncode == 2
    assert result.stderr == "umci config: error: deploy/nowhere.yaml: no such scenario file\n"


def test_show_prints_the_default_resolved_or_raw() -> None:
    resolved = run_umci("config", "show")
    assert resolved.returncode == 0, resolved.stderr
    assert config.parse_scenario(resolved.stdout) == config.load_default()
    raw = run_umci("config", "show", "--raw")
    assert raw.returncode == 0, raw.stderr
    assert raw.stdout == config.packaged_text()
    merbots = run_umci("config", "show", "merbots")
    assert config.parse_scenario(merbots.stdout) == config.load_packaged("merbots")


def test_help_explains_the_subcommands() -> None:
    result = run_umci("config", "--help")
    assert result.returncode == 0
    assert "check" in result.stdout
    assert "show" in result.stdout
    assert "FILE:LINE" in run_umci("config", "check", "--help").stdout


def test_the_topology_is_the_scenario_s_tree_as_the_stack_reads_it() -> None:
    """The stack's plain view of a scenario: every node's address, role and start
    position, every link's members, master and modem physics, and the same tree."""
    scenario = config.load_packaged("twinbot")
    topology = scenario.topology()
    assert topology is scenario.topology()  # built once
    assert topology.swarm == "twinbot"
    assert [node.name for node in topology.nodes] == [node.name for node in scenario.nodes]
    for node in scenario.nodes:
        seen = topology.node(node.name)
        assert seen.address == node.address
        assert seen.is_operator is (node.role is Role.OPERATOR)
        assert seen.position == Position(node.pose.north_m, node.pose.east_m, node.pose.down_m)
        assert topology.parent(node.name) == scenario.parent(node.name)
        assert topology.path_to(node.name) == scenario.path_to(node.name)
    for link in scenario.links:
        seen_link = topology.link(link.name)
        assert seen_link.nodes == link.nodes
        assert seen_link.slaves == tuple(n for n in link.nodes if n != link.master)
        modem = scenario.modem_of(link.name)
        assert seen_link.model.bit_rate_bps == modem.bit_rate_bps
        assert seen_link.model.effective_max_range_m == modem.effective_max_range_m
        assert seen_link.model.jitter_bound_ms == modem.jitter_bound_ms
    assert topology.operator.name == scenario.operator.name
    assert [rov.name for rov in topology.rovs] == [rov.name for rov in scenario.rovs]
    with pytest.raises(ConfigError, match="has no node 'nobody'"):
        topology.node("nobody")


def test_a_scenario_copied_with_other_modems_builds_its_own_topology() -> None:
    """The topology is cached outside the fields: equality ignores it, and a copy whose
    fields change does not keep the original's."""
    scenario = config.load_packaged("twinbot")
    clear = scenario.topology().link("vlc1").model.effective_max_range_m
    vlc = scenario.modems["vlc"].model_copy(update={"turbidity_ntu": 2.25})
    murky = scenario.model_copy(update={"modems": {**scenario.modems, "vlc": vlc}})
    assert murky.topology().link("vlc1").model.effective_max_range_m == pytest.approx(clear / 10)
    assert scenario.topology().link("vlc1").model.effective_max_range_m == clear
    assert scenario == config.load_packaged("twinbot")


# --- frame authentication (security:) ----------------------------------------------------


def _secured_merbots(tmp_path: Path, block: str, key: bytes | None = bytes(range(32))) -> Path:
    """deploy/merbots.yaml with ``block`` as its ``security:``, and ``key`` in
    ``frames.key`` beside it (owner-readable only) unless None."""
    from umci.config.security import write_key_file

    if key is not None:
        write_key_file(tmp_path / "frames.key", key)
    text = (ROOT / "deploy" / "merbots.yaml").read_text() + f"\nsecurity: {block}\n"
    path = tmp_path / "merbots.yaml"
    path.write_text(text)
    return path


def test_a_security_block_reads_its_key_file_beside_the_scenario(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)  # not the scenario's directory: the key is found beside it
    path = _secured_merbots(tmp_path, "{key_file: frames.key, tag_bytes: 4, counter_bytes: 2}")
    scenario = config.load_scenario(path)
    auth = scenario.topology().auth
    assert auth is not None
    assert (auth.key, auth.tag_bytes, auth.counter_bytes) == (bytes(range(32)), 4, 2)
    assert auth.trailer_bytes == 6
    assert "frames.key" in config.dump_scenario(scenario)
    assert bytes(range(32)).hex() not in config.dump_scenario(scenario)
    assert config.load_packaged("merbots").topology().auth is None


@pytest.mark.parametrize(
    ("block", "key", "needles"),
    [
        ("{key_file: missing.key}", None, ["missing.key", "no such key file"]),
        ("{key_file: frames.key}", bytes(8), ["frames.key", "8-byte key", "16..32 bytes"]),
        (
            "{key_file: frames.key, key: 00112233445566778899aabbccddeeff}",
            None,
            ["security.key", "never holds the key itself", "key_file"],
        ),
        ("{key_file: frames.key, links: {rf0: {key_file: rf0.key}}}", None, ["one key per swarm"]),
        (
            "{key_file: frames.key, tag_bytes: 1}",
            bytes(32),
            ["tag_bytes", "greater than or equal to 2"],
        ),
    ],
)
def test_security_mistakes_are_refused_with_what_to_do(
    tmp_path: Path, block: str, key: bytes | None, needles: list[str]
) -> None:
    path = _secured_merbots(tmp_path, block, key)
    with pytest.raises(ConfigError) as caught:
        config.load_scenario(path)
    for needle in needles:
        assert needle in str(caught.value)


def test_a_key_file_others_may_read_or_not_in_hex_is_refused(tmp_path: Path) -> None:
    path = _secured_merbots(tmp_path, "{key_file: frames.key}")
    (tmp_path / "frames.key").chmod(0o644)
    with pytest.raises(ConfigError, match="others may read the key"):
        config.load_scenario(path)
    (tmp_path / "frames.key").write_text("not a key at all\n")
    (tmp_path / "frames.key").chmod(0o600)
    with pytest.raises(ConfigError, match="not a key in hex"):
        config.load_scenario(path)


def test_the_paper_profile_refuses_an_authenticated_scenario(tmp_path: Path) -> None:
    from umci.stack.plan import Plan
    from umci.stack.profile import DEFAULT, PAPER

    topology = config.load_scenario(_secured_merbots(tmp_path, "{key_file: frames.key}")).topology()
    with pytest.raises(ConfigError, match="paper profile's frames carry no addresses"):
        Plan(topology, PAPER)
    assert Plan(topology, DEFAULT).profile.trailer_bytes == 4
