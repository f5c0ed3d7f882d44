"""One link, every ROV on it (the MERBOTS experiment): the operator's fixed cycle.

On a single link there is nothing to route and nobody to relay for, so the
operator does not poll and wait as the multi-hop TDMA does (:mod:`umci.stack.mac`):
every cycle (:meth:`~umci.stack.profile.Profile.cycle_s`, sized from the modem so
the reply fits) it sends the next ROV in turn its next PDU, and each ROV answers
when its session says (pipelined in the default profile). Both ends take their
session parameters from the profile and the modem model here, so the virtual-time
world (:mod:`umci.simnet.world`) and the real-time agents run the same cycle.

The cycle is the link's heartbeat, so nothing may stop it: whatever a cycle's work
raises (a session, the modem's ``transmit``, the agent's ``events``) is reported to
the clock (:meth:`umci.stack.clock.Clock.fault`) and the next cycle is scheduled in a
``finally``; a packet whose handling raises costs that packet's frames, never the
next ones.

When the swarm authenticates its frames, each end seals what it sends and opens
what it hears with its :class:`~umci.stack.frame_auth.FrameAuth`; a frame refused
(a bad tag, a replayed counter) is counted and never reaches a session.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from umci.stack.clock import Clock
from umci.stack.frame import BROADCAST_ADDRESS, OPERATOR_ADDRESS, Frame, Framing, encode_frame
from umci.stack.frame import split_packet as split
from umci.stack.frame_auth import FrameAuth
from umci.stack.operator_session import OperatorEvent, OperatorParams, OperatorSession
from umci.stack.profile import Profile
from umci.stack.rov_session import RovParams
from umci.stack.topology import LinkModel, Topology, airtime_s

Events = Callable[[str, list[OperatorEvent]], None]
"""``events(rov, events)``: what the operator's session with ``rov`` reported."""
Transmit = Callable[[bytes], None]
"""``transmit(packet)``: one transmission on the link (one or more frames)."""


def is_one_link(topology: Topology) -> bool:
    """Whether every ROV is on the operator's one link (the MERBOTS experiment)."""
    links = topology.links_of(topology.operator.name)
    return len(links) == 1 and all(topology.hops(r.name) == 1 for r in topology.rovs)


@dataclass(frozen=True)
class OneLink:
    """A profile on a modem: the frames, the cycle and both ends' session parameters."""

    profile: Profile
    model: LinkModel

    @property
    def trunk_len(self) -> int:
        return self.profile.trunk(self.model)

    @property
    def cycle_s(self) -> float:
        return self.profile.cycle_s(self.model)

    def airtime(self, size: int) -> float:
        """Seconds ``size`` bytes (and the modem's terminator) take on the air."""
        return airtime_s(self.model, size)

    def operator_params(self) -> OperatorParams:
        burst_reply_s, burst_gap_s = self.profile.burst_wait_s(self.model, self.trunk_len)
        return OperatorParams(
            trunk_len=self.trunk_len,
            burst_reply_s=burst_reply_s,
            burst_gap_s=burst_gap_s,
            burst_group=self.profile.burst_group(self.model, self.trunk_len),
            compact_sticks=self.profile.compact_sticks,
        )

    def rov_params(self) -> RovParams:
        return RovParams(
            trunk_len=self.trunk_len,
            report_recovery=self.profile.report_recovery,
            hold_interval_s=self.airtime(self.profile.rov_frame_max(self.trunk_len))
            + self.model.intrinsic_delay_ms / 1000,
            pipelined=self.profile.pipelined,
            burst_group=self.profile.burst_group(self.model, self.trunk_len),
            burst_interval_s=self.profile.burst_interval_s(self.model, self.trunk_len),
        )

    def frame(self, pdu: bytes, src: int, dst: int, auth: FrameAuth | None = None) -> bytes:
        """A PDU framed for the link (the paper's framings carry no addresses), sealed
        by ``auth`` when the swarm authenticates its frames."""
        if self.profile.framing is Framing.UMCI:
            frame = Frame(pdu, src, dst)
            return encode_frame(frame if auth is None else auth.seal(frame), Framing.UMCI)
        return encode_frame(Frame(pdu), self.profile.framing)

    def packet(
        self, pdus: list[bytes], src: int, dst: int, auth: FrameAuth | None = None
    ) -> list[bytes]:
        """The frames of one transmission from ``src`` to ``dst``."""
        return [self.frame(pdu, src, dst, auth) for pdu in pdus]

    def split(
        self,
        packet: bytes,
        address: int,
        auth: FrameAuth | None = None,
        now: float = 0.0,
    ) -> tuple[list[Frame], int]:
        """The good frames of a received packet addressed to ``address``, and how many
        of them single-bit repair saved. With ``auth``, the frames whose tag and counter
        it accepts, their trailers removed (repair comes first: it mends what the CRC
        covers, and a forged frame it mends still fails its tag), each verdict counted
        in ``auth.counts``."""
        frames, repaired = split(
            packet, self.profile.framing, repair=self.profile.repair_single_bit
        )
        mine = [f for f in frames if f.dst in (None, address, BROADCAST_ADDRESS)]
        if auth is None:
            return mine, repaired
        opened = (auth.open(frame, now)[0] for frame in mine)
        return [frame for frame in opened if frame is not None], repaired


