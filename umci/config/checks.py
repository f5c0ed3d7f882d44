"""The checks of a scenario that look at more than one field, and its warnings.

The checks run at the end of validation (:class:`~umci.config.schema.Scenario`) and
stop at the first problem, since later ones often follow from it: unique names and
addresses, links that name known nodes and modems, and masters-to-members edges
that form a tree rooted at the operator. The warnings (:func:`scenario_warnings`)
are about a valid scenario that cannot work as placed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from itertools import pairwise
from typing import TYPE_CHECKING

from umci.config.fields import LocatedError
from umci.config.modems import MODEM_CATALOGUE, ModemModel
from umci.stack.frame import FORMATS, OPERATOR_ADDRESS

if TYPE_CHECKING:
    from umci.config.schema import Link, Node, Scenario

# ---------------------------------------------------------------------------------------
# Semantic checks (after field validation, on models)


def check_nodes(nodes: tuple[Node, ...]) -> None:
    """Names and addresses are unique, and there is exactly one operator."""
    seen_names: dict[str, int] = {}
    seen_addresses: dict[int, int] = {}
    for index, node in enumerate(nodes):
        if node.name in seen_names:
            raise LocatedError(
                f"name {node.name} is already used by nodes[{seen_names[node.name]}]",
                ("nodes", index, "name"),
                node.name,
            )
        if node.address in seen_addresses:
            first = seen_addresses[node.address]
            raise LocatedError(
                f"address {node.address} is already used by nodes[{first}] ({nodes[first].name})",
                ("nodes", index, "address"),
                node.address,
            )
        seen_names[node.name] = index
        seen_addresses[node.address] = index
    if OPERATOR_ADDRESS not in seen_addresses:
        raise LocatedError(
            "no operator: exactly one node must have role operator and address 0", ("nodes",)
        )


def check_links(scenario: Scenario) -> None:
    """Link names are unique and every link names known nodes and a known modem."""
    node_names = [node.name for node in scenario.nodes]
    seen: dict[str, int] = {}
    for index, link in enumerate(scenario.links):
        if link.name in seen:
            raise LocatedError(
                f"name {link.name} is already used by links[{seen[link.name]}]",
                ("links", index, "name"),
                link.name,
            )
        seen[link.name] = index
        for position, name in enumerate(link.nodes):
            if name not in node_names:
                raise LocatedError(
                    f"unknown node {name}; the nodes are {', '.join(node_names)}",
                    ("links", index, "nodes", position),
                    name,
                )
        _check_modem_reference(scenario, index, link)


def _check_modem_reference(scenario: Scenario, index: int, link: Link) -> None:
    """The link's modem exists, and its medium is the one the link says."""
    modem = scenario.modems.get(link.modem)
    if modem is None:
        known = sorted(set(MODEM_CATALOGUE) | set(scenario.modems))
        raise LocatedError(
            f"unknown modem {link.modem}; the known modems are {', '.join(known)}",
            ("links", index, "modem"),
            link.modem,
        )
    if link.medium is not modem.medium:
        raise LocatedError(
            f"medium does not match modem {link.modem}, which is {modem.medium.value}",
            ("links", index, "medium"),
            link.medium.value if link.medium else None,
        )


def check_tree(scenario: Scenario) -> None:
    """Masters-to-members edges form a tree rooted at the operator; relays say so."""
    index_of = {node.name: index for index, node in enumerate(scenario.nodes)}
    parents = _unique_parents(scenario)
    for node in scenario.rovs:
        _check_reaches_operator(node.name, scenario.operator.name, parents, index_of)
    for node in scenario.rovs:
        mastered = [link.name for link in scenario.links if link.master == node.name]
        if mastered and not node.relay:
            raise LocatedError(
                f"{node.name} is master of link {mastered[0]} but relay is false",
                ("nodes", index_of[node.name], "relay"),
                node.relay,
            )


def _unique_parents(scenario: Scenario) -> dict[str, str]:
    """Child -> parent; each node is a non-master on at most one link, never the operator."""
    parents: dict[str, str] = {}
    via: dict[str, str] = {}
    operator = scenario.operator.name  # exactly one, check_nodes has made sure
    for index, link in enumerate(scenario.links):
        for position, child in enumerate(link.nodes):
            if child == link.master:
                continue
            where = ("links", index, "nodes", position)
            if child == operator:
                raise LocatedError(
                    f"the operator is the root of the tree and must be the master of "
                    f"every link it is on, not polled by {link.master}",
                    where,
                    child,
                )
            if child in parents:
                raise LocatedError(
                    f"{child} has two parents: {parents[child]} on link {via[child]} and "
                    f"{link.master} on link {link.name}",
                    where,
                    child,
                )
            parents[child] = link.master
            via[child] = link.name
    return parents


