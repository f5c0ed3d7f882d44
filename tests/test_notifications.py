"""Modem notification lines taken out of a serial stream, however the reads cut it."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from umci.links.notifications import NotificationFilter


def run(chunks: list[bytes]) -> tuple[bytes, list[bytes]]:
    filt = NotificationFilter()
    data, notes = b"", []
    for chunk in chunks:
        d, n = filt.feed(chunk)
        data += d
        notes += n
    return data + filt.flush(), notes


def test_lines_out_data_through() -> None:
    stream = b"\x55\x01+++S100 READY\r\nabc+++LINK UP\r\n\r\n\x00"
    assert run([stream]) == (b"\x55\x01abc\r\n\x00", [b"S100 READY", b"LINK UP"])


def test_an_escape_in_binary_data_longer_than_a_line_is_data() -> None:
    payload = b"+++" + bytes(range(200, 256)) * 5  # no CR LF within 200 bytes
    assert run([payload]) == (payload, [])


@given(st.data())
def test_any_cut_gives_the_same_result(data: st.DataObject) -> None:
    stream = b"ab+++one\r\ncd+++two\r\n+\r\n++ef+++three\r\n"
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    assert run(chunks) == run([stream]) == (b"abcd+\r\n++ef", [b"one", b"two", b"three"])
