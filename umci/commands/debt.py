"""``umci debt``: code a camera image to an exact byte budget, see what a prefix shows, and
benchmark DEBT against standard codecs.

The codecs (numba-compiled), OpenCV and numpy are imported only when a ``debt``
action runs, so that every other ``umci`` command (every process of a swarm goes
through this module's ``register``) starts without that cost.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from umci.errors import DecodeError, EncodeError, UmciError

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    Image = npt.NDArray[np.uint8]

#: The MERBOTS operator GUI's ROI shift range, which the stream header carries.
MAX_SHIFT = 15
#: The largest side a DEBT header can carry (the codec's MAX_SIDE, not imported here
#: so that ``umci`` starts without compiling the codec).
MAX_SIDE = 4096
#: The shift used when --roi is given without --shift: at 500-1000 bytes it buys
#: most of the ROI's gain (about +2 to +4 dB) for 2-3 dB of background.
DEFAULT_SHIFT = 2
DEFAULT_BUDGETS = "500,1000,2000"
#: The largest image ``umci debt decode`` takes unless told otherwise: 1024 a side
#: holds both orientations of the usual camera frames (320x240 to 1024x768) while a
#: hostile file stays cheap (docs/debt.md, "Untrusted streams"); the stream format
#: itself goes up to 4096x4096.
DEFAULT_MAX_SIZE = (1024, 1024)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci debt`` and its subcommands."""
    parser = subparsers.add_parser(
        "debt",
        help="code an image to an exact byte budget (DEBT), decode a prefix, benchmark",
        description=(
            "DEBT is the progressive image coder for slow links: you choose how many bytes "
            "the image may take on the link, and it uses exactly that many at most. The "
            "stream is embedded: the first N bytes alone already decode to a coarser image, "
            "so an operator sees the picture sharpen as packets arrive. Rectangles of "
            "interest (a robot, a valve, a gripper) can be coded before the rest."
        ),
    )
    sub = parser.add_subparsers(dest="debt_command", metavar="ACTION", required=True)
    _register_encode(sub)
    _register_decode(sub)
    _register_bench(sub)


