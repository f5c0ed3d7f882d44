"""The ROV's side of UMCI-RCP: one reply per operator PDU, orders, images, link loss.

Sans-IO, in aioquic's shape: :meth:`RovSession.receive` takes an operator PDU's bytes
and the time and returns the reply to send (exactly one PDU per valid PDU: the
poll/response of the point-to-point TDMA; several, to go in one transmission, when
it starts an :class:`~umci.stack.orders.ImageBurst`); :meth:`RovSession.handle_timer`
runs when :meth:`RovSession.next_timer` is due and returns what the ROV sends on its
own. What the vehicle, the camera and the logs must do comes out of
:meth:`RovSession.pop_events`. The vehicle layer feeds the pose in with
:meth:`RovSession.update_vehicle` and says when a GoTo is reached with
:meth:`RovSession.order_finished`; the camera pipeline hands encoded images to
:meth:`RovSession.offer_image` whenever :class:`ImageWanted` asked for one.

The session is small machines, each with an explicit mode:

- order execution (:mod:`umci.stack.order_execution`): the original's 1-bit
  handshake (an order runs when its OID equals the EOID, which then flips; CLO
  cancels and sets LOC), and whether a long order runs;
- image transmission (:mod:`umci.stack.image_transmission`): the image in flight
  and the one queued behind it, the trunk each reply carries, the cancel (CI until
  the operator's IC) when the settings change;
- the ROV's own transmissions (:mod:`umci.stack.rov_channel`): the hold-channel
  stream and the image burst (bulk mode), during which the operator is silent;
- link-loss recovery (:mod:`umci.stack.recovery`): breadcrumbs, and the way back
  when no operator PDU arrives for the heartbeat timeout.

Their transitions, (machine, state, event) -> next state, which the code reads from
each module's ``TRANSITIONS``::

    | machine   | state      | event          | next state |
    |-----------|------------|----------------|------------|
    | execution | idle       | long order     | running    |
    | execution | idle       | short order    | idle       |
    | execution | idle       | clo            | idle       |
    | execution | idle       | finished       | idle       |
    | execution | running    | long order     | running    |
    | execution | running    | short order    | running    |
    | execution | running    | clo            | idle       |
    | execution | running    | finished       | idle       |
    | sending   | sending    | cancel         | cancelling |
    | sending   | cancelling | cancel         | cancelling |
    | sending   | cancelling | ic             | sending    |
    | channel   | replying   | hold order     | holding    |
    | channel   | holding    | hold over      | replying   |
    | channel   | replying   | burst order    | bursting   |
    | channel   | bursting   | last sent      | replying   |
    | channel   | bursting   | operator heard | replying   |
    | link      | up         | timeout        | lost       |
    | link      | lost       | operator heard | up         |

A long order is a GoTo, a hold channel or a burst with trunks to send; it runs
(the status says not ready) until it is ``finished``: the vehicle reached the GoTo,
the hold's time is up, the burst's last transmission went or an operator PDU
stopped it. Any new order, and a CLO, first stops the running one
(:class:`CancelRunning`). New image settings cancel the images in flight
(``cancel``). While the ROV holds the channel or bursts, the heartbeat timeout is
suspended: the operator is silent on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from umci.errors import DecodeError
from umci.stack.crc import CRC_SIZE
from umci.stack.image import MAX_TRUNKS
from umci.stack.image_transmission import ImageTransmission, ImageWanted, trunk_pdu
from umci.stack.operator_pdu import decode_operator_pdu
from umci.stack.order_execution import (
    CancelRunning,
    Execute,
    OrderExecution,
    OrderInput,
    Teleop,
)
from umci.stack.orders import (
    DisableKeepOrientation,
    GoTo,
    HoldChannel,
    ImageBurst,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
    Order,
)
from umci.stack.recovery import LinkState, Position, Recovery, RecoveryParams
from umci.stack.rov_channel import Channel, RovChannel
from umci.stack.rov_pdu import RovPdu, encode_rov_pdu
from umci.stack.status import RovStatus

__all__ = [
    "Backtrack",
    "CancelRunning",
    "Execute",
    "ImageWanted",
    "LinkLost",
    "LinkRestored",
    "RovEvent",
    "RovParams",
    "RovSession",
    "Teleop",
]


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
        #: Operator PDUs that did not decode (dropped, unanswered).
        self.undecodable = 0
        self._events: list[RovEvent] = [ImageWanted()]
        self.execution = OrderExecution(self._events.append)
        self.images = ImageTransmission(
            params.trunk_len, pipelined=params.pipelined, emit=self._events.append
        )
        self.channel = RovChannel(
            hold_interval_s=params.hold_interval_s,
            burst_group=params.burst_group,
            burst_interval_s=params.burst_interval_s,
        )
        # Replies until then say ``recovered`` (a lost one cannot hide the recovery).
        self._recovered_until: float | None = None

    @property
    def duplicates(self) -> int:
        """Sequenced operator PDUs ignored as repeats."""
        return self.execution.duplicates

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
        self._finished()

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
        return self.images.wants_image

    def offer_image(self, image: bytes) -> bool:
        """Load an encoded image for transfer; False when both slots are full or cancelling."""
        return self.images.offer(image)

    def cancel_image(self) -> None:
        """Drop the images in flight and queued (made with old settings) and tell the operator
        (CI) until it acknowledges (IC)."""
        self.images.cancel()

    # --- the link ---------------------------------------------------------------------

    @property
    def holding(self) -> bool:
        """Streaming image trunks on its own (hold channel) while the operator is silent."""
        return self.channel.mode is Channel.HOLDING

    @property
    def bursting(self) -> bool:
        """An image burst has transmissions left to send."""
        return self.channel.mode is Channel.BURSTING

    def next_timer(self) -> float:
        """When :meth:`handle_timer` wants to run: the next hold-channel PDU or burst
        transmission, or the heartbeat check."""
        due = self.channel.next_timer()
        return self.recovery.next_timer() if due is None else due

    def handle_timer(self, now: float) -> list[bytes]:
        """Send the hold-channel stream or the burst when due, and watch the heartbeat.

        Returns the PDUs to send, together in one transmission.
        """
        channel = self.channel
        if channel.mode is Channel.BURSTING:
            return self._burst_transmission(now) if now >= channel.burst_next else []
        if channel.mode is Channel.HOLDING:
            if now >= channel.hold_until:
                channel.end_hold()
                self._finished()
                self.images.next_image()  # the operator starts afresh: drop the half-streamed image
            elif now >= channel.hold_next:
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
        if self.bursting:
            # The operator speaks again, so it no longer listens to the burst: stop it.
            self.channel.stop_burst()
            self._burst_over()
        if self.recovery.heard_operator(now):
            self._events.append(LinkRestored(now))
            # Flag the replies of the next heartbeat period, so a lost reply cannot hide it.
            self._recovered_until = now + self.params.recovery.timeout_s
        self.status = replace(self.status, poll_echo=pdu.pp)
        self.images.heard(pdu)
        self.status, order = self.execution.receive(pdu, self.status)
        if order is not None:
            self._start(order, pdu.eisn, now)
        self.replies += 1
        if self.bursting:
            return self._burst_transmission(now)
        first = self.params.status_first and self.replies == 1
        reply = self.images.reply(pdu, self.status, trunk=not first)
        recovered = self._recovered_until is not None and now <= self._recovered_until
        if self.params.report_recovery and recovered:
            reply = replace(reply, recovered=True)
        return [encode_rov_pdu(reply)]

    def pop_events(self) -> list[RovEvent]:
        """What happened since the last call, oldest first."""
        events = list(self._events)
        self._events.clear()  # the machines append to this very list
        return events

    # --- orders -----------------------------------------------------------------------

    def _start(self, order: Order, isn: int, now: float) -> None:
        """Start a new order (the handshake took it)."""
        if isinstance(order, ImageBurst):
            trunks = self.images.trunks
            if trunks is not None and self.channel.start_burst(order, trunks, isn):
                self._run()
                # No Move will come while the channel carries images: sticks to neutral.
                self._events.append(Teleop(Move(mode=self.status.mode)))
            else:
                # Nothing to send: the reply says ready, and the burst is over.
                self.execution.take(OrderInput.SHORT_ORDER)
            return
        self._events.append(Execute(order))
        if isinstance(order, GoTo | HoldChannel):
            self._run()
        else:
            self.execution.take(OrderInput.SHORT_ORDER)
        if isinstance(order, HoldChannel):
            # The reply to this PDU (with the flipped EOID) goes first; the stream follows.
            self.channel.start_hold(now, order.seconds)
            self.recovery.suspend(self.channel.hold_until)
        elif isinstance(order, KeepOrientation):
            self.status = replace(self.status, hold_heading=True)
        elif isinstance(order, DisableKeepOrientation):
            self.status = replace(self.status, hold_heading=False)
        elif isinstance(order, ImageSettings):
            if self.settings is not None and order != self.settings:
                self.cancel_image()  # once per change, not once per frame
            self.settings = order

    def _run(self) -> None:
        """A long order starts: the status says not ready until it is finished."""
        self.execution.take(OrderInput.LONG_ORDER)
        self.status = replace(self.status, ready=False)

    def _finished(self) -> None:
        """The long order finished (or none ran): ready again."""
        self.execution.take(OrderInput.FINISHED)
        self.status = replace(self.status, ready=True)

    # --- the ROV's own transmissions --------------------------------------------------

    def _hold_pdu(self) -> RovPdu | None:
        """The next trunk of the hold stream (own sequence bit, no retransmission)."""
        trunks = self.images.trunks
        if trunks is None:
            self.channel.skip_hold_pdu()
            return None
        k, isn, last = self.channel.hold_trunk(len(trunks))
        pdu = trunk_pdu(self.status, trunks, k, isn)
        if last:
            self.images.next_image()
        return pdu

    def _burst_transmission(self, now: float) -> list[bytes]:
        """The next transmission of the burst: its first PDU with the status, the rest bare.

        The last one says ready again, which tells the operator the burst is over.
        """
        channel = self.channel
        trunks, isn = channel.burst_trunks, channel.burst_isn
        group, last = channel.next_group(now)
        self.images.sent_in_burst(group)
        if last:
            self._burst_over()
        # The operator is silent on purpose until this transmission is on the air and
        # the next begins: the heartbeat timeout counts from the burst's real end.
        self.recovery.suspend(now + (1 if last else 2) * self.params.burst_interval_s)
        pdus = [trunk_pdu(self.status, trunks, k, isn) for k in group]
        return [
            encode_rov_pdu(p if i == 0 else replace(p, status=None)) for i, p in enumerate(pdus)
        ]

    def _burst_over(self) -> None:
        self._finished()
        # The next request names exactly what is missing: nothing is in flight.
        self.images.forget_last()
