"""Protocol profiles: the original's behaviour (``paper``) and UMCI's own (``default``).

``paper`` reproduces the system of the paper so that its Table 4 can be reproduced
and every improvement measured against it in the same simulator: the original
``VariableLengthPacket`` framing, 40-byte trunks, one trunk per reply, and the fixed
cycle that gives the paper's 640 ms between operator PDUs.

``default`` puts the 4-bit addresses on the wire (the ``umci`` framing) and sizes
everything from the link model instead of constants:

* the poll is pipelined: the operator hands its next PDU to its modem while the
  ROV's reply is still on the air, so the operator modem's intrinsic delay overlaps
  that airtime; a cycle is both frames' airtime, the ROV modem's intrinsic delay,
  the propagation both ways and a guard of a few jitter deviations;
* the trunk is the largest that keeps that cycle within the paper's 640 ms (so the
  operator's orders still reach the ROV at least as often);
* a frame with a single wrong bit is repaired from its CRC's syndrome instead of
  dropped (:func:`umci.stack.frame.repair_single_bit`);
* teleoperation that changes no flight mode or arming goes as a 4-byte Sticks order
  instead of a 5-byte Move, so the address byte costs the operator's frames nothing.

Both profiles size image bursts (bulk-image mode) from the link model: as many trunk
PDUs per transmission as the modem's TX FIFO holds, one transmission per airtime
and modem latency.

``docs/protocol.md`` says what each lever buys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from umci.stack.frame import Framing, frame_format
from umci.stack.operator_pdu import HEADER_SIZE as OPERATOR_HEADER
from umci.stack.orders import ORDER_CLASSES
from umci.stack.rov_pdu import BARE_HEADER_SIZE, MAX_TRUNK
from umci.stack.rov_pdu import HEADER_SIZE as ROV_HEADER
from umci.stack.topology import LinkModel, airtime_s

#: The most trunk PDUs one burst transmission carries.
MAX_BURST_GROUP = 8


@dataclass(frozen=True)
class Profile:
    """What a profile fixes."""

    name: str
    framing: Framing
    #: Trunk length in bytes, or None for the largest that fits ``target_cycle_s``.
    trunk_len: int | None
    #: The operator's cycle in seconds, or None to size it from the link model.
    fixed_cycle_s: float | None
    #: The longest cycle a computed one may take (the paper's, so orders are no rarer),
    #: before frame authentication's trailers (see :meth:`trunk`).
    target_cycle_s: float = 0.640
    #: Guard of the computed cycle, in jitter standard deviations (see _fixed_part_s).
    guard_sigmas: float = 3.0
    #: Whether the ROV reports link-loss recovery in its replies.
    report_recovery: bool = True
    #: Whether, on a multi-hop scenario, the ROV's first reply of a session carries its
    #: status alone, no image trunk (see :class:`~umci.stack.rov_session.RovParams`;
    #: the paper's did not). One link gains nothing by it: its one ROV's reply crosses
    #: no relay, and its first reply keeps the size of the others (the delay jitter).
    status_first: bool = True
    #: Whether the operator polls before the ROV's reply has arrived (see the module).
    pipelined: bool = False
    #: Whether receivers repair single-bit errors from the CRC syndrome.
    repair_single_bit: bool = False
    #: Whether the operator sends Sticks for a Move that changes no mode or arming.
    compact_sticks: bool = False
    #: Bytes frame authentication adds to every frame's payload (its counter and tag,
    #: :mod:`umci.stack.frame_auth`); 0: frames are not authenticated. The plan sets it
    #: from the scenario (:class:`~umci.stack.plan.Plan`), so every size below counts it.
    trailer_bytes: int = 0

    def frame_bytes(self, pdu_len: int) -> int:
        """Bytes of a frame carrying a PDU of ``pdu_len`` bytes (and the trailer)."""
        return frame_format(self.framing).size(pdu_len + self.trailer_bytes)

    def operator_frame_max(self) -> int:
        """Bytes of the largest operator frame (a GoTo or image-settings order)."""
        body = max(cls.LAYOUT.size for cls in ORDER_CLASSES.values())
        return self.frame_bytes(OPERATOR_HEADER + body)

    def rov_frame_max(self, trunk_len: int) -> int:
        """Bytes of a ROV frame carrying a full trunk."""
        return self.frame_bytes(ROV_HEADER + trunk_len)

    def bare_frame(self, trunk_len: int) -> int:
        """Bytes of a status-less ROV frame carrying a full trunk (in a burst)."""
        return self.frame_bytes(BARE_HEADER_SIZE + trunk_len)

    def burst_group(self, model: LinkModel, trunk_len: int) -> int:
        """Trunk PDUs per burst transmission: what the modem's TX FIFO takes at once."""
        room = model.tx_fifo_bytes - model.terminator_bytes - self.rov_frame_max(trunk_len)
        return max(1, min(MAX_BURST_GROUP, 1 + room // self.bare_frame(trunk_len)))

    def burst_bytes(self, model: LinkModel, trunk_len: int) -> int:
        """Bytes of a full burst transmission, terminator included."""
        group = self.burst_group(model, trunk_len)
        bare = (group - 1) * self.bare_frame(trunk_len)
        return self.rov_frame_max(trunk_len) + bare + model.terminator_bytes

    def burst_interval_s(self, model: LinkModel, trunk_len: int) -> float:
        """Time between two burst transmissions: one's airtime and the modem's latency."""
        airtime = airtime_s(model, self.burst_bytes(model, trunk_len), packets=0)
        return airtime + model.intrinsic_delay_ms / 1000

    def burst_wait_s(self, model: LinkModel, trunk_len: int) -> tuple[float, float]:
        """How long the operator waits, silent, for a burst's first and next transmissions.

        The first comes after the order's airtime, both modems' latency and one
        transmission; each next one a burst interval after the one before; both
        with a guard of the jitter and the propagation.
        """
        guard = (
            2 * self.guard_sigmas * model.jitter_ms * math.sqrt(2)
            + 2 * model.propagation_ms_per_m * model.max_range_m
        ) / 1000
        order = airtime_s(model, self.operator_frame_max())
        interval = self.burst_interval_s(model, trunk_len)
        first = order + model.intrinsic_delay_ms / 1000 + interval + guard
        return first, interval + guard

    def _fixed_part_s(self, model: LinkModel) -> float:
        """The cycle's time that does not depend on the frames' sizes.

        The guard covers the jitter of the modem latencies between two polls. It is
        sized for the largest operator frame, so the usual, shorter Move frames leave
        a few more milliseconds of slack.
        """
        modems = 1 if self.pipelined else 2
        latency = modems * model.intrinsic_delay_ms
        latency += 2 * model.propagation_ms_per_m * model.max_range_m
        guard = self.guard_sigmas * model.jitter_ms * math.sqrt(2)
        return (latency + guard) / 1000

    def trunk(self, model: LinkModel) -> int:
        """The trunk length on a link of ``model``.

        Frame authentication's trailers do not shorten it: the cycle grows by their air
        time instead (two trailers a cycle, one in each direction). Shortening the
        trunk to keep the cycle would cost the images both trailers out of the trunk
        alone (S100: 82 -> 74 bytes, -10 % goodput); lengthening the cycle costs them
        the trailers' share of the cycle (-5 %), and orders go that much less often.
        """
        if self.trunk_len is not None:
            return self.trunk_len
        seconds = self.target_cycle_s - self._fixed_part_s(model)
        budget = int(seconds * model.bit_rate_bps / 8) - 2 * model.terminator_bytes
        budget -= self.operator_frame_max() + self.rov_frame_max(0) - 2 * self.trailer_bytes
        return max(1, min(MAX_TRUNK - self.trailer_bytes, budget))

    def cycle_s(self, model: LinkModel) -> float:
        """Seconds between two operator PDUs on a link of ``model``."""
        if self.fixed_cycle_s is not None:
            return self.fixed_cycle_s
        frames = self.operator_frame_max() + self.rov_frame_max(self.trunk(model))
        airtime = airtime_s(model, frames, packets=2)
        return airtime + self._fixed_part_s(model)


PAPER = Profile(
    "paper",
    Framing.PAPER,
    trunk_len=40,
    fixed_cycle_s=0.640,
    report_recovery=False,
    status_first=False,
)
DEFAULT = Profile(
    "default",
    Framing.UMCI,
    trunk_len=None,
    fixed_cycle_s=None,
    pipelined=True,
    repair_single_bit=True,
    compact_sticks=True,
)
PROFILES = {p.name: p for p in (PAPER, DEFAULT)}
