"""``umci debt`` as a field team runs it: real processes, files on disk."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.helpers import run_umci
from umci import debt_benchmark as benchmark
from umci.codecs.peers import available_peers
from umci.codecs.quality import psnr


def photo(height: int = 240, width: int = 320, seed: int = 3) -> np.ndarray:
    """A colour frame with smooth shapes and some texture, like a hazy underwater view."""
    rng = np.random.default_rng(seed)
    planes = [cv2.GaussianBlur(rng.normal(0, 1, (height, width)), (0, 0), 6) for _ in range(3)]
    yy, xx = np.mgrid[0:height, 0:width]
    waves = 25 * np.sin(xx / 11.0) * np.cos(yy / 17.0)
    bgr = [110 + 50 * p / p.std() + waves + 20 * k for k, p in enumerate(planes)]
    return np.clip(np.dstack(bgr), 0, 255).astype(np.uint8)


@pytest.fixture
def frame(tmp_path: Path) -> Path:
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), photo())
    return path


def grey(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2GRAY)


def encode(frame: Path, out: Path, *options: str) -> None:
    result = run_umci("debt", "encode", str(frame), "-o", str(out), *options)
    assert result.returncode == 0, result.stderr
    assert len(result.stderr.splitlines()) == 1


def decode(stream: Path, out: Path, *options: str) -> np.ndarray:
    result = run_umci("debt", "decode", str(stream), "-o", str(out), *options)
    assert result.returncode == 0, result.stderr
    assert len(result.stderr.splitlines()) == 1
    image = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert image is not None
    return image


def test_help_texts() -> None:
    for args in (["debt"], ["debt", "encode"], ["debt", "decode"], ["debt", "bench"]):
        result = run_umci(*args, "--help")
        assert result.returncode == 0
        assert "usage: umci debt" in result.stdout


def test_round_trip(frame: Path, tmp_path: Path) -> None:
    stream = tmp_path / "frame.debt"
    result = run_umci("debt", "encode", str(frame), "--bytes", "1000", "-o", str(stream))
    assert result.returncode == 0, result.stderr
    assert 0 < stream.stat().st_size <= 1000
    summary = result.stderr.strip()
    assert "\n" not in summary
    assert "1000" in summary
    assert "320x240" in summary

    image = decode(stream, tmp_path / "out.png")
    assert image.shape == (240, 320)
    assert image.dtype == np.uint8
    assert psnr(grey(frame), image) > 25


def test_a_prefix_is_a_coarser_image(frame: Path, tmp_path: Path) -> None:
    stream = tmp_path / "frame.debt"
    encode(frame, stream, "--bytes", "2000")
    full = decode(stream, tmp_path / "full.png")
    coarse = decode(stream, tmp_path / "coarse.png", "--prefix", "300")
    assert coarse.shape == full.shape
    reference = grey(frame)
    assert psnr(reference, coarse) < psnr(reference, full) - 2


def test_colour(frame: Path, tmp_path: Path) -> None:
    stream = tmp_path / "frame.debt"
    encode(frame, stream, "--bytes", "2000", "--colour")
    image = decode(stream, tmp_path / "out.png")
    assert image.shape == (240, 320, 3)
    assert psnr(cv2.imread(str(frame)), image) > 20


def test_roi_is_sharper(frame: Path, tmp_path: Path) -> None:
    rect = (112, 64, 208, 128)
    plain, focused = tmp_path / "plain.debt", tmp_path / "roi.debt"
    encode(frame, plain, "--bytes", "800")
    encode(frame, focused, "--bytes", "800", "--roi", ",".join(map(str, rect)), "--shift", "3")
    x0, y0, x1, y1 = rect
    inside = grey(frame)[y0:y1, x0:x1]
    without = decode(plain, tmp_path / "plain.png")[y0:y1, x0:x1]
    with_roi = decode(focused, tmp_path / "roi.png")[y0:y1, x0:x1]
    assert psnr(inside, with_roi) > psnr(inside, without) + 1


@pytest.mark.parametrize(
    "options",
    [
        ["--roi", "1,2,3"],
        ["--roi", "a,b,c,d"],
        ["--roi", "50,10,40,20"],
        ["--roi", "0,0,400,100"],
        ["--roi", "0,0,10,10", "--shift", "16"],
        ["--roi", "0,0,10,10", "--shift", "-1"],
        ["--shift", "3"],
        ["--bytes", "0"],
        ["--bytes", "3"],
    ],
    ids=lambda options: " ".join(options),
)
def test_bad_encode_options(frame: Path, tmp_path: Path, options: list[str]) -> None:
    args = ["--bytes", "1000", *options] if "--bytes" not in options else options
    result = run_umci("debt", "encode", str(frame), *args, "-o", str(tmp_path / "x.debt"))
    assert_user_error(result.returncode, result.stderr)
    assert not (tmp_path / "x.debt").exists()


def test_bad_files(frame: Path, tmp_path: Path) -> None:
    stream = tmp_path / "frame.debt"
    encode(frame, stream, "--bytes", "500")
    not_an_image = tmp_path / "notes.png"
    not_an_image.write_text("not a picture")
    attempts = [
        ["encode", str(tmp_path / "missing.png"), "--bytes", "500", "-o", str(stream)],
        ["encode", str(not_an_image), "--bytes", "500", "-o", str(stream)],
        ["decode", str(tmp_path / "missing.debt"), "-o", str(tmp_path / "x.png")],
        ["decode", str(frame), "-o", str(tmp_path / "x.png")],
        ["decode", str(stream), "--prefix", "0", "-o", str(tmp_path / "x.png")],
        ["decode", str(stream), "--prefix", "2", "-o", str(tmp_path / "x.png")],
        ["decode", str(stream), "-o", str(tmp_path / "x.unknown")],
        ["decode", str(stream), "-o", str(tmp_path / "no" / "such" / "dir.png")],
    ]
    for args in attempts:
        result = run_umci("debt", *args)
        assert_user_error(result.returncode, result.stderr)


def test_max_size_bounds_what_decode_takes(tmp_path: Path) -> None:
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), photo(300, 1100))
    stream = tmp_path / "big.debt"
    encode(big, stream, "--bytes", "500")
    out = tmp_path / "out.png"
    refused = run_umci("debt", "decode", str(stream), "-o", str(out))  # above 1024x1024
    assert_user_error(refused.returncode, refused.stderr)
    assert "1100x300" in refused.stderr
    assert not out.exists()
    assert decode(stream, out, "--max-size", "1100x300").shape == (300, 1100)
    for bad in ("1100", "0x300", "axb", "5000x10", "1100x300x2"):
        result = run_umci("debt", "decode", str(stream), "--max-size", bad, "-o", str(out))
        assert_user_error(result.returncode, result.stderr)
        assert "--max-size" in result.stderr


def assert_user_error(status: int, stderr: str) -> None:
    assert status == 2, stderr
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert stderr.startswith("umci debt: error: ")
    assert "Traceback" not in stderr


def test_bench_json(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    (photos / "masks_suim").mkdir(parents=True)
    cv2.imwrite(str(photos / "a.png"), photo(150, 200, seed=1))
    cv2.imwrite(str(photos / "b.png"), photo(256, 256, seed=2))
    # A SUIM-style label mask: a robot (red) at x 64-128, y 96-160 of the 256x256 photo.
    mask = np.zeros((256, 256, 3), np.uint8)
    mask[96:160, 64:128] = (0, 0, 255)
    mask[0:40, :] = (255, 0, 0)
    cv2.imwrite(str(photos / "masks_suim" / "b_mask.png"), mask)

    result = run_umci(
        "debt",
        "bench",
        "--images",
        str(photos),
        "--budgets",
        "500,1000",
        "--repeats",
        "1",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip(), "no progress shown"
    report = json.loads(result.stdout)
    assert set(report) == {"budgets", "codecs", "timing_ms", "roi"}
    assert report["budgets"] == [500, 1000]

    usable, _ = available_peers()
    assert set(report["codecs"]) == {"debt", *usable}
    prepared = benchmark.load_photos(photos)
    for name, per_budget in report["codecs"].items():
        assert set(per_budget) == {"500", "1000"}
        for budget, summary in per_budget.items():
            assert set(summary) == {"psnr_mean", "ssim_mean", "fit"}
            if name == "debt":
                expected = 2
            else:
                coder = usable[name].encode_within
                expected = sum(coder(p.image, int(budget)) is not None for p in prepared)
            assert summary["fit"] == expected, (name, budget)
            if expected:
                assert summary["psnr_mean"] > 15
                assert 0 < summary["ssim_mean"] <= 1
            else:
                assert summary["psnr_mean"] is None
                assert summary["ssim_mean"] is None

    assert "debt" in report["timing_ms"]
    assert set(report["timing_ms"]) <= {"debt", "j2k", "jp2"}
    assert len(report["timing_ms"]) == 2
    for times in report["timing_ms"].values():
        assert set(times) == {"encode_median", "decode_median"}
        assert times["encode_median"] > 0
        assert times["decode_median"] > 0

    # The robot's rectangle, cropped to 4:3 and scaled 1.25x like the photo.
    assert len(report["roi"]) == 2 * 5
    for row in report["roi"]:
        assert set(row) == {"image", "rect", "budget", "shift", "roi_psnr", "bg_psnr"}
        assert row["image"] == "b"
        assert row["rect"] == [80, 80, 160, 160]
    assert {(r["budget"], r["shift"]) for r in report["roi"]} == {
        (b, s) for b in (500, 1000) for s in range(5)
    }


def test_bench_refuses_bad_options(tmp_path: Path) -> None:
    for args in (
        ["--images", str(tmp_path / "missing")],
        ["--images", str(tmp_path)],
        ["--budgets", "500,lots"],
        ["--budgets", "0"],
        ["--repeats", "0"],
    ):
        result = run_umci("debt", "bench", *args)
        assert_user_error(result.returncode, result.stderr)


def test_bench_markdown() -> None:
    result = {
        "budgets": [500, 1000],
        "codecs": {
            "debt": {
                "500": {"psnr_mean": 30.12, "ssim_mean": 0.8012, "fit": 12},
                "1000": {"psnr_mean": 32.5, "ssim_mean": 0.85, "fit": 12},
            },
            "jpeg": {
                "500": {"psnr_mean": None, "ssim_mean": None, "fit": 0},
                "1000": {"psnr_mean": 29.41, "ssim_mean": 0.771, "fit": 11},
            },
        },
        "timing_ms": {"debt": {"encode_median": 11.5, "decode_median": 8.25}},
        "roi": [
            {
                "image": "x",
                "rect": [1, 2, 3, 4],
                "budget": 500,
                "shift": s,
                "roi_psnr": 30.0 + s,
                "bg_psnr": 40.0 - s,
            }
            for s in range(2)
        ],
    }
    table = benchmark.format_table(result)
    assert "| codec | 500 B | 1000 B |" in table
    assert "| debt | 30.12 / 0.801 / 12 | 32.50 / 0.850 / 12 |" in table
    assert "| jpeg | - / - / 0 | 29.41 / 0.771 / 11 |" in table
    assert "| debt | 11.50 | 8.25 |" in table
    assert "| x | 1,2,3,4 | 500 B | 30.00 / 40.00 | 31.00 / 39.00 |" in table
