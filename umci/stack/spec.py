"""Every declared field table in wire order, rendered for people.

``umci frame layouts`` prints it and ``docs/protocol.md`` embeds it (a test keeps
the two equal), so the specification is written from the declarations themselves.
"""

from __future__ import annotations

from umci.stack import dcmac
from umci.stack.bits import Layout
from umci.stack.operator_pdu import IMAGE_FLAGS, ORDER_CONTROL
from umci.stack.orders import ORDER_CLASSES
from umci.stack.rov_pdu import INFO, TRUNK_INFO
from umci.stack.status import STATUS


def all_layouts() -> list[Layout]:
    """The operator PDU's tables, each order body, the ROV PDU's, then the original DcMac's."""
    bodies = [cls.LAYOUT for cls in ORDER_CLASSES.values() if cls.LAYOUT.size]
    mac = [dcmac.HEADER, dcmac.SYNC, dcmac.REQUEST, dcmac.DATA_LENGTH]
    return [IMAGE_FLAGS, ORDER_CONTROL, *bodies, INFO, STATUS, TRUNK_INFO, *mac]


def render_markdown() -> str:
    """All tables as Markdown sections."""
    sections = []
    for layout in all_layouts():
        unit = "byte" if layout.size == 1 else "bytes"
        sections.append(f"### {layout.name} ({layout.size} {unit})\n\n{layout.describe()}\n")
    return "\n".join(sections)
