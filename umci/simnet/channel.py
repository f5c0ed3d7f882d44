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
* bit errors are drawn i.i.d. at the bit error rate, constant or a function of the
  distance; a frame hit by any is delivered with those bits flipped, so the
  receiver's CRC rejects it as a real one would (counted ``ber``).

A transmission is one modem packet: usually one frame, several back to back when a
ROV bursts image trunks (:class:`umci.stack.orders.ImageBurst`). It pays one
latency and one terminator; frames are counted one by one (a bit error costs only
its own frame), the terminator with the packet's last frame.

Jitter is a zero-mean normal with the model's ``jitter_ms`` as standard deviation,
cut at ``jitter_bound_ms`` (4 deviations) and so that no frame leaves before it was
handed over: a modem's latency varies around its typical value and never far from
it, which lets a TDMA master know how long a reply can take.

A modem that does its own medium access (``own_mac``, the EvoLogics S2CR's D-MAC)
waits until the medium is quiet before it transmits, so its link has no collisions
whatever UMCI sends it; the wait adds to the delay, as the modem's handshakes do.

Everything is counted per direction (``sender->receiver``), the way the report and
the paper's Table 4 present it.
"""

from __future__ import annotations

import enum
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field

from umci.config import ModemModel, Scenario
from umci.stack.clock import Clock
from umci.stack.cycle import is_one_link
from umci.stack.recovery import Position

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


Deliver = Callable[[str, str, bytes], None]
"""``deliver(receiver, sender, packet)``: a transmission's bytes reached a receiver's modem."""
Trace = Callable[[dict[str, object]], None]
"""Receives one dict per channel event (``tx``, ``rx``, ``lost`` with its cause)."""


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
        self.trace = trace
        self.stats = {
            f"{a}->{b}": DirectionStats() for a in self.nodes for b in self.nodes if a != b
        }
        self.busy_time = 0.0
        self._modems = {n: _Modem() for n in self.nodes}
        self._ber = model.ber_function()
        # When the last transmission has reached every node (own_mac links wait for it).
        self._medium_quiet = 0.0

    def airtime(self, size: int) -> float:
        """Seconds a frame of ``size`` bytes (plus the modem's terminator) occupies the medium."""
        return (size + self.terminator_bytes) * 8 / self.model.bit_rate_bps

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
            jitter = min(max(self.rng.gauss(0.0, self.model.jitter_ms / 1000), -bound), bound)
            delay = max(delay + jitter, 0.0)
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
        if self.model.half_duplex:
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
        if self.model.half_duplex:
            for tx_start, tx_end in target.tx:
                if tx_start < reception.end and reception.start < tx_end:
                    reception.collided = True
        target.rx[id(reception)] = reception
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
            return
        for k, (frame, got) in enumerate(zip(frames, received, strict=True)):
            if got is not frame:
                self._lost(reception.sender, receiver, LossCause.BER)
                continue
            direction.frames_received += 1
            direction.bytes_received += len(frame)
            direction.bytes_received += self.terminator_bytes if k == len(frames) - 1 else 0
            direction.delays.append(self.scheduler.now - requested)
            if self.trace is not None:
                self.trace({"t": self.scheduler.now, "event": "rx", "link": self.name,
                            "from": reception.sender, "to": receiver})  # fmt: skip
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
    return random.Random(seed if is_one_link(scenario) else f"{seed}:{link}")
