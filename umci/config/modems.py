"""Modems: the physics of each kind, the built-in catalogue, and a scenario's table.

A :class:`ModemModel` is what the simulator's channel and the protocol's sizing know
about one kind of modem; the stack reads the part it needs as a
:class:`~umci.stack.topology.LinkModel` (:meth:`ModemModel.link_model`). A scenario's
``modems:`` entries are merged over :data:`MODEM_CATALOGUE` before validation
(:func:`merge_modems`), so that a merged entry is validated as a whole.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator

from umci.config.fields import (
    Flag,
    LocatedError,
    Model,
    NonNegativeFloat,
    NotAFlag,
    PositiveFloat,
    PositiveInt,
)
from umci.expr import compile_expr
from umci.stack.frame import MAX_PAYLOAD
from umci.stack.topology import JITTER_BOUND_SIGMAS, LinkModel

#: Beam attenuation of blue light in clear ocean water (1/m), and its growth per NTU.
CLEAR_WATER_ATTENUATION_PER_M = 0.05
TURBIDITY_ATTENUATION = 0.2


class Medium(str, enum.Enum):
    """What carries a link's bits: it decides the physics the simulator applies."""

    ACOUSTIC = "acoustic"
    RF = "rf"
    OPTICAL = "optical"


class GilbertElliott(Model):
    """Bit errors in bursts: the two-state channel of Gilbert (1960) and Elliott (1963).

    The channel a receiver hears is, at each bit, in a good state or a bad one, and
    moves between them as a Markov chain, one step per bit period: from good to bad
    with probability p, from bad back to good with probability r. A bit is wrong
    with probability ``good_ber`` in the good state (Elliott's addition; Gilbert's
    good state was error-free) and ``bad_ber`` in the bad one. A burst is one stay in
    the bad state: it lasts 1/r bits on average (``mean_burst_bits``), and holds
    ``bad_ber`` x 1/r errors on average.

    The modem's ``ber`` is the long-run rate, the one a long measurement sees:
    ber = pi x bad_ber + (1 - pi) x good_ber, with pi = p / (p + r) the share of time
    in the bad state. So a scenario states the rate (and ``umci sim --ber`` changes
    it) in the same terms for both error models, and the chain follows from it:
    r = 1 / mean_burst_bits, pi = (ber - good_ber) / (bad_ber - good_ber),
    p = r x pi / (1 - pi). A rate below ``good_ber`` or above what bursts of that
    length can give (pi at most L / (L + 1), where p reaches 1) has no chain.
    """

    #: Mean length of a burst (a stay in the bad state), in bits; at least one.
    mean_burst_bits: Annotated[float, NotAFlag, Field(ge=1)]
    #: Probability that a bit is wrong in the bad state: 0.5 is a receiver that has
    #: lost the signal and reads noise.
    bad_ber: Annotated[float, NotAFlag, Field(gt=0, le=1)] = 0.5
    #: Probability that a bit is wrong in the good state (0: Gilbert's model).
    good_ber: Annotated[float, NotAFlag, Field(ge=0, lt=1)] = 0.0

    @model_validator(mode="after")
    def _bad_is_worse(self) -> GilbertElliott:
        """The bad state must err more: else a burst is no burst, and with equal rates
        the long-run rate would fix no share of bad time."""
        if self.good_ber >= self.bad_ber:
            raise LocatedError(
                f"good_ber must be below bad_ber ({self.bad_ber:g}): the bad state is the "
                "one that errs more",
                ("good_ber",),
                self.good_ber,
            )
        return self

    @property
    def max_ber(self) -> float:
        """The highest long-run rate: the bad state for L / (L + 1) of the time (p = 1)."""
        length = self.mean_burst_bits
        return self.good_ber + (self.bad_ber - self.good_ber) * length / (length + 1)

    def refusal(self, ber: float) -> str | None:
        """Why no chain of these bursts has the long-run rate ``ber``, or None if one has."""
        if ber < self.good_ber:
            return (
                f"a bit error rate of {ber:g} is below good_ber ({self.good_ber:g}): "
                "the good state alone errs more often"
            )
        if ber > self.max_ber:
            return (
                f"a bit error rate of {ber:g} is more than bursts of "
                f"{self.mean_burst_bits:g} bits at bad_ber {self.bad_ber:g} can give: at most "
                f"{self.max_ber:.6g} (bad_ber for L / (L + 1) of the time, L = mean_burst_bits)"
            )
        return None

    def transitions(self, ber: float) -> tuple[float, float]:
        """(p, r): the per-bit probabilities of entering and of leaving the bad state
        that give the long-run rate ``ber``. A rate without a chain (a distance where
        an expression leaves the window :meth:`refusal` describes) gets its nearest
        end: no bad state below ``good_ber``, p = 1 above :attr:`max_ber`."""
        leave = 1.0 / self.mean_burst_bits
        share = (ber - self.good_ber) / (self.bad_ber - self.good_ber)
        share = min(max(share, 0.0), 1.0 / (1.0 + leave))
        return min(leave * share / (1.0 - share), 1.0), leave


