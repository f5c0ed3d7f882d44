"""The sans-IO protocol core: wire formats and state machines, no I/O.

Nothing in this package opens a socket, reads a clock, sleeps or starts a thread:
functions take bytes (and, for state machines, the current time) and return bytes
and decisions, so the same code runs in tests, in the virtual-time simulator and on
a robot.
"""
