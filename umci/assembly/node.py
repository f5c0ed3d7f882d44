"""A node built from the plan: the operator's sessions or a ROV's core, on its medium.

Both runtimes build their nodes here and hand in what differs: the clock (virtual
or wall), ``transmit`` (a simulated channel, or a link plugin over Zenoh), and for a
ROV what flies it and what it films (the built-in models, or an autopilot and a
real camera). What a node is and how it talks follows from the plan alone:
:mod:`umci.assembly.params` gives its sessions' parameters and
:mod:`umci.assembly.medium` its medium access, the fixed cycle on one link or the
multi-hop TDMA. When the swarm authenticates its frames, each node gets its own
:class:`~umci.stack.frame_auth.FrameAuth` (:func:`frame_auth`), from the plan's
parameters and, in real time, the counters its earlier process left
(:class:`CounterStore`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

from umci.assembly.medium import FixedCycle, Medium, OneLinkRov, Stacked, StackedRov, Transmit
from umci.assembly.params import fixed_cycle, operator_link, operator_params, rov_params
from umci.config import Node
from umci.stack.clock import Clock
from umci.stack.cycle import Events, OperatorCycle
from umci.stack.frame import Frame
from umci.stack.frame_auth import FrameAuth, Pair
from umci.stack.operator_session import OperatorSession
from umci.stack.plan import Plan
from umci.stack.poller import OperatorPoller, Sent

if TYPE_CHECKING:  # the operator's process never loads the camera and the image coder
    from umci.assembly.rov_core import Log, OnOffer, Pilot, RovCore
    from umci.camera import Camera

Heard = Callable[[bytes], None]
"""``heard(pdu)``: an operator PDU reached the ROV, before its session takes it."""


class CounterStore(Protocol):
    """Where a node's frame counters outlive its process
    (:class:`umci.agents.frame_counters.CounterFile`)."""

    def load(self) -> tuple[dict[Pair, int], dict[Pair, int]] | None:
        """The send counters to start from and the receive floors (None: none stored)."""

    def save(self, send: dict[Pair, int], floors: dict[Pair, int]) -> None:
        """Store them durably."""


def frame_auth(plan: Plan, store: CounterStore | None = None) -> FrameAuth | None:
    """A node's frame authentication (None: the swarm's frames are not authenticated),
    starting from the counters in ``store`` and keeping them there (none in virtual
    time: a run starts afresh)."""
    params = plan.topology.auth
    if params is None:
        return None
    send, floors = (store.load() if store is not None else None) or ({}, {})
    return FrameAuth(
        params,
        send_counters=send,
        receive_floors=floors,
        reserve=None if store is None else store.save,
    )


class OperatorNode:
    """The operator: one session per ROV, driven by its medium."""

    def __init__(
        self,
        sessions: dict[str, OperatorSession],
        medium: Medium,
        driver: OperatorCycle | OperatorPoller,
    ):
        self.sessions = sessions
        self.medium = medium
        #: What clocks the sessions: the fixed cycle, or the multi-hop poller.
        self.driver = driver

    @property
    def poller(self) -> OperatorPoller | None:
        """The multi-hop poller (None on one link, whose cycle polls every ROV anyway)."""
        return self.driver if isinstance(self.driver, OperatorPoller) else None

    def start(self) -> None:
        """Start polling the ROVs (before the medium starts: the first polls carry the
        first PDUs)."""
        self.driver.start()


class RovNode:
    """A ROV: its core (session, vehicle, camera) on its medium."""

    def __init__(self, core: RovCore, medium: OneLinkRov | StackedRov):
        self.core = core
        self.medium = medium


def operator_node(
    plan: Plan,
    clock: Clock,
    transmit: Transmit,
    events: Events,
    *,
    sent: Sent | None = None,
    counters: CounterStore | None = None,
) -> OperatorNode:
    """The operator of ``plan``'s scenario. ``events(rov, events)``: what each session
    reported; ``sent(rov, pdu)``: a PDU went to the multi-hop stack (never called on
    one link); ``counters``: where its frame counters are kept (see :func:`frame_auth`)."""
    topology = plan.topology
    auth = frame_auth(plan, counters)
    sessions = {rov.name: OperatorSession(operator_params(plan, rov.name)) for rov in topology.rovs}
    cycle = fixed_cycle(plan)
    if cycle is not None:
        link = operator_link(topology)
        addresses = {rov.name: rov.address for rov in topology.rovs}
        fixed = FixedCycle(cycle, link, clock, sessions, addresses, transmit, events, auth)
        return OperatorNode(sessions, fixed, fixed.cycle)

    def arrived(frame: Frame) -> None:
        poller.arrived(frame)  # the poller below, built once its stack is

    stacked = Stacked(plan, topology.operator.name, clock, transmit, arrived, auth)
    poller = OperatorPoller(plan, clock, stacked.stack, sessions, events, sent=sent)
    return OperatorNode(sessions, stacked, poller)


def rov_node(
    plan: Plan,
    spec: Node,
    clock: Clock,
    transmit: Transmit,
    *,
    seed: int,
    log: Log,
    camera: Camera | None = None,
    pilot: Pilot | None = None,
    sequence: Callable[[int], None] | None = None,
    heard: Heard | None = None,
    on_offer: OnOffer | None = None,
    counters: CounterStore | None = None,
) -> RovNode:
    """The ROV ``spec`` of ``plan``'s scenario; ``camera``, ``pilot``, ``sequence`` and
    ``on_offer`` as :class:`~umci.assembly.rov_core.RovCore` takes them (the built-in
    models unless given). ``heard(pdu)``: told each operator PDU before the core gets it.
    ``counters``: where its frame counters are kept (see :func:`frame_auth`)."""
    from umci.assembly.rov_core import RovCore  # numpy, OpenCV, DEBT: a ROV's alone

    def deliver(payloads: list[bytes]) -> None:
        if heard is not None:
            for payload in payloads:
                heard(payload)
        core.receive(payloads)  # the core below, built once its medium is

    name = spec.name
    cycle = fixed_cycle(plan)
    auth = frame_auth(plan, counters)
    medium: OneLinkRov | StackedRov
    if cycle is not None:
        link = operator_link(plan.topology)
        medium = OneLinkRov(cycle, link, spec.address, transmit, deliver, clock=clock, auth=auth)
    else:
        medium = StackedRov(plan, name, clock, transmit, deliver, auth)
    core = RovCore(
        clock,
        spec,
        rov_params(plan, name),
        seed=seed,
        send=medium.send,
        log=log,
        camera=camera,
        pilot=pilot,
        sequence=sequence,
        on_offer=on_offer,
    )
    return RovNode(core, medium)
