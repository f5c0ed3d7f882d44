"""Declared field tables: the one place where a PDU's bits and values are laid out.

Every wire format of UMCI is a :class:`Layout`, a list of :class:`Field`\\ s read from
the most significant bit of the first byte onward (the original's "MSB-first
bitstream"). A field declares its width, whether it is signed, its byte order when
it is a whole little-endian integer (the original mixes endianness), and the bounds
of the values it may carry (DCCL's habit: a heading is 0..360 even though 9 bits hold
511). Packing checks every value against its bounds and names the field; unpacking
names the field and the byte offset of what does not fit.

A field also says where its value lives in the PDU's frozen dataclass and how it
looks there: the attribute (``x_cm`` travels for ``x_m``), the scale between the two
(:data:`CENTIMETRES`), the enum it is read as, and its :class:`Form` (a flag, a
header bit, a bitset). So :meth:`Layout.pack_object` and :meth:`Layout.read` map a
dataclass to bits and back with no mapper of its own, and the JSON codec of ``umci
frame`` (:mod:`umci.frame_json`) and the command validators (:mod:`umci.agents.commands`)
are derived from the same table: a new field is one line here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum, IntEnum
from functools import cached_property
from typing import Any

from umci.errors import DecodeError, EncodeError


class Form(Enum):
    """How the PDU's attribute holds a field's value, and so how JSON shows it."""

    #: an int (a float in the field's unit when it has a :class:`Scale`; an enum member
    #: when it has an enum, shown by its lower-case name)
    NUMBER = "number"
    #: a bool with a meaning of its own (armed, mono); JSON ``true``/``false``
    FLAG = "flag"
    #: a bool that is a protocol header bit (IC, CLO, FT...); JSON 0/1, as the bit it is
    BIT = "bit"
    #: an int whose bit k says "k is in"; JSON the list of such k
    BITSET = "bitset"
    #: no attribute: the PDU's codec computes it (an order type, a length)
    COMPUTED = "computed"


@dataclass(frozen=True)
class Scale:
    """Wire steps per unit of the attribute: the wire's 100 centimetres carry one metre."""

    per_unit: int
    unit: str

    def from_wire(self, raw: int) -> float:
        """The attribute's value of ``raw`` wire steps."""
        return raw / self.per_unit

    def steps(self, value: float, bounds: tuple[int, int]) -> int:
        """``value`` in wire steps, rounded; one below ``bounds`` when it is far out of
        them, so that the bounds check refuses it with the value as given.

        The units are bounded before scaling: 1e307 m scales to inf, which round()
        cannot take, and math.isfinite() cannot take an int of 400 digits.
        """
        lo, hi = bounds
        near = lo / self.per_unit - 1 <= value <= hi / self.per_unit + 1
        return round(value * self.per_unit) if near else lo - 1


#: Positions travel as int16 centimetres of metres.
CENTIMETRES = Scale(100, "m")


