"""Scenarios: the swarm, its nodes, its links and the modems behind them, as data.

A scenario file (YAML, ``deploy/*.yaml``) says which nodes exist, where they start,
which vehicle and camera each ROV drives, and which modem joins which nodes. Every
runtime reads the same :class:`Scenario`: the simulator takes the channel models
from it, a node its address and links, the routing layer its next-hop tree (through
:meth:`Scenario.topology`, the plain data the protocol stack takes). So everything
that can be checked is checked here, once, at load time, and a mistake is reported
as ``FILE:LINE: PATH: MESSAGE (got VALUE)`` for the person who wrote the file,
never as a stack trace later on a robot.

The package, by job:

* :mod:`~umci.config.fields`: the models' base, number types and located errors;
* :mod:`~umci.config.modems`: modem physics, the built-in catalogue, a scenario's
  modem table resolved over it;
* :mod:`~umci.config.security`: frame authentication and the swarm's key file;
* :mod:`~umci.config.schema`: poses, vehicles, cameras, nodes, links, the scenario;
* :mod:`~umci.config.checks`: the checks across fields (the tree) and the warnings;
* :mod:`~umci.config.yaml_io`: the bounded YAML loader and the dumper;
* :mod:`~umci.config.errors`: the located error reports;
* :mod:`~umci.config.loading`: files in and out, the scenarios shipped in the package.
"""

from __future__ import annotations

from umci.config.checks import scenario_warnings
from umci.config.loading import (
    DEFAULT_SCENARIO,
    PACKAGED_SCENARIOS,
    dump_scenario,
    load_default,
    load_packaged,
    load_scenario,
    packaged_text,
    parse_scenario,
    with_fresh_key,
    with_security,
)
from umci.config.modems import MODEM_CATALOGUE, GilbertElliott, Medium, ModemModel
from umci.config.schema import (
    POSITION_MAX_M,
    POSITION_MIN_M,
    Camera,
    Link,
    Node,
    Pose,
    Role,
    Scenario,
    Vehicle,
)
from umci.config.security import Security
from umci.config.yaml_io import MAX_SCENARIO_BYTES

__all__ = [
    "DEFAULT_SCENARIO",
    "MAX_SCENARIO_BYTES",
    "MODEM_CATALOGUE",
    "PACKAGED_SCENARIOS",
    "POSITION_MAX_M",
    "POSITION_MIN_M",
    "Camera",
    "GilbertElliott",
    "Link",
    "Medium",
    "ModemModel",
    "Node",
    "Pose",
    "Role",
    "Scenario",
    "Security",
    "Vehicle",
    "dump_scenario",
    "load_default",
    "load_packaged",
    "load_scenario",
    "packaged_text",
    "parse_scenario",
    "scenario_warnings",
    "with_fresh_key",
    "with_security",
]
