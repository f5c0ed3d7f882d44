"""Protocol profiles: the original's behaviour (``paper``) and UMCI's own (``default``).

``paper`` reproduces the system of the paper so that its Table 4 can be reproduced
and every improvement measured against it in the same simulator: the original
``VariableLengthPacket`` framing, 40-byte trunks, one trunk per reply, and the fixed
cycle that gives the paper's 640 ms between operator PDUs.

``default`` puts the 4-bit addresses on the wire (the ``umci`` framing) and sizes
the cycle from the link model instead of a constant: both frames' airtime, the
intrinsic delay of each modem, the propagation over the link's range and a guard of
a few jitter deviations. What else it changes is written in ``docs/protocol.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from umci.config import ModemModel
from umci.stack.frame import Framing, frame_format
from umci.stack.operator_pdu import HEADER_SIZE as OPERATOR_HEADER
from umci.stack.orders import ORDER_CLASSES
from umci.stack.rov_pdu import HEADER_SIZE as ROV_HEADER


@dataclass(frozen=True)
class Profile:
    """What a profile fixes."""

    name: str
    framing: Framing
    trunk_len: int
    #: The operator's cycle in seconds, or None to size it from the link model.
    fixed_cycle_s: float | None
    #: Guard of the computed cycle, in jitter standard deviations.
    guard_sigmas: float = 3.0
    #: Whether the ROV reports link-loss recovery in its replies.
    report_recovery: bool = True

    def operator_frame_max(self) -> int:
        """Bytes of the largest operator frame (a GoTo or image-settings order)."""
        body = max(cls.LAYOUT.size for cls in ORDER_CLASSES.values())
        return frame_format(self.framing).size(OPERATOR_HEADER + body)

    def rov_frame_max(self) -> int:
        """Bytes of a ROV frame carrying a full trunk."""
        return frame_format(self.framing).size(ROV_HEADER + self.trunk_len)

    def cycle_s(self, model: ModemModel, terminator_bytes: int = 0) -> float:
        """Seconds between two operator PDUs on a link of ``model``."""
        if self.fixed_cycle_s is not None:
            return self.fixed_cycle_s
        airtime = (
            (self.operator_frame_max() + self.rov_frame_max() + 2 * terminator_bytes)
            * 8
            / model.bit_rate_bps
        )
        latency = 2 * (model.intrinsic_delay_ms + model.propagation_ms_per_m * model.max_range_m)
        guard = self.guard_sigmas * model.jitter_ms * 2**0.5
        return airtime + (latency + guard) / 1000


PAPER = Profile("paper", Framing.PAPER, trunk_len=40, fixed_cycle_s=0.640, report_recovery=False)
DEFAULT = Profile("default", Framing.UMCI, trunk_len=40, fixed_cycle_s=None)
PROFILES = {p.name: p for p in (PAPER, DEFAULT)}
