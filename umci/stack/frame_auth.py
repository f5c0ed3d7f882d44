"""Frame authentication: a truncated MAC and an implicit counter in every ``umci`` frame.

An authenticated frame is an ordinary ``umci`` frame whose payload is
``PDU ‖ CTR ‖ TAG``; ``LEN`` counts all three, so scanning, single-bit repair, the
deframer and every link plugin see nothing but a longer payload. CRC-16 is checked
(and repaired) first; the tag is checked here, after it::

    0x55 | SRC:4 DST:4 | LEN | PDU | CTR | TAG | CRC-16

``CTR`` is the low ``counter_bytes`` of the sender's 32-bit counter for this
(source, destination) pair, big-endian; ``TAG`` is keyed BLAKE2s (digest
``tag_bytes``, personalisation ``umci-frm``) over the address byte, ``LEN``, the PDU
and the *full* counter (4 bytes, big-endian), so a receiver that rebuilds the high
bits wrongly computes a tag that does not match.

Counter reconstruction (as LoRaWAN's FCnt): a receiver whose highest accepted
counter of the pair is ``H`` takes the one value ``c ≡ CTR (mod M)``, ``M =
2^(8·counter_bytes)``, in ``[H - window, H - window + M)``: up to ``M - window - 1``
counters ahead of ``H``. A longer gap (about ``M - window`` frames of the pair lost in
a row to this receiver, or a sender restarted many times without sending) puts the
counter past that reach, and the tag fails there. The receiver then looks for the
counter among ``c + M, c + 2M, ...`` (:data:`MAX_GAP_CANDIDATES` of them) but does not
accept on that alone: it notes where the tag matched, and accepts the *next* frame
of the pair whose tag matches just after that counter (the first frame after the
gap is lost). An acceptance by this path needs two tags right, so the search
spends nothing of the lockout's budget and raises an attacker's odds over ``n`` tries
by a factor of at most ``1 + MAX_GAP_CANDIDATES · 2^(-8·tag_bytes) · n``.

Replays (IPsec's sliding window): a counter above ``H`` is fresh; one within
``window`` behind ``H`` is fresh once; anything else is a replay. A replay older
than the window rebuilds to a wrong counter, so its tag fails where it lands;
the receiver then also tries up to :data:`REPLAY_LOOKBACK` older candidates (which
can only ever say "replay", never accept, so they cost no try beyond the failed one)
to tell a replay from a forgery in its counts.

Lockout: a receiver has a budget of ``max_bad_tags`` failed tag checks, refilled
continuously at ``max_bad_tags`` per ``lockout_seconds`` of ``now`` (0: no lockout).
While it is below one try, every frame is refused (LOCKED) unchecked. So an attacker gets at most
``max_bad_tags · (1 + t / lockout_seconds)`` tries in ``t`` seconds, whatever
addresses he forges; the price is that a receiver under attack hears nobody
until the budget refills (docs/security.md has the arithmetic).

Sans-IO: no clock and no file of its own. A ``reserve`` hook is called with the
counters to persist (umci/agents/frame_counters.py) before a sealed frame whose
counter passes the persisted reservation leaves, and before an accepted frame is
handed up, so a restarted node neither reuses a counter nor accepts a replay of a
frame it accepted before.
"""

from __future__ import annotations

import collections
import enum
import hashlib
import hmac
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from umci.errors import EncodeError
from umci.stack.frame import MAX_PAYLOAD, Frame

#: The largest counter a sender may use plus one: a sender whose next counter is this
#: refuses to seal (a new key is needed), so counters never wrap.
COUNTER_LIMIT = (1 << 32) - 1
#: BLAKE2s personalisation, so that a tag of a umci frame is never valid for anything else.
PERSON = b"umci-frm"
#: Older candidates a failed tag is tried at, to count it as a replay rather than a forgery.
REPLAY_LOOKBACK = 64
#: The largest window (its bitmap is one integer of that many bits).
MAX_WINDOW = 4096
#: Candidates past the first at which a long gap is looked for (``MAX_GAP_CANDIDATES · M``
#: frames lost in a row is the most that is ever bridged).
MAX_GAP_CANDIDATES = 256

