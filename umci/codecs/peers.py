"""Standard codecs to set DEBT beside, each driven to the largest file within a byte budget.

Over a 1.9 kbit/s modem the operator asks for an image of N bytes, not of a given
quality, so every peer is compared the way DEBT is used: its quality knob is
bisected to the largest output that fits the budget (the method of the anchor
figures, ``shared/reference/image-coding-anchors.md`` section 4.3). Output size
grows with each knob, so bisection finds the fitting boundary; a codec whose
smallest output is already too big (JPEG, WebP and AVIF below about 1 KB at
320x240) does not fit at all, and says so with ``None``.
"""

from __future__ import annotations

import importlib
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

Image = npt.NDArray[np.uint8]

#: Stop bisecting a continuous knob when its interval is this narrow; for J2K's
#: log2(bits per pixel) knob it is a 0.1 % step in size, finer than OpenJPEG's own
#: rate control.
_FLOAT_TOLERANCE = 1e-3

#: The oldest OpenJPEG that glymur supports; glymur reports "0.0.0" when it
#: cannot load libopenjp2 at all.
_MIN_OPENJPEG = (2, 4)


@dataclass(frozen=True)
class Fit:
    """The largest output of a peer within a budget: the bytes, the knob that made them,
    and what a receiver decodes from them."""

    data: bytes
    knob: float
    decoded: Image


@dataclass(frozen=True)
class Peer:
    """One codec with a quality knob over ``[low, high]``; larger knob values give larger
    files. ``integer`` knobs are bisected over whole numbers."""

    name: str
    description: str
    low: float
    high: float
    integer: bool
    encode: Callable[[Image, float], bytes]
    decode: Callable[[bytes], Image]
    unavailable_reason: Callable[[], str | None]

    def available(self) -> bool:
        """Whether this Python environment can run the codec (library present, built in)."""
        return self.unavailable_reason() is None

    def fit(self, image: Image, budget: int) -> Fit | None:
        """The largest output that fits ``budget`` bytes; ``None`` when even the smallest
        does not. The decoded image has the channels of ``image``."""
        low, high = self.low, self.high
        smallest = self.encode(image, low)
        if len(smallest) > budget:
            return None
        best, best_knob = smallest, low
        largest = self.encode(image, high)
        if len(largest) <= budget:
            best, best_knob = largest, high
        else:
            step = 1.0 if self.integer else _FLOAT_TOLERANCE
            while high - low > step:
                mid = (low + high) / 2
                if self.integer:
                    mid = float(math.floor(mid))
                data = self.encode(image, mid)
                if len(data) <= budget:
                    best, best_knob, low = data, mid, mid
                else:
                    high = mid
        return Fit(best, best_knob, _like(self.decode(best), image))

    def encode_within(self, image: Image, budget: int) -> tuple[bytes, Image] | None:
        """The bytes of :meth:`fit` and their decoded image, or ``None``."""
        found = self.fit(image, budget)
        return None if found is None else (found.data, found.decoded)


def available_peers() -> tuple[dict[str, Peer], dict[str, str]]:
    """The peers this environment can run, and for each other one the reason it cannot."""
    usable: dict[str, Peer] = {}
    skipped: dict[str, str] = {}
    for name, peer in PEERS.items():
        reason = peer.unavailable_reason()
        if reason is None:
            usable[name] = peer
        else:
            skipped[name] = reason
    return usable, skipped


# --- OpenCV codecs -----------------------------------------------------------------


def _cv2_encoder(ext: str, param: str, *extra: int) -> Callable[[Image, float], bytes]:
    def encode(image: Image, knob: float) -> bytes:
        ok, buf = cv2.imencode(ext, image, [getattr(cv2, param), int(knob), *extra])
        if not ok:
            raise RuntimeError(f"OpenCV could not encode {ext} at {param}={int(knob)}")
        return bytes(buf)

    return encode


def _cv2_decode(data: bytes) -> Image:
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RuntimeError("OpenCV could not decode its own output")
    return np.asarray(image, dtype=np.uint8)


def _cv2_reason(ext: str, param: str) -> Callable[[], str | None]:
    def reason() -> str | None:
        if not hasattr(cv2, param) or not cv2.haveImageWriter(ext):
            return f"this OpenCV build ({cv2.__version__}) cannot write {ext}"
        return None

    return reason


