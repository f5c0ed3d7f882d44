"""``umci config``: check a scenario file, or show the built-in one.

``check`` is what to run after editing a scenario: it either prints the scenario as
every runtime will see it (defaults filled in, modems resolved, the routing tree
drawn on top), with a warning for every ROV its start poses leave silent, or one
``FILE:LINE: PATH: MESSAGE`` line per problem.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator

from umci import config

#: Exit status of a successful command.
EXIT_OK = 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci config`` and its subcommands ``check`` and ``show``."""
    parser = subparsers.add_parser(
        "config",
        help="check a scenario file or show the built-in one",
        description=(
            "Validate scenario files (the swarm's nodes, links and modems, in YAML) and "
            "print them resolved: every default filled in, the modems' channel models "
            "merged over the built-in catalogue, the routing tree drawn on top."
        ),
    )
    commands = parser.add_subparsers(dest="config_command", metavar="SUBCOMMAND", required=True)

    check = commands.add_parser(
        "check",
        help="validate a scenario file and print it resolved",
        description=(
            "Validate FILE. On success print its topology tree (as YAML comments) and "
            "the resolved scenario on standard output and exit 0, with one line "
            "FILE: warning: MESSAGE on standard error for each hop that carries nothing "
            "at the start poses (out of its modem's range, or a hopeless bit error rate) "
            "and each ROV the operator can therefore never hear; otherwise print one "
            "line per problem, FILE:LINE: PATH: MESSAGE, on standard error and exit 2."
        ),
    )
    check.add_argument("file", metavar="FILE", help="scenario file, e.g. deploy/twinbot.yaml")
    check.set_defaults(func=run_check)

    show = commands.add_parser(
        "show",
        help="print a built-in scenario (the default: TWINBOT)",
        description=(
            "Print a scenario shipped with UMCI, resolved like 'umci config check' does; "
            "with --raw, the file as shipped, comments included (a starting point for "
            "your own: umci config show --raw > my-swarm.yaml)."
        ),
    )
    show.add_argument(
        "name",
        metavar="NAME",
        nargs="?",
        default=config.DEFAULT_SCENARIO,
        choices=config.PACKAGED_SCENARIOS,
        help=(
            f"which built-in scenario: {', '.join(config.PACKAGED_SCENARIOS)} "
            f"(default: {config.DEFAULT_SCENARIO}, the one 'umci swarm' runs with no file)"
        ),
    )
    show.add_argument(
        "--raw", action="store_true", help="print the file as shipped instead of resolved"
    )
    show.set_defaults(func=run_show)


def run_check(args: argparse.Namespace) -> int:
    """``umci config check FILE``: a bad file raises ConfigError, which umci.cli reports.

    A file that loads but leaves a ROV silent still exits 0: the warnings say why, and
    the scenario may mean it (a ROV a pilot brings into range).
    """
    scenario = config.load_scenario(args.file)
    for warning in config.scenario_warnings(scenario):
        print(f"{args.file}: warning: {warning}", file=sys.stderr)
    print(resolved_text(scenario, args.file), end="")
    return EXIT_OK


def run_show(args: argparse.Namespace) -> int:
    """``umci config show [NAME] [--raw]``."""
    if args.raw:
        print(config.packaged_text(args.name), end="")
    else:
        scenario = config.load_packaged(args.name)
        print(resolved_text(scenario, f"built-in {args.name}"), end="")
    return EXIT_OK


def resolved_text(scenario: config.Scenario, source: str) -> str:
    """The resolved scenario YAML, preceded by its topology tree as YAML comments."""
    rovs = len(scenario.rovs)
    header = [
        f"Scenario {source}: swarm {scenario.swarm}, {rovs} ROV{'s' if rovs != 1 else ''}, "
        f"{len(scenario.links)} link{'s' if len(scenario.links) != 1 else ''}, resolved.",
        "Topology (link [modem] node (address, relay, hops from the operator)):",
        "",
        *topology_lines(scenario),
    ]
    comments = "".join(f"# {line}".rstrip() + "\n" for line in header)
    return comments + "\n" + config.dump_scenario(scenario)


def topology_lines(scenario: config.Scenario) -> list[str]:
    """The routing tree, one node per line, drawn with box characters.

    ``operator (0)`` then, indented under each master, ``└─ rf1 [s100] iv1 (2, relay,
    2 hops)``: the link that reaches the node, its modem and the node.
    """
    operator = scenario.operator
    return [f"{operator.name} ({operator.address})", *_subtree(scenario, operator.name, "")]


def _subtree(scenario: config.Scenario, name: str, indent: str) -> Iterator[str]:
    children = scenario.children(name)
    for position, child in enumerate(children):
        last = position == len(children) - 1
        yield indent + ("└─ " if last else "├─ ") + _describe(scenario, child)
        yield from _subtree(scenario, child, indent + ("   " if last else "│  "))


def _describe(scenario: config.Scenario, name: str) -> str:
    """``rf1 [s100] iv1 (2, relay, 2 hops)`` for a node below the operator."""
    node = scenario.node(name)
    step = scenario.parent(name)
    link = scenario.link(step[1]) if step else None
    hops = scenario.hops(name)
    tags = [str(node.address), *(["relay"] if node.relay else []), f"{hops} hop" + "s" * (hops > 1)]
    via = f"{link.name} [{link.modem}] " if link else ""
    return f"{via}{name} ({', '.join(tags)})"
