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

import functools
import math
from collections.abc import Callable

from umci.errors import ConfigError
from umci.simnet.stage import Stage, discarding
from umci.stack.operator_session import OperatorSession
from umci.stack.orders import (
    DEFAULT_IMAGE_BYTES,
    GoTo,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)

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

    def __init__(self, stage: Stage):
        self.stage = stage
        scenario = stage.scenario
        self.pair = _intervention_pair(stage)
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
        parent = self.stage.scenario.parent(name)
        return parent is not None and parent[0] != self.stage.scenario.operator.name

    def start(self) -> None:
        stage, scenario = self.stage, self.stage.scenario
        script = stage.script
        if script not in ("mission", "relay-loss"):
            raise ConfigError(
                f"script {script!r} is for one link; a multi-hop scenario runs "
                "'mission' or 'relay-loss'"
            )
        if script == "relay-loss" and self.inspector is None:
            raise ConfigError(f"{scenario.swarm} has no relay below another ROV to lose")
        for k, rov in enumerate(scenario.rovs):
            session = stage.sessions[rov.name]
            session.set_move(HOLD)
            self._at(1 + k, functools.partial(self._settings, session))
        for start in range(0, int(stage.duration_s) + 1, int(PERIOD_S)):
            self._period(float(start))

    def _period(self, start: float) -> None:
        if self.pair:
            home = self.stage.scenario.node(self.pair[0]).pose.position()
            for k, (dn, de, dd) in enumerate(PIPE_LEGS):
                target = (home.north_m + dn, home.east_m + de, home.down_m + dd)
                self._at(start + 20 + 60 * k, functools.partial(self._formation, target))
        if self.inspector is not None:
            session = self.stage.sessions[self.inspector.name]
            heading = self._heading_to_pair()
            self._at(start + 10, lambda: session.submit(KeepOrientation(heading), self._now()))
            if self.stage.script == "relay-loss":
                self._at(start + 200, self._drive_out)
                self._at(start + 200 + DRIVE_OUT_S, lambda: session.set_move(HOLD))

    def _formation(self, target: tuple[float, float, float]) -> None:
        """Both intervention vehicles to the next leg, the second at the fixed offset."""
        now = self._now()
        for name, offset in zip(self.pair, ((0.0, 0.0, 0.0), FORMATION_OFFSET), strict=True):
            north, east, down = (t + o for t, o in zip(target, offset, strict=True))
            self.stage.sessions[name].submit(GoTo(north, east, down, 0), now)

    def _drive_out(self) -> None:
        """Sticks that take the relay toward its first child, from where the operator last
        saw both: its parent falls out of range behind it, its child stays near."""
        assert self.inspector is not None
        scenario, sessions = self.stage.scenario, self.stage.sessions
        child = next(n for n in scenario.children(self.inspector.name))
        me, them = sessions[self.inspector.name].status, sessions[child].status
        if me is None or them is None:
            return
        bearing = math.atan2(them.y_m - me.y_m, them.x_m - me.x_m) - math.radians(me.heading_deg)
        limits = self.stage.vehicle_limits(self.inspector.name)
        x = round(127 * DRIVE_OUT_MPS * math.cos(bearing) / limits.max_surge_mps)
        y = round(127 * DRIVE_OUT_MPS * math.sin(bearing) / limits.max_sway_mps)
        sessions[self.inspector.name].set_move(Move(x=x, y=y, mode=NavMode.STABILIZE))

    def _heading_to_pair(self) -> int:
        assert self.inspector is not None
        me = self.inspector.pose.position()
        if not self.pair:
            return 0
        them = self.stage.scenario.node(self.pair[0]).pose.position()
        bearing = math.degrees(math.atan2(them.east_m - me.east_m, them.north_m - me.north_m))
        return round(bearing) % 360

    def _at(self, offset: float, action: Callable[[], object]) -> None:
        self.stage.clock.at(offset, discarding(action))

    def _now(self) -> float:
        return self.stage.clock.now

    def _settings(self, session: OperatorSession) -> None:
        session.submit(ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES), self._now())


def _intervention_pair(stage: Stage) -> tuple[str, ...]:
    """The two ROVs joined by an optical link (TWINBOT's iv1 and iv2), if any."""
    scenario = stage.scenario
    for link in scenario.links:
        if scenario.modem_of(link.name).medium.value == "optical" and len(link.nodes) == 2:
            master = link.master
            other = next(n for n in link.nodes if n != master)
            if scenario.node(master).role.value == "rov":
                return (master, other)
    return ()
