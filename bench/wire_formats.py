"""How fast the wire formats run: PDUs and frames per second, deframing throughput.

The optical (VLC) links of the real-time runtime must carry thousands of frames per
second through Python; this prints what one core does with the codecs alone.

    python bench/wire_formats.py [--seconds S]
"""

from __future__ import annotations

import argparse
import random
import time
from collections.abc import Callable

from umci.stack.deframer import Deframer
from umci.stack.frame import Frame, decode_frame, encode_frame
from umci.stack.operator_pdu import OperatorPdu, decode_operator_pdu, encode_operator_pdu
from umci.stack.orders import GoTo, Move, NavMode
from umci.stack.rov_pdu import RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import RovStatus


def rate(fn: Callable[[], object], seconds: float) -> float:
    """Calls per second of ``fn`` over about ``seconds``."""
    n, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(200):
            fn()
        n += 200
    return n / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per figure")
    args = parser.parse_args()

    move = OperatorPdu(order=Move(10, -20, 0, 5, arm=True, mode=NavMode.STABILIZE), oid=1)
    goto = OperatorPdu(order=GoTo(12.5, -3.25, 27.0, 90), oid=0)
    status = RovStatus(ready=True, armed=True, x_m=152.3, y_m=2.1, z_m=28.0, heading_deg=270)
    reply = RovPdu(status, ft=True, isn=1, itsn=0, trunk=bytes(range(40)))
    move_bytes, goto_bytes = encode_operator_pdu(move), encode_operator_pdu(goto)
    reply_bytes = encode_rov_pdu(reply)
    frame = encode_frame(Frame(reply_bytes, src=3, dst=0))

    rng = random.Random(1)
    stream = b"".join(
        rng.randbytes(rng.randint(0, 8)) + encode_frame(Frame(reply_bytes, src=3, dst=0))
        for _ in range(2000)
    )

    def deframe() -> None:
        d = Deframer()
        for pos in range(0, len(stream), 64):
            d.feed(stream[pos : pos + 64])

    figures = {
        "encode operator PDU (move)": rate(lambda: encode_operator_pdu(move), args.seconds),
        "decode operator PDU (move)": rate(lambda: decode_operator_pdu(move_bytes), args.seconds),
        "decode operator PDU (goto)": rate(lambda: decode_operator_pdu(goto_bytes), args.seconds),
        "encode ROV PDU + frame (40 B trunk)": rate(
            lambda: encode_frame(Frame(encode_rov_pdu(reply), src=3, dst=0)), args.seconds
        ),
        "decode frame + ROV PDU": rate(
            lambda: decode_rov_pdu(decode_frame(frame).payload), args.seconds
        ),
    }
    for name, value in figures.items():
        print(f"{name:40s} {value:12,.0f} /s")
    start = time.perf_counter()
    deframe()
    elapsed = time.perf_counter() - start
    print(
        f"{'deframe 2000 frames in 64-byte chunks':40s} {2000 / elapsed:12,.0f} frames/s "
        f"({len(stream) / elapsed / 1e6:.1f} MB/s)"
    )


if __name__ == "__main__":
    main()
