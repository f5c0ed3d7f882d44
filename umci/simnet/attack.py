"""What an attacker's frames did to each receiver, in virtual time: the report's ``attack``.

``umci sim --attack LINK`` puts an :class:`~umci.models.attacker.Attacker` on the link's
channel; an :class:`AttackLedger` follows each of its frames to every receiver of the
link (every node on it), through the channel and through the receiver's medium:

* ``lost``: its reception never ended in a delivery (``collision``, ``range``), as the
  channel counted it (:attr:`~umci.models.channel.Channel.watch`);
* ``rejected.crc``: delivered, but not a frame after the CRC and single-bit repair;
* ``ignored``: a good frame the receiver never checks (another node's: a slave
  overhears its master's frames to the other slaves);
* ``accepted`` or ``rejected.<cause>``: the receiver's frame authentication's verdict
  (:class:`~umci.stack.frame_auth.Verdict`), read from its counts around the one
  ``receive`` of the attacker's transmission, whose frames are all of one kind; on a
  swarm that does not authenticate, every good frame the receiver checks would be
  taken, and ``accepted`` counts those: what the swarm took from the attacker, which is
  what ``--secure`` is for;
* ``late_originals``: a copy of a genuine frame (a replay, or a one-bit copy that repair
  mends back) that the receiver accepted as its *first* copy of that frame, because it
  had lost the original (often to the attacker's own transmission): a genuine frame
  delivered late, once, as the protocol allows. For these kinds ``accepted`` counts
  copies the receiver had accepted before, which is what a replay attack needs, and
  copies of the receiver's own frames (``reflected``, a part of ``accepted``: a node
  never has to hear itself);
* ``in_flight``: on the air when the run ended.

So for each receiver and each kind: ``injected = accepted + late_originals +
sum(rejected) + ignored + sum(lost) + in_flight`` (:func:`balance` checks it). To tell
a first copy from a second, the ledger also watches the legitimate frames each
receiver accepts (a packet with any accepted frame counts all its checked frames as
accepted: the conservative side, for the claim that no replay is taken).

``legitimate`` is what the legitimate traffic of the attacked link did in the same
run: its frames sent and received and its losses by cause, as the channel counted
them (collisions with the attacker's transmissions among them). What the operator
got (statuses, images, orders) is in the report's other sections; bench/attack.py
sets them beside the same seed's run without the attacker.
"""

from __future__ import annotations

from collections import Counter, defaultdict, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from umci.assembly.medium import Medium
from umci.models.attacker import COPIES, Attacker, Kind
from umci.models.channel import Channel, LossCause
from umci.stack.frame import BROADCAST_ADDRESS, Frame, Framing, encode_frame, split_packet
from umci.stack.frame_auth import Verdict
from umci.stack.plan import Plan

#: The refusals of the report, every one named: the CRC's, then frame authentication's.
REJECTIONS = ("crc", *(v.value for v in Verdict if v is not Verdict.ACCEPTED))
#: Losses on the air the ledger follows (an attacker never overflows its FIFO).
LOSSES = (LossCause.COLLISION.value, LossCause.RANGE.value)


@dataclass
class Tally:
    """What one receiver did with one kind of the attacker's frames."""

    injected: int = 0
    accepted: int = 0
    #: of ``accepted``: the receiver's own frames, reflected back to it
    reflected: int = 0
    late_originals: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    ignored: int = 0
    lost: Counter[str] = field(default_factory=Counter)
    in_flight: int = 0

    def add(self, other: Tally) -> None:
        self.injected += other.injected
        self.accepted += other.accepted
        self.reflected += other.reflected
        self.late_originals += other.late_originals
        self.rejected.update(other.rejected)
        self.ignored += other.ignored
        self.lost.update(other.lost)
        self.in_flight += other.in_flight

    def figures(self) -> dict[str, Any]:
        return {
            "injected": self.injected,
            "accepted": self.accepted,
            "reflected": self.reflected,
            "late_originals": self.late_originals,
            "rejected": {cause: self.rejected[cause] for cause in REJECTIONS},
            "ignored": self.ignored,
            "lost": {cause: self.lost[cause] for cause in LOSSES},
            "in_flight": self.in_flight,
        }


def balance(figures: Mapping[str, Any]) -> int:
    """``injected`` less everything it became (0 when the accounts add up)."""
    became = (
        figures["accepted"]
        + figures["late_originals"]
        + sum(figures["rejected"].values())
        + figures["ignored"]
        + sum(figures["lost"].values())
        + figures["in_flight"]
    )
    return int(figures["injected"]) - int(became)


@dataclass
class _Transmission:
    kind: Kind
    #: the receivers whose reception has not ended yet
    pending: set[str]


