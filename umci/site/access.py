"""A site's secure Zenoh configurations: the router's (TLS only, mutual TLS, an
access-control list that denies by default) and each process's client configuration.

Every UMCI process is a client of the site's router (:mod:`umci.runtime.zsession`), so
the router's ACL sees every message any of them sends or is sent. The ACL grants, by
certificate common name (:func:`umci.site.certs.common_name`), what each kind of process
is seen doing in the code (its puts, subscriptions, queries, queryables and liveliness
tokens) and nothing else:

- a **node** ``N`` puts its own GPLI ``tx``, pose and offered images, hears its own
  GPLI ``rx``, holds the token ``N/alive`` and watches the others' tokens;
- a **link** plugin (or modem emulator) of ``N`` puts ``N``'s GPLI ``rx`` and ``state``
  and ``N``'s modem's ``air`` in the simulated water, hears ``N``'s ``tx`` and ``heard``,
  and watches the channel service's token;
- the **channel** service hears every ``air`` and pose, and puts every node's
  ``heard``: it is the simulated water, the one process that delivers frames to every
  node (through their link plugins, which alone put ``rx``); it answers ``simnet/stats``;
- the **operator** (the operator's node, or a tool of the operator's) has the operator
  node's node rights when it is that node, puts every ``rov/...`` key (statuses, images,
  orders), serves and sends ``rov/<addr>/cmd/<command>`` queries, and reads everything;
- the **console** reads everything and sends ``cmd`` and ``simnet/stats`` queries;
- an **observer** (a recorder, the swarm's own watcher, a Foxglove tap) subscribes to
  everything and watches the tokens; it may also ask ``simnet/stats`` (a read that
  changes nothing), and nothing else.

Every subject may also learn which subscribers and queryables exist (their
declarations, ``egress``): a client's publisher sends only where a subscriber matches,
so hiding the recorder's ``umci/<swarm>/**`` from a plugin would silence the plugin's
``state`` for everyone. A site's names are no secret from its own processes.

Zenoh's ACL decides by key inclusion: a message passes only if an allow rule's key
expression includes its key (for a declaration, the declared expression). So a
subscriber to ``umci/<swarm>/**`` is allowed only by a rule on that whole expression,
never by the rules on its parts.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from umci import keys
from umci.config import Scenario
from umci.runtime.zsession import CLIENT_RETRY, SECURE_ENDPOINT
from umci.site.certs import CA_CERT, issued_identities, paths
from umci.site.roles import Role, common_name

_IN, _OUT = "ingress", "egress"
#: The Zenoh 1.x ACL's message kinds this module uses.
PUT = "put"
SUBSCRIBE = "declare_subscriber"
QUERY = "query"
REPLY = "reply"
QUERYABLE = "declare_queryable"
TOKEN = "liveliness_token"
LIVELINESS_QUERY = "liveliness_query"
LIVELINESS_SUBSCRIBE = "declare_liveliness_subscriber"

Rule = dict[str, Any]


def _rule(
    rule_id: str, messages: Sequence[str], flows: Sequence[str], exprs: Sequence[str]
) -> Rule:
    return {
        "id": rule_id,
        "permission": "allow",
        "messages": list(messages),
        "flows": list(flows),
        "key_exprs": list(exprs),
    }


def _publish(rule_id: str, exprs: Sequence[str]) -> list[Rule]:
    """Putting on ``exprs``."""
    return [_rule(rule_id, [PUT], [_IN], exprs)]


def _hear(rule_id: str, exprs: Sequence[str]) -> list[Rule]:
    """Subscribing to ``exprs`` and receiving their samples."""
    return [
        _rule(f"{rule_id}-declare", [SUBSCRIBE], [_IN], exprs),
        _rule(f"{rule_id}-receive", [PUT], [_OUT], exprs),
    ]


def _watch(rule_id: str, exprs: Sequence[str]) -> list[Rule]:
    """Watching the liveliness tokens on ``exprs`` (with their history)."""
    return [
        _rule(f"{rule_id}-declare", [LIVELINESS_SUBSCRIBE, LIVELINESS_QUERY], [_IN], exprs),
        _rule(f"{rule_id}-receive", [TOKEN, REPLY], [_OUT], exprs),
    ]


def _serve(rule_id: str, exprs: Sequence[str]) -> list[Rule]:
    """Declaring a queryable on ``exprs``, receiving its queries and replying."""
    return [
        _rule(f"{rule_id}-declare", [QUERYABLE, REPLY], [_IN], exprs),
        _rule(f"{rule_id}-receive", [QUERY], [_OUT], exprs),
    ]


def _ask(rule_id: str, exprs: Sequence[str]) -> list[Rule]:
    """Sending queries on ``exprs`` and receiving their replies."""
    return [
        _rule(f"{rule_id}-send", [QUERY], [_IN], exprs),
        _rule(f"{rule_id}-receive", [REPLY], [_OUT], exprs),
    ]


class _Keys:
    """The ACL's key expressions of one swarm, built from :mod:`umci.keys`' chunks."""

    def __init__(self, swarm: str):
        self.prefix = keys.swarm_prefix(swarm)
        self.everything = keys.everything(swarm)

    def gpli(self, node: str, stream: keys.GpliStream) -> str:
        return f"{self.prefix}/{keys.check_name(node, 'node')}/gpli/*/{stream.value}"

    def water(self, node: str, stream: keys.WaterStream) -> str:
        return f"{self.prefix}/simnet/*/{node}/{stream.value}"

    def node(self, node: str, *tail: str) -> str:
        return "/".join((self.prefix, keys.check_name(node, "node"), *tail))


def acl_rules(scenario: Scenario, role: Role, name: str) -> list[Rule]:
    """The allow rules of the process ``name`` in ``role``: those on its own keys have
    ids that start with its CN; those a whole role shares, plain ids (one rule, many
    subjects)."""
    k = _Keys(scenario.swarm)
    cn = common_name(role, name)
    heard_all = f"{k.prefix}/simnet/*/*/{keys.WaterStream.HEARD.value}"
    cmd = keys.rov_cmd_all(scenario.swarm)
    stats = keys.simnet_stats(scenario.swarm)
    simnet_alive = keys.simnet_alive(scenario.swarm)
    observe = [*_hear("observe", [k.everything]), *_watch("tokens", [k.everything])]
    rules: list[Rule] = [
        # Which subscribers and queryables exist: see the module's docstring.
        _rule("declarations", [SUBSCRIBE, QUERYABLE], [_OUT], [k.everything]),
    ]
    node_names = {node.name for node in scenario.nodes}
    if role is Role.NODE or (role is Role.OPERATOR and name in node_names):
        rules += _publish(
            f"{cn}-puts",
            [
                k.gpli(name, keys.GpliStream.TX),
                k.node(name, "nav", "pose"),
                k.node(name, "camera", "offered"),
            ],
        )
        rules += _hear(f"{cn}-rx", [k.gpli(name, keys.GpliStream.RX)])
        rules.append(_rule(f"{cn}-token", [TOKEN], [_IN], [keys.alive(scenario.swarm, name)]))
        rules += _watch("nodes-alive", [keys.alive(scenario.swarm)])
    if role is Role.LINK:
        rules += _publish(
            f"{cn}-puts",
            [
                k.gpli(name, keys.GpliStream.RX),
                k.gpli(name, keys.GpliStream.STATE),
                k.water(name, keys.WaterStream.AIR),
            ],
        )
        rules += _hear(
            f"{cn}-tx",
            [k.gpli(name, keys.GpliStream.TX), k.water(name, keys.WaterStream.HEARD)],
        )
        rules += _watch("service-alive", [simnet_alive])
    if role is Role.CHANNEL:
        rules += _publish(f"{cn}-puts", [heard_all, keys.simnet_events(scenario.swarm)])
        rules += _hear(
            f"{cn}-air",
            [keys.simnet_air_all(scenario.swarm), keys.nav_pose_all(scenario.swarm)],
        )
        rules += _serve(f"{cn}-stats", [stats])
        rules.append(_rule(f"{cn}-token", [TOKEN], [_IN], [simnet_alive]))
    if role is Role.OPERATOR:
        rules += _publish("operator-rovs", [f"{k.prefix}/rov/**"])
        rules += _serve("operator-serve-cmd", [cmd])
    if role in (Role.OPERATOR, Role.CONSOLE):
        rules += _ask("command", [cmd, stats])
    if role is Role.OBSERVER:
        rules += _ask("stats", [stats])
    if role in (Role.OPERATOR, Role.CONSOLE, Role.OBSERVER):
        rules += observe
    return rules


def access_control(scenario: Scenario, identities: Iterable[tuple[Role, str]]) -> dict[str, Any]:
    """The router's ``access_control`` block: default deny, one subject per identity."""
    rules: dict[str, Rule] = {}
    subjects = []
    policies = []
    for role, name in sorted(set(identities), key=lambda i: (i[0].value, i[1])):
        if role is Role.ROUTER:
            continue
        cn = common_name(role, name)
        own = acl_rules(scenario, role, name)
        rules.update((rule["id"], rule) for rule in own)
        subjects.append({"id": cn, "cert_common_names": [cn]})
        policies.append({"rules": [rule["id"] for rule in own], "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": list(rules.values()),
        "subjects": subjects,
        "policies": policies,
    }


def swarm_identities(scenario: Scenario) -> list[tuple[Role, str]]:
    """The identities of a swarm's processes (``umci swarm --secure``): a node and a link
    identity per node (the operator's node as the operator), the channel service, the
    console and the observers (the swarm's watcher and its recorder)."""
    operator = scenario.operator.name
    found: list[tuple[Role, str]] = [(Role.OPERATOR, operator)]
    for node in scenario.nodes:
        if node.name != operator:
            found.append((Role.NODE, node.name))
    found += [(Role.LINK, node.name) for node in scenario.nodes]
    found += [
        (Role.CHANNEL, "channel"),
        (Role.CONSOLE, "console"),
        (Role.OBSERVER, "swarm"),
        (Role.OBSERVER, "recorder"),
    ]
    return found


def _files(directory: Path, *, relative: bool) -> tuple[Path, Path]:
    """The directory the config names files in, and the CA's certificate there."""
    base = Path(directory.name) if relative else directory.resolve()
    return base, base / CA_CERT


def router_config(
    scenario: Scenario,
    directory: Path,
    *,
    listen: Sequence[str] = (SECURE_ENDPOINT,),
    identities: Iterable[tuple[Role, str]] | None = None,
    relative: bool = False,
) -> dict[str, Any]:
    """The secured router's configuration (a JSON-able dict of Zenoh 1.x keys).

    ``directory``: the site directory of :mod:`umci.site.certs` (the router's certificate
    and the CA). ``identities``: whom the ACL knows (default: every process certificate
    in ``directory``); a client whose certificate is valid but not among them may connect
    and do nothing. ``relative``: name the files relative to the directory's parent (a
    template run from there) rather than by absolute path.
    """
    base, ca = _files(directory, relative=relative)
    router = paths(base, Role.ROUTER, "router")
    known = issued_identities(directory) if identities is None else list(identities)
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(ca),
                    "listen_certificate": str(router.certificate),
                    "listen_private_key": str(router.key),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            }
        },
        "access_control": access_control(scenario, known),
    }


