"""The processes of a swarm (``umci swarm``): which children a scenario needs, and how
each one is started.

One child per job: the router, a recorder (``record``), the channel service, a link
plugin per node and link (or, ``emulated``, the serial plugin on an emulated modem),
a vehicle simulator per ROV whose vehicle is simulated, the nodes, and the console.
With ``pack``, the simulated links, the vehicles and the nodes share a few
processes (``umci pack``). :class:`umci.runtime.swarm.Swarm` supervises them.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from umci.config import Medium, Scenario
from umci.console.address import TOKEN_ENV, ConsoleAddress

#: A child that dies in its first minute is started again after 0.2 s, then 0.4,
#: 0.8 ... (see :data:`umci.runtime.swarm.MAX_BACKOFF_S`).
FIRST_BACKOFF_S = 0.2
#: The console's niceness: a person's screen can wait a few milliseconds for a slot,
#: the nodes' TDMA slots and replies cannot (its imports at start competed with theirs).
CONSOLE_NICE = 5


@dataclass
class Child:
    """One supervised process."""

    name: str
    args: list[str]
    log: Path
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    backoff_s: float = FIRST_BACKOFF_S
    due: float = 0.0
    #: What it adds to this process's environment.
    env: dict[str, str] = field(default_factory=dict)
    #: How much lower its priority is than the swarm's.
    nice: int = 0


@dataclass(frozen=True)
class SwarmOptions:
    """How a swarm runs, beyond its scenario: what decides which children it has."""

    #: The real serial plugins on emulated modems (``umci modem-emu``) for every link
    #: that has them, rather than simulated modems (``umci link sim``).
    emulated: bool = False
    #: Run the simulated modems in one process (``umci pack``), the simulated vehicles
    #: in another and the nodes in ``pack`` (0: a process for each).
    pack: int = 0
    #: Where the operator console (``umci console``) listens; None: no console.
    console: ConsoleAddress | None = None
    #: The MCAP file a recorder (``umci record``) writes everything to; None: none.
    record: Path | None = None


def _deal(names: list[str], hands: int) -> list[list[str]]:
    """``names`` dealt in turn into at most ``hands`` groups of about the same size."""
    hands = max(1, min(hands, len(names)))
    return [names[i::hands] for i in range(hands)]


def swarm_children(
    scenario: Scenario,
    config_path: Path,
    endpoint: str,
    log_dir: Path,
    options: SwarmOptions,
) -> list[Child]:
    """The children of ``scenario``'s swarm, the router first."""
    umci = [sys.executable, "-m", "umci"]
    common = ["--config", str(config_path), "--connect", endpoint]
    children = [Child("router", [*umci, "router", "--listen", endpoint], log_dir / "router.log")]
    if options.record is not None:  # right after the router: it hears the others start
        children.append(
            Child(
                "recorder",
                [*umci, "record", *common, "-o", str(options.record.resolve())],
                log_dir / "recorder.log",
            )
        )
    children.append(Child("simnet", [*umci, "simnet", *common], log_dir / "simnet.log"))
    packed: dict[str, list[str]] = {"--link": [], "--vehicle": []}
    for link in scenario.links:
        device = _device(scenario, link.name) if options.emulated else "sim"
        for node in link.nodes:
            where = ["--node", node, "--link", link.name]
            if device == "sim" and options.pack:
                packed["--link"].append(f"{link.name}/{node}")
                continue
            if device != "sim":
                pty = log_dir / f"pty-{link.name}-{node}"
                children.append(
                    Child(
                        f"modem {link.name}/{node}",
                        [*umci, "modem-emu", device, *common, *where, "--pty", str(pty)],
                        log_dir / f"modem-{link.name}-{node}.log",
                    )
                )
                where += ["--port", str(pty)]
            children.append(
                Child(
                    f"link {link.name}/{node}",
                    [*umci, "link", device, *common, *where],
                    log_dir / f"link-{link.name}-{node}.log",
                )
            )
    for rov in scenario.rovs:
        if rov.vehicle is not None and rov.vehicle.simulated:
            if options.pack:
                packed["--vehicle"].append(rov.name)
                continue
            children.append(
                Child(
                    f"vehicle {rov.name}",
                    [*umci, "vehicle-sim", *common, "--name", rov.name],
                    log_dir / f"vehicle-{rov.name}.log",
                )
            )
    for option, kind in (("--link", "links"), ("--vehicle", "vehicles")):
        if packed[option]:
            members = [arg for item in packed[option] for arg in (option, item)]
            children.append(
                Child(kind, [*umci, "pack", *common, *members], log_dir / f"{kind}.log")
            )
    # A restarted ROV node resumes its order sequence from the state directory; the
    # nodes never compile the image coder (the warm-up child does, see start).
    state = ["--state-dir", str(log_dir / "state"), "--wait-for-coder"]
    if options.pack:
        for i, names in enumerate(_deal([n.name for n in scenario.nodes], options.pack), 1):
            members = [arg for name in names for arg in ("--node", name)]
            children.append(
                Child(
                    f"nodes {i}",
                    [*umci, "pack", *common, *members, *state],
                    log_dir / f"nodes-{i}.log",
                )
            )
    else:
        for spec in scenario.nodes:
            children.append(
                Child(
                    f"node {spec.name}",
                    [*umci, "node", *common, "--name", spec.name, *state],
                    log_dir / f"node-{spec.name}.log",
                )
            )
    if options.console is not None:
        children.append(
            Child(
                "console",
                [*umci, "console", *common, "--listen", options.console.listen],
                log_dir / "console.log",
                env={TOKEN_ENV: options.console.token} if options.console.token else {},
                nice=CONSOLE_NICE,
            )
        )
    return children


def _device(scenario: Scenario, link: str) -> str:
    """The plugin that drives a link's emulated modems: RF is an S100, acoustic an S2CR;
    optical links (no serial modem of their own here) stay simulated."""
    medium = scenario.modem_of(link).medium
    return {Medium.RF: "s100", Medium.ACOUSTIC: "s2cr"}.get(medium, "sim")
