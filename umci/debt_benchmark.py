"""DEBT against the standard codecs at the byte budgets an acoustic or RF modem allows.

The question a field team asks is "what will the operator see after N bytes?", so
every codec gets the same photos (320x240 grey, :func:`umci.codecs.quality.prepare`)
and the same budgets, and reports mean PSNR and SSIM over the photos it can fit,
with how many fit: JPEG, WebP and AVIF cannot go below about 1 KB at all. It also
times DEBT and JPEG 2000, and measures what an ROI buys: for each SUIM photo whose
label mask shows a robot, the PSNR inside the robot's bounding rectangle and
outside it, for ROI shifts 0-4.

Masks are looked up as ``DIR/masks_suim/<photo stem>_mask.png`` (the layout of
``shared/underwater-images``); a photo without one takes no part in the ROI test.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from umci.codecs import debt
from umci.codecs.peers import Peer, available_peers
from umci.codecs.quality import FRAME_SIZE, centre_crop_4_3, prepare, psnr, ssim
from umci.errors import EncodeError, UmciError

Image = npt.NDArray[np.uint8]
Rect = tuple[int, int, int, int]
Coder = Callable[[Image, int], tuple[bytes, Image] | None]

#: The 12 underwater photos beside the project checkout (``../shared/underwater-images``).
DEFAULT_IMAGES = Path(__file__).resolve().parents[1].parent / "shared" / "underwater-images"
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff"})
#: SUIM's label for robots and instruments, as OpenCV reads it (BGR).
ROBOT_BGR = (0, 0, 255)
ROI_SHIFTS = range(5)


@dataclass(frozen=True)
class Photo:
    """A benchmark input: its name, its 320x240 grey pixels, and the robot rectangle
    from its label mask when it has one."""

    name: str
    image: Image
    robot: Rect | None


def run(
    images_dir: Path | None,
    budgets: list[int],
    *,
    repeats: int = 5,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure every available codec on the photos of ``images_dir`` (default: the 12
    shared underwater photos) at each budget; return the benchmark's JSON object."""
    if not budgets or any(b < 1 for b in budgets):
        raise UmciError(f"budgets must be positive byte counts, got {budgets}")
    if repeats < 1:
        raise UmciError(f"repeats must be at least 1, got {repeats}")
    say = progress or (lambda _message: None)
    if images_dir is None and not DEFAULT_IMAGES.is_dir():
        raise UmciError(
            f"the shared underwater photos are not at {DEFAULT_IMAGES}; name a folder of photos"
        )
    photos = load_photos(DEFAULT_IMAGES if images_dir is None else images_dir)
    say(f"{len(photos)} photos, budgets {', '.join(map(str, budgets))} B")
    usable, skipped = available_peers()
    for name, reason in skipped.items():
        say(f"skipping {name}: {reason}")
    coders: dict[str, Coder] = {"debt": _debt_within}
    coders.update({name: peer.encode_within for name, peer in usable.items()})
    timed = usable.get("j2k") or usable.get("jp2")
    return {
        "budgets": list(budgets),
        "codecs": _quality(photos, budgets, coders, say),
        "timing_ms": _timing(photos, max(budgets), repeats, timed, say),
        "roi": _roi(photos, budgets, say),
    }


