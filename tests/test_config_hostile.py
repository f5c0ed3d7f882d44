"""Hostile scenario files: each one is a single error line and exit 2, never a hang,
a traceback or a value that passes and crashes a runtime later.

Every file goes through the real ``umci config check`` in its own process: the shared
hostile examples (``../shared/hardening/``, beside the checkout) and variants of
MERBOTS generated here, each of which broke the loader of 2026-12-16 (a bomb of nested
aliases ran past 60 s and 1 GB; a 5,000-digit integer, deep nesting and a 450-digit
constant ended in a traceback; a 1e8 camera, a 1e308 pose, ``address: true`` and a
duplicated key passed). The processes run side by side, so the file takes seconds.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.helpers import ROOT
from umci import config
from umci.config.yaml_io import show_value

HARDENING = ROOT.parent / "shared" / "hardening"
MERBOTS = (ROOT / "deploy" / "merbots.yaml").read_text()
#: Long enough for a loaded CI machine; the old loader spent longer than this on a bomb.
CHECK_TIMEOUT_S = 60


def edit(old: str, new: str) -> str:
    """MERBOTS with ``old`` replaced by ``new`` (which must be there)."""
    assert MERBOTS.count(old) == 1, old
    return MERBOTS.replace(old, new)


def alias_bomb(levels: int, width: int, leaf: str = "[x,x,x,x,x,x,x,x,x]") -> str:
    """Billion laughs: each level a list of ``width`` aliases of the one below."""
    lines = [f"x0: &a0 {leaf}"]
    for level in range(1, levels + 1):
        lines.append(f"x{level}: &a{level} [" + ",".join([f"*a{level - 1}"] * width) + "]")
    return "\n".join(lines) + "\n" + MERBOTS


#: name -> (file text, what its error line must say, how many lines: one per problem).
VARIANTS: dict[str, tuple[str, tuple[str, ...], int]] = {
    # 9^10 = 3.5e9 strings once expanded; 81 aliases.
    "bomb_nine_levels.yaml": (alias_bomb(9, 9), ("aliases",), 1),
    # 32 aliases, the most allowed, but 8,000 x 8^4 = 33 million strings expanded.
    "bomb_under_the_alias_count.yaml": (
        alias_bomb(4, 8, "[" + ",".join(["x"] * 8000) + "]"),
        (":2:", "aliases are expanded"),
        1,
    ),
    "int_5000_digits.yaml": (
        edit(
            "s100: {jitter_ms: 11.3}", "s100: {jitter_ms: 11.3, tx_fifo_bytes: 1" + "0" * 5000 + "}"
        ),
        (":20:", "integer of 5001 characters"),
        1,
    ),
    "int_5000_hex_digits.yaml": (
        edit("address: 1", "address: 0x" + "f" * 5000),
        (":30:", "integer of 5002 characters"),
        1,
    ),
    "deep_nesting.yaml": (
        edit("description: operator console", "description: " + "[" * 5000 + "]" * 5000 + " #"),
        (":26:", "nested more than"),
        1,
    ),
    "ber_450_digit_constant.yaml": (
        edit("s100: {jitter_ms: 11.3}", 's100: {jitter_ms: 11.3, ber: "0 * ' + "9" * 450 + '"}'),
        (":20:", "modems.s100.ber", "450 digits"),
        1,
    ),
    "ber_unary_chain.yaml": (
        edit("s100: {jitter_ms: 11.3}", 's100: {jitter_ms: 11.3, ber: "' + "-" * 498 + '0"}'),
        (":20:", "modems.s100.ber", "levels deep"),
        1,
    ),
    "camera_1e8.yaml": (
        edit("camera: {source: sim}", "camera: {source: sim, width: 100000000, height: 100000000}"),
        (":37:", "camera.width", "camera.height", "4096"),
        2,
    ),
    "pose_1e308.yaml": (
        edit("north_m: 2, east_m: 0, down_m: 1", "north_m: 2, east_m: -1e308, down_m: 1"),
        (":33:", "pose.east_m", "327.67"),
        1,
    ),
    "pose_past_the_wire.yaml": (
        edit("north_m: 2, east_m: 0, down_m: 1", "north_m: 2, east_m: 0, down_m: 400.0"),
        (":33:", "pose.down_m", "int16"),
        1,
    ),
    "address_true.yaml": (
        edit("address: 1", "address: true"),
        (":30:", "nodes[1] (bluerov).address", "not true or false"),
        1,
    ),
    "count_true.yaml": (
        edit("s100: {jitter_ms: 11.3}", "s100: {jitter_ms: 11.3, tx_fifo_bytes: true}"),
        (":20:", "modems.s100.tx_fifo_bytes", "not true or false"),
        1,
    ),
    "flag_one.yaml": (
        edit("simulated: true}", "simulated: 1}"),
        (":36:", "vehicle.simulated", "boolean"),
        1,
    ),
    "duplicate_key.yaml": (
        edit("    address: 1\n", "    address: 1\n    address: 7\n"),
        (":31:", '"address"', "line 30"),
        1,
    ),
    "duplicate_key_on_one_line.yaml": (
        edit("pose: {north_m: 2, east_m: 0,", "pose: {north_m: 2, north_m: 9, east_m: 0,"),
        (":33:", '"north_m"', "line 33"),
        1,
    ),
    "duplicate_top_level_key.yaml": (MERBOTS + "swarm: other\n", (":44:", "line 11", '"swarm"'), 1),
    "too_large.yaml": (MERBOTS + ("# padding\n" * 7000), ("larger than 64 KiB",), 1),
}


@dataclass(frozen=True)
class Checked:
    path: Path
    returncode: int | None  # None: still running at the timeout
    stdout: str
    stderr: str


def _hardening_files() -> list[Path]:
    if not HARDENING.is_dir():
        return []
    return sorted([*HARDENING.glob("cfg_*.yaml"), *HARDENING.glob("yaml_bomb_*.yaml")])


@pytest.fixture(scope="module")
def checked(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Checked]]:
    """``umci config check`` of every variant and hardening file, run side by side."""
    folder = tmp_path_factory.mktemp("hostile")
    paths = []
    for name, (text, _, _) in VARIANTS.items():
        (folder / name).write_text(text)
        paths.append(folder / name)
    paths += _hardening_files()
    running = {
        path: subprocess.Popen(
            [sys.executable, "-m", "umci", "config", "check", str(path)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for path in paths
    }
    results = {}
    try:
        for path, proc in running.items():
            try:
                out, err = proc.communicate(timeout=CHECK_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
                results[path.name] = Checked(path, None, out, err)
            else:
                results[path.name] = Checked(path, proc.returncode, out, err)
        yield results
    finally:
        for proc in running.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def assert_refused(result: Checked, lines: int = 1) -> list[str]:
    """Exit 2, nothing on stdout, ``lines`` lines on stderr that each name the file's line."""
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    got = result.stderr.splitlines()
    assert len(got) == lines, got
    assert got[0].startswith(f"umci config: error: {result.path}:")
    for line in got[1:]:
        assert line.startswith(f"{result.path}:"), line
    return got


