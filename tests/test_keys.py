"""Key expressions: built in one place, parsed back to what they name."""

from __future__ import annotations

import pytest

from umci import keys


def test_every_key_builds_and_parses_back() -> None:
    cases = [
        (keys.gpli_tx("twinbot", "iv1", "rf1"), keys.KeyKind.GPLI),
        (keys.gpli_rx("twinbot", "iv1", "rf1"), keys.KeyKind.GPLI),
        (keys.gpli_state("twinbot", "iv1", "rf1"), keys.KeyKind.GPLI),
        (keys.nav_pose("twinbot", "iv2"), keys.KeyKind.POSE),
        (keys.camera_offered("twinbot", "iv2"), keys.KeyKind.CAMERA_OFFERED),
        (keys.alive("twinbot", "scout"), keys.KeyKind.ALIVE),
        (keys.rov_status("twinbot", 3), keys.KeyKind.ROV_STATUS),
        (keys.rov_image("twinbot", 14), keys.KeyKind.ROV_IMAGE),
        (keys.rov_cmd("twinbot", 1, keys.Command.GOTO), keys.KeyKind.ROV_CMD),
        (keys.rov_orders("twinbot", 2), keys.KeyKind.ROV_ORDERS),
        (keys.rov_events("twinbot", 5), keys.KeyKind.ROV_EVENTS),
        (keys.simnet_events("twinbot"), keys.KeyKind.SIMNET_EVENTS),
        (keys.simnet_stats("twinbot"), keys.KeyKind.SIMNET_STATS),
        (keys.simnet_air("twinbot", "rf1", "iv1"), keys.KeyKind.SIMNET_FRAME),
        (keys.simnet_heard("twinbot", "rf1", "iv1"), keys.KeyKind.SIMNET_FRAME),
    ]
    for key, kind in cases:
        assert key.startswith("umci/twinbot/")
        parsed = keys.parse(key)
        assert parsed is not None
        assert parsed.kind is kind
        assert parsed.swarm == "twinbot"


def test_parsed_fields() -> None:
    p = keys.parse("umci/twinbot/iv1/gpli/rf1/rx")
    assert p == keys.ParsedKey(
        keys.KeyKind.GPLI, "twinbot", node="iv1", link="rf1", stream=keys.GpliStream.RX
    )
    p = keys.parse(keys.simnet_heard("twinbot", "vlc1", "iv2"))
    assert p == keys.ParsedKey(
        keys.KeyKind.SIMNET_FRAME, "twinbot", node="iv2", link="vlc1", water=keys.WaterStream.HEARD
    )
    p = keys.parse(keys.camera_offered("twinbot", "iv2"))
    assert p == keys.ParsedKey(keys.KeyKind.CAMERA_OFFERED, "twinbot", node="iv2")
    p = keys.parse(keys.rov_cmd("twinbot", 7, keys.Command.CANCEL))
    assert p is not None
    assert (p.addr, p.command) == (7, keys.Command.CANCEL)


@pytest.mark.parametrize(
    "key",
    [
        "umci",
        "other/twinbot/iv1/alive",
        "umci/twinbot/rov/15/status",
        "umci/twinbot/rov/0/status",
        "umci/twinbot/rov/3/cmd/selfdestruct",
        "umci/twinbot/iv1/gpli/rf1/bogus",
        "umci/twinbot/iv1/nav",
        "umci/twinbot/iv1/camera",
        "umci/twinbot/iv1/camera/offered/png",
        "umci/twinbot/simnet/rf1/iv1/sent",
    ],
)
def test_foreign_keys_are_not_parsed(key: str) -> None:
    assert keys.parse(key) is None


@pytest.mark.parametrize(
    "name", ["", "Rov1", "rov/1", "rov*", "a" * 33, "1rov", "rov$", "rov", "simnet"]
)
def test_names_that_cannot_be_key_chunks(name: str) -> None:
    with pytest.raises(ValueError, match="name"):
        keys.check_name(name, "node name")


def test_bad_address() -> None:
    with pytest.raises(ValueError, match=r"1\.\.14"):
        keys.rov_status("twinbot", 15)


def test_wildcards() -> None:
    assert keys.everything() == "umci/**"
    assert keys.everything("twinbot") == "umci/twinbot/**"
    assert keys.gpli_all("twinbot") == "umci/twinbot/*/gpli/*/*"
    assert keys.alive("twinbot") == "umci/twinbot/*/alive"
    assert keys.rov_cmd_all("twinbot") == "umci/twinbot/rov/*/cmd/*"


@pytest.mark.parametrize(
    "chunk",
    [
        "\u00b2",  # a superscript two: str.isdigit() says yes, int() refuses
        "5" * 5000,  # int() refuses past 4,300 digits
        "\u0663",  # an Arabic-Indic three: int() takes it as 3
        "\u06f3",  # the Persian three
        "\uff13",  # a full-width three
        "+3",
        "-3",
        " 3",
        "3 ",
        "3\n",
        "03",  # one spelling per address: rov_status never writes a leading zero
        "0",
        "15",
        "3.0",
        "",
    ],
)
def test_an_address_chunk_is_ascii_decimal_1_to_14_or_the_key_is_not_umcis(chunk: str) -> None:
    """The key comes from the network: no chunk raises, none is read as another ROV."""
    for tail in ("status", "image", "cmd/goto"):
        assert keys.parse(f"umci/twinbot/rov/{chunk}/{tail}") is None


@pytest.mark.parametrize("chunk", ["\u00b2", "5" * 5000, "\u0663", "+3", "03", "0", "15", ""])
def test_parse_address(chunk: str) -> None:
    assert keys.parse_address(chunk) is None
    assert keys.parse_address("14") == 14


def test_every_address_spelled_by_the_builders_parses_back() -> None:
    for addr in range(1, 15):
        parsed = keys.parse(keys.rov_cmd("twinbot", addr, keys.Command.ARM))
        assert parsed is not None
        assert parsed.addr == addr


@pytest.mark.parametrize(
    "key",
    [
        "umci/Twinbot/iv1/alive",  # no builder writes a name it would refuse
        "umci/twinbot/iv1\n/alive",
        "umci/twinbot/rov/alive",
        "umci/twinbot/iv1/gpli/RF1/tx",
        "umci/twinbot/simnet/rf1/i*v1/air",
        "umci/twinbot/rov",
    ],
)
def test_names_a_builder_would_refuse_are_not_parsed(key: str) -> None:
    assert keys.parse(key) is None


def test_a_trailing_newline_is_no_name() -> None:
    with pytest.raises(ValueError, match="name"):
        keys.check_name("iv1\n", "node name")
