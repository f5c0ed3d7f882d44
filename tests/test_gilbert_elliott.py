"""Bit errors in bursts: the Gilbert-Elliott channel of the simulator and its scenario.

The statistical tests draw enough bits that a correct chain passes with near
certainty and a wrong one cannot: each tolerance is ``Z`` standard errors of the
estimate, the standard error derived from the chain's own law (a two-state Markov
chain's errors are correlated, which widens the error of a mean over plain
binomial). At ``Z`` = 5 a correct implementation fails for fewer than one seed in a
million.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from pathlib import Path

import pytest

from tests.helpers import ROOT, run_umci
from umci import config
from umci.errors import ConfigError
from umci.models.channel import BurstChain
from umci.simnet.world import SimOptions, simulate
from umci.stack.cycle import OneLink
from umci.stack.operator_pdu import OperatorPdu, encode_operator_pdu
from umci.stack.orders import DEFAULT_IMAGE_BYTES, ImageSettings
from umci.stack.profile import PROFILES

#: Standard errors a statistical estimate may stray from its expected value.
Z = 5.0
BIT_RATE = 1900.0
PAPER = ROOT / "deploy" / "merbots-paper.yaml"
MERBOTS = ROOT / "deploy" / "merbots.yaml"


def draw(
    bursts: config.GilbertElliott, ber: float, bits: int, seed: int, reception: int = 4800
) -> list[int]:
    """Error positions over ``bits`` bits heard back to back, in receptions of
    ``reception`` bits (the chain runs on from one to the next)."""
    chain, rng = BurstChain(bursts, BIT_RATE), random.Random(seed)
    errors: list[int] = []
    for start in range(0, bits, reception):
        found = chain.error_positions(reception, start / BIT_RATE, ber, rng)
        errors += [start + e for e in found]
    return errors


def chain_law(bursts: config.GilbertElliott, ber: float) -> tuple[float, float, float]:
    """The chain's share of bad time, its per-bit decay 1 - p - r, and its p."""
    enter, leave = bursts.transitions(ber)
    return enter / (enter + leave), 1.0 - enter - leave, enter


@pytest.mark.parametrize(
    ("length", "bad", "good", "ber"),
    [(8.0, 0.5, 0.0, 0.01), (2.0, 0.5, 0.0, 0.0007), (20.0, 0.3, 0.001, 0.01)],
)
def test_the_long_run_bit_error_rate_is_the_modems(
    length: float, bad: float, good: float, ber: float
) -> None:
    bursts = config.GilbertElliott(mean_burst_bits=length, bad_ber=bad, good_ber=good)
    bits = 20_000_000
    measured = len(draw(bursts, ber, bits, seed=1)) / bits
    share, decay, _ = chain_law(bursts, ber)
    # Var of the mean of the error indicators: the bits' own b(1-b), plus their
    # covariances, V lambda^k at lag k with V = pi (1 - pi) (bad - good)^2, summed.
    spread = share * (1 - share) * (bad - good) ** 2
    variance = (ber * (1 - ber) + 2 * spread * decay / (1 - decay)) / bits
    assert abs(measured - ber) <= Z * math.sqrt(variance), (measured, ber)


def test_bursts_last_their_mean_length() -> None:
    # With every bit of a burst wrong and none outside, the runs of errors are the bursts.
    length, ber = 8.0, 0.01
    bursts = config.GilbertElliott(mean_burst_bits=length, bad_ber=1.0)
    errors = draw(bursts, ber, 20_000_000, seed=2)
    runs = 1 + sum(1 for a, b in itertools.pairwise(errors) if b != a + 1)
    mean = len(errors) / runs
    # A stay in the bad state is geometric: mean 1/r, variance (1 - r) / r^2.
    leave = 1 / length
    assert abs(mean - length) <= Z * math.sqrt((1 - leave) / leave**2 / runs), mean


@pytest.mark.parametrize("gap_bits", [0, 40, 20_000])
def test_the_state_between_frames_follows_the_time_that_passed(gap_bits: int) -> None:
    """After a frame whose last bit fell in a burst, the next frame's first bit is in
    one with the chain's n-step probability: likely right after, the long-run share
    after a long silence."""
    bursts = config.GilbertElliott(mean_burst_bits=50.0, bad_ber=1.0)
    ber = 0.05
    share, decay, _ = chain_law(bursts, ber)
    chain, rng = BurstChain(bursts, BIT_RATE), random.Random(3)
    frame, t, after_bad, hit = 100, 0.0, 0, 0
    for _ in range(40_000):
        last_bad = frame - 1 in chain.error_positions(frame, t, ber, rng)
        t += (frame + gap_bits) / BIT_RATE
        first_bad = 0 in chain.error_positions(1, t, ber, rng)
        t += (1 + gap_bits) / BIT_RATE
        if last_bad:
            after_bad += 1
            hit += first_bad
    expected = share + (1 - share) * decay ** (gap_bits + 1)
    measured = hit / after_bad
    assert abs(measured - expected) <= Z * math.sqrt(expected * (1 - expected) / after_bad)


