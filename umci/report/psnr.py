"""PSNR of what the operator saw of each image against the image the camera took.

A simulated record holds the ground truth: each image a ROV offered, on
``<node>/camera/offered``, with the frame it was coded from (PNG, lossless) and the
DEBT bytes made of it. Each ``rov/<addr>/image`` payload holds the contiguous prefix
the operator had (``debt``) and a PNG the operator rendered of it; the prefix is
decoded here with :func:`umci.codecs.debt.decode`, as the operator's worker decodes
it, so the figure does not depend on that rendering, and compared with the frame by
the project's PSNR (:func:`umci.codecs.quality.psnr`).

Which offered image a transfer carries: the ROV numbers the images it offers, the
operator its transfers, and the two counts part with the first image dropped; but a
transfer's bytes are a prefix of the image's, so it is the latest image offered
before its last prefix arrived whose bytes begin with that prefix.

Decoding a prefix takes a few milliseconds and an hour's record has thousands, so
at most :data:`MAX_IMAGES` transfers per ROV are measured, spread evenly over the
run (every prefix of each), which keeps ``umci report`` on an hour's TWINBOT
record within its 30 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from umci.codecs import debt
from umci.codecs.quality import psnr
from umci.errors import DecodeError
from umci.report.load import Record, Stamped

#: Transfers measured per ROV at most (see the module).
MAX_IMAGES = 40


@dataclass(frozen=True)
class Point:
    """One prefix the operator had: how many bytes, and its PSNR (dB) against the frame
    (``inf``: identical)."""

    size: int
    psnr_db: float
    complete: bool


#: One transfer measured: its prefixes, in the order they came.
Curve = list[Point]


@dataclass(frozen=True)
class Measured:
    """One ROV's transfers that the ground truth holds the image of, and those measured."""

    matched: int
    curves: list[Curve]

    def summary(self) -> dict[str, object]:
        """``report.json``'s ``psnr_db`` of the ROV: how many transfers were measured
        of how many, how many of those came whole, the mean PSNR of their first and last
        prefixes, and each one's last prefix as ``[bytes, dB]``."""
        first = [c[0].psnr_db for c in self.curves if math.isfinite(c[0].psnr_db)]
        last = [c[-1].psnr_db for c in self.curves if math.isfinite(c[-1].psnr_db)]
        return {
            "images_measured": len(self.curves),
            "images_with_ground_truth": self.matched,
            "whole": sum(1 for c in self.curves if c[-1].complete),
            "first_prefix_mean": _db(sum(first) / len(first)) if first else None,
            "last_prefix_mean": _db(sum(last) / len(last)) if last else None,
            "last_prefix": [[c[-1].size, _db(c[-1].psnr_db)] for c in self.curves],
        }


def _transfers(images: list[Stamped]) -> list[list[Stamped]]:
    """The ``rov/<addr>/image`` payloads grouped by transfer (the operator's sequence),
    in order, each payload with its DEBT bytes."""
    out: dict[object, list[Stamped]] = {}
    for stamped in images:
        if isinstance(stamped.value.get("debt"), bytes):
            out.setdefault(stamped.value.get("sequence"), []).append(stamped)
    return list(out.values())


def _truth_of(transfer: list[Stamped], offered: list[Stamped]) -> int | None:
    """The index in ``offered`` of the image ``transfer`` carries (see the module)."""
    longest = max((s.value["debt"] for s in transfer), key=len)
    last = transfer[-1].t
    for index in range(len(offered) - 1, -1, -1):
        truth = offered[index]
        data = truth.value.get("debt")
        if truth.t <= last and isinstance(data, bytes) and data.startswith(longest):
            return index
    return None


def _spread(count: int, most: int) -> list[int]:
    """``most`` indices out of ``count``, evenly spread, first and last included."""
    if count <= most:
        return list(range(count))
    return sorted({round(k * (count - 1) / (most - 1)) for k in range(most)})


def measure(record: Record, addr: int, max_size: tuple[int, int]) -> Measured:
    """The PSNR of every prefix of the measured transfers of the ROV at ``addr`` (none
    when the record holds no ground truth for it). ``max_size``: the largest image the
    scenario's cameras make, beyond which the decoder refuses a stream."""
    offered = record.offered.get(addr, [])
    matched = [
        (transfer, truth)
        for transfer in _transfers(record.images.get(addr, []))
        if offered and (truth := _truth_of(transfer, offered)) is not None
    ]
    frames: dict[int, np.ndarray | None] = {}
    # A ROV holding station offers the same view again: its prefixes are decoded once.
    known: dict[tuple[bytes, int], float | None] = {}
    curves = []
    for index in _spread(len(matched), MAX_IMAGES):
        transfer, truth = matched[index]
        if truth not in frames:
            png = offered[truth].value.get("png")
            frames[truth] = _frame(png) if isinstance(png, bytes) else None
        frame = frames[truth]
        if frame is None:
            continue
        curve = []
        for stamped in transfer:
            data = stamped.value["debt"]
            if (data, truth) not in known:
                known[data, truth] = _psnr(frame, data, max_size)
            value = known[data, truth]
            if value is not None:
                curve.append(Point(len(data), value, stamped.value.get("complete") is True))
        if curve:
            curves.append(curve)
    return Measured(len(matched), curves)


def _frame(png: bytes) -> np.ndarray | None:
    """The ground truth's frame (None if its PNG does not decode)."""
    frame = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    return frame if isinstance(frame, np.ndarray) else None


def _psnr(frame: np.ndarray, data: bytes, max_size: tuple[int, int]) -> float | None:
    """PSNR of the prefix ``data`` decoded against ``frame`` (None: it does not decode,
    or to another size or colour than the frame's)."""
    try:
        decoded = debt.decode(data, max_size=max_size)
    except DecodeError:
        return None
    return psnr(frame, decoded) if decoded.shape == frame.shape else None


def _db(value: float) -> float | None:
    """A PSNR as JSON holds it: 0.01 dB, None for identical images (``inf``)."""
    return round(value, 2) if math.isfinite(value) else None
