"""Hypothesis strategies over the full range of every wire field."""

from __future__ import annotations

from hypothesis import strategies as st

from umci.stack.dcmac import DcMacFrame, DcMacType
from umci.stack.frame import Frame
from umci.stack.operator_pdu import OperatorPdu
from umci.stack.orders import (
    DisableKeepOrientation,
    GoTo,
    HoldChannel,
    ImageBurst,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
    NoOrder,
    Order,
    Sticks,
)
from umci.stack.rov_pdu import MAX_TRUNK, RovPdu
from umci.stack.status import RovStatus

bits = st.integers(0, 1)
sticks = st.integers(-127, 127)
headings = st.integers(0, 360)
angles = st.integers(-180, 180)
modes = st.sampled_from(NavMode)
# Positions are int16 centimetres on the wire; draw the wire value and show it in metres.
metres = st.integers(-32768, 32767).map(lambda cm: cm / 100)


@st.composite
def rois(draw: st.DrawFn) -> tuple[int, int, int, int]:
    x0, x1 = sorted(draw(st.lists(st.integers(0, 1023), min_size=2, max_size=2)))
    y0, y1 = sorted(draw(st.lists(st.integers(0, 1023), min_size=2, max_size=2)))
    return (x0, y0, x1, y1)


orders: st.SearchStrategy[Order] = st.one_of(
    st.just(NoOrder()),
    st.builds(Move, sticks, sticks, sticks, sticks, st.booleans(), st.booleans(), modes),
    st.builds(KeepOrientation, headings),
    st.builds(HoldChannel, st.integers(0, 255)),
    st.builds(ImageSettings, rois(), st.integers(0, 15), st.booleans(), st.integers(0, 65535)),
    st.just(DisableKeepOrientation()),
    st.builds(GoTo, metres, metres, metres, headings),
    st.builds(ImageBurst, st.integers(0, (1 << 64) - 1)),
    st.builds(Sticks, sticks, sticks, sticks, sticks),
)

operator_pdus = st.builds(
    OperatorPdu, orders, bits, st.booleans(), bits, st.booleans(), st.integers(0, 63), st.booleans()
)

statuses = st.builds(
    RovStatus,
    st.booleans(),
    bits,
    st.booleans(),
    st.booleans(),
    st.booleans(),
    modes,
    metres,
    metres,
    metres,
    headings,
    angles,
    angles,
    st.booleans(),
)

rov_pdus = st.builds(
    RovPdu,
    st.one_of(statuses, st.none()),
    st.booleans(),
    st.booleans(),
    bits,
    st.booleans(),
    st.integers(0, 63),
    st.binary(max_size=MAX_TRUNK),
    st.booleans(),
)

addresses = st.integers(0, 15)
umci_frames = st.builds(Frame, st.binary(max_size=255), addresses, addresses)
paper_frames = st.builds(Frame, st.binary(max_size=255))


dcmac_frames = st.one_of(
    st.builds(DcMacFrame, st.just(DcMacType.SYNC), addresses, addresses, st.integers(0, 255)),
    st.builds(
        DcMacFrame,
        st.sampled_from([DcMacType.RTS, DcMacType.CTS]),
        addresses,
        addresses,
        st.integers(0, 31),
        st.integers(0, 2047).map(lambda half: 2 * half),
    ),
    st.builds(
        DcMacFrame,
        st.just(DcMacType.DATA),
        addresses,
        addresses,
        payload=st.binary(max_size=2047),
    ),
)
