"""The secured site of one ``umci swarm --secure`` run: a fresh CA, a certificate per
process identity, the router's configuration and a client configuration per identity.

The CA lives and dies with the run (its directory is the run's): nothing outside the
run trusts it, and no key outlives the logs it sits beside.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from umci.config import Scenario
from umci.errors import UmciError
from umci.site.access import client_config, router_config, swarm_identities, write_config
from umci.site.certs import init_ca, issue, paths
from umci.site.roles import Role


@dataclass(frozen=True)
class SwarmSite:
    """Where a secured swarm's Zenoh files are."""

    directory: Path
    #: The router's configuration (``umci router --zenoh-config``).
    router: Path
    #: Each identity's client configuration (``--zenoh-config``).
    clients: dict[tuple[Role, str], Path]

    def client(self, role: Role, name: str) -> Path:
        """The client configuration of ``name`` in ``role``."""
        try:
            return self.clients[(role, name)]
        except KeyError:
            raise UmciError(f"the secured swarm has no {role.value} identity {name!r}") from None


def make_swarm_site(scenario: Scenario, directory: Path, endpoint: str) -> SwarmSite:
    """A fresh CA in ``directory`` (replacing the last run's), a certificate for every
    identity of :func:`~umci.site.access.swarm_identities`, and their Zenoh files, the
    router listening on (and the clients connecting to) ``endpoint``."""
    if not endpoint.startswith("tls/"):
        raise UmciError(f"--listen {endpoint}: a secured swarm's router listens on tls/ only")
    init_ca(directory, site=f"umci swarm {scenario.swarm}", force=True)
    identities = swarm_identities(scenario)
    clients = {}
    for role, name in identities:
        issue(directory, role, name, force=True)
        path = paths(directory, role, name).certificate.with_suffix(".json5")
        clients[(role, name)] = write_config(
            path, client_config(directory, role, name, connect=[endpoint])
        )
    router = write_config(
        directory / "router.json5",
        router_config(scenario, directory, listen=[endpoint], identities=identities),
    )
    return SwarmSite(directory, router, clients)
