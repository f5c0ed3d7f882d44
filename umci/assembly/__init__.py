"""How a node is built: its sessions, its medium and (for a ROV) its core.

The one place both runtimes share: the simulator hands in a virtual clock and
simulated channels, the real-time agents a wall clock and Zenoh.

* :mod:`~umci.assembly.params`: each session's parameters from the plan and profile;
* :mod:`~umci.assembly.medium`: a node's medium access (the one-link fixed cycle, or
  the multi-hop node stack), given a clock and a transmit function;
* :mod:`~umci.assembly.rov_core`: a ROV's session, vehicle and camera;
* :mod:`~umci.assembly.node`: an operator node or a ROV node, from the three above;
* :mod:`~umci.assembly.channels`: a link's simulated channel, for the simulator and
  the real-time channel service alike.
"""
