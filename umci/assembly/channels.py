"""A scenario's simulated links: each one a :class:`~umci.models.channel.Channel`.

The virtual-time world (:mod:`umci.simnet.world`) and the real-time channel service
(:mod:`umci.runtime.channel_service`) build their channels here, on their own
clocks, so that a link has the same model, nodes and random stream in both, and
comparing a real-time run with a virtual one shows what real time adds.
"""

from __future__ import annotations

from collections.abc import Callable

from umci.config import ModemModel, Scenario
from umci.models.channel import Channel, Deliver, Trace, link_rng
from umci.stack.clock import Clock
from umci.stack.recovery import Position


def modem_models(scenario: Scenario, ber: float | None = None) -> dict[str, ModemModel]:
    """Each link's modem model, by link name; ``ber`` overrides every link's bit error
    rate (the paper's 0 and 0.07 % runs)."""
    models = {link.name: scenario.modem_of(link.name) for link in scenario.links}
    if ber is None:
        return models
    return {name: model.model_copy(update={"ber": ber}) for name, model in models.items()}


def link_channel(
    scenario: Scenario,
    link: str,
    model: ModemModel,
    *,
    clock: Clock,
    seed: int,
    position: Callable[[str], Position],
    deliver: Deliver,
    trace: Trace | None = None,
) -> Channel:
    """The channel of ``link`` under ``model``, with the link's own random stream of
    ``seed`` (:func:`~umci.models.channel.link_rng`)."""
    return Channel(
        link,
        model,
        list(scenario.link(link).nodes),
        scheduler=clock,
        rng=link_rng(seed, link, scenario),
        position=position,
        deliver=deliver,
        terminator_bytes=model.terminator_bytes,
        trace=trace,
    )