@dataclass(frozen=True)
class Field:
    """One field of a layout.

    ``name`` starting with ``_`` marks reserved bits: written as zero, ignored when
    read (the original leaves them unspecified, so a reader must not rely on them).
    ``lo``/``hi`` default to the full range of the width. ``little_endian`` is for
    byte-aligned 16-bit integers, which the original writes in x86 order.

    ``attr`` is the dataclass attribute that holds the value (the name by default;
    JSON uses the same name), ``item`` its index when the attribute is a tuple
    (ImageSettings' ``roi``), ``scale`` what one unit of the attribute is on the wire,
    ``enum`` the IntEnum the attribute holds.

    What follows from these (``reserved``, ``bounds``...) is cached: every PDU packed
    or unpacked asks it of every field.
    """

    name: str
    bits: int
    signed: bool = False
    lo: int | None = None
    hi: int | None = None
    little_endian: bool = False
    attr: str = ""
    item: int | None = None
    scale: Scale | None = None
    enum: type[IntEnum] | None = None
    form: Form = Form.NUMBER

    @cached_property
    def reserved(self) -> bool:
        return self.name.startswith("_")

    @cached_property
    def attribute(self) -> str:
        """The dataclass attribute (and JSON name) that carries the value."""
        return self.attr or self.name

    @cached_property
    def bounds(self) -> tuple[int, int]:
        """The smallest and largest value the field may carry."""
        if self.signed:
            full = (-(1 << (self.bits - 1)), (1 << (self.bits - 1)) - 1)
        else:
            full = (0, (1 << self.bits) - 1)
        return (full[0] if self.lo is None else self.lo, full[1] if self.hi is None else self.hi)

    def to_wire(self, value: Any, layout: str) -> int:
        """The wire value of a scaled attribute's ``value``, rounded; EncodeError if
        the field cannot carry it (the packer checks the bounds of the others)."""
        if self.scale is None:
            raise TypeError(f"{layout}.{self.name} has no scale")
        per, unit = self.scale.per_unit, self.scale.unit
        lo, hi = self.bounds
        where = f"{layout}.{self.attribute}"
        finite = isinstance(value, int | float) and not isinstance(value, bool)
        if not finite or (isinstance(value, float) and not math.isfinite(value)):
            raise EncodeError(f"{value!r} is not a finite number of {unit}", field=where)
        wire = self.scale.steps(value, self.bounds)
        if not lo <= wire <= hi:
            raise EncodeError(
                f"{value} {unit} is out of range {lo / per}..{hi / per} {unit}", field=where
            )
        return wire

    @cached_property
    def from_wire(self) -> Callable[[int], Any] | None:
        """What turns a wire value into the attribute's (None: the int itself)."""
        if self.scale is not None:
            return self.scale.from_wire
        if self.enum is not None:
            return self.enum
        if self.form in (Form.FLAG, Form.BIT):
            return bool
        return None


def flag(name: str) -> Field:
    """A one-bit boolean with a meaning of its own (JSON true/false)."""
    return Field(name, 1, form=Form.FLAG)


def bit(name: str) -> Field:
    """A one-bit protocol header bit held as a bool (JSON 0/1)."""
    return Field(name, 1, form=Form.BIT)


def reserved(bits: int, tag: str = "") -> Field:
    """Bits the format leaves unused."""
    return Field(f"_reserved{tag}", bits)


@dataclass(frozen=True)
class Rule:
    """A condition across fields that bounds alone cannot say (an ROI's corners in order).

    ``broken`` gets the wire values and returns what is wrong, or None; the error
    names ``attr``, the attribute the condition is about. ``doc`` says the condition
    for people (the command table of ``docs/runtime.md``).
    """

    attr: str
    broken: Callable[[Mapping[str, int]], str | None]
    doc: str