class AttackLedger:
    """Follows one link's attacker's frames to every receiver (see the module)."""

    def __init__(
        self,
        link: str,
        channel: Channel,
        attacker: Attacker,
        media: Mapping[str, Medium],
        plan: Plan,
    ):
        self.link = link
        self.channel = channel
        self.attacker = attacker
        self.media = media
        self.plan = plan
        self.repair = plan.profile.repair_single_bit
        self.receivers = [n for n in channel.nodes if n != attacker.name]
        self.tallies: dict[str, dict[Kind, Tally]] = {
            r: {kind: Tally() for kind in Kind} for r in self.receivers
        }
        #: transmissions on the air, by their frames (equal ones in the order sent)
        self._air: dict[tuple[bytes, ...], deque[_Transmission]] = defaultdict(deque)
        #: the kind and frames of the transmission being delivered (the channel's watch
        #: says it just before it delivers)
        self._delivering: tuple[Kind, int] | None = None
        #: per receiver, the frames it accepted (as on the air)
        self._accepted: dict[str, set[bytes]] = {r: set() for r in self.receivers}
        attacker.injected = self._injected
        channel.watch = self._watch

    # --- the channel's and the attacker's hooks ---------------------------------------

    def _injected(self, kind: Kind, frames: tuple[bytes, ...]) -> None:
        self._air[frames].append(_Transmission(kind, set(self.receivers)))
        for receiver in self.receivers:
            self.tallies[receiver][kind].injected += len(frames)

    def _watch(
        self, receiver: str, sender: str, frames: tuple[bytes, ...], cause: LossCause | None
    ) -> None:
        if sender != self.attacker.name:
            return
        queue = self._air[frames]
        sent = next(t for t in queue if receiver in t.pending)
        sent.pending.discard(receiver)
        if not sent.pending:
            queue.remove(sent)
            if not queue:
                del self._air[frames]
        if cause is None:
            self._delivering = (sent.kind, len(frames))
        else:
            self.tallies[receiver][sent.kind].lost[cause.value] += len(frames)

    def deliver(self, receiver: str, sender: str, packet: bytes) -> None:
        """What the link's channel delivers: to the attacker's ears, or to the node's
        medium, its verdicts on the attacker's frames counted."""
        if receiver == self.attacker.name:
            self.attacker.heard(packet)
            return
        medium = self.media[receiver]
        auth = medium.auth
        before = Counter(auth.counts) if auth is not None else None
        # The channel's word on who sent a packet is for the paper's framings, which carry
        # no address; no node knows the attacker's modem, and in real time no medium is
        # told a sender at all: its frames come as anyone's.
        medium.receive(self.link, packet, None if sender == self.attacker.name else sender)
        found, _ = split_packet(packet, Framing.UMCI, repair=self.repair)
        checked = [f for f in found if self._checks(receiver, f)]
        if auth is None or before is None:
            verdicts: Counter[Verdict] = Counter({Verdict.ACCEPTED: len(checked)})
        else:
            verdicts = Counter(auth.counts)
            verdicts.subtract(before)
        accepted = verdicts[Verdict.ACCEPTED]
        if sender != self.attacker.name:
            if accepted:
                self._accepted[receiver].update(encode_frame(f) for f in checked)
            return
        delivering, self._delivering = self._delivering, None
        assert delivering is not None  # the channel's watch said what it delivers
        kind, sent = delivering
        tally = self.tallies[receiver][kind]
        tally.rejected["crc"] += sent - len(found)
        opened = sum(verdicts.values())
        tally.ignored += len(found) - opened
        for verdict, count in verdicts.items():
            if verdict is not Verdict.ACCEPTED and count:
                tally.rejected[verdict.value] += count
        if kind in COPIES and accepted:
            raw = encode_frame(checked[0])
            if checked[0].src == self.plan.topology.node(receiver).address:
                tally.accepted += accepted  # its own frame: it can never have lost it
                tally.reflected += accepted
            elif raw in self._accepted[receiver]:
                tally.accepted += accepted
            else:
                tally.late_originals += accepted
                self._accepted[receiver].add(raw)
        else:
            tally.accepted += accepted

    def _checks(self, receiver: str, frame: Frame) -> bool:
        """Whether ``receiver`` checks (and, unauthenticated, takes) ``frame`` from the
        link, as its medium decides (umci/stack/node.py, umci/stack/cycle.py)."""
        medium = self.media[receiver]
        address = self.plan.topology.node(receiver).address
        stack = medium.stack
        if stack is None:  # one link: what is addressed to it
            return frame.dst in (None, address, BROADCAST_ADDRESS)
        if self.link in stack.links:  # a link it masters: every reply
            return True
        if self.link != stack.up:
            return False
        return frame.dst in (BROADCAST_ADDRESS, address) or frame.dst in stack.routing.downstream

    # --- the report --------------------------------------------------------------------

    def section(self, duration: float) -> dict[str, Any]:
        """The report's ``attack.<link>`` (see the module)."""
        in_flight = self._in_flight()
        receivers: dict[str, Any] = {}
        kinds = {kind: Tally() for kind in Kind}
        total = Tally()
        for receiver, by_kind in self.tallies.items():
            mine = Tally()
            for kind, tally in by_kind.items():
                tally.in_flight = in_flight[receiver][kind]
                kinds[kind].add(tally)
                mine.add(tally)
            total.add(mine)
            receivers[receiver] = {
                **mine.figures(),
                "by_kind": {kind.value: t.figures() for kind, t in by_kind.items()},
            }
        counts = self.attacker.counts
        return {
            "receivers_count": len(self.receivers),
            **{k: v for k, v in total.figures().items() if k != "injected"},
            **counts.figures(),
            "airtime_share": round(counts.airtime_s / duration, 4) if duration > 0 else 0.0,
            "rate": self.attacker.params.rate,
            "late_replay_s": self.attacker.params.late_s,
            "by_kind": {kind.value: t.figures() for kind, t in kinds.items()},
            "receivers": receivers,
            "legitimate": self._legitimate(),
        }

    def _in_flight(self) -> dict[str, Counter[Kind]]:
        flying: dict[str, Counter[Kind]] = {r: Counter() for r in self.receivers}
        for frames, queue in self._air.items():
            for sent in queue:
                for receiver in sent.pending:
                    flying[receiver][sent.kind] += len(frames)
        return flying

    def _legitimate(self) -> dict[str, Any]:
        """The link's legitimate directions together, as the channel counted them."""
        name = self.attacker.name
        directions = [s for key, s in self.channel.stats.items() if name not in key.split("->")]
        lost: Counter[str] = Counter()
        for direction in directions:
            lost.update(direction.lost)
        return {
            "frames_sent": sum(d.frames_sent for d in directions),
            "frames_received": sum(d.frames_received for d in directions),
            "lost": dict(lost),
        }
