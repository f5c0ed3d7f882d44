"""DEBT on hostile input (issue 17): memory-safe, bounded, and only DecodeError.

The coder's numba kernels run without bounds checks, so the main test runs the
decoder (and the encoder on tiny images) in a process with numba's bounds checking
on, where an index outside an array raises IndexError instead of corrupting memory.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import ROOT, run_umci
from umci.codecs import debt, wavelet
from umci.errors import DecodeError, EncodeError

HARDENING = ROOT.parent / "shared" / "hardening"
CORPUS = ROOT / "tests" / "fuzz" / "corpus" / "debt"
#: Enough mutations to meet every header field and payload class many times over,
#: few enough to run in seconds once compiled.
MUTATIONS = 3000


def hardening(name: str) -> Path:
    path = HARDENING / name
    if not path.is_file():
        pytest.skip(f"{path.name} is not in ../shared/hardening beside the checkout")
    return path


def test_bounds_checked_corpus_and_mutations_raise_only_decode_error(
    pytestconfig: pytest.Config, tmp_path: Path
) -> None:
    # Numba's cache does not key on NUMBA_BOUNDSCHECK, so the checked machine code
    # lives in a directory of its own, kept between runs in pytest's cache (compiling
    # takes ~20 s); in a fresh one with the cache plugin off (-p no:cacheprovider).
    store = getattr(pytestconfig, "cache", None)
    cache = store.mkdir("numba-boundscheck") if store is not None else tmp_path / "numba"
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(cache)}
    script = ROOT / "tests" / "debt_boundscheck_run.py"
    result = subprocess.run(
        [sys.executable, str(script), str(CORPUS), str(MUTATIONS), "17"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    summary = result.stdout.strip().splitlines()[-1]
    assert summary.endswith(" 0 failures"), summary
    assert f"{MUTATIONS + len(list(CORPUS.iterdir()))} streams" in summary


def test_the_heap_corrupting_stream_is_one_error_line(tmp_path: Path) -> None:
    # 1x3 colour at 3 levels: empty subbands whose quadtree roots lay past the arrays
    # (exit 134, "double free or corruption", before).
    stream = hardening("heap_1x3_colour.debt")
    result = run_umci("debt", "decode", str(stream), "-o", str(tmp_path / "x.png"))
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1
    assert "levels" in result.stderr


def test_encoding_a_tiny_image_too_deep_is_one_error_line(tmp_path: Path) -> None:
    picture = hardening("tiny_1x3.png")
    out = tmp_path / "tiny.debt"
    args = ["debt", "encode", str(picture), "--bytes", "100", "--colour", "-o", str(out)]
    result = run_umci(*args, "--levels", "3")
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1
    assert "levels" in result.stderr
    assert not out.exists()
    assert run_umci(*args).returncode == 0  # at its own levels it codes
    assert debt.decode(out.read_bytes()).shape == (3, 1, 3)


def test_a_stream_read_from_stray_memory_is_refused() -> None:
    # 1x49 at 2 levels: it decoded to whatever lay past the arrays.
    ten = bytes.fromhex("420000304f41487a0fff")
    for size in (debt.MAX_SIZE, (debt.MAX_SIDE, debt.MAX_SIDE)):
        with pytest.raises(DecodeError, match="levels"):
            debt.decode(ten, max_size=size)


@pytest.mark.parametrize("size", [(1, 1), (1, 9), (9, 1), (2, 5), (3, 3), (5, 17), (240, 320)])
def test_levels_beyond_the_size_are_refused_both_ways(size: tuple[int, int]) -> None:
    height, width = size
    image = np.zeros(size, np.uint8)
    deepest = debt.max_levels(height, width)
    assert debt.decode(debt.encode(image, 100, levels=deepest), max_size=(width, height)).shape
    with pytest.raises(EncodeError, match="levels"):
        debt.encode(image, 100, levels=deepest + 1)
    fields = debt.HEADER.unpack(debt.encode(image, 100, levels=deepest))
    fields.update(levels=deepest + 1, top=2)
    with pytest.raises(DecodeError, match="levels"):
        debt.decode(debt.HEADER.pack(fields) + bytes(20), max_size=(width, height))


def test_a_header_larger_than_allowed_is_refused() -> None:
    wide = debt.encode(np.zeros((240, 321), np.uint8), 100)
    with pytest.raises(DecodeError, match="size"):
        debt.decode(wide)
    with pytest.raises(DecodeError, match="size"):
        debt.read_header(wide)
    assert debt.decode(wide, max_size=(321, 240)).shape == (240, 321)
    portrait = debt.encode(np.zeros((320, 240), np.uint8), 100)
    with pytest.raises(DecodeError, match="size"):
        debt.decode(portrait)  # width <= 320 and height <= 240: not rotated
    assert debt.decode(portrait, max_size=(240, 320)).shape == (320, 240)


def test_the_slow_crafted_prefix_is_refused_at_once() -> None:
    # 4096 x 4096 colour with a top plane no image reaches: 5-9 s and 0.9 GB before.
    data = hardening("slow_prefix82.debt").read_bytes()
    with pytest.raises(DecodeError, match="size"):
        debt.decode(data)
    with pytest.raises(DecodeError, match="top"):
        debt.decode(data, max_size=(debt.MAX_SIDE, debt.MAX_SIDE))


def test_step_gain_bounds_every_analysis_step() -> None:
    # max_top rests on STEP_GAIN: the largest absolute row sum of a one-level 1-D
    # analysis, borders included, for every length.
    gains = []
    for n in range(2, 70):
        matrix = np.stack([wavelet.forward(np.eye(n)[p : p + 1], 1)[0] for p in range(n)], 1)
        gains.append(np.abs(matrix).sum(axis=1).max())
    assert max(gains) <= debt.STEP_GAIN
    assert max(gains) > debt.STEP_GAIN - 1e-3  # and is not loose


@pytest.mark.parametrize("levels", [0, 1, 3, 6, 8])
def test_no_image_reaches_above_max_top(levels: int) -> None:
    # The pictures with the largest coefficients: extremes in checkerboards and blocks,
    # inside a full-shift ROI.
    y, x = np.mgrid[0:240, 0:320]
    for image in (
        ((x + y) % 2 * 255).astype(np.uint8),
        ((x // 8 + y // 8) % 2 * 255).astype(np.uint8),
        np.where((x < 160) & (y < 120), 255, 0).astype(np.uint8),
        np.full((240, 320), 255, np.uint8),
    ):
        data = debt.encode(image, 60, levels=levels, roi=[(0, 0, 320, 240)], roi_shift=15)
        info = debt.read_header(data)
        assert 0 <= info.top <= debt.max_top(levels, 15)