def test_a_seed_gives_the_same_errors_and_another_seed_others() -> None:
    bursts = config.GilbertElliott(mean_burst_bits=4.0)
    first = draw(bursts, 0.001, 200_000, seed=7)
    assert first
    assert draw(bursts, 0.001, 200_000, seed=7) == first
    assert draw(bursts, 0.001, 200_000, seed=8) != first


def test_a_simulated_run_is_reproducible_with_its_seed() -> None:
    scenario = config.load_scenario(PAPER)

    def run(seed: int) -> dict[str, object]:
        options = SimOptions(duration_s=120, seed=seed, profile="paper", ber=0.002, script="paper")
        links: dict[str, object] = simulate(scenario, options)["links"]
        return links

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_at_ber_0_bursts_change_nothing(tmp_path: Path) -> None:
    """A perfect link draws no errors, so the run is the independent-error run."""
    options = SimOptions(duration_s=60, seed=1, profile="paper", script="paper")
    bursty = simulate(config.load_scenario(PAPER), options)
    text = PAPER.read_text(encoding="utf-8")
    assert "    bursts: {" in text
    without = tmp_path / "merbots-paper-iid.yaml"
    without.write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("    bursts: {")),
        encoding="utf-8",
    )
    independent = simulate(config.load_scenario(without), options)
    assert bursty["links"] == independent["links"]
    assert bursty["images"] == independent["images"]


def modem(entry: str) -> str:
    text = MERBOTS.read_text(encoding="utf-8")
    return text.replace("s100: {jitter_ms: 11.3}", f"s100: {entry}")


@pytest.mark.parametrize(
    ("entry", "needles"),
    [
        (
            "{bursts: {mean_burst_bits: 0.5}}",
            ["bursts.mean_burst_bits", "greater than or equal to 1"],
        ),
        ("{bursts: {}}", ["bursts.mean_burst_bits", "required field is missing"]),
        ("{bursts: {mean_burst_bits: 4, bad_ber: 0}}", ["bursts.bad_ber", "greater than 0"]),
        (
            "{bursts: {mean_burst_bits: 4, bad_ber: 1.5}}",
            ["bursts.bad_ber", "less than or equal to 1"],
        ),
        (
            "{bursts: {mean_burst_bits: 4, bad_ber: 0.2, good_ber: 0.3}}",
            ["bursts.good_ber", "good_ber must be below bad_ber (0.2)"],
        ),
        ("{bursts: {mean_burst_bits: 4, burst: 2}}", ["bursts.burst: unknown field"]),
        ("{bursts: {mean_burst_bits: true}}", ["bursts.mean_burst_bits", "not true or false"]),
        (
            "{ber: 0.45, bursts: {mean_burst_bits: 4}}",
            ["modems.s100.ber", "0.45 is more than bursts of 4 bits", "at most 0.4 "],
        ),
        (
            "{ber: '0.2 * m', bursts: {mean_burst_bits: 4}}",
            ["modems.s100.ber", "0.5 is more than bursts", "(at m = 2.5)"],
        ),
        (
            "{ber: 0.001, bursts: {mean_burst_bits: 4, good_ber: 0.01}}",
            ["modems.s100.ber", "0.001 is below good_ber (0.01)"],
        ),
    ],
)
def test_bad_parameters_are_refused_with_a_clear_message(entry: str, needles: list[str]) -> None:
    with pytest.raises(ConfigError) as caught:
        config.parse_scenario(modem(entry), "merbots.yaml")
    message = str(caught.value)
    assert message.count("\n") == 0, message
    for needle in needles:
        assert needle in message, message


def test_a_ber_given_to_the_run_is_checked_against_the_bursts() -> None:
    scenario = config.load_scenario(PAPER)
    largest = scenario.modem_of("rf0").bursts.max_ber  # type: ignore[union-attr]
    with pytest.raises(ConfigError, match=r"link rf0: a bit error rate of .* is more than bursts"):
        simulate(scenario, SimOptions(duration_s=1, ber=min(2 * largest, 1.0)))


def test_umci_sim_runs_the_paper_experiment() -> None:
    result = run_umci(
        "sim", str(PAPER.relative_to(ROOT)), "--profile", "paper", "--script", "paper",
        "--ber", "0.002", "--duration", "60", "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    down, up = report["links"]["operator->bluerov"], report["links"]["bluerov->operator"]
    assert down["lost"]["ber"] > 0
    assert up["lost"]["ber"] > 0
    # Every operator frame carried a 10-byte order: the frame of an image-settings PDU.
    model = config.load_scenario(PAPER).modem_of("rf0").link_model()
    pdu = encode_operator_pdu(OperatorPdu(ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES)))
    frame = len(OneLink(PROFILES["paper"], model).frame(pdu, 0, 1)) + model.terminator_bytes
    assert down["throughput_bps"] * report["sim_seconds"] / 8 == pytest.approx(
        frame * down["frames_received"], rel=1e-3
    )
    assert report["orders"]["bluerov"]["done"] > 0
