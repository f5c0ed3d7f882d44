"""The S2CR AT interface: commands built, the modem's output parsed by declared length."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from umci.links.s2cr_at import LINE_MAX, Line, LineParser, Received, send_burst, send_im


def test_commands() -> None:
    assert send_im(b"\x55\r\n", 3) == b"AT*SENDIM,3,3,ack,\x55\r\n\r"
    assert send_im(b"x", 255) == b"AT*SENDIM,1,255,noack,x\r"  # broadcast is never acked
    assert send_burst(bytes(100), 2).startswith(b"AT*SEND,100,2,")
    with pytest.raises(ValueError, match="at most 64"):
        send_im(bytes(65), 2)


PAYLOAD = b"ab\r\nRECVIM,\r\n,+++\x00"  # CR LF, a fake header and commas inside
STREAM = (
    b"OK\r\n"
    + b"RECVIM,%d,2,3,ack,1500,-60,97,0.1," % len(PAYLOAD)
    + PAYLOAD
    + b"\r\nDELIVEREDIM,2\r\n"
    + b"RECV,3,4,3,1620,-55,100,1200,0.0,xyz\r\n"
    + b"BUSY BACKOFF\r\n"
)
EXPECTED = [
    Line("OK"),
    Received("RECVIM", 2, 3, PAYLOAD, ("ack", "1500", "-60", "97", "0.1")),
    Line("DELIVEREDIM,2"),
    Received("RECV", 4, 3, b"xyz", ("1620", "-55", "100", "1200", "0.0")),
    Line("BUSY BACKOFF"),
]


@given(st.data())
def test_payloads_are_read_by_their_length_wherever_the_reads_fall(data: st.DataObject) -> None:
    cuts = sorted(data.draw(st.lists(st.integers(0, len(STREAM)), max_size=10)))
    parser = LineParser()
    items = []
    for a, b in zip([0, *cuts], [*cuts, len(STREAM)], strict=True):
        items += parser.feed(STREAM[a:b])
    assert items == EXPECTED


def test_a_malformed_recv_line_is_shown_not_swallowed() -> None:
    assert LineParser().feed(b"RECVIM,bad\r\nOK\r\n") == [Line("RECVIM,bad"), Line("OK")]


def test_many_blank_lines_do_not_exhaust_the_stack() -> None:
    """Each blank line was one more level of recursion: 5,000 of them raised RecursionError."""
    assert LineParser().feed(b"\r\n" * 5000 + b"OK\r\n") == [Line("OK")]


@pytest.mark.parametrize(
    "length", [b"-5", b"\xd9\xa3", b"1_0", b" 7", b"65", b"2049", b"99999999999"]
)
def test_a_declared_length_that_the_modem_cannot_send_is_a_line(length: bytes) -> None:
    """int() took a negative length, other scripts' digits, underscores and spaces, and a
    length of 10^11 made the parser hold everything that followed, waiting for it."""
    kind = b"RECV" if length == b"2049" else b"RECVIM"
    head = kind + b"," + length + b",2,3,ack,1500,-60,97,0.1,"
    items = LineParser().feed(head + b"payload\r\nOK\r\n")
    assert items == [Line((head + b"payload").decode(errors="replace")), Line("OK")]


def test_what_the_parser_holds_is_bounded() -> None:
    """A line that never ends is shown in LINE_MAX pieces instead of being held forever."""
    parser = LineParser()
    items = parser.feed(b"x" * (LINE_MAX * 3 + 1))
    assert items == [Line("x" * LINE_MAX)] * 3
    assert parser.pending == 1


def test_a_header_never_spans_a_line_end_whatever_the_chunks() -> None:
    """Commas after an LF made a header when the LF and commas came in one read, a short
    line when the read ended at the LF: the items depended on where the reads fell."""
    stream = b"RECVIM,1,2,3\r\n,a,b,c,d,e,Z\r\nOK\r\n"
    whole = LineParser().feed(stream)
    parser = LineParser()
    split = parser.feed(stream[:14]) + parser.feed(stream[14:])
    assert whole == split == [Line("RECVIM,1,2,3"), Line(",a,b,c,d,e,Z"), Line("OK")]