class OperatorCycle:
    """The operator's side: one session per ROV, polled in turn every cycle."""

    def __init__(
        self,
        link: OneLink,
        clock: Clock,
        sessions: dict[str, OperatorSession],
        addresses: dict[str, int],
        transmit: Transmit,
        events: Events,
        auth: FrameAuth | None = None,
    ):
        """``auth``: the operator's frame authentication (None: frames are not
        authenticated)."""
        self.link = link
        self.clock = clock
        self.sessions = sessions
        self.addresses = addresses
        self.transmit = transmit
        self.events = events
        self.auth = auth
        self.repaired = 0
        self._order = list(sessions)
        self._by_address = {address: name for name, address in addresses.items()}
        self._turn = 0

    def start(self) -> None:
        """The first poll one cycle from now, as every next one."""
        self.clock.after(self.link.cycle_s, self._cycle)

    def _cycle(self) -> None:
        try:
            self._poll_next()
        except Exception as exc:
            self.clock.fault("operator cycle", exc)
        finally:
            self.clock.after(self.link.cycle_s, self._cycle)

    def _poll_next(self) -> None:
        """The next ROV in turn gets its session's next PDU (its timers handled first:
        the cycle is the session's only chance to speak, so it needs no other wake-up)."""
        name = self._order[self._turn % len(self._order)]
        self._turn += 1
        session = self.sessions[name]
        session.handle_timer(self.clock.now)
        pdu = session.next_pdu(self.clock.now)
        if pdu is not None:
            self.transmit(self.link.frame(pdu, OPERATOR_ADDRESS, self.addresses[name], self.auth))
        self.events(name, session.pop_events())

    def receive(self, packet: bytes, sender: str | None = None) -> None:
        """A packet the operator's modem heard. Its frames name their sender; the paper
        framings do not, and then the one ROV (or ``sender``, when the channel knows) is."""
        frames, repaired = self.link.split(packet, OPERATOR_ADDRESS, self.auth, self.clock.now)
        self.repaired += repaired
        for frame in frames:
            name = self._by_address.get(frame.src) if frame.src is not None else None
            known = sender if sender in self.sessions else None  # not a stranger's modem
            name = name or known or (self._order[0] if len(self._order) == 1 else None)
            if name is None:
                continue
            try:
                self.sessions[name].receive(frame.payload, self.clock.now)
                self.events(name, self.sessions[name].pop_events())
            except Exception as exc:
                self.clock.fault("operator receive", exc)
