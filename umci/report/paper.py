"""The paper's Table 4: what the MERBOTS experiment measured on its S100 link.

Centelles et al., "Wireless HROV Control with Compressed Visual Feedback Using
Acoustic and RF Links" (2020), Table 4: one operator and one BlueROV over the S100
RF modem (1.9 kbit/s), at a bit error rate of 0 and of 0.07 %. The table lists
twelve figures; the others of its cells are not given. This is the one place in
the code that holds them (``umci report`` sets a MERBOTS run's beside them).
"""

from __future__ import annotations

from umci.config import Scenario

#: The bit error rates of the paper's two runs.
BERS = (0.0, 0.0007)
#: The figures of a direction, in the table's order, with their headings and units.
FIGURES = {
    "throughput_bps": "throughput (kbit/s)",
    "delay_ms_mean": "delay (ms)",
    "jitter_ms": "jitter (ms)",
    "iat_ms_mean": "inter-arrival time (ms)",
    "iat_ms_std": "inter-arrival sd (ms)",
}
#: The two directions of the table: ``rov`` is ROV -> operator, ``op`` the other.
SIDES = {"rov": "ROV → operator", "op": "operator → ROV"}
#: (BER, side, figure) -> the paper's value, in the units of ``umci sim``'s links.
TABLE4: dict[tuple[float, str, str], float] = {
    (0.0, "rov", "throughput_bps"): 720.0,
    (0.0, "rov", "delay_ms_mean"): 333.0,
    (0.0, "rov", "jitter_ms"): 12.8,
    (0.0, "rov", "iat_ms_mean"): 640.0,
    (0.0, "rov", "iat_ms_std"): 16.0,
    (0.0, "op", "throughput_bps"): 200.0,
    (0.0, "op", "delay_ms_mean"): 159.0,
    (0.0, "op", "jitter_ms"): 10.0,
    (0.0007, "rov", "throughput_bps"): 410.0,
    (0.0007, "rov", "iat_ms_mean"): 727.0,
    (0.0007, "rov", "iat_ms_std"): 158.0,
    (0.0007, "op", "throughput_bps"): 180.0,
}


def is_merbots(scenario: Scenario) -> bool:
    """Whether ``scenario`` is the paper's experiment: the MERBOTS swarm (or one of its
    variants, ``merbots-…``), one operator and one ROV on one link."""
    name = scenario.swarm
    return (
        (name == "merbots" or name.startswith("merbots-"))
        and len(scenario.rovs) == 1
        and len(scenario.links) == 1
    )


def directions(scenario: Scenario) -> dict[str, str]:
    """Side (``rov``, ``op``) -> the ``links`` key of that direction of ``scenario``."""
    rov, operator = scenario.rovs[0].name, scenario.operator.name
    return {"rov": f"{rov}->{operator}", "op": f"{operator}->{rov}"}


def in_table_unit(figure: str, value: float | None) -> float | None:
    """A links figure in the table's unit (throughput in kbit/s, the rest in ms)."""
    if value is None:
        return None
    return round(value / 1000, 3) if figure == "throughput_bps" else value
