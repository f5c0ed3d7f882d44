"""The ROV agent: its RCP session, vehicle and camera on the wall clock.

The node (its :class:`~umci.assembly.rov_core.RovCore`: the session, its events and
the image pipeline, on its medium) is the assembly's
(:func:`umci.assembly.node.rov_node`), as in virtual time, driven by the real clock;
this module is its adapter to Zenoh, MAVLink and the camera. What flies is the
scenario's vehicle over MAVLink (:class:`~umci.agents.autopilot.Autopilot`: ArduSub,
or ``umci vehicle-sim``, which publishes its own true pose for the channel
service), or, with ``builtin_vehicle``, the simulator's model, whose pose the agent
publishes on ``<node>/nav/pose`` twice a second; the agent also publishes the
autopilot's estimate when the vehicle is a real one, so that a real BlueROV can
fly on a simulated channel. The camera is the scenario's (simulated or OpenCV).
Relays are ROVs too: their node stack forwards the others' frames, the agent only
sees its own. On a one-link scenario the ROV answers on the link itself, with the
session parameters of the operator's fixed cycle
(:class:`~umci.stack.cycle.OneLink`).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import zenoh

from umci import keys
from umci.agents.autopilot import Autopilot
from umci.agents.autopilot_params import AutopilotParams
from umci.agents.node import LinkTx, NodeLinks, counter_file
from umci.agents.sequence import SequenceFile
from umci.assembly.node import rov_node
from umci.assembly.rov_core import SEABED_BELOW_START_M
from umci.camera import Camera, open_camera
from umci.codecs import compiled, debt
from umci.config import Node, Scenario
from umci.runtime import messages
from umci.runtime.clock import RealTimeClock
from umci.stack.plan import Plan
from umci.stack.recovery import Position

#: How often the true pose is published.
POSE_INTERVAL_S = 0.5


class CoderGate:
    """A camera that shows no frame until DEBT's kernels are loaded.

    The image pipeline codes each frame it gets; before the kernels are loaded a
    frame would make numba load them on the agent's loop, or compile them there
    while the swarm's own compile holds the lock (two compiles at once, the first
    cycles seconds late). "No frame yet" is what a real camera says before its first
    frame too, so the session goes on with statuses alone."""

    def __init__(self, camera: Camera, ready: threading.Event):
        self.inner = camera
        self.ready = ready
        self.width, self.height = camera.width, camera.height
        self.deterministic = camera.deterministic

    def capture(
        self, position: Position, heading_deg: float = 0.0, *, colour: bool = False
    ) -> np.ndarray | None:
        if not self.ready.is_set():
            return None
        return self.inner.capture(position, heading_deg, colour=colour)

    def close(self) -> None:
        self.inner.close()


class RovAgent:
    """A ROV's session, vehicle and camera on its links."""

    def __init__(
        self,
        scenario: Scenario,
        plan: Plan,
        node: Node,
        session: zenoh.Session,
        clock: RealTimeClock,
        *,
        seed: int = 1,
        builtin_vehicle: bool = False,
        state_dir: Path | None = None,
        compile_coder: bool = True,
    ):
        """``state_dir``: where the order sequence (and, when the swarm authenticates its
        frames, the frame counters) are kept across restarts (None: not kept).
        ``compile_coder`` False: never compile DEBT's kernels, wait for another process
        (``umci swarm``'s warm-up) to have compiled them."""
        camera = open_camera(
            node.camera, seed=seed, seabed_depth_m=node.pose.down_m + SEABED_BELOW_START_M
        )
        #: Set once DEBT's kernels are loaded: the camera shows no frame before.
        self.coder_ready = threading.Event()
        if not compile_coder or compiled.is_warm() or compiled.being_compiled():
            # Load them (or wait for the swarm's compile, then load) in the background:
            # the session answers polls with statuses meanwhile, images come after.
            threading.Thread(
                target=self._load_coder, args=(compile_coder,), name="coder", daemon=True
            ).start()
        else:  # a lone node on a fresh install compiles before its stack runs
            self._load_coder(compile_coder)
        self.camera = CoderGate(camera, self.coder_ready)
        vehicle = None if builtin_vehicle else node.vehicle
        self.autopilot = (
            None
            if vehicle is None
            else Autopilot(vehicle.mavlink, AutopilotParams(use_guided=vehicle.guided))
        )
        #: Whether this agent tells the channel service where the ROV is.
        self.publishes_pose = vehicle is None or not vehicle.simulated
        self.sequence = (
            None if state_dir is None else SequenceFile(state_dir, plan.topology.swarm, node.name)
        )
        self.clock = clock
        self.address = node.address
        self.tx = LinkTx(scenario, node.name, session)
        self.node = rov_node(
            plan,
            node,
            clock,
            self.tx.transmit,
            seed=seed,
            log=lambda _: None,
            camera=self.camera,
            pilot=self.autopilot,
            sequence=None if self.sequence is None else self.sequence.save,
            counters=counter_file(state_dir, plan, node.name),
        )
        self.rov = self.node.core
        self.links = NodeLinks(scenario, node.name, session, clock, self.node.medium)
        stored = None if self.sequence is None else self.sequence.load()
        if stored is not None:
            self.rov.resume(stored)
        self._pose = session.declare_publisher(
            keys.nav_pose(plan.topology.swarm, node.name), encoding=zenoh.Encoding(messages.MSGPACK)
        )

    def _load_coder(self, may_compile: bool) -> None:
        debt.warm_up(compile=may_compile)
        self.coder_ready.set()

    def start(self) -> None:
        """Fly, then start the medium and say the node runs."""
        if self.autopilot is not None:
            self.autopilot.start()
        if self.publishes_pose:
            self._publish_pose()
        self.links.start()

    def _publish_pose(self) -> None:
        vehicle = self.rov.vehicle
        self._pose.put(messages.encode_pose(vehicle.position, vehicle.heading_deg))
        self.clock.after(POSE_INTERVAL_S, self._publish_pose)

    def close(self) -> None:
        if self.autopilot is not None:
            self.autopilot.close()
        self.camera.close()
        self._pose.undeclare()
        self.links.close()
        self.tx.close()
