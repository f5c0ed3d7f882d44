"""DEBT's coder over hostile inputs, meant to run with numba's bounds checking on.

``NUMBA_BOUNDSCHECK=1 python tests/debt_boundscheck_run.py CORPUS MUTATIONS SEED`` (what
tests/test_debt_safety.py runs, with a cache directory of its own, since numba's cache
does not key on the flag). Under bounds checking an index outside an array raises
IndexError instead of reading or writing whatever memory lies there, so this finds
what the kernels, compiled without the checks for speed, would do out of bounds.

It decodes every file of the seed corpus and ``MUTATIONS`` deterministic mutations of
them (bit flips, bytes set, cut, inserted, deleted or spliced, header fields rewritten),
encodes every tiny image size at every level count (valid or not), and calls the
kernels directly with subband tables that hold an empty subband. Anything but a
DecodeError / EncodeError (or the kernels' refusal) is printed with its input, and the
exit status is 1. The last line is a summary.
"""

from __future__ import annotations

import random
import sys
from pathlib import Path

import numpy as np

from umci.codecs import bitplane, debt
from umci.errors import DecodeError, EncodeError

#: Small enough that a mutated header decodes quickly, large enough for every corpus file.
MAX_SIZE = (128, 128)
#: (bit offset, width) of the header fields a mutation rewrites.
FIELDS = {}
_offset = 0
for _field in debt.HEADER.fields:
    FIELDS[_field.name] = (_offset, _field.bits)
    _offset += _field.bits


def set_bits(data: bytearray, offset: int, width: int, value: int) -> None:
    for k in range(width):
        bit = offset + k
        if bit // 8 >= len(data):
            return
        mask = 0x80 >> (bit % 8)
        if (value >> (width - 1 - k)) & 1:
            data[bit // 8] |= mask
        else:
            data[bit // 8] &= ~mask & 0xFF


def mutate(rng: random.Random, data: bytes, corpus: list[bytes]) -> bytes:
    out = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        kind = rng.randrange(8)
        if kind == 0 and out:  # flip a bit, often in the header
            pos = (
                rng.randrange(min(len(out), 12)) if rng.random() < 0.5 else rng.randrange(len(out))
            )
            out[pos] ^= 1 << rng.randrange(8)
        elif kind == 1 and out:
            out[rng.randrange(len(out))] = rng.randrange(256)
        elif kind == 2:
            del out[rng.randrange(len(out) + 1) :]
        elif kind == 3:
            pos = rng.randrange(len(out) + 1)
            out[pos:pos] = rng.randbytes(rng.randint(1, 16))
        elif kind == 4 and out:
            pos = rng.randrange(len(out))
            del out[pos : pos + rng.randint(1, 16)]
        elif kind == 5:
            other = rng.choice(corpus)
            out = out[: rng.randrange(len(out) + 1)] + other[rng.randrange(len(other) + 1) :]
        elif kind == 6:  # a header field set to anything its bits can hold
            offset, width = FIELDS[rng.choice(list(FIELDS))]
            set_bits(out, offset, width, rng.randrange(1 << width))
        else:  # a payload of constant bytes: cheap decisions, many planes
            out = out[: debt.HEADER.size] + bytes([rng.choice((0, 255))]) * rng.randint(1, 64)
    return bytes(out)


def check_decode(data: bytes, failures: list[str]) -> bool:
    """True if it decoded; a failure is recorded for anything but a DecodeError."""
    try:
        debt.decode(data, max_size=MAX_SIZE)
    except DecodeError:
        return False
    except Exception as exc:  # what this script is looking for
        failures.append(f"decode {data.hex()}: {exc!r}")
        return False
    return True


def check_encodes(rng: random.Random, failures: list[str]) -> int:
    """Every size up to 9x9, grey and colour, at every level count up to one too many."""
    runs = 0
    for height in range(1, 10):
        for width in range(1, 10):
            image = np.frombuffer(rng.randbytes(height * width * 3), np.uint8)
            image = image.reshape(height, width, 3)
            for levels in range(debt.max_levels(height, width) + 2):
                for mono in (True, False):
                    runs += 1
                    try:
                        data = debt.encode(image, 64, mono=mono, levels=levels)
                        debt.decode(data, max_size=MAX_SIZE)
                    except EncodeError:
                        if levels <= debt.max_levels(height, width):
                            failures.append(f"encode {width}x{height} at {levels}: refused")
                    except Exception as exc:
                        failures.append(f"encode {width}x{height} at {levels}: {exc!r}")
    return runs


def check_kernels(failures: list[str]) -> None:
    """The kernels refuse a table with an empty subband instead of coding past it."""
    for h, w in ((0, 1), (1, 0), (0, 5), (3, 0)):
        bands = np.array([[0, h, w, 0, 0, -1, 0, 0]], np.int64)
        tree = np.zeros((1, bitplane.MAX_TREE + 1, 3), np.int64)
        nodes = bitplane.tree_shapes(bands, tree)
        count = h * w
        arrays = [np.zeros(count, np.int8) for _ in range(3)]
        known, nodesig = np.zeros(count, np.int64), np.zeros(max(nodes, 0), np.int8)
        payload = np.full(16, 0xFF, np.uint8)
        st = bitplane.new_state(payload.size)
        bitplane.start_decoder(st, payload)
        try:
            status = bitplane.run(
                True, bands, tree, 5, known, arrays[0].copy(), known, payload, st,
                bitplane.new_contexts(), arrays[0], arrays[1], arrays[2], known, nodesig,
            )  # fmt: skip
        except Exception as exc:
            failures.append(f"run on an empty {h}x{w} subband: {exc!r}")
            continue
        if status != bitplane.LAYOUT_ERROR:
            failures.append(f"run on an empty {h}x{w} subband returned {status}")


def main() -> int:
    corpus_dir, mutations, seed = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    corpus = [p.read_bytes() for p in sorted(corpus_dir.iterdir()) if p.is_file()]
    rng = random.Random(seed)
    failures: list[str] = []
    inputs = corpus + [mutate(rng, rng.choice(corpus), corpus) for _ in range(mutations)]
    decoded = sum(check_decode(data, failures) for data in inputs)
    encodes = check_encodes(rng, failures)
    check_kernels(failures)
    for line in failures[:20]:
        print(line)
    print(
        f"{len(inputs)} streams ({len(corpus)} seeds): {decoded} decoded, "
        f"{len(inputs) - decoded} refused; {encodes} encodes; {len(failures)} failures"
    )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