def _check_reaches_operator(
    name: str, operator: str, parents: Mapping[str, str], index_of: Mapping[str, int]
) -> None:
    """Following parents from ``name`` ends at the operator, not in a loop or a dead end."""
    chain = [name]
    while chain[-1] in parents:
        step = parents[chain[-1]]
        if step in chain:
            # Printed parent first: "rov1 -> rov2" reads "rov1 polls rov2".
            loop = [*chain[chain.index(step) :], step]
            raise LocatedError(
                "cycle: " + " -> ".join(reversed(loop)), ("nodes", index_of[step]), step
            )
        chain.append(step)
    top = chain[-1]
    if top != operator:
        raise LocatedError(
            f"{top} is not connected to the operator: no link has it as a polled (non-master) node",
            ("nodes", index_of[top]),
            top,
        )


# ---------------------------------------------------------------------------------------
# Warnings: what loads but cannot work as placed
#
# A scenario can be valid and still leave a ROV silent from the first second: its link's
# two ends start farther apart than the modem reaches (or closer than its minimum), or
# the bit error rate there lets nothing through. Nothing moves a ROV that hears no
# order, so in virtual time it stays silent for the whole run. These are warnings, not
# errors: a scenario may mean it (a ROV that a pilot brings into range in real time).

#: The shortest frame on any link: the smallest framing's overhead and one payload byte.
_SHORTEST_FRAME_BITS = 8 * min(fmt.size(1) for fmt in FORMATS.values())
#: Below this chance of arriving intact, a frame "never" gets through.
_HOPELESS_FRAME_ODDS = 1e-6


def scenario_warnings(scenario: Scenario) -> list[str]:
    """One line per problem of the start poses, for ``umci config check`` and the runtimes.

    First every hop (a link's master and one of the nodes it polls) that carries
    nothing at the start: out of the modem's range window, or a bit error rate at which
    not one frame in a million arrives intact (the shortest frame, so no frame does
    better), or a rate that cannot be computed there. Then every ROV whose path to the
    operator crosses such a hop, since the operator can never hear it.
    """
    dead: dict[tuple[str, str], str] = {}
    lines: list[str] = []
    for link in scenario.links:
        modem = scenario.modems[link.modem]
        master = scenario.node(link.master)
        for name in link.nodes:
            if name == link.master:
                continue
            distance = master.pose.distance_to(scenario.node(name).pose)
            problem = _hop_problem(link.modem, modem, distance)
            if problem is not None:
                dead[(link.master, name)] = link.name
                lines.append(
                    f"link {link.name}: {name} starts {_metres(distance)} from {link.master}, "
                    f"{problem}"
                )
    for rov in scenario.rovs:
        crossed = [dead[hop] for hop in pairwise(scenario.path_to(rov.name)) if hop in dead]
        if crossed:
            verb = "carries" if len(crossed) == 1 else "carry"
            lines.append(
                f"ROV {rov.name} can never be heard: its path to the operator crosses "
                f"{', '.join(crossed)}, which {verb} nothing at the start poses"
            )
    return lines


def _metres(value: float) -> str:
    """``9.06 m``, ``0.952 m``, ``1134 m``: three figures, never an exponent."""
    return f"{value:.3g} m" if value < 1000 else f"{value:.0f} m"


def _hop_problem(name: str, modem: ModemModel, distance: float) -> str | None:
    """Why a hop ``distance`` metres long carries nothing on modem ``name``, or None."""
    reach = modem.effective_max_range_m
    if distance > reach:
        murk = f" at {modem.turbidity_ntu:g} NTU" if reach < modem.max_range_m else ""
        return f"beyond the {name} modem's range of {_metres(reach)}{murk}"
    if distance < modem.min_range_m:
        return f"closer than the {name} modem's minimum range of {_metres(modem.min_range_m)}"
    try:
        rate = modem.ber_function()(distance)
    except (ArithmeticError, ValueError) as exc:
        return f"where the {name} modem's bit error rate cannot be evaluated: {exc}"
    if math.isnan(rate):
        return f"where the {name} modem's bit error rate is not a number"
    ber = min(max(rate, 0.0), 1.0)  # as the channel takes it
    if (1.0 - ber) ** _SHORTEST_FRAME_BITS < _HOPELESS_FRAME_ODDS:  # also true for BER 1
        return f"where the {name} modem's bit error rate is {ber:g}: no frame gets through"
    return None
