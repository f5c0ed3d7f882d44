"""``umci frame``: decode and encode single frames by hand, show the field tables, and make
the swarm key that authenticates frames (docs/security.md)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from umci.config.security import new_key, read_key_file, write_key_file
from umci.errors import DecodeError, EncodeError
from umci.frame_json import frame_from_json, frame_to_json
from umci.stack.frame_auth import COUNTER_LIMIT, AuthParams
from umci.stack.spec import render_markdown

#: Exit status when a frame parsed but its payload is not a valid PDU.
EXIT_BAD_PDU = 1


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci frame`` and its subcommands."""
    parser = subparsers.add_parser(
        "frame",
        help="decode or encode one frame (hex <-> JSON)",
        description="Decode a frame captured from a modem or a GPLI key, or build one by hand.",
    )
    sub = parser.add_subparsers(dest="frame_command", metavar="ACTION", required=True)

    decode = sub.add_parser(
        "decode",
        help="print a frame given in hex as one JSON object",
        description=(
            "Print the frame given in hex as one JSON object: framing, addresses, length, "
            "whether the CRC matches, and the PDU field by field. Spaces and colons in HEX "
            "are ignored; '-' reads one frame per line from standard input. Exit status 1 "
            "when the frame parses but its payload is not a valid PDU (the JSON then has "
            "an 'error')."
        ),
    )
    decode.add_argument("hex", metavar="HEX", help="the frame's bytes in hex, or '-'")
    decode.add_argument(
        "--framing",
        choices=["auto", "umci", "paper", "waframe", "dcmac"],
        default="auto",
        help="umci: 0x55, SRC|DST, length, payload, CRC; paper: the original "
        "VariableLengthPacket (no addresses); waframe: the original's 2021 frame (three "
        "0x55); dcmac: the original multi-node MAC; auto: the one whose CRC matches "
        "(default)",
    )
    decode.add_argument(
        "--direction",
        choices=["auto", "op2rov", "rov2op"],
        default="auto",
        help="which PDU the payload is; auto: from the addresses, else from its shape",
    )
    _add_key_options(decode)
    decode.add_argument(
        "--floor",
        type=_counter,
        metavar="N",
        help="with --key: the receiver's highest accepted counter of the frame's pair, "
        "for the verdict (default: a receiver that has accepted nothing of it)",
    )
    decode.set_defaults(func=_decode)

    encode = sub.add_parser(
        "encode",
        help="read one JSON object on standard input, print the frame in hex",
        description=(
            "Read a JSON object shaped like the output of 'umci frame decode' on standard "
            "input and print the frame's bytes in hex. 'length' and 'crc_ok' may be "
            "omitted; the CRC written is always correct. The direction is taken from "
            "'direction' or, when absent, from whether the PDU has an 'order' or a 'status'. "
            "With --key the frame is sealed at the 'auth' object's 'counter' (default 0)."
        ),
        epilog='example: echo \'{"src":0,"dst":1,"pdu":{"oid":1,"order":{"type":"move",'
        '"x":10}}}\' | umci frame encode',
    )
    _add_key_options(encode)
    encode.set_defaults(func=_encode)

    keygen = sub.add_parser(
        "keygen",
        help="write a fresh random swarm key to FILE (mode 0600)",
        description=(
            "Write 32 random bytes, in hex on one line, to a new FILE readable only by its "
            "owner: the key that every node of a swarm authenticates its frames with. An "
            "existing file is never overwritten. A scenario names the file; it never holds "
            "the key."
        ),
    )
    keygen.add_argument("file", metavar="FILE", type=Path, help="the key file to create")
    keygen.set_defaults(func=_keygen)

    layouts = sub.add_parser(
        "layouts",
        help="print the field table of every PDU",
        description="Print every declared field table (bits, name, allowed range) as Markdown.",
    )
    layouts.set_defaults(func=_layouts)


def _add_key_options(parser: argparse.ArgumentParser) -> None:
    defaults = AuthParams(bytes(16))
    parser.add_argument(
        "--key",
        type=Path,
        metavar="FILE",
        help="the swarm key file (umci frame keygen): the payload is PDU, CTR and TAG",
    )
    parser.add_argument(
        "--tag-bytes",
        type=int,
        default=defaults.tag_bytes,
        metavar="N",
        help=f"with --key: bytes of the tag (default {defaults.tag_bytes})",
    )
    parser.add_argument(
        "--counter-bytes",
        type=int,
        default=defaults.counter_bytes,
        metavar="N",
        help=f"with --key: bytes of the counter on the air (default {defaults.counter_bytes})",
    )


def _counter(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < COUNTER_LIMIT:
        raise argparse.ArgumentTypeError(f"{text!r} is not a counter 0..{COUNTER_LIMIT - 1}")
    return value


def auth_params(args: argparse.Namespace) -> AuthParams | None:
    """The authentication that ``--key``, ``--tag-bytes`` and ``--counter-bytes`` ask for."""
    if args.key is None:
        return None
    return AuthParams(
        read_key_file(args.key), tag_bytes=args.tag_bytes, counter_bytes=args.counter_bytes
    )


def parse_hex(text: str) -> bytes:
    """The bytes written in ``text`` (spaces, colons and a leading ``0x`` ignored).

    DecodeError when it is not hexadecimal or holds no byte at all: an empty argument
    is a mistake (an unset shell variable, a blank capture line), not an empty frame.
    """
    cleaned = "".join(text.replace(":", " ").split())
    if cleaned.lower().startswith("0x"):
        cleaned = cleaned[2:]
    if not cleaned:
        raise DecodeError("no bytes given", field="HEX")
    try:
        return bytes.fromhex(cleaned)
    except ValueError:
        raise DecodeError(f"{text.strip()!r} is not hexadecimal", field="HEX") from None


def parse_json(text: str, auth: AuthParams | None = None) -> bytes:
    """The frame that the JSON object in ``text`` describes; EncodeError says what is wrong.

    The standard library's parser raises more than ``JSONDecodeError`` on hostile
    text: ``RecursionError`` past ~1,000 levels of nesting and ``ValueError`` for an
    integer of more than 4,300 digits; each is one line here, like any bad input.
    """
    try:
        obj = json.loads(text)
    except RecursionError:
        raise EncodeError("standard input is nested too deeply to be a frame") from None
    except ValueError as exc:  # JSONDecodeError is one
        raise EncodeError(f"standard input is not JSON: {exc}") from None
    return frame_from_json(obj, auth)


def _decode(args: argparse.Namespace) -> int:
    if args.hex == "-":
        lines = [line for line in sys.stdin.read().splitlines() if line.strip()]
        if not lines:
            raise DecodeError("standard input holds no frame", field="HEX")
    else:
        lines = [args.hex]
    auth = auth_params(args)
    status = 0
    for line in lines:
        obj = frame_to_json(
            parse_hex(line),
            framing=args.framing,
            direction=args.direction,
            auth=auth,
            floor=args.floor,
        )
        print(json.dumps(obj))
        if "error" in obj:
            status = EXIT_BAD_PDU
    return status


def _encode(args: argparse.Namespace) -> int:
    print(parse_json(sys.stdin.read(), auth_params(args)).hex())
    return 0


def _keygen(args: argparse.Namespace) -> int:
    write_key_file(args.file, new_key())
    print(f"wrote a new swarm key to {args.file} (mode 0600)", file=sys.stderr)
    return 0


def _layouts(args: argparse.Namespace) -> int:
    print(render_markdown(), end="")
    return 0
