"""The S2CR AT interface: commands built, the modem's output parsed by declared length."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from umci.links.s2cr_at import Line, LineParser, Received, send_burst, send_im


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