# --- OpenJPEG codestream through glymur ----------------------------------------------


def _glymur_reason() -> str | None:
    try:
        glymur = importlib.import_module("glymur")
    except ImportError:
        return "glymur is not installed (pip install 'umci[bench]')"
    version = str(glymur.version.openjpeg_version)
    found = tuple(int(part) for part in version.split(".")[:2] if part.isdigit())
    if found < _MIN_OPENJPEG:
        return f"glymur cannot load libopenjp2 (found {version!r}; apt-get install libopenjp2-7)"
    return None


def _resolutions(image: Image) -> int:
    """Five resolutions (four wavelet levels), the anchors' setting: on the 12 photos at
    320x240 it beats six by 0.02-0.09 dB. Fewer for an image too small to halve that often."""
    return max(1, min(5, int(math.log2(min(image.shape[:2]))) + 1))


def _j2k_encode(image: Image, log2_bpp: float) -> bytes:
    """A raw J2K codestream, irreversible 9/7, at a target of 2**log2_bpp bits per pixel."""
    glymur = importlib.import_module("glymur")
    channels = 1 if image.ndim == 2 else image.shape[2]
    ratio = 8 * channels / 2.0**log2_bpp
    pixels = image if channels == 1 else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "image.j2k"
        glymur.Jp2k(
            str(path),
            data=pixels,
            cratios=[ratio],
            irreversible=True,
            numres=_resolutions(image),
        )
        return path.read_bytes()


def _j2k_decode(data: bytes) -> Image:
    glymur = importlib.import_module("glymur")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "image.j2k"
        path.write_bytes(data)
        pixels = np.asarray(glymur.Jp2k(str(path))[:], dtype=np.uint8)
    if pixels.ndim == 3:
        pixels = np.asarray(cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR), dtype=np.uint8)
    return pixels


def _like(decoded: Image, original: Image) -> Image:
    """``decoded`` with the channels of ``original``: WebP, for one, has no grey mode."""
    if original.ndim == 2 and decoded.ndim == 3:
        return np.asarray(cv2.cvtColor(decoded, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if original.ndim == 3 and decoded.ndim == 2:
        return np.asarray(cv2.cvtColor(decoded, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    return decoded


def _cv2_peer(
    name: str, description: str, ext: str, param: str, low: int, high: int, *extra: int
) -> Peer:
    """An OpenCV peer: written as ``ext`` with ``param`` as its integer knob (and
    ``extra`` flags), read back by ``imdecode``, available when the build writes ``ext``."""
    return Peer(
        name=name,
        description=description,
        low=low,
        high=high,
        integer=True,
        encode=_cv2_encoder(ext, param, *extra),
        decode=_cv2_decode,
        unavailable_reason=_cv2_reason(ext, param),
    )


#: Every peer, strongest at these budgets first (anchor table 4.3).
PEERS: dict[str, Peer] = {
    peer.name: peer
    for peer in (
        Peer(
            name="j2k",
            description="JPEG 2000 raw codestream (OpenJPEG via glymur), 9/7, fine rate control",
            low=-10.0,
            high=3.0,
            integer=False,
            encode=_j2k_encode,
            decode=_j2k_decode,
            unavailable_reason=_glymur_reason,
        ),
        _cv2_peer(
            "jp2",
            "JPEG 2000 JP2 file (OpenCV), IMWRITE_JPEG2000_COMPRESSION_X1000 1..1000",
            ".jp2",
            "IMWRITE_JPEG2000_COMPRESSION_X1000",
            1,
            1000,
        ),
        _cv2_peer(
            "jpeg",
            "baseline JPEG (OpenCV, libjpeg-turbo), quality 1..100, optimised Huffman",
            ".jpg",
            "IMWRITE_JPEG_QUALITY",
            1,
            100,
            cv2.IMWRITE_JPEG_OPTIMIZE,
            1,
        ),
        _cv2_peer(
            "webp",
            "lossy WebP (OpenCV), quality 1..100; always carries chroma",
            ".webp",
            "IMWRITE_WEBP_QUALITY",
            1,
            100,
        ),
        _cv2_peer(
            "avif",
            "AVIF (OpenCV, libavif), quality 0..100",
            ".avif",
            "IMWRITE_AVIF_QUALITY",
            0,
            100,
        ),
    )
}
