"""The ROV agent: its RCP session, vehicle and camera on the wall clock.

Until the vehicle issue brings MAVLink, the vehicle and the camera are the
simulator's (:class:`~umci.simnet.rov.SimRov`, the same object the virtual-time
worlds use), driven by the real clock; the true pose goes out on ``<node>/nav/pose``
twice a second for the channel service. Relays are ROVs too: their node stack
forwards the others' frames, the agent only sees its own. On a one-link scenario
the ROV answers on the link itself, with the session parameters of the operator's
fixed cycle (:class:`~umci.stack.cycle.OneLink`), as in virtual time.
"""

from __future__ import annotations

import zenoh

from umci import keys
from umci.agents.node import NodeLinks
from umci.codecs import debt
from umci.config import Node
from umci.runtime import messages
from umci.simnet.rov import SimRov
from umci.stack.frame import OPERATOR_ADDRESS, Frame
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
        links: NodeLinks,
        *,
        seed: int = 1,
    ):
        debt.warm_up()
        self.clock = links.clock
        self.links = links
        self.address = node.address
        if links.one_link is not None:
            one_link, link = links.one_link, links.names[0]

            def send(pdus: list[bytes]) -> None:
                if pdus:
                    links.transmit(link, b"".join(one_link.packet(pdus, self.address, 0)))

            def receive(_link: str, packet: bytes) -> None:
                frames, _ = one_link.split(packet, self.address)
                if frames:
                    self.rov.receive([f.payload for f in frames])

            self.rov = SimRov(
                self.clock, node, one_link.rov_params(), seed=seed, send=send, log=lambda _: None
            )
            links.receive = receive
        else:
            stack = links.stack
            assert stack is not None

            def send(pdus: list[bytes]) -> None:
                for pdu in pdus:
                    stack.send(Frame(pdu, self.address, OPERATOR_ADDRESS))

            params = RovParams(
                trunk_len=plan.trunk[node.name],
                report_recovery=profile.report_recovery,
                recovery=RecoveryParams(timeout_s=plan.heartbeat_timeout_s(node.name)),
            )
            self.rov = SimRov(self.clock, node, params, seed=seed, send=send, log=lambda _: None)
            stack.deliver = lambda frame: self.rov.receive([frame.payload])
        self._pose = session.declare_publisher(
            keys.nav_pose(plan.scenario.swarm, node.name), encoding=zenoh.Encoding(messages.MSGPACK)
        )

    def start(self) -> None:
        self._publish_pose()

    def _publish_pose(self) -> None:
        vehicle = self.rov.vehicle
        self._pose.put(messages.encode_pose(vehicle.position, vehicle.heading_deg))
        self.clock.after(POSE_INTERVAL_S, self._publish_pose)

    def close(self) -> None:
        self._pose.undeclare()
