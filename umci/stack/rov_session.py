"""The ROV's side of UMCI-RCP: one reply per operator PDU, orders, images, link loss.

Sans-IO: :meth:`RovSession.receive` takes an operator PDU's bytes and the time and
returns the reply to send (exactly one PDU per valid PDU: the poll/response of the
point-to-point TDMA; several, to go in one transmission, when it starts an
:class:`~umci.stack.orders.ImageBurst`); what the vehicle, the camera and the logs
must do comes out of
:meth:`RovSession.pop_events`. The vehicle layer feeds the pose in with
:meth:`RovSession.update_vehicle` and says when a GoTo is reached with
:meth:`RovSession.order_finished`; the camera pipeline hands encoded images to
:meth:`RovSession.offer_image` whenever :class:`ImageWanted` asked for one.

Orders follow the original's 1-bit handshake: an order is executed only when its OID
equals the ROV's EOID, which then flips (the operator's acknowledgement); a repeat
of an order already taken has OID != EOID and is ignored. CLO with OID == EOID
cancels the running order and sets LOC (the original never set it, so its operator
could not tell a cancel from a completion).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from umci.errors import DecodeError
from umci.stack.crc import CRC_SIZE
from umci.stack.image import MAX_TRUNKS, make_image_object, split_trunks
from umci.stack.operator_pdu import OperatorPdu, decode_operator_pdu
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
from umci.stack.recovery import LinkState, Position, Recovery, RecoveryParams
from umci.stack.rov_pdu import RovPdu, encode_rov_pdu
from umci.stack.status import RovStatus

# --- events ---------------------------------------------------------------------


@dataclass(frozen=True)
class Teleop:
    """Sticks, arm/disarm and flight mode from the operator's latest Move."""

    move: Move


@dataclass(frozen=True)
class Execute:
    """Start a high-level order (GoTo, heading hold, hold channel, image settings)."""

    order: Order


@dataclass(frozen=True)
class CancelRunning:
    """Stop the running order (the operator cancelled it, or a new one replaces it)."""


@dataclass(frozen=True)
class ImageWanted:
    """The transfer slot is free: hand the next encoded image to ``offer_image``."""


@dataclass(frozen=True)
class LinkLost:
    """No operator PDU for the heartbeat timeout: recovery starts."""

    time: float


@dataclass(frozen=True)
class LinkRestored:
    """An operator PDU arrived after a loss: recovery ends."""

    time: float


@dataclass(frozen=True)
class Backtrack:
    """While the link is lost: go to this breadcrumb (None: none left, hold position)."""

    target: Position | None


#: ``_last_sent`` after a reply that carried a trunk of the queued image.
ANTICIPATED = -2

RovEvent = Teleop | Execute | CancelRunning | ImageWanted | LinkLost | LinkRestored | Backtrack


@dataclass(frozen=True)
class RovParams:
    """Protocol parameters of the ROV side (a profile chooses them)."""

    trunk_len: int = 40
    recovery: RecoveryParams = field(default_factory=RecoveryParams)
    #: Set the info byte's ``recovered`` bit after a link loss (the paper profile does not).
    report_recovery: bool = True
    #: The session's first reply carries the status alone, whatever image is ready: on
    #: a slow trunk each reply with a trunk is ~100 bytes, and a relay's first replies
    #: would carry a few ROVs' frames each, so the fleet would be heard over several
    #: exchanges (FLEET14's last first status at 16.9 s in virtual time, 9.1 s so).
    status_first: bool = False
    #: Time between two PDUs of the hold-channel stream: the link's airtime per frame
    #: (the original paced at 1850 bit/s: 57 bytes every 0.25 s).
    hold_interval_s: float = 0.25
    #: The operator polls before it has seen the previous reply (pipelined poll), so a
    #: request for the trunk just sent means "not seen yet", not "lost": send new ones.
    pipelined: bool = False
    #: Trunk PDUs per transmission of an image burst (the first carries the status).
    burst_group: int = 1
    #: Time between two transmissions of a burst: one's airtime and the modem's latency.
    burst_interval_s: float = 0.5


