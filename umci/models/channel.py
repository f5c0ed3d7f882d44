"""The simulated medium of one link: airtime, delays, range, bit errors, collisions.

The model is the original simulator's custom device and channel (reference §5.2),
without its known defects:

* a frame handed to an idle modem waits the modem's intrinsic delay plus a jitter,
  then occupies the medium for its airtime (bytes x 8 / bit rate); a frame handed to
  a busy modem waits in its TX FIFO (bounded in bytes: what does not fit is lost,
  ``overflow``) and pays the intrinsic delay too when its turn comes (the original
  skipped it for queued frames);
* each receiver hears it after the propagation delay (per metre) if it lies within
  the sender's range window (else ``range``);
* two receptions overlapping at a receiver are both lost (``collision``), and so is
  a reception while the receiver itself transmits on a half-duplex modem;
* bit errors are drawn at the bit error rate, constant or a function of the
  distance, either independently of each other (i.i.d., the default and the
  original's model) or in bursts, from a Gilbert-Elliott channel per receiver
  (:class:`BurstChain`) whose long-run rate is that bit error rate; a frame hit by
  any is delivered with those bits flipped, so the receiver's CRC rejects it as a
  real one would (counted ``ber``).

A transmission is one modem packet: usually one frame, several back to back when a
ROV bursts image trunks (:class:`umci.stack.orders.ImageBurst`). It pays one
latency and one terminator; frames are counted one by one (a bit error costs only
its own frame), the terminator with the packet's last frame.

Jitter is a zero-mean normal with the model's ``jitter_ms`` as standard deviation,
each transmission's following the modem's previous one by ``jitter_correlation``
(an AR(1) process, independent draws at 0),
cut at ``jitter_bound_ms`` (4 deviations) and so that no frame leaves before it was
handed over: a modem's latency varies around its typical value and never far from
it, which lets a TDMA master know how long a reply can take.

A modem that does its own medium access (``own_mac``, the EvoLogics S2CR's D-MAC)
waits until the medium is quiet before it transmits, so its link has no collisions
whatever UMCI sends it; the wait adds to the delay, as the modem's handshakes do.

Everything is counted per direction (``sender->receiver``), the way the report and
the paper's Table 4 present it.

A modem that is not a node of the scenario (an attacker's, :mod:`umci.models.attacker`)
joins the medium with :meth:`Channel.join` and is then one more modem there: its
transmissions take airtime, collide and wait for the medium as the others' do. It
may listen while it transmits (a second modem), which the nodes' half-duplex modems
cannot. :attr:`Channel.watch` is told how each reception ended, with the frames as
they were sent, so that what happened to an attacker's frames can be followed.
"""

from __future__ import annotations

import enum
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from umci.config import GilbertElliott, ModemModel, Scenario
from umci.errors import ConfigError
from umci.stack.clock import Clock
from umci.stack.cycle import is_one_link
from umci.stack.recovery import Position
from umci.stack.topology import airtime_s

#: Gap between two frames of one modem's FIFO, as in the original simulator.
FIFO_GAP_S = 100e-6


class LossCause(str, enum.Enum):
    """Why a frame did not reach a receiver."""

    BER = "ber"
    COLLISION = "collision"
    RANGE = "range"
    OVERFLOW = "overflow"


@dataclass
class DirectionStats:
    """What one sender sent one receiver over one link."""

    frames_sent: int = 0
    frames_received: int = 0
    bytes_received: int = 0
    lost: dict[str, int] = field(default_factory=lambda: {c.value: 0 for c in LossCause})
    delays: list[float] = field(default_factory=list)
    tx_starts: list[float] = field(default_factory=list)


@dataclass
class _Reception:
    sender: str
    start: float
    end: float
    collided: bool = False


@dataclass
class _Modem:
    """One node's modem on this link."""

    busy_until: float = 0.0
    fifo: list[tuple[tuple[bytes, ...], float]] = field(default_factory=list)
    fifo_bytes: int = 0
    tx: list[tuple[float, float]] = field(default_factory=list)
    #: Receptions not yet finished with, by id (their end may have passed already).
    rx: dict[int, _Reception] = field(default_factory=dict)
    #: The last transmission's latency jitter, before the cut (s): the next follows it
    #: by the model's ``jitter_correlation``.
    jitter_s: float = 0.0
    #: It hears while it transmits, even on a half-duplex link (see :meth:`Channel.join`).
    full_duplex: bool = False


