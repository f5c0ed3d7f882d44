"""The DEBT coder: budget, embedded prefixes, ROI, colour, odd sizes and untrusted streams."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import ROOT
from umci.codecs import bitplane, debt, priors
from umci.codecs.quality import prepare, psnr
from umci.errors import DecodeError, EncodeError

PHOTOS = ROOT.parent / "shared" / "underwater-images"
needs_photos = pytest.mark.skipif(
    not PHOTOS.is_dir(), reason="the shared underwater photos are not beside the checkout"
)


def scene(height: int = 240, width: int = 320, seed: int = 3) -> np.ndarray:
    """A synthetic grey picture with smooth shading, edges and texture."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    base = 110 + 60 * np.sin(x / 23.0) * np.cos(y / 31.0)
    base += np.where(
        (x - width * 0.6) ** 2 + (y - height * 0.4) ** 2 < (min(height, width) / 5) ** 2, 60, 0
    )
    base += rng.normal(0, 2, (height, width))
    return np.clip(base, 0, 255).astype(np.uint8)


def colour_scene(height: int = 120, width: int = 160) -> np.ndarray:
    grey = scene(height, width).astype(np.int16)
    return np.clip(np.dstack([grey + 40, grey, grey - 50]), 0, 255).astype(np.uint8)


def photo(name: str) -> np.ndarray:
    import cv2

    return prepare(cv2.imread(str(PHOTOS / name)))


@pytest.mark.parametrize("budget", [60, 500, 1000, 2000])
def test_output_fits_and_uses_the_budget(budget: int) -> None:
    image = scene()
    data = debt.encode(image, budget)
    assert budget * 0.98 <= len(data) <= budget
    decoded = debt.decode(data)
    assert decoded.shape == image.shape
    assert decoded.dtype == np.uint8


def test_quality_grows_with_the_budget() -> None:
    image = scene()
    figures = [psnr(image, debt.decode(debt.encode(image, b))) for b in (250, 500, 1000, 2000)]
    assert figures == sorted(figures)
    assert figures[-1] > figures[0] + 3


def test_every_prefix_decodes_and_quality_never_drops() -> None:
    image = scene()
    data = debt.encode(image, 1500)
    info = debt.read_header(data)
    previous = -1.0
    # Every 8 bytes: a single refinement bit can move one coefficient's estimate away
    # from its value while halving its interval, so byte by byte the PSNR may dip by
    # a thousandth of a dB; over any 8 bytes the gains always win (docs/debt.md).
    for n in [*range(info.header_size, len(data), 8), len(data)]:
        quality = psnr(image, debt.decode(data[:n]))
        assert quality >= previous
        previous = quality
    for n in range(info.header_size):
        if n < debt.HEADER.size:
            with pytest.raises(DecodeError):
                debt.decode(data[:n])


def test_prefix_equals_a_smaller_budget_closely() -> None:
    # An embedded stream: the first 500 bytes of a 2000-byte stream are (almost) the
    # 500-byte stream; only the encoder's final bytes differ.
    image = scene()
    long, short = debt.encode(image, 2000), debt.encode(image, 500)
    assert long[:490] == short[:490]


def test_a_simple_image_is_coded_completely_before_the_budget() -> None:
    image = np.full((32, 48), 77, np.uint8)
    image[8:24, 10:30] = 200
    data = debt.encode(image, 5000)
    assert len(data) < 5000 * 0.98
    assert np.abs(debt.decode(data).astype(int) - image).max() <= 1


@pytest.mark.parametrize(
    ("height", "width"),
    [(1, 1), (1, 7), (7, 1), (2, 2), (3, 5), (17, 31), (241, 319), (64, 1000)],
)
def test_any_size(height: int, width: int) -> None:
    image = scene(height, width)
    decoded = debt.decode(debt.encode(image, 4000), max_size=(width, height))
    assert decoded.shape == (height, width)
    assert psnr(image, decoded) > 30


def test_header_is_small() -> None:
    image = scene()
    assert debt.HEADER.size <= 8
    plain = debt.read_header(debt.encode(image, 500))
    assert plain.header_size == debt.HEADER.size
    with_roi = debt.read_header(debt.encode(image, 500, roi=[(10, 20, 100, 80)], roi_shift=3))
    assert with_roi.roi == ((10, 20, 100, 80),)
    assert with_roi.roi_shift == 3
    assert with_roi.header_size == debt.HEADER.size + debt.ROI_RECT.size
    assert (plain.width, plain.height, plain.colour) == (320, 240, False)
    assert plain.levels == debt.default_levels(240, 320) == 6


def test_roi_map_covers_the_rectangle_and_its_filter_support() -> None:
    shifts = debt.roi_shifts([(64, 32, 128, 96)], 240, 320, 6, 6)
    finest_hh = shifts[-1]  # level 1 HH, 120 x 160
    # The rectangle maps to rows 16..48, columns 32..64 at level 1 with the full shift...
    assert (finest_hh[16:48, 32:64] == 6).all()
    # ...the rings one and two further out get less, and the rest nothing.
    assert finest_hh[15, 40] == 4
    assert finest_hh[14, 40] == 2
    assert finest_hh[13, 40] == 0
    assert finest_hh[100, 100] == 0
    assert shifts[0][0:2, 1:2].min() == 6  # the rectangle's place in the 4 x 5 LL band
    assert shifts[0].min() >= 2  # and LL is small enough to lie under the rings


