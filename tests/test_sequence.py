"""The ROV agent's order sequence file: what a restarted node resumes from."""

from __future__ import annotations

from pathlib import Path

import pytest

from umci.agents.sequence import SequenceFile


def test_the_stored_eoid_is_read_back_by_the_next_process(tmp_path: Path) -> None:
    store = SequenceFile(tmp_path / "state", "twinbot", "iv1")
    assert store.load() is None  # no earlier process
    store.save(1)
    assert SequenceFile(tmp_path / "state", "twinbot", "iv1").load() == 1
    store.save(0)
    assert store.load() == 0
    assert sorted(p.name for p in (tmp_path / "state").iterdir()) == ["twinbot-iv1.eoid"]


def test_a_damaged_file_starts_the_sequence_afresh(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    store = SequenceFile(tmp_path, "twinbot", "iv1")
    store.path.write_text("7\n")
    assert store.load() is None
    assert "not 0 or 1" in caplog.text
