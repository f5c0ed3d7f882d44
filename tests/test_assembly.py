"""The assembly layer on its own: nodes built from the plan talk over any transmit.

Both runtimes build their nodes with :mod:`umci.assembly` and differ only in the
clock and the ``transmit`` they hand in; here the clock is the simulator's and the
medium a perfect wire (every transmission reaches the link's other nodes a little
later, whole), so what is tested is the assembly's wiring: sessions, medium and
ROV core, on one link and on many.
"""

from __future__ import annotations

import functools
import subprocess
import sys
from collections.abc import Sequence

import pytest

from umci import config
from umci.assembly.medium import FixedCycle, Medium, Stacked, Transmit
from umci.assembly.node import operator_node, rov_node
from umci.assembly.params import fixed_cycle, operator_params, rov_params
from umci.simnet.scheduler import Scheduler
from umci.stack.operator_session import OperatorEvent, StatusReceived
from umci.stack.plan import Plan
from umci.stack.poller import OperatorPoller
from umci.stack.profile import DEFAULT

MERBOTS = config.load_packaged("merbots")
TWINBOT = config.load_packaged("twinbot")
#: The perfect wire's delay.
WIRE_S = 0.05


def _run(scenario: config.Scenario, seconds: float) -> tuple[dict[str, int], Medium]:
    """The statuses the operator heard from each ROV in ``seconds``, and its medium."""
    scheduler = Scheduler()
    plan = Plan(scenario.topology(), DEFAULT)
    media: dict[str, Medium] = {}

    def arrive(receiver: str, link: str, packet: bytes, sender: str) -> None:
        media[receiver].receive(link, packet, sender)

    def transmitter(node: str) -> Transmit:
        def transmit(link: str, frames: Sequence[bytes]) -> None:
            packet = b"".join(frames)
            for other in scenario.link(link).nodes:
                if other != node:
                    scheduler.after(WIRE_S, functools.partial(arrive, other, link, packet, node))

        return transmit

    heard = {rov.name: 0 for rov in scenario.rovs}

    def events(name: str, batch: list[OperatorEvent]) -> None:
        heard[name] += sum(isinstance(event, StatusReceived) for event in batch)

    operator = operator_node(plan, scheduler, transmitter(scenario.operator.name), events)
    media[scenario.operator.name] = operator.medium
    for rov in scenario.rovs:
        node = rov_node(plan, rov, scheduler, transmitter(rov.name), seed=1, log=lambda _: None)
        media[rov.name] = node.medium
    operator.start()
    for medium in media.values():
        medium.start()
    scheduler.run(seconds)
    return heard, operator.medium


@pytest.mark.parametrize("scenario", [MERBOTS, TWINBOT], ids=["one-link", "multi-hop"])
def test_every_rov_reports_over_a_perfect_wire(scenario: config.Scenario) -> None:
    heard, medium = _run(scenario, 60.0)
    assert all(count >= 3 for count in heard.values()), heard
    assert medium.repaired == 0  # nothing was damaged on the way


def test_the_medium_follows_the_scenario() -> None:
    """One link: the operator's fixed cycle, no stack; many: a stack and the poller."""
    one = operator_node(Plan(MERBOTS.topology(), DEFAULT), Scheduler(), _nowhere, _ignore)
    many = operator_node(Plan(TWINBOT.topology(), DEFAULT), Scheduler(), _nowhere, _ignore)
    assert isinstance(one.medium, FixedCycle)
    assert one.medium.stack is None
    assert one.poller is None
    assert isinstance(many.medium, Stacked)
    assert many.medium.stack is not None
    assert isinstance(many.poller, OperatorPoller)


def test_the_session_parameters_are_the_fixed_cycles_on_one_link_the_plans_on_many() -> None:
    plan = Plan(MERBOTS.topology(), DEFAULT)
    cycle = fixed_cycle(plan)
    assert cycle is not None
    assert operator_params(plan, "bluerov") == cycle.operator_params()
    assert rov_params(plan, "bluerov") == cycle.rov_params()
    plan = Plan(TWINBOT.topology(), DEFAULT)
    assert fixed_cycle(plan) is None
    for rov in TWINBOT.rovs:
        assert operator_params(plan, rov.name).trunk_len == plan.trunk[rov.name]
        params = rov_params(plan, rov.name)
        assert params.trunk_len == plan.trunk[rov.name]
        assert params.recovery.timeout_s == plan.heartbeat_timeout_s(rov.name)


def _nowhere(link: str, frames: Sequence[bytes]) -> None:
    """A transmit that goes nowhere (the nodes are only looked at)."""


def _ignore(name: str, events: list[OperatorEvent]) -> None:
    """Events nobody counts."""


def test_the_operators_process_loads_no_camera_and_no_image_coder() -> None:
    """The operator node is built by the same assembly as a ROV, but a ROV's core
    (numpy, OpenCV, DEBT's numba kernels, ~90 MB) must stay out of its process: its
    images are decoded by its image worker."""
    heavy = ("numba", "numpy", "cv2", "scipy")
    probe = "import sys, umci.cli, umci.agents.operator; print([m for m in %r if m in sys.modules])"
    result = subprocess.run(
        [sys.executable, "-c", probe % (heavy,)], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"
