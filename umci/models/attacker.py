"""An attacker's modem on one link: it hears every frame and injects its own.

The threat of docs/security.md ("Over the water"): someone with a compatible modem in
range of a link, who knows the protocol (the frame layout and the trailer's shape are
public) but not the swarm's key. Both runtimes place it the same way: it joins the
link's :class:`~umci.models.channel.Channel` as one more modem
(:meth:`~umci.models.channel.Channel.join`), so its transmissions take airtime,
collide with the nodes' and wait for the medium where the modem does its own medium
access, exactly by the channel model; it listens with a second modem, so it hears
while it transmits even on a half-duplex link. The simulator (:mod:`umci.simnet.attack`)
follows each of its frames to every receiver's verdict; the channel service
(:mod:`umci.runtime.channel_service`) publishes what it injected.

Each transmission is one frame (so that a receiver's verdict on it is the verdict on
that frame), of one :class:`Kind`:

* ``random``: random addresses, a random payload and trailer, a good CRC;
* ``forged``: well-formed PDUs with the addresses of the link's traffic (a GoTo to a
  ROV it heard, or a ROV PDU it heard, to the operator), sealed with a key of its own
  (the swarm's trailer shape, the counter just after the pair's last one heard); on a
  swarm that does not authenticate, the bare PDUs, which need no key there;
* ``bitflip``: a heard frame with one bit of its address byte or payload flipped and
  the CRC computed again;
* ``onebit``: a heard frame with one payload bit flipped and the CRC left as it was, so
  that single-bit repair mends it back into the frame it heard (a replay then);
* ``onebit_forged``: the same of a forged frame: repair mends it into the forgery;
* ``replay``: every frame it heard, again at once;
* ``replay_late``: every frame it heard, again ``late_s`` later (an hour).

At each transmission it picks one of the kinds that have something to send (a heard
frame to copy, a replay due) by the weights of its mix; when none has, it waits. It
offers its modem a new transmission ``airtime / rate`` after the last one (``rate`` 1:
the link's full bit rate) and never more than one behind the one on the air, so its
FIFO never overflows; the modem's own latency between transmissions is what it cannot
avoid, as no modem of the link can.
"""

from __future__ import annotations

import enum
import random
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

from umci.config import Scenario
from umci.errors import ConfigError
from umci.models.channel import Channel
from umci.stack.clock import Clock
from umci.stack.frame import (
    BROADCAST_ADDRESS,
    MAX_PAYLOAD,
    OPERATOR_ADDRESS,
    Frame,
    Framing,
    encode_frame,
    frame_format,
    split_packet,
)
from umci.stack.frame_auth import AuthParams, mac_tag
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.orders import GoTo
from umci.stack.recovery import Position

#: The attacker's modem's name on the medium (no scenario node may have it).
ATTACKER = "attacker"
#: Frames heard that are kept to copy from (the freshest).
HEARD_POOL = 256
#: Heard frames waiting for their immediate replay (the oldest dropped beyond it).
REPLAY_QUEUE = 256
#: Heard frames waiting for their late replay (the oldest dropped beyond it).
LATE_QUEUE = 1 << 18
#: The longest random payload (a frame of the link's usual size).
RANDOM_PAYLOAD_MAX = 64


class Kind(str, enum.Enum):
    """What an injected frame is (see the module)."""

    RANDOM = "random"
    FORGED = "forged"
    BITFLIP = "bitflip"
    ONEBIT = "onebit"
    ONEBIT_FORGED = "onebit_forged"
    REPLAY = "replay"
    REPLAY_LATE = "replay_late"


#: Kinds that are copies of a heard frame as it was (repair mends ``onebit``'s): a
#: receiver that had lost the original may take one as its first copy.
COPIES = frozenset({Kind.REPLAY, Kind.REPLAY_LATE, Kind.ONEBIT})
#: The smallest frame: how long the attacker waits before it looks at its modem again.
MIN_FRAME = frame_format(Framing.UMCI).size(0)
#: Every kind, equally often.
DEFAULT_MIX: tuple[tuple[Kind, float], ...] = tuple((kind, 1.0) for kind in Kind)


