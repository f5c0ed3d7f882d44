"""The roles of a site's processes and the identities their certificates carry.

Kept apart from :mod:`umci.site.certs` (which loads ``cryptography``) so that the
commands' parsers and the swarm can name roles without loading it.
"""

from __future__ import annotations

import enum


class Role(str, enum.Enum):
    """What a process is, hence what the router lets it do (:mod:`umci.site.access`)."""

    #: The operator's node (its agent serves the ``cmd`` queries and puts the ROVs'
    #: statuses) and an operator's own tools: may command every ROV.
    OPERATOR = "operator"
    #: A ROV's node (``umci node``) and its simulated vehicle: its own GPLI ``tx``, pose, token.
    NODE = "node"
    #: A node's link plugins and modem emulators: its own GPLI ``rx`` and ``state``, and its
    #: modems' side of the simulated water.
    LINK = "link"
    #: The channel service (``umci simnet``): the simulated water, the one process that
    #: delivers every node's ``heard`` frames.
    CHANNEL = "channel"
    #: Recorders, the swarm's own watcher, a Foxglove tap: subscribe only.
    OBSERVER = "observer"
    #: The operator console (``umci console``): reads everything and sends commands.
    CONSOLE = "console"
    #: The router itself (its certificate is the TLS server's).
    ROUTER = "router"


def common_name(role: Role, name: str) -> str:
    """``<name>.<role>`` (the router's certificate is plain ``router``)."""
    return "router" if role is Role.ROUTER else f"{name}.{Role(role).value}"
