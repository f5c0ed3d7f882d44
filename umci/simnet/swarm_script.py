"""What the simulated operator does with a team of ROVs (the TWINBOT mission).

Every ROV gets image settings and holds station (neutral sticks), so every one sends
images. The two intervention vehicles (the first two ROVs reached over an optical
link, or else the first two that are not relays) go to a pipe and carry it together
in formation: GoTo legs with a fixed offset between them, submitted to both at once
and each tracked by its own ticket. The inspection vehicle keeps a heading toward
them. Each step repeats every ``PERIOD_S``.

``relay-loss`` adds, once a period, a drive of the relay that serves a subtree of
its own (the inspector in TWINBOT) toward its child and away from its parent, out of
its upstream link's range: it and every ROV below it lose the operator's heartbeat
and run their recovery, and come back when the relay has backtracked into range.
(Recovery is per ROV: a relay stops backtracking when it hears the operator again,
so a relay that had also left its children's range would leave them cut off.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from umci.assembly.rov_core import node_position
from umci.errors import ConfigError
from umci.stack.orders import (
    DEFAULT_IMAGE_BYTES,
    GoTo,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)

if TYPE_CHECKING:
    from umci.simnet.swarm import SwarmWorld

PERIOD_S = 300.0
#: The second intervention vehicle's place relative to the first's, in metres (N, E, D).
FORMATION_OFFSET = (0.0, 2.0, 0.0)
#: The pipe legs of the first intervention vehicle, relative to its start (N, E, D).
PIPE_LEGS = ((-1.0, 0.0, 1.0), (1.0, 0.0, 1.0), (-1.0, 0.0, 1.0), (0.0, 0.0, 0.0))
HOLD = Move(mode=NavMode.STABILIZE)
#: The relay-loss drive: this long, at this speed.
DRIVE_OUT_S = 15.0
DRIVE_OUT_MPS = 0.3


class SwarmScript:
    """Schedules the operator's orders for every ROV of a multi-hop world."""

    def __init__(self, world: SwarmWorld):
        self.world = world
        scenario = world.scenario
        self.pair = _intervention_pair(world)
        # The inspection vehicle: a relay below another ROV, outside the pair.
        self.inspector = next(
            (
                r
                for r in scenario.rovs
                if r.relay and r.name not in self.pair and self._parent_is_rov(r.name)
            ),
            None,
        )

    def _parent_is_rov(self, name: str) -> bool:
        parent = self.world.scenario.parent(name)
        return parent is not None and parent[0] != self.world.scenario.operator.name

    def start(self) -> None:
        world, scenario = self.world, self.world.scenario
        script = world.options.script
        if script not in ("mission", "relay-loss"):
            raise ConfigError(
                f"script {script!r} is for one link; a multi-hop scenario runs "
                "'mission' or 'relay-loss'"
            )
        if script == "relay-loss" and self.inspector is None:
            raise ConfigError(f"{scenario.swarm} has no relay below another ROV to lose")
        for k, rov in enumerate(scenario.rovs):
            session = world.sessions[rov.name]
            session.set_move(HOLD)
            self._at(1 + k, lambda s=session: s.submit(_settings(), self._now()))
        for start in range(0, int(world.options.duration_s) + 1, int(PERIOD_S)):
            self._period(float(start))

    def _period(self, start: float) -> None:
        if self.pair:
            home = node_position(self.world.scenario.node(self.pair[0]))
            for k, (dn, de, dd) in enumerate(PIPE_LEGS):
                target = (home.north_m + dn, home.east_m + de, home.down_m + dd)
                self._at(start + 20 + 60 * k, lambda t=target: self._formation(t))
        if self.inspector is not None:
            session = self.world.sessions[self.inspector.name]
            heading = self._heading_to_pair()
            self._at(start + 10, lambda: session.submit(KeepOrientation(heading), self._now()))
            if self.world.options.script == "relay-loss":
                self._at(start + 200, self._drive_out)
                self._at(start + 200 + DRIVE_OUT_S, lambda: session.set_move(HOLD))

    def _formation(self, target: tuple[float, float, float]) -> None:
        """Both intervention vehicles to the next leg, the second at the fixed offset."""
        now = self._now()
        for name, offset in zip(self.pair, ((0.0, 0.0, 0.0), FORMATION_OFFSET), strict=True):
            north, east, down = (t + o for t, o in zip(target, offset, strict=True))
            self.world.sessions[name].submit(GoTo(north, east, down, 0), now)

    def _drive_out(self) -> None:
        """Sticks that take the relay toward its first child, from where the operator last
        saw both: its parent falls out of range behind it, its child stays near."""
        assert self.inspector is not None
        scenario, sessions = self.world.scenario, self.world.sessions
        child = next(n for n in scenario.children(self.inspector.name))
        me, them = sessions[self.inspector.name].status, sessions[child].status
        if me is None or them is None:
            return
        bearing = math.atan2(them.y_m - me.y_m, them.x_m - me.x_m) - math.radians(me.heading_deg)
        model = self.world.rovs[self.inspector.name].model
        assert model is not None  # virtual time flies the built-in model
        limits = model.params
        x = round(127 * DRIVE_OUT_MPS * math.cos(bearing) / limits.max_surge_mps)
        y = round(127 * DRIVE_OUT_MPS * math.sin(bearing) / limits.max_sway_mps)
        sessions[self.inspector.name].set_move(Move(x=x, y=y, mode=NavMode.STABILIZE))

    def _heading_to_pair(self) -> int:
        assert self.inspector is not None
        me = node_position(self.inspector)
        if not self.pair:
            return 0
        them = node_position(self.world.scenario.node(self.pair[0]))
        bearing = math.degrees(math.atan2(them.east_m - me.east_m, them.north_m - me.north_m))
        return round(bearing) % 360

    def _at(self, offset: float, action: Callable[[], None]) -> None:
        self.world.scheduler.at(offset, action)

    def _now(self) -> float:
        return self.world.scheduler.now


def _settings() -> ImageSettings:
    return ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES)


def _intervention_pair(world: SwarmWorld) -> tuple[str, ...]:
    """The two ROVs joined by an optical link (TWINBOT's iv1 and iv2), if any."""
    scenario = world.scenario
    for link in scenario.links:
        if scenario.modem_of(link.name).medium.value == "optical" and len(link.nodes) == 2:
            master = link.master
            other = next(n for n in link.nodes if n != master)
            if scenario.node(master).role.value == "rov":
                return (master, other)
    return ()