@dataclass(frozen=True)
class AttackParams:
    """How hard and with what the attacker attacks, checked when made."""

    #: the share of the link's bit rate it offers its modem (0 < rate ≤ 1)
    rate: float = 1.0
    #: each kind's weight (a kind left out, or weighed 0, is never sent)
    mix: tuple[tuple[Kind, float], ...] = DEFAULT_MIX
    #: seconds after hearing a frame that it replays it again
    late_s: float = 3600.0

    def __post_init__(self) -> None:
        if not 0 < self.rate <= 1:
            raise ConfigError(f"the attack's rate {self.rate!r} is not in (0, 1]")
        if any(weight < 0 for _, weight in self.mix) or not any(w > 0 for _, w in self.mix):
            raise ConfigError("the attack's mix needs weights ≥ 0, one of them > 0")
        if not self.late_s > 0:
            raise ConfigError(f"the late replay's delay {self.late_s!r} is not positive")


def parse_mix(text: str) -> tuple[tuple[Kind, float], ...]:
    """``random=2,forged=1``: the kinds named, with their weights (the others 0)."""
    weights: dict[Kind, float] = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        try:
            kind = Kind(name.strip())
            weights[kind] = float(value) if value.strip() else 1.0
        except ValueError:
            kinds = ", ".join(k.value for k in Kind)
            raise ConfigError(
                f"--attack-mix {item!r}: not KIND[=WEIGHT], KIND one of {kinds}"
            ) from None
    return tuple((kind, weights.get(kind, 0.0)) for kind in Kind)


@dataclass(frozen=True)
class Trailer:
    """The shape of the swarm's frame trailer (public: only the key is secret)."""

    counter_bytes: int
    tag_bytes: int


Injected = Callable[[Kind, tuple[bytes, ...]], None]
"""``injected(kind, frames)``: one transmission handed to the modem (the tuple the
channel carries, so its receptions can be told apart by identity)."""


@dataclass
class Counts:
    """What the attacker did."""

    #: frames injected, by kind
    injected: Counter[Kind] = field(default_factory=Counter)
    transmissions: int = 0
    #: seconds its transmissions occupied the medium
    airtime_s: float = 0.0
    #: good frames it heard
    heard: int = 0
    #: heard frames whose immediate or late replay was dropped (it fell behind)
    replays_dropped: int = 0

    def figures(self) -> dict[str, object]:
        """As the reports print them."""
        return {
            "injected": sum(self.injected.values()),
            "injected_by_kind": {kind.value: self.injected[kind] for kind in Kind},
            "transmissions": self.transmissions,
            "airtime_s": round(self.airtime_s, 3),
            "heard": self.heard,
            "replays_dropped": self.replays_dropped,
        }


