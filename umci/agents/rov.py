"""The ROV agent: its RCP session, vehicle and camera on the wall clock.

Until the vehicle issue brings MAVLink, the vehicle and the camera are the
simulator's (:class:`~umci.simnet.rov.SimRov`, the same object the virtual-time
worlds use), driven by the real clock; the true pose goes out on ``<node>/nav/pose``
twice a second for the channel service. Relays are ROVs too: their node stack
forwards the others' frames, the agent only sees its own.
"""

from __future__ import annotations

import zenoh

from umci import keys
from umci.config import Node
from umci.runtime import messages
from umci.runtime.clock import RealTimeClock
from umci.simnet.rov import SimRov
from umci.stack.frame import OPERATOR_ADDRESS, Frame
from umci.stack.node import NodeStack
from umci.stack.plan import Plan
from umci.stack.profile import Profile
from umci.stack.recovery import RecoveryParams
from umci.stack.rov_session import RovParams

#: How often the true pose is published.
POSE_INTERVAL_S = 0.5


class RovAgent:
    """A ROV's session, simulated vehicle and camera on its node stack."""

    def __init__(
        self,
        plan: Plan,
        profile: Profile,
        node: Node,
        session: zenoh.Session,
        clock: RealTimeClock,
        stack: NodeStack,
        *,
        seed: int = 1,
    ):
        self.clock = clock
        self.stack = stack
        params = RovParams(
            trunk_len=plan.trunk[node.name],
            report_recovery=profile.report_recovery,
            recovery=RecoveryParams(timeout_s=plan.heartbeat_timeout_s(node.name)),
        )
        self.rov = SimRov(clock, node, params, seed=seed, send=self._send, log=lambda _: None)
        stack.deliver = lambda frame: self.rov.receive([frame.payload])
        self._pose = session.declare_publisher(
            keys.nav_pose(plan.scenario.swarm, node.name), encoding=zenoh.Encoding(messages.MSGPACK)
        )

    def start(self) -> None:
        self._publish_pose()

    def _send(self, pdus: list[bytes]) -> None:
        for pdu in pdus:
            self.stack.send(Frame(pdu, self.stack.address, OPERATOR_ADDRESS))

    def _publish_pose(self) -> None:
        vehicle = self.rov.vehicle
        self._pose.put(messages.encode_pose(vehicle.position, vehicle.heading_deg))
        self.clock.after(POSE_INTERVAL_S, self._publish_pose)

    def close(self) -> None:
        self._pose.undeclare()
