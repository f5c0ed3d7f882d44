"""What the simulated operator does with each ROV of one link (the MERBOTS experiment).

The scripts of ``umci sim --script`` on a one-link scenario: ``mission``, ``teleop``,
``paper`` and ``bulk`` (see :class:`OperatorScript`). They see the world only as a
:class:`~umci.simnet.stage.Stage`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from umci.config import Node
from umci.simnet.stage import Stage, discarding
from umci.stack.operator_session import OperatorSession, Ticket
from umci.stack.orders import (
    DEFAULT_IMAGE_BYTES,
    GoTo,
    ImageSettings,
    KeepOrientation,
    Move,
    NavMode,
)
from umci.stack.recovery import Position

#: The bulk script's images: the largest an image may be (64 trunks).
BULK_IMAGE_BYTES = 65535


class OperatorScript:
    """What the simulated operator does with each ROV, by time.

    Sticks sway on a slow sinusoid; image settings change twice (the second change
    cancels the image in flight); a GoTo a few metres away and back; a heading hold;
    a GoTo cancelled half way; and a drive straight out of range that the ROV's
    recovery must undo. Each step is repeated every ``period_s``.

    The ``paper`` script is the operator of the paper's Table 4, as far as the table
    tells (docs/simulator.md, "The paper script"): every operator PDU carries a
    10-byte order, the 16-byte frames the table's operator throughput counts.
    Image settings go back to back (the ones in force: new ones would cancel the
    image in flight), and every ``paper_goto_s`` a GoTo to the ROV's station. The
    ROV says it is busy until it is there, so the next PDU carries NoOrder, a
    shorter frame: rare enough to leave the operator's delay jitter as the table has it.
    """

    period_s = 300.0
    paper_goto_s = 300.0
    #: Orders the paper script keeps submitted: the one in flight and the next ones,
    #: so that the PDU after an order's last one carries the next.
    paper_orders_ahead = 3

    def __init__(self, stage: Stage):
        self.stage = stage

    def start(self) -> None:
        """Schedule every ROV's steps, in the scenario's order."""
        for rov in self.stage.scenario.rovs:
            self._start(rov, self.stage.sessions[rov.name])

    def _start(self, rov: Node, session: OperatorSession) -> None:
        home = rov.pose.position()
        t0 = self.stage.clock.now

        def at(offset: float, action: Callable[[], object]) -> None:
            self.stage.clock.at(t0 + offset, discarding(action))

        def now() -> float:
            return self.stage.clock.now

        self._sticks(session, t0)
        if self.stage.script == "teleop":
            at(1, lambda: session.submit(ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES), now()))
            return
        if self.stage.script == "bulk":
            at(1, lambda: session.submit(ImageSettings(size_bytes=BULK_IMAGE_BYTES), now()))
            at(1, lambda: session.set_bulk(True))
            return
        if self.stage.script == "paper":
            self._orders_in_every_pdu(session, home)
            return
        period = self.period_s
        for start in _repeat(period, self.stage.duration_s):
            at(start + 5, lambda: session.submit(ImageSettings(size_bytes=398), now()))
            at(
                start + 30,
                lambda: session.submit(GoTo(home.north_m + 2, home.east_m, home.down_m, 0), now()),
            )
            at(
                start + 70,
                lambda: session.submit(GoTo(home.north_m, home.east_m, home.down_m, 0), now()),
            )
            at(start + 110, lambda: session.submit(KeepOrientation(90), now()))
            at(
                start + 130,
                lambda: session.submit(ImageSettings((100, 60, 220, 180), 3, True, 798), now()),
            )
            at(start + 150, lambda: self._goto_and_cancel(session, home))
            at(start + 200, lambda: session.set_move(Move(x=127, mode=NavMode.STABILIZE)))
            at(start + 212, lambda: session.set_move(Move(mode=NavMode.STABILIZE)))
            at(
                start + 260,
                lambda: session.submit(GoTo(home.north_m, home.east_m, home.down_m, 0), now()),
            )
        self._sticks(session, t0)

    def _orders_in_every_pdu(self, session: OperatorSession, home: Position) -> None:
        """The paper script: once a cycle, keep ``paper_orders_ahead`` orders submitted,
        each an image-settings order unless a GoTo to the station is due."""
        scheduler, cycle_s = self.stage.clock, self.stage.cycle_s
        t0 = scheduler.now
        waiting: list[Ticket] = []
        gotos = 0

        def top_up() -> None:
            nonlocal gotos
            now = scheduler.now
            waiting[:] = [ticket for ticket in waiting if not ticket.state.final]
            while len(waiting) < self.paper_orders_ahead:
                order: GoTo | ImageSettings = ImageSettings(size_bytes=DEFAULT_IMAGE_BYTES)
                if (now - t0) // self.paper_goto_s > gotos:
                    order, gotos = GoTo(home.north_m, home.east_m, home.down_m, 0), gotos + 1
                waiting.append(session.submit(order, now))
            scheduler.after(cycle_s, top_up)

        top_up()

    def _goto_and_cancel(self, session: OperatorSession, home: Position) -> None:
        now = self.stage.clock.now
        ticket = session.submit(GoTo(home.north_m + 4, home.east_m + 2, home.down_m, 0), now)
        self.stage.clock.after(4.0, lambda: session.cancel(ticket.id, self.stage.clock.now))

    def _sticks(self, session: OperatorSession, t0: float) -> None:
        """Sway back and forth (a cosine, so the ROV swings about where it started)."""
        t = self.stage.clock.now - t0
        driving_out = self.stage.script == "mission" and 200 <= t % self.period_s < 212
        if not driving_out:
            sway = round(40 * math.cos(2 * math.pi * t / 60))
            session.set_move(Move(y=sway, mode=NavMode.STABILIZE))
        self.stage.clock.after(1.0, lambda: self._sticks(session, t0))


def _repeat(period: float, duration: float) -> list[float]:
    return [k * period for k in range(int(duration // period) + 1)]