class Layout:
    """A fixed-size sequence of fields packed MSB first; immutable once built."""

    def __init__(self, name: str, fields: list[Field], rules: tuple[Rule, ...] = ()):
        self.name = name
        self.fields = tuple(fields)
        self.rules = rules
        total = 0
        for f in self.fields:
            lo, hi = f.bounds
            if f.little_endian and (f.bits % 8 or total % 8):
                raise ValueError(f"{name}.{f.name}: a little-endian field must be whole bytes")
            full_lo, full_hi = Field(f.name, f.bits, f.signed).bounds
            if not full_lo <= lo <= hi <= full_hi:
                raise ValueError(f"{name}.{f.name}: bounds {lo}..{hi} do not fit {f.bits} bits")
            if f.enum is not None and not set(range(lo, hi + 1)) <= {m.value for m in f.enum}:
                # A value in bounds must decode: a DecodeError, never the enum's ValueError.
                raise ValueError(f"{name}.{f.name}: {f.enum.__name__} lacks values of {lo}..{hi}")
            total += f.bits
        if total % 8:
            raise ValueError(f"{name}: {total} bits is not a whole number of bytes")
        self.size = total // 8
        self._offsets = self._field_offsets()
        #: the fields as :meth:`read` and :meth:`pack_object` use them, looked up once
        self._computed = tuple(f.name for f in self.fields if f.form is Form.COMPUTED)
        self._plain = tuple(f for f in self.values if f.item is None)
        #: attribute -> the fields of its items, in item order (tuple attributes)
        self.items: dict[str, tuple[Field, ...]] = {}
        for f in sorted((f for f in self.fields if f.item is not None), key=lambda f: f.item or 0):
            self.items[f.attribute] = (*self.items.get(f.attribute, ()), f)

    @cached_property
    def values(self) -> tuple[Field, ...]:
        """The fields an attribute carries (not reserved, not computed), in wire order."""
        return tuple(f for f in self.fields if not f.reserved and f.form is not Form.COMPUTED)

    def field(self, attribute: str) -> Field:
        """The field that carries ``attribute`` (the first item's, for a tuple)."""
        return next(f for f in self.values if f.attribute == attribute)

    def _field_offsets(self) -> dict[str, int]:
        """Byte offset of the first bit of each field (for error messages)."""
        offsets, bit = {}, 0
        for f in self.fields:
            offsets[f.name] = bit // 8
            bit += f.bits
        return offsets

    def pack(self, values: Mapping[str, int | bool]) -> bytes:
        """Pack ``values`` (one per non-reserved field); raise EncodeError if one does not fit."""
        return self._pack(values, None)

    def pack_object(self, obj: object, **computed: int) -> bytes:
        """Pack the attributes of ``obj`` (a PDU's dataclass) and the ``computed`` fields."""
        return self._pack(self._wire_values(obj, computed, None), None)

    def problems(self, obj: object, **computed: int) -> list[EncodeError]:
        """Every reason :meth:`pack_object` would refuse ``obj`` (it raises the first)."""
        found: list[EncodeError] = []
        self._pack(self._wire_values(obj, computed, found), found)
        return found

    def _wire_values(
        self, obj: object, computed: Mapping[str, int], problems: list[EncodeError] | None
    ) -> dict[str, Any]:
        """The wire value of each field of ``obj``; an error is raised, or with
        ``problems`` collected (and the field left out)."""
        values: dict[str, Any] = dict(computed)
        for attribute, items in self.items.items():
            seq = getattr(obj, attribute)
            if isinstance(seq, tuple | list) and len(seq) == len(items):
                values.update((f.name, v) for f, v in zip(items, seq, strict=True))
                continue
            names = ", ".join(f.name for f in items)
            error = EncodeError(f"{seq!r} is not ({names})", field=f"{self.name}.{attribute}")
            if problems is None:
                raise error
            problems.append(error)
        for f in self._plain:
            value = getattr(obj, f.attribute)
            if f.scale is None:
                values[f.name] = value
            else:
                try:
                    values[f.name] = f.to_wire(value, self.name)
                except EncodeError as error:
                    if problems is None:
                        raise
                    problems.append(error)
        return values

    def _pack(self, values: Mapping[str, Any], problems: list[EncodeError] | None) -> bytes:
        """Pack ``values``; an error is raised, or with ``problems`` collected (a field
        missing from ``values`` is then one whose error is already collected)."""
        acc = 0
        for f in self.fields:
            raw = 0
            if not f.reserved and (problems is None or f.name in values):
                try:
                    raw = self._to_raw(f, values)
                except EncodeError as error:
                    if problems is None:
                        raise
                    problems.append(error)
            acc = (acc << f.bits) | raw
        if not problems:
            self._check_rules(values, EncodeError, problems=problems)
        return acc.to_bytes(self.size, "big")

    def _to_raw(self, f: Field, values: Mapping[str, Any]) -> int:
        if f.name not in values:
            raise EncodeError("missing", field=f"{self.name}.{f.name}")
        value = values[f.name]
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

    def _check_rules(
        self,
        raws: Mapping[str, int],
        error: type[EncodeError] | type[DecodeError],
        offset: int = 0,
        problems: list[EncodeError] | None = None,
    ) -> None:
        for rule in self.rules:
            problem = rule.broken(raws)
            if problem is None:
                continue
            where = f"{self.name}.{rule.attr}"
            if error is DecodeError:
                raise DecodeError(problem, field=where, offset=offset)
            if problems is None:
                raise EncodeError(problem, field=where)
            problems.append(EncodeError(problem, field=where))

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
        self._check_rules(out, DecodeError, offset)
        return out

    def read(self, data: bytes, offset: int = 0) -> dict[str, Any]:
        """The layout at ``data[offset:]`` as attribute values (computed fields as ints,
        by field name): the keyword arguments of the PDU's dataclass."""
        raw = self.unpack(data, offset)
        out: dict[str, Any] = {name: raw[name] for name in self._computed}
        for f in self._plain:
            value, convert = raw[f.name], f.from_wire
            out[f.attribute] = value if convert is None else convert(value)
        for attribute, items in self.items.items():
            out[attribute] = tuple(
                raw[f.name] if f.from_wire is None else f.from_wire(raw[f.name]) for f in items
            )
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