def load_photos(images_dir: Path) -> list[Photo]:
    """The photos of ``images_dir`` in name order, prepared as the anchors' inputs."""
    if not images_dir.is_dir():
        raise UmciError(f"{images_dir} is not a directory of images")
    files = sorted(p for p in images_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise UmciError(f"{images_dir} holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
    return [_load_photo(path) for path in files]


def robot_rect(mask: Image) -> Rect | None:
    """The bounding rectangle (x0, y0, x1, y1; x1, y1 exclusive) of the robot pixels of a
    SUIM label mask, or ``None`` when it shows no robot."""
    ys, xs = np.nonzero(np.all(mask == ROBOT_BGR, axis=2))
    if xs.size == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def _load_photo(path: Path) -> Photo:
    image = _read(path)
    mask_path = path.parent / "masks_suim" / f"{path.stem}_mask.png"
    robot = None
    if mask_path.is_file():
        # Cropped and scaled exactly as the photo, but without mixing label colours.
        cropped = centre_crop_4_3(_read(mask_path))
        mask = cv2.resize(cropped, FRAME_SIZE, interpolation=cv2.INTER_NEAREST)
        robot = robot_rect(np.asarray(mask, dtype=np.uint8))
    return Photo(path.stem, prepare(image), robot)


def _read(path: Path) -> Image:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise UmciError(f"{path}: not an image OpenCV can read")
    return np.asarray(image, dtype=np.uint8)


def _debt_within(image: Image, budget: int) -> tuple[bytes, Image] | None:
    """DEBT in the peers' terms: it always fills the budget, unless even its header
    does not fit."""
    try:
        data = debt.encode(image, budget)
    except EncodeError:
        return None
    return data, np.asarray(debt.decode(data), dtype=np.uint8)


def _quality(
    photos: Sequence[Photo],
    budgets: Sequence[int],
    coders: dict[str, Coder],
    say: Callable[[str], None],
) -> dict[str, dict[str, dict[str, Any]]]:
    scores: dict[str, dict[int, list[tuple[float, float]]]] = {
        name: {b: [] for b in budgets} for name in coders
    }
    for k, photo in enumerate(photos, 1):
        start = time.perf_counter()
        debt_psnr = []
        for name, coder in coders.items():
            for budget in budgets:
                score = _score(photo.image, coder, budget)
                if score is not None:
                    scores[name][budget].append(score)
                if name == "debt":
                    debt_psnr.append("-" if score is None else f"{score[0]:.1f}")
        elapsed = time.perf_counter() - start
        say(f"[{k}/{len(photos)}] {photo.name}: DEBT {'/'.join(debt_psnr)} dB ({elapsed:.1f} s)")
    return {
        name: {str(b): _summary(per_budget[b]) for b in budgets}
        for name, per_budget in scores.items()
    }


def _score(image: Image, coder: Coder, budget: int) -> tuple[float, float] | None:
    """PSNR and SSIM of what ``coder`` fits in ``budget`` bytes, or ``None`` if nothing fits."""
    found = coder(image, budget)
    if found is None or len(found[0]) > budget:
        return None
    return psnr(image, found[1]), ssim(image, found[1])


def _summary(scores: list[tuple[float, float]]) -> dict[str, Any]:
    if not scores:
        return {"psnr_mean": None, "ssim_mean": None, "fit": 0}
    return {
        "psnr_mean": round(statistics.fmean(s[0] for s in scores), 2),
        "ssim_mean": round(statistics.fmean(s[1] for s in scores), 4),
        "fit": len(scores),
    }


def _timing(
    photos: Sequence[Photo],
    budget: int,
    repeats: int,
    peer: Peer | None,
    say: Callable[[str], None],
) -> dict[str, dict[str, float | None]]:
    """Median encode and decode times of DEBT and of JPEG 2000 (``peer``) over every
    photo, ``repeats`` times each.

    The peer is timed at the knob its bisection chose, so the search is not counted;
    glymur's time includes its temporary file, which is how it is used.
    """
    times: dict[str, tuple[list[float], list[float]]] = {"debt": ([], [])}
    for photo in photos:
        encode = partial(debt.encode, photo.image, budget)
        _clock(times["debt"], repeats, encode, debt.decode, encode())
        found = None if peer is None else peer.fit(photo.image, budget)
        if peer is not None and found is not None:
            encode = partial(peer.encode, photo.image, found.knob)
            _clock(times.setdefault(peer.name, ([], [])), repeats, encode, peer.decode, found.data)
    say(f"timed {', '.join(times)} at {budget} B, {repeats} runs per photo")
    return {name: _medians(enc, dec) for name, (enc, dec) in times.items()}


def _clock(
    into: tuple[list[float], list[float]],
    repeats: int,
    encode: Callable[[], object],
    decode: Callable[[bytes], object],
    data: bytes,
) -> None:
    for _ in range(repeats):
        start = time.perf_counter()
        encode()
        middle = time.perf_counter()
        decode(data)
        into[0].append((middle - start) * 1000)
        into[1].append((time.perf_counter() - middle) * 1000)


def _medians(encode: list[float], decode: list[float]) -> dict[str, float | None]:
    if not encode:
        return {"encode_median": None, "decode_median": None}
    return {
        "encode_median": round(statistics.median(encode), 2),
        "decode_median": round(statistics.median(decode), 2),
    }


def _roi(
    photos: Sequence[Photo], budgets: Sequence[int], say: Callable[[str], None]
) -> list[dict[str, Any]]:
    rows = []
    for photo in photos:
        if photo.robot is None:
            continue
        inside = np.zeros(photo.image.shape, dtype=bool)
        x0, y0, x1, y1 = photo.robot
        inside[y0:y1, x0:x1] = True
        for budget in budgets:
            for shift in ROI_SHIFTS:
                data = debt.encode(photo.image, budget, roi=[photo.robot], roi_shift=shift)
                decoded = debt.decode(data)
                rows.append(
                    {
                        "image": photo.name,
                        "rect": list(photo.robot),
                        "budget": budget,
                        "shift": shift,
                        "roi_psnr": round(psnr(photo.image[inside], decoded[inside]), 2),
                        "bg_psnr": round(psnr(photo.image[~inside], decoded[~inside]), 2),
                    }
                )
        say(f"ROI {photo.name} {list(photo.robot)}: shifts 0-{ROI_SHIFTS[-1]} measured")
    return rows


def format_table(result: dict[str, Any]) -> str:
    """The result as Markdown: quality per codec and budget, timing, and the ROI test."""
    budgets = result["budgets"]
    lines = [
        "Mean PSNR (dB) / mean SSIM / photos that fit, over the photos that fit the budget:",
        "",
        "| codec | " + " | ".join(f"{b} B" for b in budgets) + " |",
        "|---" * (len(budgets) + 1) + "|",
    ]
    for name, per_budget in result["codecs"].items():
        cells = [_quality_cell(per_budget[str(b)]) for b in budgets]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Median time at {max(budgets)} B, 320x240 grey (ms):",
        "",
        "| codec | encode | decode |",
        "|---|---|---|",
    ]
    for name, t in result["timing_ms"].items():
        lines.append(f"| {name} | {_number(t['encode_median'])} | {_number(t['decode_median'])} |")
    if result["roi"]:
        lines += ["", *_roi_table(result["roi"])]
    return "\n".join(lines) + "\n"


def _roi_table(rows: list[dict[str, Any]]) -> list[str]:
    shifts = sorted({r["shift"] for r in rows})
    lines = [
        "DEBT with the robot's bounding rectangle as ROI: PSNR inside / outside it (dB):",
        "",
        "| image | rect | budget | " + " | ".join(f"shift {s}" for s in shifts) + " |",
        "|---" * (len(shifts) + 3) + "|",
    ]
    groups: dict[tuple[str, int], dict[int, dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["image"], r["budget"]), {})[r["shift"]] = r
    for (image, budget), by_shift in groups.items():
        rect = ",".join(map(str, next(iter(by_shift.values()))["rect"]))
        cells = [
            f"{_number(by_shift[s]['roi_psnr'])} / {_number(by_shift[s]['bg_psnr'])}"
            for s in shifts
        ]
        lines.append(f"| {image} | {rect} | {budget} B | " + " | ".join(cells) + " |")
    return lines


def _quality_cell(summary: dict[str, Any]) -> str:
    if summary["fit"] == 0:
        return "- / - / 0"
    return f"{summary['psnr_mean']:.2f} / {summary['ssim_mean']:.3f} / {summary['fit']}"


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