@pytest.mark.parametrize("name", list(VARIANTS))
def test_a_hostile_variant_is_one_line_per_problem_and_exit_2(
    checked: dict[str, Checked], name: str
) -> None:
    _, words, lines = VARIANTS[name]
    text = "\n".join(assert_refused(checked[name], lines))
    for word in words:
        assert word in text, (word, text)


@pytest.mark.parametrize("name", [path.name for path in _hardening_files()] or ["(none)"])
def test_each_shared_hostile_file_is_one_line_and_exit_2(
    checked: dict[str, Checked], name: str
) -> None:
    if name == "(none)":
        pytest.skip(f"the shared hostile scenario files are not beside the checkout ({HARDENING})")
    line = assert_refused(checked[name])[0]
    # The line says what is wrong where: the field, or the construct the loader refuses.
    expected = {
        "cfg_address_bool.yaml": "nodes[1] (bluerov).address",
        "cfg_huge_pose.yaml": "pose.north_m",
        "cfg_dup_key.yaml": 'duplicate key "address"',
        "cfg_ber_unary_chain.yaml": "modems.s100.ber",
        "yaml_bomb_7.yaml": "aliases",
    }
    assert expected.get(name, "") in line


def test_the_shipped_scenarios_are_within_every_limit() -> None:
    """The limits leave room: the shipped files are far below each one."""
    for name in config.PACKAGED_SCENARIOS:
        text = config.packaged_text(name)
        assert len(text.encode()) * 10 < config.MAX_SCENARIO_BYTES, name
        config.parse_scenario(text)


def test_the_error_report_spells_only_the_start_of_a_huge_value() -> None:
    """A value that cannot be spelt in full -- one that contains itself, an integer of
    5,000 digits (str() refuses it), a million items -- is shown by its first characters."""
    looped: list[object] = ["x"]
    looped.append(looped)
    shared = ["x"] * 1000
    huge = [shared] * 1000
    assert show_value(looped) == '["x", ' * 9 + '["x...'
    assert show_value(10**5000) == "an integer of more than 60 digits"
    assert show_value(huge).startswith('[["x", "x", "x"')
    assert len(show_value(huge)) == 60
    # Ordinary values are spelt exactly as JSON (and so YAML) spells them.
    assert show_value({"a": [1, 2.5, None, True]}) == '{"a": [1, 2.5, null, true]}'
    assert show_value("é" * 100) == '"' + "é" * 56 + "..."