def client_config(
    directory: Path,
    role: Role,
    name: str,
    *,
    connect: Sequence[str] = (SECURE_ENDPOINT,),
    relative: bool = False,
) -> dict[str, Any]:
    """A process's client configuration: TLS to ``connect`` with its own certificate
    and key, trusting the site's CA; it waits for the router like any UMCI client."""
    base, ca = _files(directory, relative=relative)
    own = paths(base, role, name)
    return {
        "mode": "client",
        "connect": {
            "endpoints": list(connect),
            "timeout_ms": -1,
            "exit_on_failure": False,
            "retry": CLIENT_RETRY,
        },
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(ca),
                    "connect_certificate": str(own.certificate),
                    "connect_private_key": str(own.key),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            }
        },
    }


def write_config(path: Path, config: dict[str, Any], header: str = "") -> Path:
    """Write ``config`` as a Zenoh JSON5 file (JSON is JSON5), ``header`` as comments."""
    comments = "".join(f"// {line}\n" if line else "//\n" for line in header.splitlines())
    path.write_text(comments + dumps(config) + "\n")
    return path


def dumps(value: Any, indent: str = "") -> str:
    """``value`` as JSON, one line per list item (an ACL rule per line), for a reader."""
    inner = indent + "  "
    if isinstance(value, dict) and value:
        items = [f"{inner}{json.dumps(k)}: {dumps(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{indent}}}"
    if isinstance(value, list) and any(isinstance(item, dict) for item in value):
        lines = [f"{inner}{json.dumps(item, separators=(', ', ': '))}" for item in value]
        return "[\n" + ",\n".join(lines) + f"\n{indent}]"
    return json.dumps(value, separators=(", ", ": "))
