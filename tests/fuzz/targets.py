"""One fuzz target per decoder of untrusted bytes, and the seeds of their corpus.

A target takes any bytes. The decoder under it may refuse them with its one error
type (``DecodeError``; ``EncodeError`` for ``umci frame encode``'s JSON, a user's
input); anything else escaping is a finding. Where a decoder accepts, the target also
checks the round trip: what decodes re-encodes to the same bytes (reserved bits,
which the spec has written as zero and ignored when read, aside), so the encoder
can never refuse what the decoder let in. A broken round trip raises
:class:`RoundTripError`.

Several targets start with a selector byte (which framing, which key kind, how to
chunk a stream) so that one coverage-guided run explores all of them.

``python -m tests.fuzz.targets`` rewrites ``corpus/<target>/`` from :func:`seeds`
(valid encodes and the reference's vectors; ``corpus/debt/`` is DEBT's own and
left alone).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import msgpack

from umci import keys
from umci.agents.commands import CommandError, apply, parse_payload
from umci.commands.frame import parse_hex, parse_json
from umci.errors import DecodeError, EncodeError
from umci.frame_json import frame_from_json, frame_to_json
from umci.links.s2cr_at import BURST_MAX, IM_MAX, LINE_MAX, LineParser, Received
from umci.runtime.messages import decode_pose
from umci.stack.bits import Layout
from umci.stack.dcmac import HEADER as DCMAC_HEADER
from umci.stack.dcmac import DcMacFrame, DcMacType, encode_dcmac, inspect_dcmac
from umci.stack.deframer import Deframer
from umci.stack.frame import (
    Frame,
    Framing,
    decode_frame,
    encode_frame,
    frame_format,
    repair_single_bit,
    split_packet,
)
from umci.stack.image import Reassembly, image_from_object, make_image_object, split_trunks
from umci.stack.operator_pdu import (
    IMAGE_FLAGS,
    ORDER_CONTROL,
    OperatorPdu,
    decode_operator_pdu,
    encode_operator_pdu,
)
from umci.stack.operator_session import OperatorParams, OperatorSession
from umci.stack.orders import (
    ORDER_CLASSES,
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
    decode_order,
    encode_order,
)
from umci.stack.rov_pdu import INFO, MAX_TRUNK, TRUNK_INFO, RovPdu, decode_rov_pdu, encode_rov_pdu
from umci.stack.status import STATUS, RovStatus, decode_status, encode_status
from umci.zenoh_decoder import decode as zenoh_decode

CORPUS = Path(__file__).resolve().parent / "corpus"
#: Filled by DEBT's own seeds (valid streams and their prefixes), not by :func:`seeds`.
DEBT_TARGET = "debt"


class RoundTripError(AssertionError):
    """What decoded does not encode back to the same bytes (or to anything)."""


Target = Callable[[bytes], None]
#: name -> (target, the exceptions that are its decoder's refusal)
TARGETS: dict[str, tuple[Target, tuple[type[Exception], ...]]] = {}


def _target(
    name: str, refusals: tuple[type[Exception], ...] = (DecodeError,)
) -> Callable[[Target], Target]:
    def register(fn: Target) -> Target:
        TARGETS[name] = (fn, refusals)
        return fn

    return register


def prepare(name: str) -> None:
    """What target ``name`` loads before its first input: DEBT's kernels, which numba
    loads from its cache (or compiles, waiting for another process's compile) in up to
    tens of seconds, a time libFuzzer would otherwise blame on the first input (a
    21-second "slow unit" while another process compiled them)."""
    if name == DEBT_TARGET:
        from umci.codecs import debt as debt_codec

        debt_codec.warm_up()


def run_one(name: str, data: bytes) -> None:
    """Run target ``name`` on ``data``: its refusal passes, anything else propagates."""
    fn, refusals = TARGETS[name]
    with contextlib.suppress(*refusals):
        fn(data)


# --- helpers -------------------------------------------------------------------------


def _must(what: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args)`` where a refusal would be a bug: it becomes a RoundTripError."""
    try:
        return fn(*args, **kwargs)
    except (DecodeError, EncodeError) as exc:
        raise RoundTripError(f"{what}: {type(exc).__name__}: {exc}") from exc


def _same(what: str, got: object, expected: object) -> None:
    if got != expected:
        raise RoundTripError(f"{what}: re-encoded {got!r}, expected {expected!r}")


def _clear_reserved(data: bytes, layouts: Iterable[tuple[Layout, int]]) -> bytes:
    """``data`` with the reserved bits of each ``(layout, byte offset)`` set to zero."""
    out = bytearray(data)
    for layout, offset in layouts:
        bit = 0
        for f in layout.fields:
            if f.reserved:
                for b in range(bit, bit + f.bits):
                    out[offset + b // 8] &= ~(0x80 >> (b % 8)) & 0xFF
            bit += f.bits
    return bytes(out)


FRAMINGS = tuple(Framing)
FRAME_KINDS: tuple[Framing | str, ...] = (*FRAMINGS, "dcmac")


# --- frames --------------------------------------------------------------------------


@_target("frame")
def frame(data: bytes) -> None:
    """Byte 0 picks the framing (umci, paper, waframe, dcmac); the rest is one packet."""
    if not data:
        return
    kind, packet = FRAME_KINDS[data[0] % len(FRAME_KINDS)], data[1:]
    if kind == "dcmac":
        _dcmac(packet)
        return
    framing = Framing(kind)
    # Whatever a packet yields can be sent again: payload <= 255, 4-bit addresses.
    for found in split_packet(packet, framing, repair=True)[0]:
        _must("split_packet frame", encode_frame, found, framing)
    fixed = repair_single_bit(packet, framing)
    if fixed is not None:
        _must("repaired frame", decode_frame, fixed, framing)
    decoded = decode_frame(packet, framing)
    _same("frame", _must("frame", encode_frame, decoded, framing), packet)


def _dcmac(packet: bytes) -> None:
    decoded, _crc_ok = inspect_dcmac(packet)
    again = _must("dcmac", encode_dcmac, decoded)
    expected = bytearray(_clear_reserved(packet[:-2], [(DCMAC_HEADER, 1)]))
    if decoded.type is not DcMacType.DATA:
        expected[2] &= 0x8F  # the length bits are DATA's, unused (so ignored) in the others
    _same("dcmac", again[:-2], bytes(expected))
    _same("dcmac", _must("dcmac", inspect_dcmac, again), (decoded, True))


@_target("deframer")
def deframer(data: bytes) -> None:
    """Byte 0: framing and payload limit; byte 1: chunk size; then the stream."""
    if len(data) < 2:
        return
    framing = FRAMINGS[data[0] % len(FRAMINGS)]
    max_payload = (255, 100, 14, 0)[data[0] // len(FRAMINGS) % 4]
    chunk, stream = data[1] % 32 + 1, data[2:]
    chunked = Deframer(framing, max_payload=max_payload)
    frames = []
    for k in range(0, len(stream), chunk):
        frames += chunked.feed(stream[k : k + chunk])
    frames += chunked.idle()
    whole = Deframer(framing, max_payload=max_payload)
    _same("deframer: chunked vs whole", frames, whole.feed(stream) + whole.idle())
    _same("deframer: bytes held after idle", chunked.pending, 0)
    _same("deframer: frames counted", chunked.stats.frames, len(frames))
    fmt = frame_format(framing)
    sizes = sum(fmt.size(len(f.payload)) for f in frames)
    _same("deframer: every byte a frame's or skipped", sizes + chunked.stats.bytes_skipped,
          len(stream))  # fmt: skip
    for found in frames:
        if len(found.payload) > max_payload:
            raise RoundTripError(f"deframer: {len(found.payload)} bytes > {max_payload}")
        if _must("deframer frame", encode_frame, found, framing) not in stream:
            raise RoundTripError(f"deframer: {found!r} is not in the stream")


# --- PDUs ----------------------------------------------------------------------------


@_target("operator_pdu")
def operator_pdu(data: bytes) -> None:
    pdu = decode_operator_pdu(data)
    layouts = [(IMAGE_FLAGS, 0), (ORDER_CONTROL, 1), (pdu.order.LAYOUT, 2)]
    again = _must("operator_pdu", encode_operator_pdu, pdu)
    _same("operator_pdu", again, _clear_reserved(data, layouts))


@_target("rov_pdu")
def rov_pdu(data: bytes) -> None:
    pdu = decode_rov_pdu(data)
    status_len = 0 if pdu.status is None else STATUS.size
    layouts = [(INFO, 0), (TRUNK_INFO, INFO.size + status_len)]
    if status_len:
        layouts.append((STATUS, INFO.size))
    again = _must("rov_pdu", encode_rov_pdu, pdu)
    _same("rov_pdu", again, _clear_reserved(data, layouts))


@_target("status")
def status(data: bytes) -> None:
    decoded = decode_status(data)
    expected = _clear_reserved(data[: STATUS.size], [(STATUS, 0)])
    _same("status", _must("status", encode_status, decoded), expected)


@_target("order")
def order(data: bytes) -> None:
    """Byte 0's low nibble is the order type (OT); the body follows."""
    if not data:
        return
    decoded = decode_order(data[0] & 0x0F, data, 1)
    body = data[1 : 1 + decoded.LAYOUT.size]
    expected = _clear_reserved(body, [(decoded.LAYOUT, 0)])
    _same("order", _must("order", encode_order, decoded), expected)


@_target("image")
def image(data: bytes) -> None:
    """Byte 0 sets the trunk length; then records ``LT:1 index:7 | size | bytes``."""
    image_from_object(data)  # a whole object: CRC checked, DecodeError otherwise
    if not data:
        return
    trunk_len = data[0] % MAX_TRUNK + 1
    parts = Reassembly(trunk_len)
    pos = 1
    while pos + 2 <= len(data):
        head, size = data[pos], data[pos + 1]
        trunk, pos = data[pos + 2 : pos + 2 + size], pos + 2 + size
        try:
            parts.add(head & 0x7F, trunk, last=bool(head & 0x80))
        except DecodeError:
            continue
        if len(parts.prefix()) > parts.count * trunk_len:
            raise RoundTripError("image: prefix longer than the trunks received")
    if parts.complete:
        parts.image()


@_target(DEBT_TARGET)
def debt(data: bytes) -> None:
    """DEBT's decoder (imported here: numba's start-up is for this target only)."""
    from umci.codecs import debt as debt_codec

    debt_codec.decode(data)


# --- umci frame decode / encode ------------------------------------------------------

DECODE_FRAMINGS = ("auto", "umci", "paper", "waframe", "dcmac")
DIRECTIONS = ("auto", "op2rov", "rov2op")


@_target("frame_decode")
def frame_decode(data: bytes) -> None:
    """``umci frame decode HEX``: byte 0 picks --framing and --direction, the rest is HEX.

    Whatever decodes to a PDU is encoded back by ``umci frame encode`` and decodes to
    the same JSON (with a correct CRC).
    """
    if not data:
        return
    framing = DECODE_FRAMINGS[data[0] % len(DECODE_FRAMINGS)]
    direction = DIRECTIONS[data[0] // len(DECODE_FRAMINGS) % len(DIRECTIONS)]
    raw = parse_hex(data[1:].decode("utf-8", "replace"))
    obj = frame_to_json(raw, framing=framing, direction=direction)
    json.dumps(obj, allow_nan=False)
    if "error" in obj:
        return
    again = _must("frame_decode: encode", frame_from_json, obj)
    shown = _must(
        "frame_decode: decode again",
        frame_to_json,
        again,
        framing=obj["framing"],
        direction=obj.get("direction", "auto"),
    )
    _same("frame_decode", shown, {**obj, "crc_ok": True})


@_target("frame_encode", refusals=(EncodeError,))
def frame_encode(data: bytes) -> None:
    """``umci frame encode``: standard input as JSON. What encodes decodes, to the same bytes."""
    text = data.decode("utf-8", "replace")
    encoded = parse_json(text)
    given = json.loads(text)
    pdu = given.get("pdu")
    direction = given.get("direction") or (
        "auto" if pdu is None else "op2rov" if "order" in pdu else "rov2op"
    )
    framing = given.get("framing", "umci")
    shown = _must("frame_encode: decode", frame_to_json, encoded, framing, direction)
    if not shown["crc_ok"] or "error" in shown:
        raise RoundTripError(f"frame_encode: {encoded.hex()} decodes as {shown}")
    _same("frame_encode", _must("frame_encode: again", frame_from_json, shown), encoded)


# --- S2CR AT parser ------------------------------------------------------------------


@_target("s2cr_at")
def s2cr_at(data: bytes) -> None:
    """Byte 0 sets the chunk size; the rest is the modem's output."""
    if not data:
        return
    chunk, stream = data[0] % 16 + 1, data[1:]
    chunked = LineParser()
    items = []
    for k in range(0, len(stream), chunk):
        items += chunked.feed(stream[k : k + chunk])
        if chunked.pending > LINE_MAX + BURST_MAX + 2:
            raise RoundTripError(f"s2cr_at: {chunked.pending} bytes held")
    _same("s2cr_at: chunked vs whole", items, LineParser().feed(stream))
    for item in items:
        if isinstance(item, Received):
            limit = IM_MAX if item.kind == "RECVIM" else BURST_MAX
            if len(item.payload) > limit:
                raise RoundTripError(f"s2cr_at: {len(item.payload)}-byte {item.kind}")


# --- msgpack and frames on every key kind --------------------------------------------

SWARM = "twinbot"
ZENOH_KEYS: tuple[str, ...] = (
    keys.gpli_tx(SWARM, "operator", "rf0"),
    keys.gpli_rx(SWARM, "rov3", "rf0"),
    keys.gpli_state(SWARM, "rov3", "rf0"),
    keys.nav_pose(SWARM, "rov3"),
    keys.alive(SWARM, "rov3"),
    keys.simnet_alive(SWARM),
    keys.rov_status(SWARM, 3),
    keys.rov_image(SWARM, 3),
    *(keys.rov_cmd(SWARM, 3, command) for command in keys.Command),
    keys.simnet_events(SWARM),
    keys.simnet_stats(SWARM),
    keys.simnet_air(SWARM, "rf0", "rov3"),
    keys.simnet_heard(SWARM, "rf0", "rov3"),
    f"{keys.ROOT}/{SWARM}/not/a/umci/key",
    keys.rov_orders(SWARM, 3),
    keys.rov_events(SWARM, 3),
    keys.rov_commands(SWARM, 3),
    keys.camera_offered(SWARM, "rov3"),
)
_KINDS = {parsed.kind for parsed in map(keys.parse, ZENOH_KEYS) if parsed is not None}
if set(keys.KeyKind) != _KINDS:
    raise RuntimeError(f"no fuzzed key for {set(keys.KeyKind) - _KINDS}")


@_target("zenoh", refusals=())
def zenoh(data: bytes) -> None:
    """The ``zenoh`` CLI decoder: byte 0 picks the key (one of every kind), then the payload.

    It never raises and always prints one line of strict JSON.
    """
    if not data:
        return
    line = zenoh_decode(ZENOH_KEYS[data[0] % len(ZENOH_KEYS)], data[1:])
    if "\n" in line:
        raise RoundTripError(f"zenoh: {line!r} is more than one line")
    json.loads(line, parse_constant=_no_constant)


#: What the ``payloads`` target's byte 0 picks: a pose, or one of the commands.
PAYLOAD_KINDS: tuple[str | keys.Command, ...] = ("pose", *keys.Command)


@_target("payloads", refusals=(DecodeError, CommandError))
def payloads(data: bytes) -> None:
    """The msgpack (or JSON) payloads the processes themselves read, as they read them:
    byte 0 picks a ``<node>/nav/pose`` (the channel service) or a command carried out on
    a fresh operator session (the operator agent), then the payload."""
    if not data:
        return
    kind = PAYLOAD_KINDS[data[0] % len(PAYLOAD_KINDS)]
    if kind == "pose":
        decode_pose(data[1:])
        return
    assert isinstance(kind, keys.Command)
    session = OperatorSession(OperatorParams())
    reply = apply(session, kind, parse_payload(data[1:]), 0.0)
    if reply.get("ok") is not True:
        raise RoundTripError(f"payloads: {kind.value} answered {reply!r}")


def _no_constant(name: str) -> None:
    raise RoundTripError(f"zenoh: {name} is not JSON")


# --- seeds ---------------------------------------------------------------------------

#: The reference's vectors (docs/reference, tests/test_vectors.py).
STATUS_HEX = "897B00D3FFFA00877FEC0180"
VECTOR_FRAMES: dict[Framing | str, list[str]] = {
    Framing.PAPER: [
        "55070081 0AEC0005 8162AA",
        f"550E0C{STATUS_HEX}001705",
        f"5512CC{STATUS_HEX}8041424344A410",
    ],
    Framing.WAFRAME: ["55555507 00810AEC 00058162 43"],
    "dcmac": ["550F00020C73", "55100100 1DEF0B"],
}

ORDERS: tuple[Order, ...] = (
    NoOrder(),
    Move(10, -20, 0, 5, arm=True, mode=NavMode.STABILIZE),
    Move(-127, 127, -127, 127, disarm=True, mode=NavMode.UNKNOWN),
    KeepOrientation(360),
    HoldChannel(255),
    ImageSettings((10, 20, 300, 200), 3, mono=False, size_bytes=398),
    DisableKeepOrientation(),
    GoTo(1.5, -2.25, 3.0, 90),
    GoTo(-327.68, 327.67, 0.01, 0),
    ImageBurst((1 << 64) - 1),
    ImageBurst(0b1011),
    Sticks(1, -1, 127, -127),
)
STATUSES = (
    RovStatus(),
    RovStatus(False, 1, True, True, True, NavMode.GUIDED, 1.23, -0.45, 2.5, 270, -5, 12, True),
    RovStatus(x_m=-327.68, y_m=327.67, heading_deg=360, roll_deg=-180, pitch_deg=180),
)


def _operator_pdus() -> list[bytes]:
    return [
        encode_operator_pdu(OperatorPdu(o, oid=k & 1, eisn=k >> 1 & 1, rit=k % 64, pp=k % 3 == 0))
        for k, o in enumerate(ORDERS)
    ]


def _rov_pdus() -> list[bytes]:
    out = [encode_rov_pdu(RovPdu(s, itsn=k)) for k, s in enumerate(STATUSES)]
    trunks = split_trunks(make_image_object(bytes(range(200))), 80)
    out += [
        encode_rov_pdu(
            RovPdu(STATUSES[1] if k == 0 else None, k == 0, k == len(trunks) - 1, 1, False, k, t)
        )
        for k, t in enumerate(trunks)
    ]
    out.append(encode_rov_pdu(RovPdu(STATUSES[2], ci=True, trunk=bytes(MAX_TRUNK))))
    out.append(encode_rov_pdu(RovPdu(None, trunk=b"\x55" * MAX_TRUNK)))
    return out


def _frames(framing: Framing) -> list[bytes]:
    addressed = framing is Framing.UMCI
    out = []
    for k, payload in enumerate([b"", *_operator_pdus(), *_rov_pdus()]):
        src, dst = ((0, 1 + k % 14) if k % 2 else (1 + k % 14, 0)) if addressed else (None, None)
        out.append(encode_frame(Frame(payload, src, dst), framing))
    out += [bytes.fromhex(h) for h in VECTOR_FRAMES.get(framing, [])]
    return out


def _dcmac_frames() -> list[bytes]:
    return [
        encode_dcmac(DcMacFrame(DcMacType.SYNC, 0, 15, ack_mask=0b101)),
        encode_dcmac(DcMacFrame(DcMacType.RTS, 2, 0, ack_mask=3, size_bytes=58)),
        encode_dcmac(DcMacFrame(DcMacType.CTS, 0, 2, size_bytes=4094)),
        encode_dcmac(DcMacFrame(DcMacType.DATA, 2, 0, payload=_operator_pdus()[1])),
        encode_dcmac(DcMacFrame(DcMacType.DATA, 3, 0, payload=bytes(300))),
        *(bytes.fromhex(h) for h in VECTOR_FRAMES["dcmac"]),
    ]


def _all_frames() -> dict[Framing | str, list[bytes]]:
    found: dict[Framing | str, list[bytes]] = {f: _frames(f) for f in FRAMINGS}
    found["dcmac"] = _dcmac_frames()
    return found


def _streams() -> list[bytes]:
    """Deframer input: frames back to back, with noise, stray preambles and a cut."""
    umci = _frames(Framing.UMCI)
    return [
        b"".join(umci[:4]),
        b"\x00\x55\x55" + umci[5] + b"\xff" * 3 + umci[7] + umci[7][:5],
        umci[-1] + umci[-2][1:] + umci[-3],
    ]


def _s2cr_streams() -> list[bytes]:
    payload = b"ab\r\nRECVIM,\r\n,+++\x00"
    return [
        b"OK\r\nRECVIM,%d,2,3,ack,1500,-60,97,0.1," % len(payload) + payload + b"\r\n"
        b"DELIVEREDIM,2\r\nRECV,3,4,3,1620,-55,100,1200,0.0,xyz\r\nBUSY BACKOFF\r\n",
        b"RECVIM,bad\r\nOK\r\nERROR WRONG FORMAT\r\nFAILEDIM,4\r\n",
        b"RECV,%d,1,2,1620,-55,100,1200,0.0," % 64 + bytes(range(64)) + b"\r\n",
    ]


def _zenoh_payloads() -> list[tuple[int, bytes]]:
    def key(kind_key: str) -> int:
        return ZENOH_KEYS.index(kind_key)

    status_map = {
        "ready": True, "eoid": 0, "armed": False, "mode": "manual", "x_m": 1.5, "y_m": -0.5,
        "z_m": 2.0, "heading_deg": 90, "roll_deg": 0, "pitch_deg": 0, "recovered": False,
        "t": 12.5, "last_order": None,
    }  # fmt: skip
    order_update = {
        "ticket": 2, "order": {"type": "goto", "x_m": 3.0}, "state": "done", "reason": "",
        "t": 40.5,
    }  # fmt: skip
    offered = {"addr": 3, "sequence": 7, "t": 20.5, "png": b"\x89PNG", "debt": b"DEBT"}
    frame = _frames(Framing.UMCI)[2]
    return [
        (key(keys.gpli_tx(SWARM, "operator", "rf0")), frame),
        (key(keys.gpli_rx(SWARM, "rov3", "rf0")), _frames(Framing.UMCI)[-1]),
        (key(keys.gpli_state(SWARM, "rov3", "rf0")), msgpack.packb({"state": "up", "tx": 3})),
        (key(keys.nav_pose(SWARM, "rov3")), msgpack.packb({"x": 1.0, "y": 2.0, "z": 3.0})),
        (key(keys.rov_status(SWARM, 3)), msgpack.packb(status_map)),
        (key(keys.rov_image(SWARM, 3)), msgpack.packb({"png": b"\x89PNG", "size": 4})),
        (key(keys.rov_orders(SWARM, 3)), msgpack.packb(order_update)),
        (key(keys.rov_events(SWARM, 3)), msgpack.packb({"event": "link_lost", "t": 9.0})),
        (key(keys.rov_commands(SWARM, 3)), msgpack.packb({"command": "goto", "ok": False})),
        (key(keys.camera_offered(SWARM, "rov3")), msgpack.packb(offered)),
        (key(keys.rov_cmd(SWARM, 3, keys.Command.VELOCITY)), msgpack.packb({"x": 0.5})),
        (key(keys.rov_cmd(SWARM, 3, keys.Command.ARM)), msgpack.packb({"arm": True})),
        (key(keys.simnet_events(SWARM)), msgpack.packb({"event": "rx_lost", "t": 1.0})),
        (key(keys.simnet_air(SWARM, "rf0", "rov3")), frame),
        (key(keys.simnet_stats(SWARM)), msgpack.packb(msgpack.Timestamp(1, 2))),
        (key(keys.alive(SWARM, "rov3")), msgpack.packb([msgpack.ExtType(5, b"x"), 2**64 - 1])),
    ]


def _process_payloads() -> list[tuple[str | keys.Command, bytes]]:
    pose = msgpack.packb({"north_m": 1.0, "east_m": -2.0, "down_m": 3.0, "yaw_deg": 90.0})
    c = keys.Command
    return [
        ("pose", pose),
        (c.VELOCITY, msgpack.packb({"x": 0.5, "y": -0.25, "z": 0.0, "r": 1.0})),
        # Found by the fuzzer: a stick of 1.7e308 scaled to infinity (OverflowError).
        (c.VELOCITY, msgpack.packb({"x": 1.7e308, "y": -1e308, "z": 0.0, "r": 1.5})),
        (c.GOTO, b'{"x_m": 1.5, "y_m": -2.25, "z_m": 3, "heading_deg": 90}'),
        (c.KEEP_HEADING, msgpack.packb({"heading_deg": 180})),
        (c.KEEP_HEADING, msgpack.packb({"off": True})),
        (c.HOLD_CHANNEL, msgpack.packb({"seconds": 30})),
        (c.IMAGE_SETTINGS, msgpack.packb({"size_bytes": 800, "roi": [10, 20, 110, 120]})),
        (c.ARM, msgpack.packb({"arm": False})),
        (c.MODE, msgpack.packb({"mode": "depth_hold"})),
    ]


def _image_records(selector: int, obj: bytes, trunk_len: int) -> bytes:
    """An image target input: the selector, then every trunk of ``obj`` as a record."""
    trunks = split_trunks(obj, trunk_len)
    records = (
        bytes(((0x80 if k == len(trunks) - 1 else 0) | k, len(t))) + t for k, t in enumerate(trunks)
    )
    return bytes((selector,)) + b"".join(records)


def seeds() -> dict[str, list[bytes]]:
    """The seed inputs of every target but DEBT's, each with its selector byte."""
    frames = _all_frames()
    out: dict[str, list[bytes]] = {
        "frame": [
            bytes((FRAME_KINDS.index(kind),)) + data
            for kind, found in frames.items()
            for data in found
        ],
        "deframer": [bytes((k % 3, 7 * k + 1)) + s for k, s in enumerate(_streams())],
        "operator_pdu": _operator_pdus(),
        "rov_pdu": _rov_pdus(),
        "status": [encode_status(s) for s in STATUSES],
        "order": [bytes((o.TYPE,)) + encode_order(o) for o in ORDERS],
        "image": [
            _image_records(79, make_image_object(bytes(range(170))), 80),
            make_image_object(b"DEBT"),
        ],
        "frame_decode": [
            bytes((DECODE_FRAMINGS.index("auto"),)) + data.hex(" ").encode()
            for found in frames.values()
            for data in found[:8]
        ],
        "frame_encode": [
            json.dumps(frame_to_json(data)).encode()
            for found in frames.values()
            for data in found
            if "error" not in frame_to_json(data)
        ],
        "s2cr_at": [bytes((k * 5,)) + s for k, s in enumerate(_s2cr_streams())],
        "zenoh": [bytes((k,)) + p for k, p in _zenoh_payloads()],
        "payloads": [bytes((PAYLOAD_KINDS.index(k),)) + p for k, p in _process_payloads()],
    }
    missing = set(TARGETS) - set(out) - {DEBT_TARGET}
    if missing or set(ORDER_CLASSES) - {o.TYPE for o in ORDERS}:
        raise RuntimeError(f"no seeds for {missing or 'every order type'}")
    return out


def write_corpus(root: Path = CORPUS) -> dict[str, int]:
    """Rewrite ``root/<target>/`` from :func:`seeds`; files are named by their SHA-1."""
    counts = {}
    for name, inputs in seeds().items():
        folder = root / name
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.iterdir():
            old.unlink()
        for data in inputs:
            run_one(name, data)  # a seed that crashes its own target is a bug of the seeds
            (folder / hashlib.sha1(data).hexdigest()[:16]).write_bytes(data)
        counts[name] = len(list(folder.iterdir()))
    return counts


if __name__ == "__main__":
    for target_name, count in write_corpus().items():
        print(f"{target_name}: {count} seeds", file=sys.stderr)