class BurstChain:
    """The Gilbert-Elliott state of the channel one receiver hears, and its bit errors.

    Bursts are something the receiver hears (noise, interference, a fade where it
    is), so each receiver of a link has its own chain, whoever sends. The chain
    steps once per bit period of the link's bit rate, on the air or not: between
    two receptions it runs on for the bit periods that passed, so a burst can
    spread over frames that follow closely (a poll and its reply) and is forgotten
    over a long silence, as noise in time would be, instead of starting each frame
    afresh or resuming where the last frame left it however long ago. The state at a
    reception's first bit is drawn from the chain's n-step law (exact: the two-state
    chain's transition matrix to the power n has a closed form), and within the
    reception the stays in each state are geometric, so a draw costs a few random
    numbers per state change and per error, not one per bit.
    """

    def __init__(self, bursts: GilbertElliott, bit_rate_bps: float):
        self.bursts = bursts
        self.bit_rate_bps = bit_rate_bps
        #: The state at the last bit heard (None: nothing heard yet, the chain at rest).
        self.bad: bool | None = None
        #: When the last bit heard ended, in seconds.
        self.until = 0.0

    def error_positions(self, bits: int, start: float, ber: float, rng: random.Random) -> list[int]:
        """The wrong bits among ``bits`` heard from ``start`` (seconds), at the long-run
        rate ``ber`` (it may change with the distance, so the chain's transition
        probabilities are those of each reception's)."""
        enter, leave = self.bursts.transitions(ber)
        bad = self._state_at(start, enter, leave, rng)
        errors: list[int] = []
        position = 0
        while True:
            stay = 1 + _geometric(leave if bad else enter, rng)  # bits in this state from here
            rate = self.bursts.bad_ber if bad else self.bursts.good_ber
            errors += _bernoulli_positions(position, min(position + stay, bits), rate, rng)
            if position + stay >= bits:
                break  # the last bit is in this state (what is left of the stay is forgotten)
            bad = not bad
            position += stay
        self.bad = bad
        self.until = start + bits / self.bit_rate_bps
        return errors

    def _state_at(self, start: float, enter: float, leave: float, rng: random.Random) -> bool:
        """Whether the first bit heard at ``start`` falls in the bad state.

        n steps after a known state the chain is bad with probability
        pi + (1[bad] - pi) x (1 - p - r)^n, pi = p / (p + r) its long-run share of
        bad (and pi itself before anything was heard). A reception that starts
        before the last one ended (they overlap, and collide) continues from it.
        """
        share = enter / (enter + leave)
        if self.bad is None:
            return rng.random() < share
        steps = 1 + max(int((start - self.until) * self.bit_rate_bps), 0)
        decay = (1.0 - enter - leave) ** steps
        return rng.random() < share + (float(self.bad) - share) * decay


def _geometric(p: float, rng: random.Random) -> int:
    """Failures before the first success of trials of probability ``p`` (huge for 0)."""
    if p >= 1.0:
        return 0
    if p <= 0.0:
        return 1 << 62
    return int(math.log(1.0 - rng.random()) / math.log1p(-p))


def _bernoulli_positions(start: int, end: int, rate: float, rng: random.Random) -> list[int]:
    """Positions in [start, end) of bits each wrong with probability ``rate``."""
    if rate <= 0.0:
        return []
    positions = []
    position = start + _geometric(rate, rng)
    while position < end:
        positions.append(position)
        position += 1 + _geometric(rate, rng)
    return positions


Deliver = Callable[[str, str, bytes], None]
"""``deliver(receiver, sender, packet)``: a transmission's bytes reached a receiver's modem."""
Trace = Callable[[dict[str, object]], None]
"""Receives one dict per channel event (``tx``, ``rx``, ``lost`` with its cause)."""
Watch = Callable[[str, str, tuple[bytes, ...], "LossCause | None"], None]
"""``watch(receiver, sender, frames, cause)``: a transmission's reception at a receiver
ended; ``frames`` as sent (the same tuple object ``send`` was given), ``cause`` the
loss (``range``, ``collision``) or None when it is delivered (just before ``deliver``)."""


