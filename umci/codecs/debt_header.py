"""The DEBT stream's header, alone: what a stream says it holds, readable without the
coder (no numpy, OpenCV or numba), so that a client such as the operator console
shows which settings an image was coded with at no cost.

A 6-byte header (:data:`HEADER`), then 6 bytes per ROI rectangle (:data:`ROI_RECT`);
:mod:`umci.codecs.debt` writes it with :func:`pack_header` and checks every stream
it decodes with :func:`read_header`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from umci.errors import DecodeError
from umci.stack.bits import Field, Layout, flag, reserved

VERSION = 1
MAX_SIDE = 4096
#: The largest image (width, height) :func:`decode` accepts unless told otherwise: the
#: default camera's frame. What a decode costs grows with this area (docs/debt.md,
#: "Untrusted streams"), so a caller passes the largest its camera can send, not more.
MAX_SIZE = (320, 240)
MAX_LEVELS = 12
MAX_ROIS = 7
MAX_SHIFT = 15
#: Magnitudes are coded with two fractional bits (quarter-unit precision).
FRACTION_BITS = 2
#: At most how much one 1-D analysis step (low- or high-pass, borders included) can
#: multiply the largest magnitude of its input: the largest absolute row sum of the
#: step's matrix, 1.95211 for the low-pass (tests/test_debt_safety.py computes it).
#: With pixels within +-128 it bounds the top plane a stream can honestly have.
STEP_GAIN = 1.9522

HEADER = Layout(
    "debt",
    [
        Field("version", 2, lo=VERSION, hi=VERSION),
        flag("colour"),
        Field("transform", 1, hi=0),
        Field("levels", 4, hi=MAX_LEVELS),
        Field("width_m1", 12),
        Field("height_m1", 12),
        Field("top", 6),
        Field("roi_shift", 4),
        Field("roi_count", 3),
        reserved(3),
    ],
)
ROI_RECT = Layout(
    "debt_roi", [Field("x0", 12), Field("y0", 12), Field("x1_m1", 12), Field("y1_m1", 12)]
)

Rect = tuple[int, int, int, int]


@dataclass(frozen=True)
class StreamInfo:
    """What a DEBT header says."""

    width: int
    height: int
    colour: bool
    levels: int
    top: int
    roi: tuple[Rect, ...]
    roi_shift: int

    @property
    def header_size(self) -> int:
        return HEADER.size + ROI_RECT.size * len(self.roi)


def default_levels(height: int, width: int) -> int:
    """Decomposition levels for a size: until the LL band is about 4-8 pixels a side.

    Five or six levels at 320x240; four would cost about 2 dB at 500 bytes.
    """
    side = min(height, width)
    if side < 8:
        return 0 if side < 2 else 1
    return max(1, min(MAX_LEVELS, math.ceil(math.log2(side / 4))))


def max_levels(height: int, width: int) -> int:
    """The most decomposition levels a size can take.

    A level splits rows and columns in two, so both must still be at least 2 when it
    starts: a level on a side of 1 would leave subbands with no coefficients, which
    the coder has nothing to code in (and which corrupted memory before issue 17).
    Chroma, at half size with one level fewer, meets the same condition.
    """
    return min(MAX_LEVELS, (min(height, width) - 1).bit_length())


def max_top(levels: int, roi_shift: int) -> int:
    """The highest bitplane any image can reach at ``levels`` and ``roi_shift``.

    Pixels are level-shifted into -128..127, each of the ``2 * levels`` 1-D steps
    multiplies the largest magnitude by at most :data:`STEP_GAIN`, magnitudes get
    :data:`FRACTION_BITS` and an ROI scales them by ``2**roi_shift``. A header asking
    for a higher plane is not an encoder's and would only buy a crafted stream empty
    planes to scan.
    """
    largest = math.floor(128 * STEP_GAIN ** (2 * levels) * (1 << FRACTION_BITS) + 0.5)
    return (largest << roi_shift).bit_length() - 1


def pack_header(info: StreamInfo) -> bytes:
    """The header of a stream ``info`` describes (what :func:`read_header` reads)."""
    head = HEADER.pack(
        {
            "version": VERSION,
            "colour": info.colour,
            "transform": 0,
            "levels": info.levels,
            "width_m1": info.width - 1,
            "height_m1": info.height - 1,
            "top": info.top + 1,
            "roi_shift": info.roi_shift,
            "roi_count": len(info.roi),
        }
    )
    for x0, y0, x1, y1 in info.roi:
        head += ROI_RECT.pack({"x0": x0, "y0": y0, "x1_m1": x1 - 1, "y1_m1": y1 - 1})
    return head


def read_header(data: bytes, *, max_size: tuple[int, int] = MAX_SIZE) -> StreamInfo:
    """Parse and check a stream's header; DecodeError names what is wrong.

    Everything the header implies is checked before anything is allocated: the size
    against ``max_size`` (width, height: the largest image the caller will take; a
    rotated frame is not the same size), the levels against what the size can take
    (:func:`max_levels`), the top plane against what any image can reach
    (:func:`max_top`) and the ROI rectangles against the image.
    """
    data = bytes(data)
    v = HEADER.unpack(data, 0)
    width, height = v["width_m1"] + 1, v["height_m1"] + 1
    max_width, max_height = max_size
    if width > max_width or height > max_height:
        raise DecodeError(
            f"{width}x{height} is larger than the {max_width}x{max_height} allowed",
            field="size",
            offset=1,
        )
    levels, top, shift = v["levels"], v["top"] - 1, v["roi_shift"]
    if levels > max_levels(height, width):
        raise DecodeError(
            f"{levels} levels is more than a {width}x{height} image can take "
            f"({max_levels(height, width)})",
            field="levels",
            offset=0,
        )
    if top > max_top(levels, shift):
        raise DecodeError(
            f"plane {top} is above {max_top(levels, shift)}, the highest any image reaches "
            f"at {levels} levels and ROI shift {shift}",
            field="top",
            offset=4,
        )
    rects = []
    for k in range(v["roi_count"]):
        offset = HEADER.size + k * ROI_RECT.size
        r = ROI_RECT.unpack(data, offset)
        rect = (r["x0"], r["y0"], r["x1_m1"] + 1, r["y1_m1"] + 1)
        if not (rect[0] < rect[2] <= width and rect[1] < rect[3] <= height):
            raise DecodeError(f"ROI {rect} is outside {width}x{height}", field="roi", offset=offset)
        rects.append(rect)
    return StreamInfo(width, height, bool(v["colour"]), levels, top, tuple(rects), shift)