def _register_encode(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    encode = sub.add_parser(
        "encode",
        help="code an image file into at most N bytes",
        description=(
            "Code the image IN (any format OpenCV reads) into a DEBT stream of at most "
            "--bytes bytes and write it to OUT. The image is coded at its own size; at "
            "1.9 kbit/s, 500 / 1000 / 2000 bytes are 2 / 4 / 8 s of air time, and a "
            "320x240 grey frame looks usable from about 500 bytes. A one-line summary "
            "goes to standard error."
        ),
        epilog="example: umci debt encode frame.png --bytes 1000 --roi 112,64,224,128 "
        "-o frame.debt",
    )
    encode.add_argument("input", metavar="IN", type=Path, help="image file to code")
    encode.add_argument(
        "--bytes",
        dest="max_bytes",
        metavar="N",
        type=int,
        required=True,
        help="largest stream size in bytes, header included (the MERBOTS GUI sends n "
        "packets of 40 bytes, i.e. 40*n-2 image bytes)",
    )
    encode.add_argument(
        "--roi",
        metavar="X0,Y0,X1,Y1",
        action="append",
        default=[],
        help="a rectangle to code first, in pixels of IN: left, top, right, bottom, right "
        "and bottom exclusive; repeat for several (at most 7). Pays when it covers at most "
        "about a quarter of the image",
    )
    encode.add_argument(
        "--shift",
        metavar="S",
        type=int,
        help=f"ROI priority 0..{MAX_SHIFT}: each step doubles the weight of the rectangles "
        f"against the rest (default {DEFAULT_SHIFT} with --roi). 2-3 is a good trade at "
        "0.5-2 KB; large shifts starve the background",
    )
    encode.add_argument(
        "--colour",
        action="store_true",
        help="code colour (luma, then half-size chroma) instead of grey; costs bytes that "
        "grey spends on detail",
    )
    encode.add_argument(
        "--levels",
        metavar="L",
        type=int,
        help="wavelet decomposition levels (default: chosen from the image size; fewer "
        "levels cost quality at small budgets)",
    )
    encode.add_argument(
        "-o", "--output", metavar="OUT", type=Path, required=True, help="DEBT file to write"
    )
    encode.set_defaults(func=_encode)


def _register_decode(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    decode = sub.add_parser(
        "decode",
        help="decode a DEBT stream, or its first N bytes, to an image file",
        description=(
            "Decode the DEBT stream IN and write the image to OUT (the format follows OUT's "
            "extension: .png keeps every pixel). With --prefix N only the first N bytes are "
            "used: the image the operator has on screen once N bytes have arrived."
        ),
        epilog="example: umci debt decode frame.debt --prefix 400 -o after-400-bytes.png",
    )
    decode.add_argument("input", metavar="IN", type=Path, help="DEBT file to decode")
    decode.add_argument(
        "--prefix",
        metavar="N",
        type=int,
        help="decode only the first N bytes (N at least the header)",
    )
    decode.add_argument(
        "--max-size",
        metavar="WxH",
        default=f"{DEFAULT_MAX_SIZE[0]}x{DEFAULT_MAX_SIZE[1]}",
        help="largest image to decode, width x height (default %(default)s; streams go up "
        "to 4096x4096). A stream whose header asks for more is refused before any work: "
        "what a decode can cost grows with this size, so a hostile file cannot make it "
        "take long",
    )
    decode.add_argument(
        "-o", "--output", metavar="OUT", type=Path, required=True, help="image file to write"
    )
    decode.set_defaults(func=_decode)


def _register_bench(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    bench = sub.add_parser(
        "bench",
        help="compare DEBT with JPEG 2000, JPEG, WebP and AVIF at fixed byte budgets",
        description=(
            "Code every photo of DIR (centre-cropped to 4:3, scaled to 320x240, grey) with "
            "DEBT and with each standard codec available here, each at the largest size "
            "within every budget, and print mean PSNR / SSIM and how many photos fit (JPEG, "
            "WebP and AVIF cannot go below about 1 KB), the median coding times, and what "
            "an ROI buys on the photos whose SUIM mask (DIR/masks_suim/NAME_mask.png) shows "
            "a robot. Takes a minute or so; progress goes to standard error."
        ),
    )
    bench.add_argument(
        "--images",
        metavar="DIR",
        type=Path,
        help="folder of photos (default: the 12 photos of ../shared/underwater-images)",
    )
    bench.add_argument(
        "--budgets",
        metavar="B,B,...",
        default=DEFAULT_BUDGETS,
        help=f"byte budgets, comma-separated (default {DEFAULT_BUDGETS})",
    )
    bench.add_argument(
        "--repeats",
        metavar="R",
        type=int,
        default=5,
        help="runs per photo for the timing medians (default 5)",
    )
    bench.add_argument(
        "--json", action="store_true", help="print one JSON object instead of Markdown tables"
    )
    bench.set_defaults(func=_bench)


def _encode(args: argparse.Namespace) -> int:
    image = _read_image(args.input, colour=args.colour)
    height, width = image.shape[:2]
    if args.max_bytes < 1:
        raise EncodeError(f"{args.max_bytes} is not a positive byte count", field="--bytes")
    rects = [_parse_rect(text, width, height) for text in args.roi]
    shift = _shift(args.shift, bool(rects))
    from umci.codecs import debt  # once the options are known good: it takes a second

    data = debt.encode(
        image,
        args.max_bytes,
        roi=rects or None,
        roi_shift=shift,
        mono=not args.colour,
        levels=args.levels,
    )
    _write_bytes(args.output, data)
    roi = f", ROI {len(rects)} rectangle(s) at shift {shift}" if rects else ""
    print(
        f"{args.output}: {len(data)} of {args.max_bytes} bytes "
        f"({100 * len(data) / args.max_bytes:.1f} % of the budget), {width}x{height} "
        f"{'colour' if args.colour else 'grey'}{roi}",
        file=sys.stderr,
    )
    return 0


def _decode(args: argparse.Namespace) -> int:
    max_size = _parse_size(args.max_size)
    stream = _read_bytes(args.input)
    data = stream
    if args.prefix is not None:
        if args.prefix < 1:
            raise DecodeError(f"{args.prefix} is not a positive byte count", field="--prefix")
        data = stream[: args.prefix]
    from umci.codecs import debt

    image = debt.decode(data, max_size=max_size)
    _write_image(args.output, image)
    height, width = image.shape[:2]
    kind = "grey" if image.ndim == 2 else "colour"
    print(
        f"{args.output}: {width}x{height} {kind} from {len(data)} of {len(stream)} bytes",
        file=sys.stderr,
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    budgets = _parse_budgets(args.budgets)
    from umci import debt_benchmark as benchmark

    def progress(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    result = benchmark.run(args.images, budgets, repeats=args.repeats, progress=progress)
    if args.json:
        print(json.dumps(result))
    else:
        print(benchmark.format_table(result), end="")
    return 0


def _read_image(path: Path, *, colour: bool) -> Image:
    """The image file as DEBT codes it: BGR with --colour, else BT.601 luma.

    The file is checked first because OpenCV only warns, on standard error, about a
    file it cannot open.
    """
    import cv2
    import numpy as np

    if not path.is_file():
        raise EncodeError(f"{path}: no such file", field="IN")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise EncodeError(f"{path}: not an image OpenCV can read", field="IN")
    if not colour:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return np.asarray(image, dtype=np.uint8)


def _parse_rect(text: str, width: int, height: int) -> tuple[int, int, int, int]:
    parts = text.split(",")
    try:
        x0, y0, x1, y1 = (int(p) for p in parts)
    except ValueError:
        raise EncodeError(f"{text!r} is not four integers X0,Y0,X1,Y1", field="--roi") from None
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise EncodeError(
            f"{text!r} is not a rectangle inside the {width}x{height} image "
            "(0 <= X0 < X1 <= width, 0 <= Y0 < Y1 <= height)",
            field="--roi",
        )
    return x0, y0, x1, y1


def _shift(shift: int | None, has_roi: bool) -> int:
    if shift is None:
        return DEFAULT_SHIFT if has_roi else 0
    if not 0 <= shift <= MAX_SHIFT:
        raise EncodeError(f"{shift} is not in 0..{MAX_SHIFT}", field="--shift")
    if not has_roi:
        raise EncodeError("a shift needs at least one --roi rectangle", field="--shift")
    return shift


def _parse_size(text: str) -> tuple[int, int]:
    """``WxH`` as (width, height), each 1..4096 (the most a DEBT header can say)."""
    parts = text.lower().split("x")
    try:
        width, height = (int(p) for p in parts)
    except ValueError:
        raise UmciError(f"--max-size: {text!r} is not WIDTHxHEIGHT, e.g. 320x240") from None
    if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
        raise UmciError(f"--max-size: {text!r} is not within 1..{MAX_SIDE} a side")
    return width, height


def _parse_budgets(text: str) -> list[int]:
    try:
        budgets = [int(part) for part in text.split(",")]
    except ValueError:
        raise UmciError(f"--budgets: {text!r} is not a comma-separated list of bytes") from None
    if any(b < 1 for b in budgets):
        raise UmciError(f"--budgets: {text!r} has a budget below 1 byte")
    return budgets


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise DecodeError(f"{path}: {exc.strerror}", field="IN") from None


def _write_bytes(path: Path, data: bytes) -> None:
    try:
        path.write_bytes(data)
    except OSError as exc:
        raise UmciError(f"{path}: cannot write: {exc.strerror}") from None


def _write_image(path: Path, image: Image) -> None:
    import cv2

    try:
        written = cv2.imwrite(str(path), image)
    except cv2.error:
        kind = path.suffix or "a name without an extension"
        raise UmciError(f"{path}: OpenCV cannot write images as {kind}") from None
    if not written:
        raise UmciError(f"{path}: cannot write the image")
