"""Image objects, trunks and the 64-trunk reassembly bitmap."""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from umci.errors import DecodeError, EncodeError
from umci.stack.image import MAX_TRUNKS, Reassembly, make_image_object, split_trunks


@given(st.binary(min_size=0, max_size=64 * 40 - 2), st.randoms())
def test_any_order_reassembles(image: bytes, rng: random.Random) -> None:
    trunks = split_trunks(make_image_object(image), 40)
    order = list(range(len(trunks)))
    rng.shuffle(order)
    r = Reassembly(40)
    for k in order:
        assert not r.complete
        assert r.add(k, trunks[k], last=k == len(trunks) - 1)
    assert r.complete
    assert r.image() == image
    assert r.prefix() == image


def test_sixty_four_trunks_use_the_whole_bitmap() -> None:
    image = bytes(range(256)) * 10
    image = image[: 64 * 40 - 2]
    trunks = split_trunks(make_image_object(image), 40)
    assert len(trunks) == MAX_TRUNKS
    r = Reassembly(40)
    for k in reversed(range(64)):
        r.add(k, trunks[k], last=k == 63)
        # Trunks above 31 must not alias lower ones (the original's 32-bit shift bug).
        assert r.lowest_missing == (0 if k else 64)
    assert r.bitmap == (1 << 64) - 1
    assert r.image() == image


def test_too_many_trunks() -> None:
    with pytest.raises(EncodeError, match="65 trunks"):
        split_trunks(bytes(64 * 40 + 1), 40)


def test_lost_trunk_is_the_one_requested_and_prefix_stops_there() -> None:
    image = bytes(range(200))
    trunks = split_trunks(make_image_object(image), 40)
    r = Reassembly(40)
    for k in (0, 1, 3, 4):
        r.add(k, trunks[k], last=k == 5)
    assert r.lowest_missing == 2
    assert r.prefix() == image[:80]
    assert not r.complete
    with pytest.raises(DecodeError, match="first missing 2"):
        r.image()
    assert r.add(2, trunks[2], last=False)
    assert not r.add(2, trunks[2], last=False)  # a duplicate is not new
    r.add(5, trunks[5], last=True)
    assert r.image() == image


def test_corrupted_image_fails_its_crc() -> None:
    obj = bytearray(make_image_object(b"progressive image bytes"))
    obj[3] ^= 1
    r = Reassembly(40)
    r.add(0, bytes(obj), last=True)
    with pytest.raises(DecodeError, match="CRC"):
        r.image()


@pytest.mark.parametrize(
    ("steps", "match"),
    [
        ([(0, 39, False)], "not 40"),
        ([(2, 10, True), (3, 40, False)], "not flagged last"),
        ([(3, 40, False), (2, 10, True)], "later ones"),
        ([(2, 10, True), (1, 10, True)], "was"),
        ([(0, 0, True)], "1..40"),
    ],
)
def test_contradictory_trunks(steps: list[tuple[int, int, bool]], match: str) -> None:
    r = Reassembly(40)
    *good, (index, size, last) = steps
    for k, n, is_last in good:
        r.add(k, bytes(n), last=is_last)
    with pytest.raises(DecodeError, match=match):
        r.add(index, bytes(size), last=last)


def test_bad_trunk_length() -> None:
    with pytest.raises(EncodeError, match="trunk_len"):
        Reassembly(0)
    with pytest.raises(EncodeError, match="trunk_len"):
        split_trunks(b"abc", 242)