class Attacker:
    """One attacker's modem on one link's channel (see the module)."""

    def __init__(
        self,
        channel: Channel,
        params: AttackParams,
        *,
        clock: Clock,
        rng: random.Random,
        trailer: Trailer | None,
        injected: Injected | None = None,
        name: str = ATTACKER,
    ):
        """``trailer``: the swarm's trailer shape (None: it does not authenticate)."""
        self.channel = channel
        self.params = params
        self.clock = clock
        self.rng = rng
        self.trailer = trailer
        self.name = name
        self.injected = injected
        self.counts = Counts()
        self._payload_max = min(channel.model.mtu_bytes, MAX_PAYLOAD)
        #: its own key: what it seals forgeries with (the swarm's is not his)
        self._forger = (
            None
            if trailer is None
            else AuthParams(
                key=rng.randbytes(32),
                tag_bytes=trailer.tag_bytes,
                counter_bytes=trailer.counter_bytes,
            )
        )
        self._heard: deque[Frame] = deque(maxlen=HEARD_POOL)
        self._replays: deque[bytes] = deque()
        self._late: deque[tuple[float, bytes]] = deque()
        #: per (src, dst), the last counter's low bits heard
        self._counters: dict[tuple[int, int], int] = {}
        self._rovs: set[int] = set()
        weights = dict(params.mix)
        self._weights = {kind: weights.get(kind, 0.0) for kind in Kind}
        channel.join(name, full_duplex=True)

    def start(self) -> None:
        """Begin transmitting (at once)."""
        self.clock.after(0.0, self._step)

    # --- what it hears ---------------------------------------------------------------

    def heard(self, packet: bytes) -> None:
        """A transmission its modem heard: every good frame is kept, and replayed."""
        frames, _ = split_packet(packet, Framing.UMCI, repair=True)
        now = self.clock.now
        for frame in frames:
            if frame.src is None or frame.dst is None:
                continue
            self.counts.heard += 1
            raw = encode_frame(frame)
            self._heard.append(frame)
            self._replays.append(raw)
            self._late.append((now + self.params.late_s, raw))
            for queue, bound in ((self._replays, REPLAY_QUEUE), (self._late, LATE_QUEUE)):
                if len(queue) > bound:
                    queue.popleft()
                    self.counts.replays_dropped += 1
            for address in (frame.src, frame.dst):
                if address not in (OPERATOR_ADDRESS, BROADCAST_ADDRESS):
                    self._rovs.add(address)
            if self.trailer is not None and len(frame.payload) >= self._trailer_len:
                end = len(frame.payload) - self.trailer.tag_bytes
                low = frame.payload[end - self.trailer.counter_bytes : end]
                self._counters[(frame.src, frame.dst)] = int.from_bytes(low, "big")

    @property
    def _trailer_len(self) -> int:
        return 0 if self.trailer is None else self.trailer.counter_bytes + self.trailer.tag_bytes

    # --- what it sends ---------------------------------------------------------------

    def _step(self) -> None:
        """Offer the modem its next frame, unless one still waits behind the air."""
        kind = None if self.channel.queued_bytes(self.name) else self._pick()
        if kind is None:
            self.clock.after(self.channel.airtime(MIN_FRAME), self._step)
            return
        frames = (self._frame(kind),)
        air = self.channel.airtime(len(frames[0]))
        self.counts.injected[kind] += 1
        self.counts.transmissions += 1
        self.counts.airtime_s += air
        if self.injected is not None:  # before the channel may already judge it
            self.injected(kind, frames)
        self.channel.send(self.name, *frames)
        self.clock.after(air / self.params.rate, self._step)

    def _pick(self) -> Kind | None:
        """A kind with something to send, by the mix's weights (None: none has)."""
        ready = {
            Kind.REPLAY: bool(self._replays),
            Kind.REPLAY_LATE: bool(self._late) and self._late[0][0] <= self.clock.now,
            Kind.BITFLIP: bool(self._heard),
            Kind.ONEBIT: bool(self._heard),
        }
        kinds = [k for k, w in self._weights.items() if w > 0 and ready.get(k, True)]
        if not kinds:  # only copies asked for, and nothing to copy now
            return None
        return self.rng.choices(kinds, [self._weights[k] for k in kinds])[0]

    def _frame(self, kind: Kind) -> bytes:
        """The next frame of ``kind`` (``_pick`` chose one that has something to send)."""
        if kind is Kind.REPLAY:
            return self._replays.popleft()
        if kind is Kind.REPLAY_LATE:
            return self._late.popleft()[1]
        if kind is Kind.RANDOM:
            return self._random()
        if kind is Kind.FORGED:
            return encode_frame(self._forged())
        if kind is Kind.ONEBIT_FORGED:
            return one_bit_copy(encode_frame(self._forged()), self.rng)
        heard = self.rng.choice(self._heard)
        if kind is Kind.ONEBIT:
            return one_bit_copy(encode_frame(heard), self.rng)
        return encode_frame(self._bit_flipped(heard))

    def _random(self) -> bytes:
        rng = self.rng
        length = rng.randint(0, min(RANDOM_PAYLOAD_MAX, self._payload_max))
        return encode_frame(Frame(rng.randbytes(length), rng.randrange(16), rng.randrange(16)))

    def _bit_flipped(self, frame: Frame) -> Frame:
        """``frame`` with one bit of its addresses or payload flipped (CRC made anew)."""
        assert frame.src is not None
        assert frame.dst is not None
        bit = self.rng.randrange(8 * (1 + len(frame.payload)))
        if bit < 8:
            address = ((frame.src << 4) | frame.dst) ^ (0x80 >> bit)
            return Frame(frame.payload, address >> 4, address & 0xF)
        payload = bytearray(frame.payload)
        bit -= 8
        payload[bit // 8] ^= 0x80 >> (bit % 8)
        return Frame(bytes(payload), frame.src, frame.dst)

    def _forged(self) -> Frame:
        """A well-formed PDU with the link's addresses, sealed with the attacker's key."""
        rng = self.rng
        rovs = sorted(self._rovs) or list(range(1, BROADCAST_ADDRESS))
        rov = rng.choice(rovs)
        uplink = [f for f in self._heard if f.dst == OPERATOR_ADDRESS]
        if uplink and rng.random() < 0.5:  # a ROV's PDU it heard, as if from the ROV again
            heard = rng.choice(uplink)
            cut = len(heard.payload) - self._trailer_len
            src, dst, pdu = heard.src, OPERATOR_ADDRESS, heard.payload[: max(cut, 0)]
        else:
            order = GoTo(
                x_m=round(rng.uniform(-300, 300), 2),
                y_m=round(rng.uniform(-300, 300), 2),
                z_m=round(rng.uniform(0, 100), 2),
                heading_deg=rng.randrange(360),
            )
            pdu = encode_operator_pdu(
                OperatorPdu(order=order, oid=rng.randrange(2), pp=bool(rng.randrange(2)))
            )
            src, dst = OPERATOR_ADDRESS, rov
        assert src is not None
        if self._forger is None or len(pdu) + self._forger.trailer_bytes > self._payload_max:
            return Frame(pdu, src, dst)
        params = self._forger
        modulus = params.counter_modulus
        low = (self._counters.get((src, dst), rng.randrange(modulus)) + 1) % modulus
        trailer = low.to_bytes(params.counter_bytes, "big")
        return Frame(pdu + trailer + mac_tag(params, src, dst, pdu, low), src, dst)


def one_bit_copy(raw: bytes, rng: random.Random) -> bytes:
    """An encoded frame with one payload bit flipped and its CRC left: single-bit repair
    mends it back (a frame without a payload gets its address byte's bit flipped)."""
    fmt = frame_format(Framing.UMCI)
    first, end = fmt.header_size, len(raw) - (fmt.overhead - fmt.header_size)
    if end <= first:
        first, end = fmt.crc_from, fmt.crc_from + 1  # the address byte
    bit = rng.randrange(8 * first, 8 * end)
    data = bytearray(raw)
    data[bit // 8] ^= 0x80 >> (bit % 8)
    return bytes(data)


def swarm_trailer(scenario: Scenario) -> Trailer | None:
    """The trailer shape of the scenario's frames (None: they are not authenticated)."""
    security = scenario.security
    return None if security is None else Trailer(security.counter_bytes, security.tag_bytes)


def placement(scenario: Scenario, link: str) -> Position:
    """Where the attacker sits on ``link``: amid its nodes (where the scenario puts them)."""
    nodes = [scenario.node(name).pose.position() for name in scenario.link(link).nodes]
    return Position(
        sum(p.north_m for p in nodes) / len(nodes),
        sum(p.east_m for p in nodes) / len(nodes),
        sum(p.down_m for p in nodes) / len(nodes),
    )
