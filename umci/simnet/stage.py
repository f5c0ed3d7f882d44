"""What an operator script sees of its world: the narrow interface the scripts use.

The scripts (:mod:`umci.simnet.link_script` on one link,
:mod:`umci.simnet.swarm_script` on many) schedule what the operator does; they need
the scenario, the clock, the operator's sessions and a few figures, never the world
that runs them, which imports them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

from umci.config import Scenario
from umci.models.vehicle import VehicleParams
from umci.stack.clock import Clock
from umci.stack.operator_session import OperatorSession


class Stage(Protocol):
    """The world as an operator script sees it."""

    @property
    def scenario(self) -> Scenario: ...

    @property
    def clock(self) -> Clock: ...

    @property
    def sessions(self) -> Mapping[str, OperatorSession]:
        """The operator's session with each ROV, by name."""

    @property
    def script(self) -> str:
        """Which script runs (``umci sim --script``)."""

    @property
    def duration_s(self) -> float:
        """How long the run lasts (the scripts repeat their steps until then)."""

    @property
    def cycle_s(self) -> float:
        """The operator's fixed cycle on one link (the paper script tops up once a cycle)."""

    def vehicle_limits(self, rov: str) -> VehicleParams:
        """The speeds the built-in model of ``rov`` flies at."""


def discarding(action: Callable[[], object]) -> Callable[[], None]:
    """``action`` as a timer's callback, its result dropped (a script's steps submit
    orders, and ``submit`` returns the order's ticket)."""

    def run() -> None:
        action()

    return run
