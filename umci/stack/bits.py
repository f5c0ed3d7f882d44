"""Declared field tables: the one place where a PDU's bits are laid out.

Every wire format of UMCI is a :class:`Layout`, a list of :class:`Field`\\ s read from
the most significant bit of the first byte onward (the original's "MSB-first
bitstream"). A field declares its width, whether it is signed, its byte order when
it is a whole little-endian integer (the original mixes endianness), and the bounds
of the values it may carry (DCCL's habit: a heading is 0..360 even though 9 bits hold
511). Packing checks every value against its bounds and names the field; unpacking
names the field and the byte offset of what does not fit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

from umci.errors import DecodeError, EncodeError


@dataclass(frozen=True)
class Field:
    """One field of a layout.

    ``name`` starting with ``_`` marks reserved bits: written as zero, ignored when
    read (the original leaves them unspecified, so a reader must not rely on them).
    ``lo``/``hi`` default to the full range of the width. ``little_endian`` is for
    byte-aligned 16-bit integers, which the original writes in x86 order.

    What follows from these (``reserved``, ``bounds``) is cached: every PDU packed or
    unpacked asks it of every field.
    """

    name: str
    bits: int
    signed: bool = False
    lo: int | None = None
    hi: int | None = None
    little_endian: bool = False

    @cached_property
    def reserved(self) -> bool:
        return self.name.startswith("_")

    @cached_property
    def bounds(self) -> tuple[int, int]:
        """The smallest and largest value the field may carry."""
        if self.signed:
            full = (-(1 << (self.bits - 1)), (1 << (self.bits - 1)) - 1)
        else:
            full = (0, (1 << self.bits) - 1)
        return (full[0] if self.lo is None else self.lo, full[1] if self.hi is None else self.hi)


def flag(name: str) -> Field:
    """A one-bit boolean."""
    return Field(name, 1)


def reserved(bits: int, tag: str = "") -> Field:
    """Bits the format leaves unused."""
    return Field(f"_reserved{tag}", bits)


class Layout:
    """A fixed-size sequence of fields packed MSB first; immutable once built."""

    def __init__(self, name: str, fields: list[Field]):
        self.name = name
        self.fields = tuple(fields)
        total = 0
        for f in self.fields:
            lo, hi = f.bounds
            if f.little_endian and (f.bits % 8 or total % 8):
                raise ValueError(f"{name}.{f.name}: a little-endian field must be whole bytes")
            full_lo, full_hi = Field(f.name, f.bits, f.signed).bounds
            if not full_lo <= lo <= hi <= full_hi:
                raise ValueError(f"{name}.{f.name}: bounds {lo}..{hi} do not fit {f.bits} bits")
            total += f.bits
        if total % 8:
            raise ValueError(f"{name}: {total} bits is not a whole number of bytes")
        self.size = total // 8
        self._offsets = self._field_offsets()

    def _field_offsets(self) -> dict[str, int]:
        """Byte offset of the first bit of each field (for error messages)."""
        offsets, bit = {}, 0
        for f in self.fields:
            offsets[f.name] = bit // 8
            bit += f.bits
        return offsets

    def pack(self, values: Mapping[str, int | bool]) -> bytes:
        """Pack ``values`` (one per non-reserved field); raise EncodeError if one does not fit."""
        acc = 0
        for f in self.fields:
            raw = 0
            if not f.reserved:
                try:
                    value = values[f.name]
                except KeyError:
                    raise EncodeError("missing", field=f"{self.name}.{f.name}") from None
                raw = self._to_raw(f, value)
            acc = (acc << f.bits) | raw
        return acc.to_bytes(self.size, "big")

    def _to_raw(self, f: Field, value: int | bool) -> int:
        if not isinstance(value, int):  # bool is an int: flags take True/False or 0/1
            raise EncodeError(f"{value!r} is not an integer", field=f"{self.name}.{f.name}")
        lo, hi = f.bounds
        if not lo <= value <= hi:
            raise EncodeError(
                f"{int(value)} is out of range {lo}..{hi}", field=f"{self.name}.{f.name}"
            )
        raw = int(value) & ((1 << f.bits) - 1)
        if f.little_endian:
            raw = int.from_bytes(raw.to_bytes(f.bits // 8, "big"), "little")
        return raw

    def unpack(self, data: bytes, offset: int = 0) -> dict[str, int]:
        """Read the layout at ``data[offset:]``; raise DecodeError if short or out of bounds."""
        end = offset + self.size
        if len(data) < end:
            raise DecodeError(
                f"{self.name} needs {self.size} bytes, only {max(len(data) - offset, 0)} left",
                field=self.name,
                offset=offset,
            )
        acc = int.from_bytes(data[offset:end], "big")
        shift = self.size * 8
        out: dict[str, int] = {}
        for f in self.fields:
            shift -= f.bits
            raw = (acc >> shift) & ((1 << f.bits) - 1)
            if f.reserved:
                continue
            if f.little_endian:
                raw = int.from_bytes(raw.to_bytes(f.bits // 8, "big"), "little")
            if f.signed and raw >> (f.bits - 1):
                raw -= 1 << f.bits
            lo, hi = f.bounds
            if not lo <= raw <= hi:
                raise DecodeError(
                    f"{raw} is out of range {lo}..{hi}",
                    field=f"{self.name}.{f.name}",
                    offset=offset + self._offsets[f.name],
                )
            out[f.name] = raw
        return out

    def describe(self) -> str:
        """The field table as Markdown, for the protocol spec."""
        rows = ["| bits | field | range |", "|---|---|---|"]
        for f in self.fields:
            lo, hi = f.bounds
            kind = (" LE" if f.little_endian else "") + (" signed" if f.signed else "")
            rng = "—" if f.reserved else f"{lo}..{hi}"
            rows.append(f"| {f.bits}{kind} | {f.name.lstrip('_')} | {rng} |")
        return "\n".join(rows)
