"""Models of the world a swarm works in: the acoustic/RF/optical channel, the vehicle,
the seabed camera.

Both runtimes import them: the simulator (:mod:`umci.simnet`) steps them on its virtual
clock, the real-time processes (``umci simnet``, ``umci vehicle-sim``, the ROV agent's
built-in camera) on the wall clock. Nothing here knows which clock it is on.
"""