class ModemModel(Model):
    """The channel model of one kind of modem, as the simulator and the GLL use it.

    The fields follow the original simulator's custom device and channel
    (``reference/original-umci.md`` §5.2): airtime from the bit rate, a fixed
    intrinsic delay before each transmission, jitter, propagation time per metre,
    a range window outside which nothing is received, and a bit error rate, whose
    errors fall independently of each other (the original's model) or in bursts
    (``bursts``).
    """

    medium: Medium
    bit_rate_bps: PositiveFloat
    intrinsic_delay_ms: NonNegativeFloat
    jitter_ms: NonNegativeFloat = 0.0
    #: How much a transmission's latency jitter follows the modem's previous one: the
    #: jitters are an AR(1) process of this lag-one correlation, each still of
    #: deviation ``jitter_ms``. 0: independent, the original simulator's model.
    jitter_correlation: Annotated[float, NotAFlag, Field(ge=0, lt=1)] = 0.0
    propagation_ms_per_m: NonNegativeFloat
    min_range_m: NonNegativeFloat = 0.0
    max_range_m: PositiveFloat
    #: A constant in [0, 1] or an expression of the distance ``m`` in metres: the
    #: long-run bit error rate, whichever way the errors fall.
    ber: float | str = 0.0
    #: None: bit errors independent of each other, as the original simulator drew
    #: them; else they come in bursts, from a Gilbert-Elliott channel.
    bursts: GilbertElliott | None = None
    #: 2048 B is the original simulator's default TX FIFO.
    tx_fifo_bytes: PositiveInt = 2048
    half_duplex: Flag = True
    #: Largest frame payload: the frame's length byte.
    mtu_bytes: Annotated[int, NotAFlag, Field(ge=1, le=MAX_PAYLOAD)] = MAX_PAYLOAD
    #: The device does its own medium access (EvoLogics), so UMCI's TDMA only paces it.
    own_mac: Flag = False
    #: Bytes the modem needs after each packet and sends with it (the S100's CR LF).
    terminator_bytes: Annotated[int, NotAFlag, Field(ge=0, le=8)] = 0
    #: Water turbidity (NTU): shortens an optical link's range (see effective_max_range_m).
    turbidity_ntu: NonNegativeFloat = 0.0
    #: The rate its driver feeds it a packet over the serial line, when the modem sends
    #: only once the packet's terminator has arrived and that feeding takes a while
    #: (a slow serial line, or a driver that paces every byte at the air rate, as the
    #: original S100 driver did; None: the packet is handed over at once, as
    #: ``umci link s100`` does when it fits the TX FIFO). A TDMA slot allows for it.
    feed_bps: PositiveFloat | None = None

    @property
    def jitter_bound_ms(self) -> float:
        """The most a modem's latency strays from its typical value (the simulator draws
        jitter within it): as :attr:`~umci.stack.topology.LinkModel.jitter_bound_ms`."""
        return JITTER_BOUND_SIGMAS * self.jitter_ms

    @property
    def effective_max_range_m(self) -> float:
        """The range the medium allows: ``max_range_m``, shortened by turbidity for light.

        Light's beam attenuation grows with turbidity, about c = 0.05 + 0.2 NTU per
        metre from clear ocean to turbid coastal water, and an optical link's range
        scales with 1 / c: ``max_range_m`` holds in clear water, half of it at
        0.25 NTU, a tenth at 2.25 NTU.
        """
        if self.medium is not Medium.OPTICAL or not self.turbidity_ntu:
            return self.max_range_m
        clear = CLEAR_WATER_ATTENUATION_PER_M
        return self.max_range_m * clear / (clear + TURBIDITY_ATTENUATION * self.turbidity_ntu)

    @field_validator("ber", mode="before")
    @classmethod
    def _ber_shape(cls, value: object) -> float | str:
        """Accept a number or an expression that compiles; the range is checked later."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ValueError(
                "ber must be a number in [0, 1] or an expression of the distance m in metres"
            )
        if isinstance(value, str):
            compile_expr(value)
            return value
        return float(value)

    @model_validator(mode="after")
    def _check_ranges(self) -> ModemModel:
        """The range window must be a window and the BER a probability over all of it."""
        if self.max_range_m < self.min_range_m:
            raise LocatedError(
                f"max_range_m must not be below min_range_m ({self.min_range_m:g} m)",
                ("max_range_m",),
                self.max_range_m,
            )
        ber = self.ber_function()
        # Sampled, not proven: enough to catch a sign error or a unit slip.
        for distance in (0.0, self.max_range_m / 2, self.max_range_m):
            try:
                rate = ber(distance)
            except (ArithmeticError, ValueError) as exc:
                raise LocatedError(
                    f"bit error rate cannot be evaluated at m = {distance:g}: {exc}",
                    ("ber",),
                    self.ber,
                ) from None
            if not 0.0 <= rate <= 1.0:  # also false for NaN
                raise LocatedError(
                    f"bit error rate must be in [0, 1] at every distance, "
                    f"but is {rate:g} at m = {distance:g}",
                    ("ber",),
                    self.ber,
                )
            refusal = None if self.bursts is None else self.bursts.refusal(rate)
            if refusal is not None:
                where = f" (at m = {distance:g})" if isinstance(self.ber, str) else ""
                raise LocatedError(refusal + where, ("ber",), self.ber)
        return self

    def ber_function(self) -> Callable[[float], float]:
        """The bit error rate as a function of distance in metres.

        Compiles the expression on each call: call it once per modem and keep it.
        """
        if isinstance(self.ber, str):
            return compile_expr(self.ber)
        constant = self.ber
        return lambda _distance_m: constant

    def link_model(self) -> LinkModel:
        """The part of this model the protocol stack sizes frames, slots and waits from.

        Built on each call, not cached: a model copied with other values
        (``model_copy(update=...)``, as ``umci sim --ber`` does) must not keep the
        original's.
        """
        return LinkModel(
            bit_rate_bps=self.bit_rate_bps,
            intrinsic_delay_ms=self.intrinsic_delay_ms,
            jitter_ms=self.jitter_ms,
            propagation_ms_per_m=self.propagation_ms_per_m,
            max_range_m=self.max_range_m,
            effective_max_range_m=self.effective_max_range_m,
            tx_fifo_bytes=self.tx_fifo_bytes,
            mtu_bytes=self.mtu_bytes,
            terminator_bytes=self.terminator_bytes,
            feed_bps=self.feed_bps,
        )


#: Built-in modems, from the design's table and the reference §5.4. A scenario's
#: ``modems:`` entries are merged over these (``base:`` names the one to start from).
MODEM_CATALOGUE: Mapping[str, ModemModel] = MappingProxyType(
    {
        # The S100 RF modem of the MERBOTS experiment (the paper's values).
        "s100": ModemModel(
            medium=Medium.RF,
            bit_rate_bps=1900,
            intrinsic_delay_ms=85.28,
            jitter_ms=13.2,
            # The speed of light: 1 / 3e8 m/s = 3.336e-9 s/m = 3.336e-6 ms/m. The
            # design's table says "3.3e-9 ms/m", which is the value in seconds per metre.
            propagation_ms_per_m=3.336e-6,
            min_range_m=0.5,
            max_range_m=5,
            ber=0.0,
            tx_fifo_bytes=500,
            half_duplex=True,
            mtu_bytes=MAX_PAYLOAD,
            own_mac=False,
            terminator_bytes=2,
        ),
        # EvoLogics S2CR acoustic modem, burst data mode; it runs its own medium access.
        "s2cr-burst": ModemModel(
            medium=Medium.ACOUSTIC,
            bit_rate_bps=1620,
            intrinsic_delay_ms=443,
            jitter_ms=413,
            propagation_ms_per_m=0.67,  # sound in water, about 1500 m/s
            min_range_m=0,
            max_range_m=3500,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=MAX_PAYLOAD,
            own_mac=True,
        ),
        # The same modem, messages carried on D-MAC acknowledgements: slow, and an
        # instant message holds at most 64 bytes.
        "s2cr-ack": ModemModel(
            medium=Medium.ACOUSTIC,
            bit_rate_bps=100,
            intrinsic_delay_ms=443,
            jitter_ms=444,
            propagation_ms_per_m=0.67,
            min_range_m=0,
            max_range_m=3500,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=64,
            own_mac=True,
        ),
        # Blue-light optical modem: fast and short, less in turbid water.
        "vlc": ModemModel(
            medium=Medium.OPTICAL,
            bit_rate_bps=1_000_000,
            intrinsic_delay_ms=0.1,
            jitter_ms=0.05,
            propagation_ms_per_m=4.4e-6,  # light in water, n = 1.33: 2.25e8 m/s
            min_range_m=0,
            max_range_m=20,
            ber=0.0,
            tx_fifo_bytes=2048,
            half_duplex=True,
            mtu_bytes=MAX_PAYLOAD,
            own_mac=False,
        ),
    }
)


# ---------------------------------------------------------------------------------------
# A scenario's modem table, resolved over the catalogue (before field validation, on
# raw data)


def resolve_modems(data: dict[Any, Any]) -> dict[Any, Any]:
    """Raw scenario ``data`` with its modem table merged over the catalogue and each
    link given its modem's medium. Malformed parts are left as they are, for field
    validation to report."""
    entries = {} if data.get("modems") is None else data["modems"]
    if not isinstance(entries, dict):
        return data
    resolved = {**data, "modems": _merge_modems(entries, _modem_names(data.get("links")))}
    if "links" in data:
        resolved["links"] = _with_media(data["links"], resolved["modems"])
    return resolved


def _modem_names(links: object) -> list[str]:
    """The modem names the (raw) links use, in order; malformed entries are skipped."""
    if not isinstance(links, list):
        return []
    return [
        link["modem"]
        for link in links
        if isinstance(link, dict) and isinstance(link.get("modem"), str)
    ]


def _merge_modems(entries: dict[Any, Any], used: list[str]) -> dict[Any, Any]:
    """The file's modem entries merged over their bases, plus the built-ins ``used``."""
    table = {name: _merge_modem(name, entry) for name, entry in entries.items()}
    for name in used:
        if name not in table and name in MODEM_CATALOGUE:
            table[name] = MODEM_CATALOGUE[name]
    return table


