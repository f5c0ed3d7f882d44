"""``umci frame`` as a user runs it: real processes, real pipes."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from tests.helpers import MOVE_PDU_JSON, run_umci
from umci import __version__
from umci.stack.crc import crc16_bytes

STATUS_HEX = "897B00D3FFFA00877FEC0180"
STATUS_JSON = {
    "ready": True,
    "eoid": 0,
    "loc": False,
    "hold_heading": False,
    "armed": True,
    "mode": "stabilize",
    "x_m": 1.23,
    "y_m": -0.45,
    "z_m": 2.5,
    "heading_deg": 270,
    "roll_deg": -5,
    "pitch_deg": 12,
    "poll_echo": 0,
}


def decode(hex_text: str, *options: str) -> dict[str, object]:
    result = run_umci("frame", "decode", hex_text, *options)
    assert result.returncode == 0, result.stderr
    obj = json.loads(result.stdout)
    assert isinstance(obj, dict)
    return obj


def test_version_and_help() -> None:
    assert run_umci("--version").stdout.strip() == f"umci {__version__}"
    for args in (["--help"], ["frame", "--help"], ["frame", "decode", "--help"],
                 ["frame", "encode", "--help"], ["config", "--help"]):  # fmt: skip
        result = run_umci(*args)
        assert result.returncode == 0
        assert "usage: umci" in result.stdout


def test_paper_move_vector() -> None:
    obj = decode("55 07 00 81 0A EC 00 05 81 62 AA", "--framing", "paper")
    assert obj == {
        "framing": "paper",
        "length": 7,
        "crc_ok": True,
        "direction": "op2rov",
        "pdu": MOVE_PDU_JSON,
    }
    # The same frame is found without being told its framing.
    assert decode("5507008 10AEC00058162AA") == obj


def test_rov_reply_vectors() -> None:
    no_image = decode(f"550E0C{STATUS_HEX}001705", "--framing", "paper", "--direction", "rov2op")
    assert no_image["pdu"] == {
        "ft": 0,
        "lt": 0,
        "recovered": 0,
        "status": STATUS_JSON,
        "isn": 0,
        "ci": 0,
        "itsn": 0,
        "trunk_hex": "",
    }
    trunk = decode(f"5512CC{STATUS_HEX}8041424344A410", "--framing", "paper")
    assert trunk["direction"] == "rov2op"
    assert trunk["pdu"] == {
        "ft": 1,
        "lt": 1,
        "recovered": 0,
        "status": STATUS_JSON,
        "isn": 1,
        "ci": 0,
        "itsn": 0,
        "trunk_hex": "41424344",
    }


@pytest.mark.parametrize(
    "hex_frame",
    [
        "55070081 0AEC0005 8162AA",
        f"550E0C{STATUS_HEX}001705",
        f"5512CC{STATUS_HEX}8041424344A410",
    ],
)
def test_decode_then_encode_gives_the_bytes_back(hex_frame: str) -> None:
    decoded = run_umci("frame", "decode", hex_frame)
    encoded = run_umci("frame", "encode", stdin=decoded.stdout)
    assert encoded.returncode == 0, encoded.stderr
    assert encoded.stdout.strip() == hex_frame.replace(" ", "").lower()


def test_encode_goto_and_image_settings_vectors() -> None:
    goto = {"framing": "paper", "pdu": {"oid": 1, "order": {
        "type": "goto", "x_m": 1.5, "y_m": -2.25, "z_m": 3.0, "heading_deg": 90}}}  # fmt: skip
    out = run_umci("frame", "encode", stdin=json.dumps(goto))
    assert out.returncode == 0, out.stderr
    # 0x55, length 10, image flags 0, then the reference's OperatorMessageV2 bytes.
    assert out.stdout.strip()[:24] == "550a00" + "86" + "96001fff2c015a00"
    settings = {"src": 0, "dst": 1, "pdu": {"order": {
        "type": "image_settings", "roi": [10, 20, 300, 200], "shift": 3, "mono": True,
        "size_bytes": 398}}}  # fmt: skip
    out = run_umci("frame", "encode", stdin=json.dumps(settings))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip()[6:26] == "0004" + "028144b0c831018e"


def test_issue_example_json_encodes() -> None:
    example = (
        '{"framing":"umci","src":0,"dst":3,"length":7,"crc_ok":true,"direction":"op2rov",'
        '"pdu":{"eisn":0,"ic":0,"rit":0,"oid":1,"clo":0,"order":{"type":"move","x":10,'
        '"y":-20,"z":0,"r":5,"arm":true,"disarm":false,"mode":"stabilize"}}}'
    )
    out = run_umci("frame", "encode", stdin=example)
    assert out.returncode == 0, out.stderr
    expected = json.loads(example)
    expected["pdu"]["pp"] = 0  # a field added since: the poll parity, 0 when not given
    assert decode(out.stdout.strip()) == expected


@pytest.mark.parametrize(
    ("stdin", "message"),
    [
        ("not json", "not JSON"),
        (
            '{"src":0,"dst":1,"pdu":{"order":{"type":"move","x":300}}}',
            "move.x: 300 is out of range",
        ),
        ('{"src":0,"dst":1,"pdu":{"order":{"type":"warp"}}}', "type"),
        ('{"src":0,"dst":1,"pdu":{"order":{"type":"move","speed":3}}}', "speed"),
        ('{"src":16,"dst":1}', "src"),
        ('{"src":0,"dst":1,"length":3}', "length"),
    ],
)
def test_encode_errors_are_one_line(stdin: str, message: str) -> None:
    out = run_umci("frame", "encode", stdin=stdin)
    assert out.returncode == 2
    assert message in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert "Traceback" not in out.stderr


def test_decode_errors() -> None:
    bad_hex = run_umci("frame", "decode", "55zz")
    assert bad_hex.returncode == 2
    assert "not hexadecimal" in bad_hex.stderr
    short = run_umci("frame", "decode", "5501")
    assert short.returncode == 2
    assert "Traceback" not in short.stderr
    # A well-framed payload that is no PDU: JSON with an error, exit status 1.
    junk = run_umci("frame", "decode", "550101ff1af1", "--framing", "umci")
    assert junk.returncode == 1
    obj = json.loads(junk.stdout)
    assert obj["crc_ok"] is True
    assert obj["pdu"] is None
    assert "byte" in obj["error"]


def test_bad_crc_is_reported_not_hidden() -> None:
    obj = decode("55 07 00 81 0A EC 00 05 81 62 AB", "--framing", "paper")
    assert obj["crc_ok"] is False
    assert obj["pdu"]["order"]["type"] == "move"


def test_decode_many_from_stdin_and_layouts() -> None:
    out = run_umci(
        "frame", "decode", "-", stdin="55070081 0AEC00058162AA\n\n550E0C" + STATUS_HEX + "001705\n"
    )
    assert out.returncode == 0
    assert [json.loads(x)["direction"] for x in out.stdout.splitlines()] == ["op2rov", "rov2op"]
    layouts = run_umci("frame", "layouts")
    assert layouts.returncode == 0
    assert "### status (12 bytes)" in layouts.stdout
    assert "| 13 signed | roll_deg | -180..180 |" in layouts.stdout


def test_original_frames_of_later_versions() -> None:
    wa = decode("55 55 55 07 00 81 0A EC 00 05 81 62 43")
    assert wa["framing"] == "waframe"
    assert wa["pdu"]["order"]["type"] == "move"
    assert decode("55 0F 00 02 0C 73") == {
        "framing": "dcmac",
        "src": 0,
        "dst": 15,
        "length": 0,
        "crc_ok": True,
        "mac": {"type": "sync", "ack_mask": 2},
    }
    rts = decode("55 10 01 00 1D EF 0B", "--framing", "dcmac")
    assert rts["mac"] == {"type": "rts", "ack_mask": 0, "size_bytes": 58}
    again = run_umci("frame", "encode", stdin=json.dumps(rts))
    assert again.stdout.strip() == "551001001def0b"


@pytest.mark.parametrize(
    ("stdin", "message"),
    [
        (
            '{"src":0,"dst":1,"pdu":{"order":{"type":"goto","x_m":1e307,"y_m":0,"z_m":0,'
            '"heading_deg":0}}}',
            "goto.x_m: 1e+307 m is out of range",
        ),
        ('{"src":0,"dst":1,"pdu":{"status":{"z_m":-1e308}}}', "status.z_m"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ('{"src":0,"dst":1,"pdu":{"order":{"type":"move","x":' + "9" * 5000 + "}}}", "digits"),
    ],
    ids=["goto-1e307", "status-1e308", "nested", "5000-digits"],
)
def test_hostile_json_is_one_line_and_exit_2(stdin: str, message: str) -> None:
    """Each of these ended in a traceback and exit 1 (OverflowError, RecursionError,
    ValueError from the JSON parser)."""
    out = run_umci("frame", "encode", stdin=stdin)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(("args", "stdin"), [(("",), ""), ((" : ",), ""), (("-",), "\n  \n")])
def test_decoding_nothing_is_an_error(args: tuple[str, ...], stdin: str) -> None:
    """``umci frame decode ""`` printed nothing and exited 0, as if a frame had decoded."""
    out = run_umci("frame", "decode", *args, stdin=stdin)
    assert out.returncode == 2
    assert out.stdout == ""
    assert out.stderr.startswith("umci frame: error: HEX: ")
    assert len(out.stderr.strip().splitlines()) == 1


#: docs/security.md's worked example: key 00..1f, the Move above from 0 to 3 at counter 300.
SEALED_300 = "55030b00810aec0005812cd77f0f6e85"


def test_keygen_writes_a_private_key_once(tmp_path: Path) -> None:
    key = tmp_path / "swarm.key"
    made = run_umci("frame", "keygen", str(key))
    assert made.returncode == 0, made.stderr
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert len(bytes.fromhex(key.read_text().strip())) == 32
    again = run_umci("frame", "keygen", str(key))
    assert again.returncode == 2
    assert "never overwritten" in again.stderr
    other = tmp_path / "other.key"
    assert run_umci("frame", "keygen", str(other)).returncode == 0
    assert other.read_text() != key.read_text()


def _vector_key(tmp_path: Path, mode: int = 0o600) -> str:
    key = tmp_path / "vector.key"
    key.write_text(bytes(range(32)).hex() + "\n")
    key.chmod(mode)
    return str(key)


def test_decode_shows_the_trailer_and_the_verdict(tmp_path: Path) -> None:
    key = _vector_key(tmp_path)
    # One changed tag bit, the CRC made right: the tag is bad whatever the floor.
    forged = bytearray(bytes.fromhex(SEALED_300))
    forged[12] ^= 1
    forged[-2:] = crc16_bytes(bytes(forged[1:-2]))
    out = run_umci(
        "frame",
        "decode",
        "-",
        "--key",
        key,
        "--floor",
        "299",
        stdin=f"{SEALED_300}\n{forged.hex()}",
    )
    assert out.returncode == 0, out.stderr
    good, bad = (json.loads(line) for line in out.stdout.splitlines())
    assert good["length"] == 11
    assert good["pdu"] == MOVE_PDU_JSON
    assert good["auth"] == {
        "ctr": 44,
        "tag": "d77f0f",
        "counter": 300,
        "tag_ok": True,
        "verdict": "accepted",
    }
    assert (bad["auth"]["tag_ok"], bad["auth"]["verdict"]) == (False, "tag")
    # A receiver that accepted 300 already calls it a replay; one far behind, a gap.
    assert decode(SEALED_300, "--key", key, "--floor", "300")["auth"]["verdict"] == "replay"
    fresh = decode(SEALED_300, "--key", key)["auth"]
    assert (fresh["counter"], fresh["tag_ok"], fresh["verdict"]) == (300, True, "tag")


def test_encode_seals_and_decode_encode_gives_the_bytes_back(tmp_path: Path) -> None:
    key = _vector_key(tmp_path)
    decoded = run_umci("frame", "decode", SEALED_300, "--key", key)
    encoded = run_umci("frame", "encode", "--key", key, stdin=decoded.stdout)
    assert encoded.returncode == 0, encoded.stderr
    assert encoded.stdout.strip() == SEALED_300


def test_key_errors_are_one_line(tmp_path: Path) -> None:
    shared = _vector_key(tmp_path, 0o644)
    out = run_umci("frame", "decode", SEALED_300, "--key", shared)
    assert out.returncode == 2
    assert "chmod 600" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    key = _vector_key(tmp_path)
    paper = run_umci("frame", "decode", "55070081 0AEC0005 8162AA", "--key", key,
                     "--framing", "paper")  # fmt: skip
    assert paper.returncode == 2
    assert "carries no tag" in paper.stderr
    bad = run_umci("frame", "decode", SEALED_300, "--key", key, "--tag-bytes", "1")
    assert bad.returncode == 2
    assert "tag_bytes" in bad.stderr
