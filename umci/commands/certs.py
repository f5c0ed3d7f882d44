"""``umci certs init|issue|zenoh``: a site's CA, its processes' certificates, and the
Zenoh configurations that use them (:mod:`umci.site`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from umci.commands.common import scenario_argument, scenario_from_args
from umci.site.roles import Role

#: The roles a process certificate may have (the router's is made by ``init``).
ISSUABLE = [role.value for role in Role if role is not Role.ROUTER]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``umci certs`` and its actions."""
    certs = subparsers.add_parser(
        "certs",
        help="make a site's CA and its processes' certificates (Zenoh mutual TLS)",
        description=(
            "Secure a site's Zenoh router: a site CA (init), one certificate per process "
            "(issue), and the router's and the clients' Zenoh files (zenoh): TLS only, "
            "mutual TLS, an access-control list that denies by default. A certificate's "
            "common name is <name>.<role>: the router grants rights by it "
            "(docs/security.md). Private keys are written readable by their owner only."
        ),
    )
    actions = certs.add_subparsers(dest="action", metavar="ACTION", required=True)
    init = actions.add_parser(
        "init",
        help="create the site CA and the router's certificate in DIR",
        description=(
            "Create DIR/ca.pem and DIR/ca-key.pem (the site CA) and DIR/router.pem and "
            "DIR/router-key.pem (the router's certificate, valid for localhost, 127.0.0.1 "
            "and every --host). Keep ca-key.pem off the vessel's computers once the "
            "certificates are issued. Refuses to replace a CA unless --force."
        ),
    )
    init.add_argument("directory", metavar="DIR", type=Path, help="the site's directory")
    init.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="HOST",
        help="a name or address other computers reach the router by (repeatable)",
    )
    init.add_argument("--site", default="umci", help="the CA's name (default umci)")
    init.add_argument("--force", action="store_true", help="replace an existing CA")
    init.set_defaults(func=run_init)

    issue = actions.add_parser(
        "issue",
        help="issue one process's certificate, signed by DIR's CA",
        description=(
            "Write DIR/<role>-<NAME>.pem and its key DIR/<role>-<NAME>-key.pem, common "
            "name <NAME>.<role>. Roles: operator (the operator's node and tools: serves and "
            "sends commands), node (a ROV's node, NAME its scenario name; its simulated "
            "vehicle too), link (a node's link plugins and modem emulators, NAME the node's "
            "name), channel (the channel service, umci simnet), observer (recorders, "
            "taps: subscribe only), console (umci console). Refuses to replace a "
            "certificate unless --force."
        ),
    )
    issue.add_argument("directory", metavar="DIR", type=Path, help="the site's directory")
    issue.add_argument("--role", required=True, choices=ISSUABLE, help="what the process is")
    issue.add_argument("name", metavar="NAME", help="the process's name (a node's for node, link)")
    issue.add_argument("--force", action="store_true", help="replace an existing certificate")
    issue.set_defaults(func=run_issue)

    zenoh = actions.add_parser(
        "zenoh",
        help="write the router's and every process's Zenoh file for DIR's certificates",
        description=(
            "Write DIR/router.json5 (TLS listen endpoints, mutual TLS, and an access-control "
            "list for the scenario and every certificate issued in DIR) and DIR/<role>-"
            "<NAME>.json5 for each certificate (pass it to the process with --zenoh-config). "
            "Issue a certificate later and run this again, then restart the router: Zenoh "
            "reads its access control once."
        ),
    )
    zenoh.add_argument("directory", metavar="DIR", type=Path, help="the site's directory")
    scenario_argument(zenoh)
    zenoh.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="where the router listens (repeatable; default tls/127.0.0.1:7447; "
        "tls/0.0.0.0:7447 for the other computers of the site)",
    )
    zenoh.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="where the clients reach the router (repeatable; default the first --listen, "
        "a wildcard address read as 127.0.0.1)",
    )
    zenoh.set_defaults(func=run_zenoh)


def run_init(args: argparse.Namespace) -> int:
    """``umci certs init``."""
    from umci.site.certs import init_ca

    router = init_ca(args.directory, site=args.site, hosts=args.host, force=args.force)
    print(f"site CA in {args.directory}; router certificate {router.certificate}")
    return 0


def run_issue(args: argparse.Namespace) -> int:
    """``umci certs issue``."""
    from umci.site.certs import issue

    issued = issue(args.directory, Role(args.role), args.name, force=args.force)
    print(f"{issued.common_name}: {issued.certificate} (key {issued.key})")
    return 0


def run_zenoh(args: argparse.Namespace) -> int:
    """``umci certs zenoh``."""
    from umci.errors import UmciError
    from umci.runtime.zsession import SECURE_ENDPOINT
    from umci.site.access import client_config, router_config, write_config
    from umci.site.certs import ca_paths, issued_identities, paths

    if not ca_paths(args.directory)[0].exists():
        raise UmciError(f"{args.directory} has no CA yet: run 'umci certs init' first")
    scenario = scenario_from_args(args)
    listen = args.listen or [SECURE_ENDPOINT]
    if any(not endpoint.startswith("tls/") for endpoint in listen):
        raise UmciError(f"--listen {' '.join(listen)}: a secured router listens on tls/ only")
    connect = args.connect or [listen[0].replace("0.0.0.0", "127.0.0.1")]
    identities = issued_identities(args.directory)
    header = f"umci certs zenoh for swarm {scenario.swarm}: `umci router --zenoh-config` this."
    written = write_config(
        args.directory / "router.json5",
        router_config(scenario, args.directory, listen=listen, identities=identities),
        header,
    )
    print(f"{written} (router, {len(identities)} identities)")
    for role, name in identities:
        path = paths(args.directory, role, name).certificate.with_suffix(".json5")
        write_config(path, client_config(args.directory, role, name, connect=connect))
        print(f"{path} ({name}.{role.value})")
    return 0
