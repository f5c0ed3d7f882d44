"""The counter file of frame authentication (umci/agents/frame_counters.py)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from umci.agents.frame_counters import CounterFile, CounterFileError
from umci.stack.frame import Frame
from umci.stack.frame_auth import COUNTER_LIMIT, AuthParams, FrameAuth, Pair

PARAMS = AuthParams(bytes(range(32)))
KEY_ID = PARAMS.key_id


def test_missing_then_saved_then_loaded(tmp_path: Path) -> None:
    file = CounterFile(tmp_path / "state", "twinbot", "rov1", KEY_ID)
    assert file.load() is None
    send = {(1, 0): 4096, (1, 15): 7}
    floors = {(0, 1): COUNTER_LIMIT - 1, (2, 0): 0}
    file.save(send, floors)
    assert file.load() == (send, floors)
    assert [p.name for p in file.path.parent.iterdir()] == ["twinbot-rov1.ctr"]


@pytest.mark.parametrize(
    "text",
    [
        "",
        "{",
        f'{{"key": "{KEY_ID}", "send": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": [], "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0-16": 1}}, "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0:1": 1}}, "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0-1": -1}}, "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0-1": 4294967296}}, "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0-1": true}}, "floors": {{}}}}',
        f'{{"key": "{KEY_ID}", "send": {{"0-1": 1.5}}, "floors": {{}}}}',
    ],
)
def test_an_unusable_file_is_a_refusal_not_a_fresh_start(
    tmp_path: Path, text: str, caplog: pytest.LogCaptureFixture
) -> None:
    file = CounterFile(tmp_path, "s", "n", KEY_ID)
    file.path.write_text(text)
    with caplog.at_level(logging.WARNING), pytest.raises(CounterFileError, match="reuse counters"):
        file.load()
    assert "refusing to start authenticated" in caplog.text


def test_a_file_kept_for_another_key_counts_as_none(tmp_path: Path) -> None:
    """Under a new key the old floors would refuse every peer's fresh counters."""
    CounterFile(tmp_path, "s", "n", KEY_ID).save({(1, 0): 500}, {(0, 1): 900})
    other = AuthParams(bytes(range(1, 33))).key_id
    assert other != KEY_ID
    assert CounterFile(tmp_path, "s", "n", other).load() is None
    assert CounterFile(tmp_path, "s", "n", KEY_ID).load() == ({(1, 0): 500}, {(0, 1): 900})


def test_an_unreadable_file_is_a_refusal(tmp_path: Path) -> None:
    file = CounterFile(tmp_path, "s", "n", KEY_ID)
    file.path.mkdir()
    with pytest.raises(CounterFileError, match="cannot be read"):
        file.load()


def test_the_sender_reserves_ahead_once_per_margin(tmp_path: Path) -> None:
    file = CounterFile(tmp_path, "s", "operator", KEY_ID)
    written: list[dict[Pair, int]] = []

    def reserve(send: dict[Pair, int], floors: dict[Pair, int]) -> None:
        written.append(send)
        file.save(send, floors)

    auth = FrameAuth(PARAMS, reserve=reserve)
    margin = PARAMS.reserve_margin
    for _ in range(2 * margin + 1):
        auth.seal(Frame(b"", 0, 1))
    assert written == [{(0, 1): margin}, {(0, 1): 2 * margin}, {(0, 1): 3 * margin}]
    loaded = file.load()
    assert loaded is not None
    assert loaded[0] == {(0, 1): 3 * margin}