def _merge_modem(name: object, entry: object) -> object:
    """One entry over its base: ``base:`` if given, else the built-in of the same name."""
    if not isinstance(entry, dict):
        return entry
    default_base = name if name in MODEM_CATALOGUE else None
    base = entry.get("base", default_base)
    overrides = {key: value for key, value in entry.items() if key != "base"}
    if base is None:
        return overrides
    if not isinstance(base, str) or base not in MODEM_CATALOGUE:
        raise LocatedError(
            f"unknown base modem; the built-in modems are {', '.join(MODEM_CATALOGUE)}",
            ("modems", str(name), "base"),
            base,
        )
    return {**MODEM_CATALOGUE[base].model_dump(), **overrides}


def _with_media(links: object, table: dict[Any, Any]) -> object:
    """The (raw) links, each given its modem's medium where the file leaves it out."""
    if not isinstance(links, list):
        return links
    return [_with_medium(link, table) for link in links]


def _with_medium(link: object, table: dict[Any, Any]) -> object:
    if not isinstance(link, dict) or link.get("medium") is not None:
        return link
    modem = table.get(link["modem"]) if isinstance(link.get("modem"), str) else None
    medium = _medium_of(modem)
    # Only a valid medium is copied: a bad one is reported once, at the modem.
    return link if medium is None else {**link, "medium": medium}


def _medium_of(modem: object) -> Medium | None:
    """The medium of a (raw or validated) modem entry, if it has a valid one."""
    raw = modem.get("medium") if isinstance(modem, dict) else getattr(modem, "medium", None)
    try:
        return Medium(raw)
    except (ValueError, TypeError):
        return None