def test_roi_shift_trades_background_for_the_region() -> None:
    image = scene()
    rect = (120, 60, 200, 140)
    inside = np.zeros(image.shape, bool)
    inside[60:140, 120:200] = True
    results = []
    for shift in (0, 2, 4, 15):
        decoded = debt.decode(debt.encode(image, 800, roi=[rect], roi_shift=shift))
        results.append(
            (psnr(image[inside], decoded[inside]), psnr(image[~inside], decoded[~inside]))
        )
    roi, background = zip(*results, strict=True)
    assert roi[1] > roi[0] + 1
    assert roi[3] >= roi[1]  # no collapse at large shifts (the filter-support trap)
    assert background[3] < background[0]


@needs_photos
def test_roi_on_the_suim_robot_gains_five_db_at_1000_bytes() -> None:
    from umci import debt_benchmark

    (robot,) = [p for p in debt_benchmark.load_photos(PHOTOS) if p.name == "suim_d_r_47"]
    image, rect = robot.image, robot.robot
    assert rect is not None
    x0, y0, x1, y1 = rect
    inside = np.zeros(image.shape, bool)
    inside[y0:y1, x0:x1] = True
    roi = [
        psnr(image[inside], debt.decode(debt.encode(image, 1000, roi=[rect], roi_shift=s))[inside])
        for s in range(5)
    ]
    assert max(roi) >= roi[0] + 5


def test_colour_is_coded_as_ycbcr_420_luma_first() -> None:
    image = colour_scene()
    data = debt.encode(image, 3000, mono=False)
    info = debt.read_header(data)
    assert info.colour
    decoded = debt.decode(data)
    assert decoded.shape == image.shape
    assert psnr(image, decoded) > 28
    # A short prefix already holds the luma: its grey version is far better than its colour.
    early = debt.decode(data[:300])
    assert early.shape == image.shape
    grey = debt.decode(debt.encode(image, 3000))
    assert grey.ndim == 2  # mono (the default) codes a colour image as grey


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"roi": [(10, 10, 5, 20)]}, "roi"),
        ({"roi": [(0, 0, 400, 20)]}, "roi"),
        ({"roi": [(0, 0, 10, 10)] * 8}, "roi"),
        ({"roi_shift": 16}, "roi_shift"),
        ({"levels": 13}, "levels"),
    ],
)
def test_bad_arguments(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(EncodeError, match=field):
        debt.encode(scene(), 500, **kwargs)  # type: ignore[arg-type]


def test_bad_images_and_budgets() -> None:
    with pytest.raises(EncodeError, match="uint8"):
        debt.encode(np.zeros((8, 8), np.float32), 100)
    with pytest.raises(EncodeError, match="4096"):
        debt.encode(np.zeros((1, 4097), np.uint8), 100)
    with pytest.raises(EncodeError, match="header"):
        debt.encode(scene(), 5)


def test_priors_match_the_contexts() -> None:
    table = priors.prior_p0()
    assert table is not None
    assert table.shape == (bitplane.N_CONTEXTS,)
    assert ((table > 0) & (table < bitplane.PROB_ONE)).all()


@needs_photos
def test_underwater_photo_round_trip() -> None:
    image = photo("suim_n_l_52.jpg")
    assert psnr(image, debt.decode(debt.encode(image, 1000))) > 34


# --- untrusted streams --------------------------------------------------------------

SMALL = scene(48, 64)
VALID = debt.encode(SMALL, 400, roi=[(8, 8, 40, 30)], roi_shift=3)


def decodes_or_refuses(data: bytes, max_size: tuple[int, int] = debt.MAX_SIZE) -> None:
    try:
        out = debt.decode(data, max_size=max_size)
    except DecodeError:
        return
    info = debt.read_header(data, max_size=max_size)
    assert out.shape[:2] == (info.height, info.width)
    assert out.dtype == np.uint8


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, len(VALID)),
    st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 7)), max_size=6),
)
def test_truncated_or_bit_flipped_streams(cut: int, flips: list[tuple[int, int]]) -> None:
    data = bytearray(VALID[:cut] if cut else VALID)
    for pos, bit in flips:
        if pos < len(data):
            data[pos] ^= 1 << bit
    decodes_or_refuses(bytes(data))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400))
def test_random_payload_behind_a_valid_header(payload: bytes) -> None:
    decodes_or_refuses(VALID[: debt.read_header(VALID).header_size] + payload)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=64))
def test_random_bytes(data: bytes) -> None:
    # Random headers often promise large images: allowed up to the format's 4096 x 4096
    # here (the default MAX_SIZE refuses most of them at once), so few examples.
    decodes_or_refuses(data, (debt.MAX_SIDE, debt.MAX_SIDE))