Pair = tuple[int, int]
#: The hook that persists ``(send counters to start from, receive floors)``.
Reserve = Callable[[dict[Pair, int], dict[Pair, int]], None]


@dataclass(frozen=True)
class AuthParams:
    """The swarm key and the trailer's shape, checked when made."""

    #: the swarm key: 16 to 32 bytes (BLAKE2s's limit); never in a repr (a plan or a
    #: topology in a traceback or a log would print it)
    key: bytes = field(repr=False)
    #: bytes of the truncated MAC: 2 to 16
    tag_bytes: int = 3
    #: bytes of the counter on the air (its low bits): 1 to 4
    counter_bytes: int = 1
    #: counters behind the highest accepted that may still arrive (once each)
    window: int = 64
    #: failed tag checks a receiver allows per ``lockout_seconds`` (0: no lockout)
    max_bad_tags: int = 16
    lockout_seconds: float = 3600.0

    def __post_init__(self) -> None:
        if not isinstance(self.key, bytes) or not 16 <= len(self.key) <= 32:
            raise EncodeError("the key must be 16 to 32 bytes", field="key")
        _check_int("tag_bytes", self.tag_bytes, 2, 16)
        _check_int("counter_bytes", self.counter_bytes, 1, 4)
        _check_int("window", self.window, 0, min(self.counter_modulus // 2, MAX_WINDOW))
        _check_int("max_bad_tags", self.max_bad_tags, 0, 1 << 20)
        seconds = self.lockout_seconds
        if isinstance(seconds, bool) or not (isinstance(seconds, int | float) and seconds > 0):
            raise EncodeError(f"{seconds!r} is not a positive number", field="lockout_seconds")
        if not math.isfinite(seconds):
            raise EncodeError("an endless lockout would never lift", field="lockout_seconds")

    @property
    def key_id(self) -> str:
        """A fingerprint of the key (keyed BLAKE2s of nothing, personalised apart from
        the tags): what a counter file is kept for, so that counters of an old key are
        never applied to a new one, and that says nothing of the key."""
        return hashlib.blake2s(key=self.key, digest_size=8, person=b"umci-kid").hexdigest()

    @property
    def trailer_bytes(self) -> int:
        """Bytes the trailer adds to every payload."""
        return self.counter_bytes + self.tag_bytes

    @property
    def counter_modulus(self) -> int:
        """How many values the counter's low bits on the air can take."""
        return 1 << (8 * self.counter_bytes)

    @property
    def reserve_margin(self) -> int:
        """How far ahead a sender reserves its counters on disk: half of what a receiver
        reaches ahead without a search, so that a restart's jump leaves room for as
        many frames lost before it."""
        return max(1, min((self.counter_modulus - self.window) // 2, 1024))


def _check_int(name: str, value: int, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise EncodeError(f"{value!r} is not an integer {low}..{high}", field=name)


class Verdict(str, enum.Enum):
    """What :meth:`FrameAuth.open` decided about a frame."""

    ACCEPTED = "accepted"
    #: the tag does not match (forged, wrong key, or damaged beyond the CRC)
    TAG = "tag"
    #: a counter at or behind the window, or seen already
    REPLAY = "replay"
    #: the payload cannot hold a trailer
    SHORT = "short"
    #: the lockout's budget is spent: refused unchecked
    LOCKED = "locked"
    #: it names as its sender a pair this node sends on: its own frame come back (a
    #: link's master hears every frame on the link), or a forgery in its name
    OWN = "own"


def mac_tag(params: AuthParams, src: int, dst: int, pdu: bytes, counter: int) -> bytes:
    """The tag of ``pdu`` from ``src`` to ``dst`` at ``counter`` (LEN includes the trailer)."""
    length = len(pdu) + params.trailer_bytes
    header = bytes(((src << 4) | dst, length))
    return hashlib.blake2s(
        header + pdu + counter.to_bytes(4, "big"),
        key=params.key,
        digest_size=params.tag_bytes,
        person=PERSON,
    ).digest()


def split_trailer(params: AuthParams, payload: bytes) -> tuple[bytes, int, bytes] | None:
    """``(PDU, CTR, TAG)`` of a sealed payload, or None when it is too short for a trailer."""
    if len(payload) < params.trailer_bytes:
        return None
    pdu_end = len(payload) - params.trailer_bytes
    ctr_end = pdu_end + params.counter_bytes
    return payload[:pdu_end], int.from_bytes(payload[pdu_end:ctr_end], "big"), payload[ctr_end:]


def reconstruct_counter(params: AuthParams, low: int, highest: int) -> int:
    """The counter whose low bits are ``low`` nearest above ``highest - window``
    (``highest`` -1: nothing accepted yet)."""
    modulus = params.counter_modulus
    base = max(0, highest - params.window)
    return base + (low - base) % modulus


@dataclass
class _Window:
    """One pair's highest accepted counter and which of the ``window`` before it arrived."""

    highest: int = -1
    #: bit i set: counter ``highest - i`` was accepted (bit 0 is ``highest`` itself)
    seen: int = 0

    def fresh(self, counter: int, window: int) -> bool:
        if counter > self.highest:
            return True
        behind = self.highest - counter
        return behind <= window and not self.seen >> behind & 1

    def mark(self, counter: int, window: int) -> None:
        if counter > self.highest:
            shift = counter - self.highest
            kept = self.seen << shift if shift <= window else 0
            self.seen = (kept | 1) & ((2 << window) - 1)
            self.highest = counter
        else:
            self.seen |= 1 << (self.highest - counter)


class FrameAuth:
    """One node's sealing and checking of umci frames (no I/O, no clock of its own).

    ``send_counters`` are the next counters per (src, dst) pair and
    ``receive_floors`` the highest accepted, as persisted; every counter at or below
    a floor counts as seen. ``reserve`` (see the module's docstring) is called with
    the send counters reserved ahead and the floors whenever they must be durable.
    """

    def __init__(
        self,
        params: AuthParams,
        *,
        send_counters: dict[Pair, int] | None = None,
        receive_floors: dict[Pair, int] | None = None,
        reserve: Reserve | None = None,
    ):
        self.params = params
        self._next: dict[Pair, int] = dict(send_counters or {})
        #: the counters from which a restarted sender would begin (persisted, or the start)
        self._reserved: dict[Pair, int] = dict(self._next)
        self._windows: dict[Pair, _Window] = {
            pair: _Window(floor, (2 << params.window) - 1)
            for pair, floor in (receive_floors or {}).items()
        }
        self._reserve = reserve
        #: per pair, the counter at which a frame's tag matched past a long gap: the next
        #: frame that matches just after it confirms the gap (see :meth:`_open`)
        self._pending: dict[Pair, int] = {}
        self._budget = float(params.max_bad_tags)
        self._budget_at: float | None = None
        self.counts: collections.Counter[Verdict] = collections.Counter()

    # --- sending -----------------------------------------------------------------

    def seal(self, frame: Frame) -> Frame:
        """The frame with CTR ‖ TAG appended to its payload, the (src, dst) counter advanced.

        EncodeError when the frame has no addresses, the trailer does not fit, or the
        pair's counters are spent (a new key is needed).
        """
        if frame.src is None or frame.dst is None:
            raise EncodeError("only umci frames (with addresses) are authenticated", field="src")
        pdu = bytes(frame.payload)
        params = self.params
        if len(pdu) + params.trailer_bytes > MAX_PAYLOAD:
            raise EncodeError(
                f"{len(pdu)} bytes and a {params.trailer_bytes}-byte trailer exceed {MAX_PAYLOAD}",
                field="payload",
            )
        pair = (frame.src, frame.dst)
        counter = self._next.get(pair, 0)
        if counter >= COUNTER_LIMIT:
            raise EncodeError(
                f"the counter of {pair[0]}->{pair[1]} is spent: a new key is needed",
                field="counter",
            )
        if counter >= self._reserved.get(pair, 0):
            self._reserved[pair] = min(counter + params.reserve_margin, COUNTER_LIMIT)
            if self._reserve is not None:
                self._reserve(dict(self._reserved), self.receive_floors())
        self._next[pair] = counter + 1
        low = (counter % params.counter_modulus).to_bytes(params.counter_bytes, "big")
        tag = mac_tag(params, frame.src, frame.dst, pdu, counter)
        return Frame(pdu + low + tag, frame.src, frame.dst)

    def send_counters(self) -> dict[Pair, int]:
        """The next counter per pair (what a clean shutdown persists)."""
        return dict(self._next)

    # --- receiving ---------------------------------------------------------------

    def open(self, frame: Frame, now: float = 0.0) -> tuple[Frame | None, Verdict]:
        """The frame with its trailer removed, or None and why; counted by verdict.

        ``now`` is a monotonic clock in seconds (virtual time in the simulator): it
        refills the lockout's budget.
        """
        frame_out, verdict = self._open(frame, now)
        self.counts[verdict] += 1
        return frame_out, verdict

    def _open(self, frame: Frame, now: float) -> tuple[Frame | None, Verdict]:
        params = self.params
        parts = split_trailer(params, bytes(frame.payload))
        if parts is None or frame.src is None or frame.dst is None:
            return None, Verdict.SHORT
        pdu, low, tag = parts
        src, dst = frame.src, frame.dst
        pair = (src, dst)
        if pair in self._next:
            # Nobody else sends as this node: refused unchecked, no try of the budget.
            return None, Verdict.OWN
        if not self._has_budget(now):
            return None, Verdict.LOCKED
        window = self._windows.get(pair) or _Window()
        first = reconstruct_counter(params, low, window.highest)
        if first < COUNTER_LIMIT and self._tag_ok(pair, pdu, first, tag):
            if not window.fresh(first, params.window):
                return None, Verdict.REPLAY
            return self._accept(pair, window, pdu, (first,)), Verdict.ACCEPTED
        self._spend()
        pending = self._pending.pop(pair, None)
        if pending is not None:
            after = reconstruct_counter(params, low, pending)
            if after > pending and after < COUNTER_LIMIT and self._tag_ok(pair, pdu, after, tag):
                return self._accept(pair, window, pdu, (pending, after)), Verdict.ACCEPTED
            self._pending[pair] = pending
        for k in range(1, MAX_GAP_CANDIDATES + 1):
            ahead = first + k * params.counter_modulus
            if ahead >= COUNTER_LIMIT:
                break
            if self._tag_ok(pair, pdu, ahead, tag):
                self._pending[pair] = ahead
                return None, Verdict.TAG
        for k in range(1, REPLAY_LOOKBACK + 1):
            older = first - k * params.counter_modulus
            if older < 0:
                break
            if self._tag_ok(pair, pdu, older, tag):
                return None, Verdict.REPLAY
        return None, Verdict.TAG

    def _tag_ok(self, pair: Pair, pdu: bytes, counter: int, tag: bytes) -> bool:
        return hmac.compare_digest(mac_tag(self.params, pair[0], pair[1], pdu, counter), tag)

    def _accept(self, pair: Pair, window: _Window, pdu: bytes, counters: tuple[int, ...]) -> Frame:
        """Mark ``counters`` seen, persist the floors, and the frame to hand up."""
        for counter in counters:
            window.mark(counter, self.params.window)
        self._windows[pair] = window
        self._pending.pop(pair, None)
        if self._reserve is not None:
            self._reserve(dict(self._reserved), self.receive_floors())
        return Frame(pdu, pair[0], pair[1])

    def _has_budget(self, now: float) -> bool:
        """Refill the lockout's budget up to ``now``; whether a try is left."""
        params = self.params
        if params.max_bad_tags == 0:
            return True
        if self._budget_at is not None and now > self._budget_at:
            rate = params.max_bad_tags / params.lockout_seconds
            self._budget = min(
                float(params.max_bad_tags), self._budget + (now - self._budget_at) * rate
            )
        if self._budget_at is None or now > self._budget_at:
            self._budget_at = now
        return self._budget >= 1.0

    def _spend(self) -> None:
        """One try of the budget spent on a tag that did not match."""
        if self.params.max_bad_tags:
            self._budget -= 1.0

    def receive_floors(self) -> dict[Pair, int]:
        """The highest accepted counter per pair (what a restart must not accept again)."""
        return {pair: w.highest for pair, w in self._windows.items() if w.highest >= 0}
