"""A simulated BlueROV that speaks MAVLink like ArduSub (``umci vehicle-sim``).

:mod:`~umci.vehicle.ardusub` decides what to answer to which message, the mode, the
arming state and the failsafes, with no sockets (messages and the time in, messages
out); :mod:`~umci.vehicle.params` is its parameter table; :mod:`~umci.vehicle.sim`
runs it in real time on a pymavlink connection with the shared vehicle model of
:mod:`umci.models.vehicle`. :mod:`~umci.vehicle.ardusub_conventions` holds what
ArduSub's MAVLink means (its modes, the sticks' scaling), shared with the autopilot
adapter that flies a real one (:mod:`umci.agents.autopilot_core`).
"""