class RovSession:
    """One ROV's protocol state."""

    def __init__(self, params: RovParams, now: float):
        self.params = params
        self.status = RovStatus()
        self.recovery = Recovery(params.recovery, now)
        self.settings: ImageSettings | None = None
        self.replies = 0
        self.duplicates = 0
        #: Operator PDUs that did not decode (dropped, unanswered).
        self.undecodable = 0
        self._events: list[RovEvent] = [ImageWanted()]
        self._running: Order | None = None
        # The image in flight, and the next one ready behind it, so that the reply to the
        # PDU that closes an image already carries the next one's first trunk.
        self._trunks: list[bytes] | None = None
        self._queued: list[bytes] | None = None
        self._cancel_pending = False
        self._last_eisn: int | None = None
        self._recovered_until = -1.0
        self._hold_until: float | None = None
        self._hold_next = 0.0
        self._hold_trunk = 0
        self._hold_isn = 0
        # Pipelined poll bookkeeping: the trunk sent in the last reply (ANTICIPATED when
        # it was one of the queued image's), the highest sent, and the same for the
        # queued image's trunks sent ahead.
        self._last_sent = -1
        self._highest_sent = -1
        self._queued_last = -1
        self._queued_highest = -1
        # The image an image burst sends, the trunks it has still to send, its ISN and
        # when the next transmission is due.
        self._burst_trunks: list[bytes] = []
        self._burst: list[int] = []
        self._burst_isn = 0
        self._burst_next = 0.0

    # --- inputs from the vehicle and the camera ------------------------------------

    def update_vehicle(
        self,
        now: float,
        *,
        position: Position,
        heading_deg: int,
        roll_deg: int = 0,
        pitch_deg: int = 0,
        armed: bool = False,
        mode: NavMode = NavMode.MANUAL,
    ) -> None:
        """The vehicle's latest state: goes into the status, and into the breadcrumbs.

        The status is rebuilt only when the state changed: a ROV at rest reports the same
        figures at every step, and a simulated swarm updates ten times a second per ROV.
        """
        s = self.status
        unchanged = (
            (s.x_m, s.y_m, s.z_m) == (position.north_m, position.east_m, position.down_m)
            and (s.heading_deg, s.roll_deg, s.pitch_deg) == (heading_deg, roll_deg, pitch_deg)
            and (s.armed, s.mode) == (armed, mode)
        )
        if not unchanged:
            self.status = replace(
                s,
                x_m=position.north_m,
                y_m=position.east_m,
                z_m=position.down_m,
                heading_deg=heading_deg,
                roll_deg=roll_deg,
                pitch_deg=pitch_deg,
                armed=armed,
                mode=mode,
            )
        target = self.recovery.update(now, position)
        if self.recovery.state is LinkState.LOST:
            self._events.append(Backtrack(target))

    def resume(self, eoid: int) -> None:
        """Continue an earlier process's order sequence: ``eoid`` is the OID it expected
        next. A restarted ROV that began again from 0 would execute a second time an
        order whose acceptance the operator had not seen yet, whenever that order's OID
        happened to be 0."""
        self.status = replace(self.status, eoid=eoid & 1)

    def order_finished(self) -> None:
        """The running order (a GoTo) is done: the status says ready again."""
        self._running = None
        self.status = replace(self.status, ready=True)

    def image_budget(self, requested: int) -> int:
        """Bytes to encode an image in, for a requested size: whole trunks, less the CRC.

        The operator asks for a size; the transfer moves whole trunks, so the image is
        made to fill its last one (the MERBOTS GUI asked for n packets: 40 n - 2 bytes),
        within the 64 trunks an image may take.
        """
        trunks = min(-(-(requested + CRC_SIZE) // self.params.trunk_len), MAX_TRUNKS)
        return max(trunks, 1) * self.params.trunk_len - CRC_SIZE

    @property
    def wants_image(self) -> bool:
        """A slot is free for :meth:`offer_image` (the one in flight or the one behind it)."""
        return not self._cancel_pending and (self._trunks is None or self._queued is None)

    def offer_image(self, image: bytes) -> bool:
        """Load an encoded image for transfer; False when both slots are full or cancelling."""
        if not self.wants_image:
            return False
        trunks = split_trunks(make_image_object(image), self.params.trunk_len)
        if self._trunks is None:
            self._trunks = trunks
        else:
            self._queued = trunks
        return True

    def cancel_image(self) -> None:
        """Drop the images in flight and queued (made with old settings) and tell the operator
        (CI) until it acknowledges (IC)."""
        if self._trunks is not None:
            self._cancel_pending = True
        self._trunks = self._queued = None

    def _next_image(self) -> None:
        """The image in flight is finished with: the queued one takes its place."""
        self._trunks, self._queued = self._queued, None
        self._last_sent, self._highest_sent = self._queued_last, self._queued_highest
        self._queued_last = self._queued_highest = -1
        self._events.append(ImageWanted())

    # --- the link ---------------------------------------------------------------------

    @property
    def holding(self) -> bool:
        """Streaming image trunks on its own (hold channel) while the operator is silent."""
        return self._hold_until is not None

    @property
    def bursting(self) -> bool:
        """An image burst has transmissions left to send."""
        return bool(self._burst)

    def next_timer(self) -> float:
        """When :meth:`handle_timer` wants to run: the next hold-channel PDU or burst
        transmission, or the heartbeat check."""
        if self._hold_until is not None:
            return min(self._hold_next, self._hold_until)
        if self._burst:
            return self._burst_next
        return self.recovery.next_timer()

    def handle_timer(self, now: float) -> list[bytes]:
        """Send the hold-channel stream or the burst when due, and watch the heartbeat.

        Returns the PDUs to send, together in one transmission.
        """
        if self._burst:
            return self._burst_transmission(now) if now >= self._burst_next else []
        if self._hold_until is not None:
            if now >= self._hold_until:
                self._end_hold()
            elif now >= self._hold_next:
                self._hold_next += self.params.hold_interval_s
                pdu = self._hold_pdu()
                return [] if pdu is None else [encode_rov_pdu(pdu)]
            return []
        if self.recovery.check(now):
            self._events.append(LinkLost(now))
        return []

    def receive(self, data: bytes, now: float) -> list[bytes]:
        """Handle one operator PDU; return the reply: the PDUs to send in one transmission.

        That is one PDU, or the first transmission of an image burst the PDU starts;
        nothing when ``data`` is not an operator PDU.
        """
        try:
            pdu = decode_operator_pdu(data)
        except DecodeError:
            self.undecodable += 1
            return []
        if self._burst:
            # The operator speaks again, so it no longer listens to the burst: stop it.
            self._end_burst()
        if self.recovery.heard_operator(now):
            self._events.append(LinkRestored(now))
            # Flag the replies of the next heartbeat period, so a lost reply cannot hide it.
            self._recovered_until = now + self.params.recovery.timeout_s
        self.status = replace(self.status, poll_echo=pdu.pp)
        self._images_from(pdu)
        self._orders_from(pdu, now)
        self.replies += 1
        if self._burst:
            return self._burst_transmission(now)
        reply = self._reply(pdu)
        if self.params.report_recovery and now <= self._recovered_until:
            reply = replace(reply, recovered=True)
        return [encode_rov_pdu(reply)]

    def pop_events(self) -> list[RovEvent]:
        """What happened since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    # --- internals --------------------------------------------------------------------

    def _images_from(self, pdu: OperatorPdu) -> None:
        if self._cancel_pending and pdu.ic:
            # The acknowledgement of a cancel also toggles EISN: that toggle is part
            # of the handshake, not news of a delivered image (the original dropped an
            # image loaded in between here).
            self._cancel_pending = False
            self._last_eisn = pdu.eisn
            self._events.append(ImageWanted())
            return
        if self._last_eisn is not None and pdu.eisn != self._last_eisn and not self._cancel_pending:
            # The operator finished (or gave up on) the image: on to the next one.
            self._next_image()
        self._last_eisn = pdu.eisn

    def _orders_from(self, pdu: OperatorPdu, now: float) -> None:
        order = pdu.order
        if isinstance(order, Move):
            self._events.append(Teleop(order))
            return
        if isinstance(order, Sticks):
            move = Move(order.x, order.y, order.z, order.r, mode=self.status.mode)
            self._events.append(Teleop(move))
            return
        if pdu.oid != self.status.eoid:
            if not isinstance(order, NoOrder) or pdu.clo:
                self.duplicates += 1
            return
        if pdu.clo:
            if self._running is not None:
                self._events.append(CancelRunning())
            self._running = None
            self.status = replace(self.status, ready=True, loc=True)
            return
        if isinstance(order, NoOrder):
            return
        if self._running is not None:
            self._events.append(CancelRunning())
        self.status = replace(self.status, eoid=1 - self.status.eoid, loc=False)
        if isinstance(order, ImageBurst):
            self._start_burst(order, pdu.eisn, now)
        else:
            self._execute(order, now)

    def _execute(self, order: Order, now: float) -> None:
        self._events.append(Execute(order))
        if isinstance(order, GoTo | HoldChannel):
            self._running = order
            self.status = replace(self.status, ready=False)
        if isinstance(order, HoldChannel):
            # The reply to this PDU (with the flipped EOID) goes first; the stream follows.
            self._hold_until = now + order.seconds
            self._hold_next = now + self.params.hold_interval_s
            self._hold_trunk = 0
            self.recovery.suspend(self._hold_until)
        elif isinstance(order, KeepOrientation):
            self.status = replace(self.status, hold_heading=True)
        elif isinstance(order, DisableKeepOrientation):
            self.status = replace(self.status, hold_heading=False)
        elif isinstance(order, ImageSettings):
            if self.settings is not None and order != self.settings:
                self.cancel_image()  # once per change, not once per frame
            self.settings = order

    def _hold_pdu(self) -> RovPdu | None:
        """The next trunk of the hold stream (own sequence bit, no retransmission)."""
        trunks = self._trunks
        if trunks is None:
            return None
        pdu = self._trunk_pdu(trunks, self._hold_trunk, self._hold_isn)
        self._hold_trunk += 1
        if self._hold_trunk == len(trunks):
            self._hold_trunk = 0
            self._hold_isn ^= 1
            self._next_image()
        return pdu

    def _end_hold(self) -> None:
        self._hold_until = None
        self._running = None
        self._hold_trunk = 0
        self.status = replace(self.status, ready=True)
        self._next_image()  # the operator starts afresh: drop the half-streamed image

    def _start_burst(self, order: ImageBurst, isn: int, now: float) -> None:
        """Queue every trunk of the image in transfer that ``order`` says is missing."""
        trunks = self._trunks
        if trunks is None:
            return  # nothing to send: the reply says ready, and the burst is over
        self._burst_trunks = trunks
        self._burst = [k for k in range(len(trunks)) if not order.have >> k & 1]
        self._burst_isn = isn
        if self._burst:
            self._running = order
            self.status = replace(self.status, ready=False)
            # No Move will come while the channel carries images: sticks to neutral.
            self._events.append(Teleop(Move(mode=self.status.mode)))

    def _burst_transmission(self, now: float) -> list[bytes]:
        """The next transmission of the burst: its first PDU with the status, the rest bare.

        The last one says ready again, which tells the operator the burst is over.
        """
        trunks = self._burst_trunks
        group = self._burst[: max(self.params.burst_group, 1)]
        del self._burst[: len(group)]
        self._highest_sent = max(self._highest_sent, *group)
        if not self._burst:
            self._end_burst()
        self._burst_next = now + self.params.burst_interval_s
        # The operator is silent on purpose until this transmission is on the air and
        # the next begins: the heartbeat timeout counts from the burst's real end.
        self.recovery.suspend(now + (2 if self._burst else 1) * self.params.burst_interval_s)
        pdus = [self._trunk_pdu(trunks, k, self._burst_isn) for k in group]
        return [
            encode_rov_pdu(p if i == 0 else replace(p, status=None)) for i, p in enumerate(pdus)
        ]

    def _end_burst(self) -> None:
        self._burst = []
        self._running = None
        self.status = replace(self.status, ready=True)
        # The next request names exactly what is missing: nothing is in flight.
        self._last_sent = -1

    def _reply(self, pdu: OperatorPdu) -> RovPdu:
        trunks = self._trunks
        if trunks is None or (self.params.status_first and self.replies == 1):
            return RovPdu(self.status, ci=self._cancel_pending)
        k = min(pdu.rit, len(trunks) - 1)
        if self.params.pipelined and k == self._last_sent:
            # The operator asks for what the last reply carried: it has not seen it yet.
            if self._highest_sent + 1 < len(trunks):
                k = self._highest_sent + 1
            elif self._queued is not None:
                return self._send_ahead(pdu, self._queued)
        self._last_sent = k
        self._highest_sent = max(self._highest_sent, k)
        return self._trunk_pdu(trunks, k, pdu.eisn)

    def _send_ahead(self, pdu: OperatorPdu, queued: list[bytes]) -> RovPdu:
        """Every trunk of the image was sent: start the queued one, with the next ISN.

        The operator takes it once it has closed the current image (EISN toggled);
        if that image's last trunk was lost, the next request names it and it is sent
        again (the last reply no longer counts as its).
        """
        q = min(self._queued_highest + 1, len(queued) - 1)
        self._queued_last = q
        self._queued_highest = max(self._queued_highest, q)
        self._last_sent = ANTICIPATED
        return self._trunk_pdu(queued, q, 1 - pdu.eisn)

    def _trunk_pdu(self, trunks: list[bytes], k: int, isn: int) -> RovPdu:
        return RovPdu(
            self.status,
            ft=k == 0,
            lt=k == len(trunks) - 1,
            isn=isn,
            itsn=k,
            trunk=trunks[k],
        )
