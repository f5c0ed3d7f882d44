"""The virtual-time simulator: channels, vehicles and the swarm's nodes in one process.

Everything runs on :class:`umci.simnet.scheduler.Scheduler`'s virtual clock with
seeded random numbers, so a run is fast and reproducible; the nodes are the same
protocol core objects (:mod:`umci.stack`) that the real-time runtime drives.
"""

#: The operator scripts of ``umci sim --script`` (see umci.simnet.link_script and swarm_script).
SCRIPTS = ("mission", "teleop", "paper", "bulk", "relay-loss")
