"""PSNR, SSIM and the benchmark input recipe mean what the anchor figures mean."""

from __future__ import annotations

import math
from itertools import pairwise

import cv2
import numpy as np
import pytest

from tests.helpers import ROOT
from umci.codecs.quality import centre_crop_4_3, prepare, psnr, ssim

SHARED_IMAGES = ROOT.parent / "shared" / "underwater-images"


def texture(height: int = 48, width: int = 64, seed: int = 1) -> np.ndarray:
    """A grey image with detail at several scales, inside 10..245 so that +-10 never clips."""
    rng = np.random.default_rng(seed)
    fine = rng.integers(0, 40, (height, width))
    coarse = cv2.resize(rng.integers(0, 195, (6, 8)).astype(np.uint8), (width, height))
    return (10 + coarse.astype(np.int64) + fine).clip(10, 245).astype(np.uint8)


def test_identical_images_are_perfect() -> None:
    image = texture()
    assert psnr(image, image) == math.inf
    assert ssim(image, image) == pytest.approx(1.0)


def test_psnr_of_a_known_error() -> None:
    image = texture()
    # Every pixel off by exactly 5: MSE 25.
    signs = np.where(np.indices(image.shape).sum(axis=0) % 2 == 0, 5, -5)
    noisy = (image.astype(np.int64) + signs).astype(np.uint8)
    assert psnr(image, noisy) == pytest.approx(10 * math.log10(255**2 / 25))


def test_psnr_of_gaussian_noise() -> None:
    image = np.full((200, 200), 128, np.uint8)
    noise = np.random.default_rng(2).normal(0, 10, image.shape)
    noisy = (image + noise).round().clip(0, 255).astype(np.uint8)
    assert psnr(image, noisy) == pytest.approx(20 * math.log10(255 / 10), abs=0.1)


def test_psnr_works_on_masked_pixels() -> None:
    image = texture()
    other = image.copy()
    other[:10] = 0
    inside = np.zeros(image.shape, bool)
    inside[20:] = True
    assert psnr(image[inside], other[inside]) == math.inf
    assert psnr(image[~inside], other[~inside]) < 20


def test_ssim_falls_as_blur_grows() -> None:
    image = texture(96, 128)
    scores = [ssim(image, cv2.GaussianBlur(image, (0, 0), sigma)) for sigma in (0.5, 1, 2, 4)]
    assert all(a > b for a, b in pairwise(scores))
    assert 0 < scores[-1] < scores[0] < 1


def direct_ssim(x: np.ndarray, y: np.ndarray) -> float:
    """Wang et al.'s definition written out window by window, for comparison."""
    offsets = np.arange(11) - 5
    g = np.exp(-(offsets**2) / (2 * 1.5**2))
    w = np.outer(g, g) / np.outer(g, g).sum()
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    x, y = x.astype(np.float64), y.astype(np.float64)
    values = []
    for i in range(x.shape[0] - 10):
        for j in range(x.shape[1] - 10):
            a, b = x[i : i + 11, j : j + 11], y[i : i + 11, j : j + 11]
            mx, my = (w * a).sum(), (w * b).sum()
            vx, vy = (w * (a - mx) ** 2).sum(), (w * (b - my) ** 2).sum()
            cxy = (w * (a - mx) * (b - my)).sum()
            values.append(
                (2 * mx * my + c1) * (2 * cxy + c2) / ((mx**2 + my**2 + c1) * (vx + vy + c2))
            )
    return float(np.mean(values))


def test_ssim_matches_the_definition() -> None:
    x = texture(17, 23, seed=3)
    y = texture(17, 23, seed=4)
    blurred = cv2.GaussianBlur(x, (0, 0), 1.2)
    for other in (y, blurred):
        assert ssim(x, other) == pytest.approx(direct_ssim(x, other), abs=1e-9)


def test_colour_ssim_is_luma_ssim() -> None:
    grey = texture(32, 40)
    blurred = cv2.GaussianBlur(grey, (0, 0), 1.5)
    as_colour = [cv2.cvtColor(g, cv2.COLOR_GRAY2BGR) for g in (grey, blurred)]
    assert ssim(*as_colour) == pytest.approx(ssim(grey, blurred), abs=1e-6)


def test_measures_refuse_mismatched_or_tiny_images() -> None:
    with pytest.raises(ValueError, match="shape"):
        psnr(texture(), texture(48, 60))
    with pytest.raises(ValueError, match="at least 11x11"):
        ssim(texture(10, 64), texture(10, 64))


@pytest.mark.parametrize(
    ("height", "width"), [(720, 1280), (256, 256), (448, 480), (480, 640), (100, 90)]
)
def test_prepare_gives_320x240_luma(height: int, width: int) -> None:
    image = np.random.default_rng(5).integers(0, 256, (height, width, 3), dtype=np.uint8)
    grey = prepare(image)
    assert grey.shape == (240, 320)
    assert grey.dtype == np.uint8
    colour = prepare(image, grey=False)
    assert colour.shape == (240, 320, 3)
    assert colour.dtype == np.uint8
    assert np.array_equal(cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY), grey)
    assert prepare(grey).shape == (240, 320)


def test_prepare_keeps_the_centre() -> None:
    # A 16:9 frame whose outer 160 columns on each side are black: the 4:3 crop drops them.
    image = np.zeros((720, 1280, 3), np.uint8)
    image[:, 160:1120] = (10, 200, 90)
    assert np.all(prepare(image) == cv2.cvtColor(image[:1, 160:161], cv2.COLOR_BGR2GRAY))
    # A tall frame loses rows top and bottom, evenly.
    tall = np.zeros((448, 480), np.uint8)
    tall[44:404] = 77
    assert centre_crop_4_3(tall).shape == (360, 480)
    assert np.all(centre_crop_4_3(tall) == 77)


def test_prepare_refuses_other_shapes() -> None:
    with pytest.raises(ValueError, match="grey or BGR"):
        prepare(np.zeros((10, 10, 4), np.uint8))


def test_prepare_follows_the_shared_recipe() -> None:
    path = SHARED_IMAGES / "suim_d_r_47.jpg"
    if not path.is_file():
        pytest.skip(f"the shared underwater photos are not at {SHARED_IMAGES}")
    photo = cv2.imread(str(path))
    assert photo.shape == (448, 480, 3)
    expected = cv2.cvtColor(
        cv2.resize(photo[44:404], (320, 240), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY
    )
    assert np.array_equal(prepare(photo), expected)
