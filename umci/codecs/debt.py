"""DEBT: a progressive wavelet image coder with regions of interest, for links of 1-2 kbit/s.

The ROV sends its camera as 0.5-2 KB images in pieces, some lost. DEBT (after the
MERBOTS coder of that name; this is a reconstruction, not bit-compatible) gives the
operator three things:

* the exact size: ``encode(image, max_bytes)`` returns at most ``max_bytes`` and
  uses the budget;
* an embedded stream: every prefix decodes to a coarser image, and quality only
  grows with the prefix, so a client can show the image refining as trunks arrive;
* regions of interest: rectangles whose coefficients are scaled by ``2**roi_shift``,
  so they are coded earlier and better at the expense of the rest.

Stream: a 6-byte header (:data:`HEADER`, in :mod:`umci.codecs.debt_header`), 6 bytes
per ROI rectangle, then the
bitplane-coded coefficients (:mod:`umci.codecs.bitplane`) of a CDF 9/7 transform
(:mod:`umci.codecs.wavelet`) of the grey image, or of Y then Cb, Cr in 4:2:0.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import cv2
import numpy as np

from umci.codecs import bitplane, compiled, priors, wavelet
from umci.codecs.debt_header import (
    FRACTION_BITS,
    HEADER,
    MAX_LEVELS,
    MAX_ROIS,
    MAX_SHIFT,
    MAX_SIDE,
    MAX_SIZE,
    ROI_RECT,
    STEP_GAIN,
    VERSION,
    Rect,
    StreamInfo,
    default_levels,
    max_levels,
    max_top,
    pack_header,
    read_header,
)
from umci.errors import DecodeError, EncodeError

#: The coder's interface: its functions and the stream's names a caller needs (the
#: header's limits and types, declared in :mod:`umci.codecs.debt_header`).
__all__ = [
    "FRACTION_BITS", "HEADER", "MAX_LEVELS", "MAX_ROIS", "MAX_SHIFT", "MAX_SIDE",
    "MAX_SIZE", "ROI_RECT", "ROI_RINGS", "ROI_RING_STEP", "STEP_GAIN", "VERSION",
    "WARM_UP_STREAM", "Rect", "StreamInfo", "context_tallies", "decode", "default_levels",
    "encode", "exercise_decoder", "exercise_encoder", "max_levels", "max_top",
    "pack_header", "read_header", "roi_shifts", "warm_up", "warm_up_image",
]  # fmt: skip

#: Where a subband lies: its component, and its rows and columns in the component's
#: wavelet plane (top, left, height, width).
Region = tuple[int, int, int, int, int]

#: Rings of coefficients around an ROI's map that get a partial shift, and how much
#: less each ring gets (see roi_shifts).
ROI_RINGS = 2
ROI_RING_STEP = 2


def _components(image: np.ndarray, mono: bool) -> tuple[list[np.ndarray], bool]:
    """The planes to code (level-shifted floats) and whether they are colour."""
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        return [image.reshape(image.shape[:2]).astype(np.float64) - 128.0], False
    if mono:
        return [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float64) - 128.0], False
    ycrcb = cv2.cvtColor(image, cv2.COLOR_BGR2YCrCb)
    h, w = image.shape[:2]
    size = ((w + 1) // 2, (h + 1) // 2)
    cr = cv2.resize(ycrcb[:, :, 1], size, interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycrcb[:, :, 2], size, interpolation=cv2.INTER_AREA)
    return [c.astype(np.float64) - 128.0 for c in (ycrcb[:, :, 0], cb, cr)], True


def _check_image(image: np.ndarray) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise EncodeError("the image must be a uint8 numpy array", field="image")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3)):
        raise EncodeError(
            f"shape {image.shape} is neither grey (H, W) nor BGR (H, W, 3)", field="image"
        )
    h, w = image.shape[:2]
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise EncodeError(f"{w}x{h} is not within 1..{MAX_SIDE} a side", field="image")


def _check_roi(roi: Sequence[Rect] | None, width: int, height: int) -> tuple[Rect, ...]:
    rects = tuple(tuple(int(v) for v in r) for r in roi or ())
    if len(rects) > MAX_ROIS:
        raise EncodeError(f"{len(rects)} rectangles, at most {MAX_ROIS}", field="roi")
    for r in rects:
        if len(r) != 4:
            raise EncodeError(f"{r} is not (x0, y0, x1, y1)", field="roi")
        x0, y0, x1, y1 = r
        if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
            raise EncodeError(
                f"{r} is not a rectangle inside the {width}x{height} image "
                "(x0 < x1 <= width, y0 < y1 <= height; x1, y1 exclusive)",
                field="roi",
            )
    return rects  # type: ignore[return-value]


def _band_table(
    shapes: list[tuple[int, int]], levels: list[int]
) -> tuple[np.ndarray, list[Region]]:
    """The coder's subband table for components of ``shapes``; also each band's region."""
    rows: list[list[int]] = []
    regions: list[Region] = []
    offset = 0
    for comp, ((h, w), lv) in enumerate(zip(shapes, levels, strict=True)):
        first = len(rows)
        comp_regions = wavelet.subband_shapes(h, w, lv)
        for k, (y, x, bh, bw) in enumerate(comp_regions):
            orient = bitplane.ORIENT_LL if k == 0 else 1 + (k - 1) % 3
            if k == 0:
                parent, same = -1, 0
            elif k <= 3:
                parent, same = first, 1
            else:
                parent, same = first + k - 3, 0
            rows.append([offset, bh, bw, orient, min(comp, 1), parent, same, 0])
            regions.append((comp, y, x, bh, bw))
            offset += bh * bw
    return np.array(rows, np.int64).reshape(-1, bitplane.BAND_COLUMNS), regions


def _component_levels(levels: int, colour: bool) -> list[int]:
    return [levels, max(levels - 1, 0), max(levels - 1, 0)] if colour else [levels]


def _component_shapes(width: int, height: int, colour: bool) -> list[tuple[int, int]]:
    if not colour:
        return [(height, width)]
    half = ((height + 1) // 2, (width + 1) // 2)
    return [(height, width), half, half]


def _interval(lo: int, hi: int, n: int, margin: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """Where a sample interval [lo, hi) of a length-n signal lands after one 9/7 step.

    The low-pass and high-pass intervals, each widened by ``margin`` coefficients a side.
    """
    a, b = max(lo // 2 - margin, 0), -(-hi // 2) + margin
    return (a, min(b, (n + 1) // 2)), (a, min(b, n // 2))


def roi_shifts(
    rects: Sequence[Rect], height: int, width: int, levels: int, shift: int
) -> list[np.ndarray]:
    """Per subband of one component (order of ``subband_shapes``), each coefficient's ROI shift.

    The coefficients a rectangle maps to get ``shift``. The synthesis filters reach
    past that map, so the coefficients one and two further out a side (at every
    level) still shape the region's edge pixels, but only through their outer taps:
    they get ``shift - 2`` and ``shift - 4``. Without them a large shift starves the
    edge of the region and its quality falls (reference §3.4); at full shift they
    would double the coefficients the region pays for. Measured on the SUIM robot
    at 1000 B: +6.2 dB in the region at the best shift, against +4.7 dB with the
    rings at full shift and +5.1 dB (falling at larger shifts) with no rings.
    """
    regions = wavelet.subband_shapes(height, width, levels)
    maps = [np.zeros((bh, bw), np.int64) for _, _, bh, bw in regions]
    steps = (len(regions) - 1) // 3
    for margin in range(ROI_RINGS, -1, -1):
        value = max(shift - ROI_RING_STEP * margin, 0)
        for x0, y0, x1, y1 in rects:
            xs, ys, h, w = (x0, x1), (y0, y1), height, width
            for step in range(steps):
                (xl, xh), (yl, yh) = _interval(*xs, w, margin), _interval(*ys, h, margin)
                base = len(regions) - 3 * (step + 1)
                maps[base][yl[0] : yl[1], xh[0] : xh[1]] = value  # HL: low in y, high in x
                maps[base + 1][yh[0] : yh[1], xl[0] : xl[1]] = value  # LH
                maps[base + 2][yh[0] : yh[1], xh[0] : xh[1]] = value  # HH
                xs, ys, h, w = xl, yl, (h + 1) // 2, (w + 1) // 2
            maps[0][ys[0] : ys[1], xs[0] : xs[1]] = value
    return maps


def _component_rects(rects: Sequence[Rect], comp: int) -> list[Rect]:
    """ROI rectangles in a component's own pixels (chroma is half size)."""
    if comp == 0:
        return list(rects)
    return [(x0 // 2, y0 // 2, -(-x1 // 2), -(-y1 // 2)) for x0, y0, x1, y1 in rects]


def encode(
    image: np.ndarray,
    max_bytes: int,
    *,
    roi: Sequence[Rect] | None = None,
    roi_shift: int = 0,
    mono: bool = True,
    levels: int | None = None,
) -> bytes:
    """Encode ``image`` (uint8 grey, or BGR) into at most ``max_bytes``; any prefix decodes.

    ``roi``: rectangles ``(x0, y0, x1, y1)`` in pixels (x1, y1 exclusive) coded with
    priority ``roi_shift`` (0-15: each step doubles their weight). ``mono`` codes a
    colour image as grey; otherwise colour is YCbCr 4:2:0, luma first.
    """
    ctx = bitplane.new_contexts(priors.prior_p0(), priors.WEIGHT)
    return _encode(image, max_bytes, roi, roi_shift, mono, levels, ctx)


def context_tallies(image: np.ndarray, max_bytes: int, *, mono: bool = True) -> np.ndarray:
    """How many zeros and ones each context coded for ``image``, starting untrained.

    What :mod:`umci.codecs.priors` is trained from (``bench/train_priors.py``).
    """
    ctx = bitplane.new_contexts()
    _encode(image, max_bytes, None, 0, mono, None, ctx)
    tallies: np.ndarray = ctx[:, 2:].copy()
    return tallies


def _encode(
    image: np.ndarray,
    max_bytes: int,
    roi: Sequence[Rect] | None,
    roi_shift: int,
    mono: bool,
    levels: int | None,
    ctx: np.ndarray,
) -> bytes:
    _check_image(image)
    height, width = image.shape[:2]
    rects = _check_roi(roi, width, height)
    if not 0 <= roi_shift <= MAX_SHIFT:
        raise EncodeError(f"{roi_shift} is not in 0..{MAX_SHIFT}", field="roi_shift")
    planes, colour = _components(image, mono)
    lv = default_levels(height, width) if levels is None else levels
    most = max_levels(height, width)
    if not 0 <= lv <= most:
        raise EncodeError(
            f"{lv} is not in 0..{most} for a {width}x{height} image (each level halves "
            "both sides, which must be at least 2 when it starts)",
            field="levels",
        )
    header_size = HEADER.size + ROI_RECT.size * len(rects)
    if max_bytes < header_size:
        raise EncodeError(
            f"{max_bytes} bytes cannot hold even the {header_size}-byte header", field="max_bytes"
        )
    comp_levels = _component_levels(lv, colour)
    bands, regions = _band_table([p.shape for p in planes], comp_levels)
    coeffs = [wavelet.forward(p, n) for p, n in zip(planes, comp_levels, strict=True)]
    shift = roi_shift if rects else 0
    shifts = [
        roi_shifts(_component_rects(rects, c), p.shape[0], p.shape[1], n, shift) if shift else None
        for c, (p, n) in enumerate(zip(planes, comp_levels, strict=True))
    ]
    mag, sign = _quantise(coeffs, regions, shifts)
    top = int(mag.max()).bit_length() - 1 if mag.size else -1
    info = StreamInfo(width, height, colour, lv, top, rects, shift)
    return pack_header(info) + _code(bands, info, mag, sign, max_bytes - header_size, ctx)


def _quantise(
    coeffs: list[np.ndarray], regions: list[Region], shifts: list[list[np.ndarray] | None]
) -> tuple[np.ndarray, np.ndarray]:
    """Flat integer magnitudes (ROI scaled up) and signs, band after band."""
    mags, signs = [], []
    band_of_comp: dict[int, int] = {}
    for comp, y, x, bh, bw in regions:
        k = band_of_comp.get(comp, 0)
        band_of_comp[comp] = k + 1
        c = coeffs[comp][y : y + bh, x : x + bw]
        m = np.floor(np.abs(c) * (1 << FRACTION_BITS) + 0.5).astype(np.int64)
        shift = shifts[comp]
        if shift is not None:
            m <<= shift[k]
        mags.append(m.ravel())
        signs.append(np.where(c < 0, -1, 1).astype(np.int8).ravel())
    return np.concatenate(mags), np.concatenate(signs)


class _Coder:
    """The coder's arrays for one stream."""

    def __init__(self, bands: np.ndarray, count: int, ctx: np.ndarray):
        self.tree = np.zeros((bands.shape[0], bitplane.MAX_TREE + 1, 3), np.int64)
        self.nodes = bitplane.tree_shapes(bands, self.tree)
        self.sig = np.zeros(count, np.int8)
        self.sig_plane = np.zeros(count, np.int8)
        self.low_plane = np.zeros(count, np.int8)
        self.known = np.zeros(count, np.int64)
        self.nodesig = np.zeros(self.nodes, np.int8)
        self.ctx = ctx
        self.bands = bands

    def run(
        self,
        decoding: bool,
        top: int,
        mag: np.ndarray,
        sign: np.ndarray,
        nodemax: np.ndarray,
        buf: np.ndarray,
        st: np.ndarray,
    ) -> int:
        """The bit-plane pass over these arrays: the encoder and the decoder walk the
        same planes, trees and contexts, so they run one pass (``decoding`` picks the
        side); returns ``bitplane.run``'s stop code."""
        stopped: int = bitplane.run(
            decoding, self.bands, self.tree, top, mag, sign, nodemax, buf, st, self.ctx,
            self.sig, self.sig_plane, self.low_plane, self.known, self.nodesig,
        )  # fmt: skip
        return stopped


def _code(
    bands: np.ndarray,
    info: StreamInfo,
    mag: np.ndarray,
    sign: np.ndarray,
    budget: int,
    ctx: np.ndarray,
) -> bytes:
    if info.top < 0 or budget <= 0:
        return b""
    coder = _Coder(bands, mag.size, ctx)
    nodemax = np.zeros(coder.nodes, np.int64)
    buf = np.zeros(budget + 8, np.uint8)
    st = bitplane.new_state(budget)
    stopped = bitplane.LAYOUT_ERROR
    if bitplane.node_maxima(bands, coder.tree, mag, nodemax):
        stopped = coder.run(False, info.top, mag, sign, nodemax, buf, st)
    if stopped == bitplane.LAYOUT_ERROR:
        raise EncodeError(f"no subband layout for {info.width}x{info.height}", field="levels")
    if stopped == -1:
        bitplane.flush(st, buf)
    return bytes(buf[: min(int(st[bitplane.S_POS]), budget)])


def decode(data: bytes, *, max_size: tuple[int, int] = MAX_SIZE) -> np.ndarray:
    """Decode a DEBT stream or any prefix of it: uint8 grey (H, W) or BGR (H, W, 3).

    ``max_size`` (width, height) is the largest image accepted; a header asking for
    more raises DecodeError before anything is allocated, so what a stream can cost
    is bounded by it and by the stream's length (docs/debt.md, "Untrusted streams").
    """
    data = bytes(data)
    info = read_header(data, max_size=max_size)
    shapes = _component_shapes(info.width, info.height, info.colour)
    comp_levels = _component_levels(info.levels, info.colour)
    bands, regions = _band_table(shapes, comp_levels)
    count = sum(h * w for h, w in shapes)
    coder = _Coder(bands, count, bitplane.new_contexts(priors.prior_p0(), priors.WEIGHT))
    sign = np.ones(count, np.int8)
    if info.top >= 0:
        payload = np.frombuffer(data, np.uint8, offset=info.header_size).copy()
        st = bitplane.new_state(payload.size)
        bitplane.start_decoder(st, payload)
        dummy = np.zeros(1, np.int64)
        stopped = coder.run(True, info.top, dummy, sign, dummy, payload, st)
        if stopped == bitplane.LAYOUT_ERROR:
            raise DecodeError(f"no subband layout for {info.width}x{info.height}", field="levels")
    values = bitplane.reconstruct(coder.sig, sign, coder.sig_plane, coder.low_plane, coder.known)
    values /= 1 << FRACTION_BITS
    planes = _dequantise(values, regions, shapes, comp_levels, info)
    return _to_image(planes, info)


def _dequantise(
    values: np.ndarray,
    regions: list[Region],
    shapes: list[tuple[int, int]],
    comp_levels: list[int],
    info: StreamInfo,
) -> list[np.ndarray]:
    coeffs = [np.zeros(s) for s in shapes]
    shifts = [
        roi_shifts(_component_rects(info.roi, c), s[0], s[1], n, info.roi_shift)
        if info.roi_shift
        else None
        for c, (s, n) in enumerate(zip(shapes, comp_levels, strict=True))
    ]
    pos = 0
    band_of_comp: dict[int, int] = {}
    for comp, y, x, bh, bw in regions:
        k = band_of_comp.get(comp, 0)
        band_of_comp[comp] = k + 1
        block = values[pos : pos + bh * bw].reshape(bh, bw)
        pos += bh * bw
        shift = shifts[comp]
        if shift is not None:
            block = block / (1 << shift[k])
        coeffs[comp][y : y + bh, x : x + bw] = block
    return [wavelet.inverse(c, n) + 128.0 for c, n in zip(coeffs, comp_levels, strict=True)]


def _to_image(planes: list[np.ndarray], info: StreamInfo) -> np.ndarray:
    pixels: list[np.ndarray] = [np.clip(np.rint(p), 0, 255).astype(np.uint8) for p in planes]
    if not info.colour:
        return pixels[0]
    size = (info.width, info.height)
    cb = cv2.resize(pixels[1], size, interpolation=cv2.INTER_LINEAR)
    cr = cv2.resize(pixels[2], size, interpolation=cv2.INTER_LINEAR)
    return cv2.cvtColor(np.dstack([pixels[0], cr, cb]), cv2.COLOR_YCrCb2BGR)


def warm_up(
    report: Callable[[compiled.Phase], None] = lambda phase: None,
    *,
    parallel: bool = False,
    compile: bool = True,
) -> bool:
    """Load (or compile) the coder's kernels now; True when this process compiled them.

    The first encode or decode of a process takes about half a second while numba
    loads its cache (13 s or more to compile it on a fresh install); a real-time agent
    calls this before its first cycle rather than be that late with a reply. Never
    two processes compile at once (:func:`umci.codecs.compiled.once`): one compiles,
    the others wait and load. ``report`` hears whether it waits, compiles or loads.
    ``parallel``: a cold cache is compiled by two helper processes at once, the
    encoder's kernels in one and the decoder's in the other (12.9 s rather than 15.3
    alone on two cores; :func:`umci.codecs.compiled.compile_in_parallel`). ``compile`` False:
    never compile here, wait for another process to have compiled them.
    """
    with _WARMING:
        if _warm_here.is_set():
            return False
        cold = compiled.compile_in_parallel if parallel else None
        compiled_here = compiled.once(_exercise, report, cold=cold, compile=compile)
        _warm_here.set()
        return compiled_here


#: Held while this process loads the kernels; ``_warm_here`` is set once it has. The
#: ROV agents of a pack each warm up in a thread of their own at the same time: the
#: first loads the kernels, the others wait and return (each loading them again cost
#: 0.4 to 1.3 s of CPU, when the pack's first statuses were due).
_WARMING = threading.Lock()
_warm_here = threading.Event()


def warm_up_image() -> np.ndarray:
    """The 32x32 image the warm-up codes: a ramp every plane of which has something."""
    return np.add.outer(np.arange(32), 3 * np.arange(32)).astype(np.uint8)


#: ``encode(warm_up_image(), 4096)``: every plane coded (what the encoder's flush
#: ends), 149 bytes whose first 64 are the 64-byte budget's stream. The decoder's half
#: of a parallel compile decodes it without the encoder (tests check it is still that).
WARM_UP_STREAM = bytes.fromhex(
    "4301f01f3000febd60e7ef27bce54f14c655125c60dd1456b85b2cb30995848b53e028ffa687e5e4d6"
    "ef99bed3fa5e29d6e60a47a25995adca6af87b928ba6efe900984561663b0b47f06803174f325bff65"
    "aed682716c6c80366a64182a44e4380826ec622333cfa6d2ec153b945c166b70ba007a0cc03e29a5fc"
    "80a8bbbc3129dec2fcb825d11d57d353b2555ee94db3ac4bb600"
)


def exercise_encoder() -> None:
    """Call every encoder kernel once: a budget that runs out (the usual case) and one
    that codes every plane (the encoder's flush)."""
    encode(warm_up_image(), 64)
    encode(warm_up_image(), 4096)


def exercise_decoder() -> None:
    """Call every decoder kernel once, on a stream that stops early and a whole one."""
    decode(WARM_UP_STREAM[:64])
    decode(WARM_UP_STREAM)


def _exercise() -> None:
    """Call every kernel once, the encoder's and the decoder's."""
    exercise_encoder()
    exercise_decoder()