class Channel:
    """One link's medium shared by its nodes."""

    def __init__(
        self,
        name: str,
        model: ModemModel,
        nodes: list[str],
        *,
        scheduler: Clock,
        rng: random.Random,
        position: Callable[[str], Position],
        deliver: Deliver,
        terminator_bytes: int = 0,
        trace: Trace | None = None,
    ):
        self.name = name
        self.model = model
        self.nodes = list(nodes)
        self.scheduler = scheduler
        self.rng = rng
        self.position = position
        self.deliver = deliver
        self.terminator_bytes = terminator_bytes
        #: The modem's air as the stack times it, with this channel's terminator.
        self._air = replace(model.link_model(), terminator_bytes=terminator_bytes)
        self.trace = trace
        self.stats = {
            f"{a}->{b}": DirectionStats() for a in self.nodes for b in self.nodes if a != b
        }
        self.busy_time = 0.0
        self._modems = {n: _Modem() for n in self.nodes}
        self._ber = model.ber_function()
        self._chains: dict[str, BurstChain] = {}
        if model.bursts is not None:
            # A rate given to the model after it was checked (umci sim --ber) is checked here.
            refusal = None if isinstance(model.ber, str) else model.bursts.refusal(model.ber)
            if refusal is not None:
                raise ConfigError(f"link {name}: {refusal}")
            self._chains = {n: BurstChain(model.bursts, model.bit_rate_bps) for n in self.nodes}
        # When the last transmission has reached every node (own_mac links wait for it).
        self._medium_quiet = 0.0
        #: Told how each reception ended (see :data:`Watch`; None: nobody asks).
        self.watch: Watch | None = None

    def join(self, name: str, *, full_duplex: bool = False) -> None:
        """A modem ``name`` that is no node of the scenario joins the medium (the
        ``position`` function must know it): it sends with :meth:`send`, hears through
        ``deliver`` and is counted per direction, as a node's modem is; with
        ``full_duplex`` it also hears while it transmits."""
        if name in self._modems:
            raise ConfigError(f"link {self.name}: {name} is on the link already")
        for other in self.nodes:
            self.stats[f"{name}->{other}"] = DirectionStats()
            self.stats[f"{other}->{name}"] = DirectionStats()
        self.nodes.append(name)
        self._modems[name] = _Modem(full_duplex=full_duplex)
        if self.model.bursts is not None:
            self._chains[name] = BurstChain(self.model.bursts, self.model.bit_rate_bps)

    def queued_bytes(self, name: str) -> int:
        """Bytes waiting in ``name``'s TX FIFO (behind the transmission on the air)."""
        return self._modems[name].fifo_bytes

    def airtime(self, size: int) -> float:
        """Seconds a frame of ``size`` bytes (plus the modem's terminator) occupies the medium."""
        return airtime_s(self._air, size)

    def send(self, sender: str, *frames: bytes) -> bool:
        """Hand frames to ``sender``'s modem, one transmission; False when its TX FIFO
        cannot take them."""
        modem = self._modems[sender]
        now = self.scheduler.now
        if modem.busy_until > now or modem.fifo:
            size = sum(map(len, frames)) + self.terminator_bytes
            if modem.fifo_bytes + size > self.model.tx_fifo_bytes:
                for receiver in self.nodes:
                    if receiver != sender:
                        for _ in frames:
                            self._lost(sender, receiver, LossCause.OVERFLOW, count_sent=True)
                return False
            modem.fifo.append((frames, now))
            modem.fifo_bytes += size
            return True
        self._start(sender, frames, now, now)
        return True

    def _start(self, sender: str, frames: tuple[bytes, ...], requested: float, now: float) -> None:
        modem = self._modems[sender]
        delay = self.model.intrinsic_delay_ms / 1000
        if self.model.jitter_ms:
            bound = self.model.jitter_bound_ms / 1000
            rho = self.model.jitter_correlation
            drawn = self.rng.gauss(0.0, self.model.jitter_ms / 1000)
            modem.jitter_s = rho * modem.jitter_s + math.sqrt(1 - rho * rho) * drawn
            delay = max(delay + min(max(modem.jitter_s, -bound), bound), 0.0)
        start = max(now, modem.busy_until) + delay
        if self.model.own_mac:
            start = max(start, self._medium_quiet)
        size = sum(map(len, frames))
        end = start + self.airtime(size)
        origin = self.position(sender)
        if self.model.own_mac:
            farthest = max(origin.distance_to(self.position(n)) for n in self.nodes)
            self._medium_quiet = end + self.model.propagation_ms_per_m * farthest / 1000
        modem.busy_until = end
        modem.tx.append((start, end))
        self.busy_time += end - start
        if self.model.half_duplex and not modem.full_duplex:
            for reception in modem.rx.values():
                if reception.start < end and start < reception.end:
                    reception.collided = True
        if self.trace is not None:
            self.trace({"t": start, "event": "tx", "link": self.name, "from": sender,
                        "frames": len(frames), "bytes": size + self.terminator_bytes})  # fmt: skip
        for receiver in self.nodes:
            if receiver != sender:
                self._propagate(sender, origin, receiver, frames, requested, start, end)
        self.scheduler.at(end, lambda: self._tx_done(sender))

    def _lost(self, sender: str, receiver: str, cause: LossCause, count_sent: bool = False) -> None:
        direction = self.stats[f"{sender}->{receiver}"]
        direction.frames_sent += count_sent
        direction.lost[cause.value] += 1
        if self.trace is not None:
            self.trace({"t": self.scheduler.now, "event": "lost", "link": self.name,
                        "from": sender, "to": receiver, "cause": cause.value})  # fmt: skip

    def _propagate(
        self,
        sender: str,
        origin: Position,
        receiver: str,
        frames: tuple[bytes, ...],
        requested: float,
        start: float,
        end: float,
    ) -> None:
        """Carry a transmission from ``sender`` (at ``origin``) to ``receiver``."""
        direction = self.stats[f"{sender}->{receiver}"]
        direction.frames_sent += len(frames)
        direction.tx_starts.append(start)
        distance = origin.distance_to(self.position(receiver))
        if not self.model.min_range_m <= distance <= self.model.effective_max_range_m:
            for _ in frames:
                self._lost(sender, receiver, LossCause.RANGE)
            if self.watch is not None:
                self.watch(receiver, sender, frames, LossCause.RANGE)
            return
        delay = self.model.propagation_ms_per_m * distance / 1000
        reception = _Reception(sender, start + delay, end + delay)
        target = self._modems[receiver]
        # Receptions that ended before now cannot overlap one that starts from now on;
        # dropping them keeps this check short when deliveries lag (real time).
        now = self.scheduler.now
        for key in [k for k, r in target.rx.items() if r.end <= now]:
            del target.rx[key]
        for other in target.rx.values():
            if other.start < reception.end and reception.start < other.end:
                other.collided = reception.collided = True
        if self.model.half_duplex and not target.full_duplex:
            for tx_start, tx_end in target.tx:
                if tx_start < reception.end and reception.start < tx_end:
                    reception.collided = True
        target.rx[id(reception)] = reception
        if self._chains:
            received = self._burst_errors(receiver, frames, distance, reception.start)
        else:
            received = tuple(self._bit_errors(frame, distance) for frame in frames)
        self.scheduler.at(
            reception.end,
            lambda: self._rx_done(receiver, reception, frames, received, requested, direction),
        )

    def _bit_errors(self, frame: bytes, distance: float) -> bytes:
        """The frame as it arrives: itself, or with the bits that errors flipped."""
        ber = min(max(self._ber(distance), 0.0), 1.0)
        bits = 8 * len(frame)
        if ber <= 0 or self.rng.random() >= 1 - (1 - ber) ** bits:
            return frame
        data = bytearray(frame)
        for bit in self._error_positions(bits, ber):
            data[bit // 8] ^= 0x80 >> (bit % 8)
        return bytes(data)

    def _burst_errors(
        self, receiver: str, frames: tuple[bytes, ...], distance: float, start: float
    ) -> tuple[bytes, ...]:
        """The frames of a transmission as ``receiver``'s bursty channel delivers them
        from ``start``: one walk of its chain over all their bits, back to back; a
        frame without an error is the frame itself. A rate of 0 is a perfect link and
        draws nothing, as with independent errors, so a run at BER 0 is the same
        whichever way its modem's errors would fall."""
        ber = min(max(self._ber(distance), 0.0), 1.0)
        if ber <= 0:
            return frames
        errors = self._chains[receiver].error_positions(
            8 * sum(map(len, frames)), start, ber, self.rng
        )
        if not errors:
            return frames
        received = []
        offset = 0
        for frame in frames:
            bits = 8 * len(frame)
            mine = [e - offset for e in errors if offset <= e < offset + bits]
            offset += bits
            if not mine:
                received.append(frame)
                continue
            data = bytearray(frame)
            for bit in mine:
                data[bit // 8] ^= 0x80 >> (bit % 8)
            received.append(bytes(data))
        return tuple(received)

    def _error_positions(self, bits: int, ber: float) -> list[int]:
        """Positions of i.i.d. bit errors, given that there is at least one.

        The first error is drawn from the geometric law cut at the frame's end (the
        condition), the others by geometric gaps after it: exactly the i.i.d. model,
        with two or more errors as often as they happen (26 % of hit 100-byte frames
        at a BER of 7e-4), which matters to a receiver that repairs single errors.
        """
        if ber >= 1:
            return list(range(bits))
        log_keep = math.log1p(-ber)
        hit = -math.expm1(bits * log_keep)  # P(at least one error)
        first = int(math.log1p(-self.rng.random() * hit) / log_keep)
        positions = [min(first, bits - 1)]
        while True:
            gap = int(math.log(1.0 - self.rng.random()) / log_keep)
            nxt = positions[-1] + 1 + gap
            if nxt >= bits:
                return positions
            positions.append(nxt)

    def _rx_done(
        self,
        receiver: str,
        reception: _Reception,
        frames: tuple[bytes, ...],
        received: tuple[bytes, ...],
        requested: float,
        direction: DirectionStats,
    ) -> None:
        self._modems[receiver].rx.pop(id(reception), None)
        if reception.collided:
            for _ in frames:
                self._lost(reception.sender, receiver, LossCause.COLLISION)
            if self.watch is not None:
                self.watch(receiver, reception.sender, frames, LossCause.COLLISION)
            return
        for k, (frame, got) in enumerate(zip(frames, received, strict=True)):
            if got is not frame:
                self._lost(reception.sender, receiver, LossCause.BER)
                continue
            size = len(frame) + (self.terminator_bytes if k == len(frames) - 1 else 0)
            delay = self.scheduler.now - requested
            direction.frames_received += 1
            direction.bytes_received += size
            direction.delays.append(delay)
            if self.trace is not None:
                # With its size and delay, so a record of the events alone gives Table 4.
                self.trace({"t": self.scheduler.now, "event": "rx", "link": self.name,
                            "from": reception.sender, "to": receiver, "bytes": size,
                            "delay_s": delay})  # fmt: skip
        if self.watch is not None:
            self.watch(receiver, reception.sender, frames, None)
        self.deliver(receiver, reception.sender, b"".join(received))

    def _tx_done(self, sender: str) -> None:
        modem = self._modems[sender]
        now = self.scheduler.now
        modem.tx = [(s, e) for s, e in modem.tx if e > now]
        if modem.fifo and modem.busy_until <= now:
            frames, requested = modem.fifo.pop(0)
            modem.fifo_bytes -= sum(map(len, frames)) + self.terminator_bytes
            self._start(sender, frames, requested, now + FIFO_GAP_S)

    def utilisation(self, duration: float) -> float:
        """Fraction of ``duration`` during which some transmission occupied the medium."""
        return min(self.busy_time / duration, 1.0) if duration > 0 else 0.0


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and (population) standard deviation; zeros for no values."""
    if not values:
        return 0.0, 0.0
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def link_rng(seed: int, link: str, scenario: Scenario) -> random.Random:
    """The random stream of ``link``'s channel, the same in virtual and in real time
    (``umci sim`` and ``umci simnet``), so that a real-time run of a scenario and seed
    draws the latencies and errors the simulator drew, and comparing the two shows
    what real time adds rather than two samples' noise. Each link of a multi-hop
    scenario has its own; the one link of a one-link scenario takes the seed itself,
    the stream Table 4's figures on record were drawn from."""
    return random.Random(seed if is_one_link(scenario.topology()) else f"{seed}:{link}")
