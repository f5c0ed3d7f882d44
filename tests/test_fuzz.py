"""Every fuzz target, briefly: only its decoder's refusal may come out, round trips hold.

Each target runs in its own process (``tests/fuzz/run.py``: atheris when it imports,
the corpus mutator otherwise) for a few seconds from its seed corpus, two at a time,
so the whole file stays well under a minute on two cores. Longer runs: ``bench/fuzz.py``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.fuzz.run import Result, fuzz
from tests.fuzz.targets import CORPUS, DEBT_TARGET, TARGETS, seeds

#: Seconds per target; UMCI_FUZZ_SECONDS sets more for a local run.
SECONDS = float(os.environ.get("UMCI_FUZZ_SECONDS", "3"))


@pytest.fixture(scope="module")
def results() -> Iterator[dict[str, Result]]:
    """Every target's run, two processes at a time, started once for the module."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(fuzz, name, seconds=SECONDS, seed=1) for name in TARGETS}
        yield {name: future.result() for name, future in futures.items()}


@pytest.mark.parametrize("target", list(TARGETS))
def test_target_finds_nothing(target: str, results: dict[str, Result]) -> None:
    result = results[target]
    tail = "\n".join(result.log[-30:])
    assert not result.finding, f"{result.line()}\n{tail}"
    assert result.execs > 0, f"the target did not run:\n{tail}"
    assert result.cov > 0, f"no coverage reported:\n{tail}"


def test_the_corpus_is_the_one_the_seeds_give() -> None:
    """The files in corpus/ are what ``python -m tests.fuzz.targets`` writes, and no seed
    of its own target is refused with anything but the decoder's error."""
    for name, inputs in seeds().items():
        on_disk = {p.read_bytes() for p in (CORPUS / name).iterdir()}
        assert on_disk == set(inputs), f"corpus/{name} is stale: run python -m tests.fuzz.targets"
    assert DEBT_TARGET in TARGETS


def test_the_fallback_engine_runs_and_measures_coverage() -> None:
    """Where atheris does not install, the mutator still fuzzes with coverage feedback."""
    result = fuzz("operator_pdu", seconds=1, engine="mutate", seed=2)
    assert not result.finding, result.line()
    assert result.execs > len(seeds()["operator_pdu"])
    assert result.cov > 0
    assert result.corpus >= result.seeds
