"""How a node is built: its sessions, its medium and (for a ROV) its core.

The one place both runtimes share: the simulator hands in a virtual clock and
simulated channels, the real-time agents a wall clock and Zenoh.
"""
