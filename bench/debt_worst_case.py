"""The most a hostile DEBT stream can cost the decoder: time and peak memory, per size.

``python bench/debt_worst_case.py`` (about a minute) decodes, at each allowed size
(``--sizes``, default 320x240, the operator's default, and 1024x1024, the CLI's):

* random: random bytes, and random payloads behind a valid header of the full
  allowed size (grey and colour, every level count, the highest top plane the header
  may carry, with and without a full-shift ROI);
* crafted: headers of the full allowed size at the highest top plane with a random
  prefix of a few bytes and then a constant tail, the shape that keeps a few
  coefficients significant (so every plane scans their subbands) while the
  arithmetic decoder spends almost nothing per decision; the slowest of ``--seeds``
  of them is kept;
* the shared hardening streams (``../shared/hardening``, if present), as they are
  and with their payload moved behind a header of the allowed size.

It prints, per size and kind, the worst decode time, the worst time per stream byte
and the worst peak memory (the growth of a forked child's resident set during one
decode). docs/debt.md quotes the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from umci.codecs import debt
from umci.errors import DecodeError

HARDENING = Path(__file__).resolve().parent.parent.parent / "shared" / "hardening"


def header(width: int, height: int, colour: bool, levels: int, shift: int) -> bytes:
    """A header of that size at the highest top plane it may carry; one ROI if ``shift``."""
    head = debt.HEADER.pack(
        {
            "version": debt.VERSION,
            "colour": colour,
            "transform": 0,
            "levels": levels,
            "width_m1": width - 1,
            "height_m1": height - 1,
            "top": debt.max_top(levels, shift) + 1,
            "roi_shift": shift,
            "roi_count": 1 if shift else 0,
        }
    )
    if shift:
        head += debt.ROI_RECT.pack({"x0": 0, "y0": 0, "x1_m1": 0, "y1_m1": 0})
    return head


def headers(width: int, height: int) -> Iterator[bytes]:
    for colour in (False, True):
        for levels in range(debt.max_levels(height, width) + 1):
            for shift in (0, debt.MAX_SHIFT):
                yield header(width, height, colour, levels, shift)


def random_streams(width: int, height: int, rng: np.random.Generator) -> Iterator[bytes]:
    for size in (10, 100, 1000):
        for _ in range(20):
            yield rng.bytes(size)
    for head in headers(width, height):
        for size in (100, 1000):
            yield head + rng.bytes(size)


def crafted_streams(
    width: int, height: int, rng: np.random.Generator, seeds: int
) -> Iterator[bytes]:
    heads = list(headers(width, height))
    for _ in range(seeds):
        head = heads[rng.integers(len(heads))]
        prefix = rng.bytes(int(rng.integers(1, 17)))
        tail = bytes([int(rng.choice([0x00, 0xFF, 0x80]))]) * int(rng.integers(16, 200))
        yield head + prefix + tail


def hardening_streams(width: int, height: int) -> Iterator[bytes]:
    if not HARDENING.is_dir():
        return
    for path in sorted(HARDENING.glob("*.debt")):
        data = path.read_bytes()
        yield data
        fields = debt.HEADER.unpack(data)  # as it is: read_header refuses these
        payload = data[debt.HEADER.size + debt.ROI_RECT.size * fields["roi_count"] :]
        for levels in range(debt.max_levels(height, width) + 1):
            yield header(width, height, bool(fields["colour"]), levels, 0) + payload


def decode_time(data: bytes, max_size: tuple[int, int]) -> float:
    start = time.perf_counter()
    with contextlib.suppress(DecodeError):
        debt.decode(data, max_size=max_size)
    return time.perf_counter() - start


def payload_cost(data: bytes, max_size: tuple[int, int]) -> float:
    """Seconds per payload byte beyond what the header alone costs (best of 3 each).

    What the bytes steer, apart from the fixed cost of the allowed size: the figure
    that a bound per byte is about. 0 for a stream the header check refuses.
    """
    try:
        info = debt.read_header(data, max_size=max_size)
    except DecodeError:
        return 0.0
    head, payload = data[: info.header_size], len(data) - info.header_size
    if payload <= 0:
        return 0.0
    whole = min(decode_time(data, max_size) for _ in range(3))
    alone = min(decode_time(head, max_size) for _ in range(3))
    return max(0.0, whole - alone) / payload


def peak_memory(data: bytes, max_size: tuple[int, int]) -> float:
    """MB by which one decode grows a forked child's resident set at its peak."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: a fresh peak, the parent's warmed-up kernels
        page = os.sysconf("SC_PAGE_SIZE")
        before = int(Path("/proc/self/statm").read_text().split()[1]) * page
        with contextlib.suppress(DecodeError):
            debt.decode(data, max_size=max_size)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        os.write(write_end, str(max(0, peak - before)).encode())
        os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end) as pipe:
        grown = int(pipe.read())
    os.waitpid(pid, 0)
    return grown / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="320x240,1024x1024", help="allowed sizes, WxH,...")
    parser.add_argument("--seeds", type=int, default=300, help="crafted streams per size")
    args = parser.parse_args()
    debt.warm_up()
    rng = np.random.default_rng(17)
    print(
        "| allowed size | kind | streams | worst ms | worst us/byte "
        "| worst us/payload byte | worst peak MB |"
    )
    print("|---|---|---|---|---|---|---|")
    for text in args.sizes.split(","):
        width, height = (int(v) for v in text.split("x"))
        size = (width, height)
        kinds = {
            "random": list(random_streams(width, height, rng)),
            "crafted": list(crafted_streams(width, height, rng, args.seeds)),
            "hardening": list(hardening_streams(width, height)),
        }
        for kind, streams in kinds.items():
            if not streams:
                continue
            times = [decode_time(s, size) for s in streams]
            per_byte = max(t / len(s) for t, s in zip(times, streams, strict=True))
            slowest = sorted(range(len(streams)), key=times.__getitem__)[-3:]
            by_byte = sorted(range(len(streams)), key=lambda k: times[k] / len(streams[k]))
            payload = max(payload_cost(streams[k], size) for k in {*slowest, *by_byte[-5:]})
            memory = max(peak_memory(streams[k], size) for k in slowest)
            print(
                f"| {width}x{height} | {kind} | {len(streams)} | {1000 * max(times):.1f} "
                f"| {1e6 * per_byte:.0f} | {1e6 * payload:.1f} | {memory:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
