"""Opening Zenoh sessions the way every UMCI process does.

A process is a client of a router (``--connect``), a peer, or the router itself
(``umci router``). Multicast scouting is off unless asked for: on a vessel's network
a process should reach the router it was pointed at, not whatever answers, and tests
on loopback must not find each other's sessions. A client waits for its router
(retrying every 0.2 to 2 s) instead of failing, so the processes of a site can start
in any order. A Zenoh JSON5 file (``deploy/zenoh/*.json5``) can replace all of it.

A router listens on loopback unless told otherwise: a plain TCP router that other
computers reach lets any of them command every ROV. :func:`exposure_warnings` says so
for a configuration that listens beyond loopback without mutual TLS (docs/security.md).
"""

from __future__ import annotations

import ipaddress
import json
import logging
from pathlib import Path

import zenoh

from umci.errors import UmciError

log = logging.getLogger(__name__)

#: Where processes connect when not told otherwise.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: Where the router listens when not told otherwise: this computer only. Other computers
#: reach a router that listens on their network (``--listen``, a Zenoh file), which
#: should be a secured one (``tls/...`` with mutual TLS and access control).
ROUTER_ENDPOINT = DEFAULT_ENDPOINT
#: Where a secured router (umci.site.access) listens when not told otherwise: loopback, TLS.
SECURE_ENDPOINT = "tls/127.0.0.1:7447"
#: Link protocols whose endpoints authenticate the other side (with mutual TLS on).
SECURE_PROTOCOLS = frozenset({"tls", "quic"})
#: How a client retries its router: quickly at first, then every 2 s.
CLIENT_RETRY = {"period_init_ms": 200, "period_max_ms": 2000, "period_increase_factor": 2}


def zenoh_config(
    mode: str,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: Path | None = None,
    multicast: bool = False,
) -> zenoh.Config:
    """A Zenoh configuration: from ``config_file`` if given, then the options on top.

    A router that neither ``listen`` nor the file tells where to listen listens on
    :data:`ROUTER_ENDPOINT` (loopback)."""
    if config_file is not None:
        try:
            conf: zenoh.Config = zenoh.Config.from_file(str(config_file))
        except Exception as exc:  # zenoh raises its own ZError with the parser's message
            raise UmciError(f"{config_file}: not a Zenoh configuration: {exc}") from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    conf.insert_json5("mode", json.dumps(mode))
    if mode == "client" and config_file is None:
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5("connect/exit_on_failure", "false")
        conf.insert_json5("connect/retry", json.dumps(CLIENT_RETRY))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    elif mode == "router" and isinstance(json.loads(conf.get_json("listen/endpoints")), dict):
        # Zenoh's own default (a table per mode) is every interface: loopback instead.
        conf.insert_json5("listen/endpoints", json.dumps([ROUTER_ENDPOINT]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def endpoints(conf: zenoh.Config, which: str) -> list[str]:
    """The ``listen`` or ``connect`` endpoints of ``conf`` (a per-mode table: the router's)."""
    value = json.loads(conf.get_json(f"{which}/endpoints"))
    if isinstance(value, dict):
        value = value.get("router") or []
    return [str(endpoint) for endpoint in value or []]


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` (``proto/host:port``, maybe ``#options``) is on this computer only."""
    protocol, _, rest = endpoint.partition("/")
    if protocol.startswith("unixsock"):
        return True  # a socket file: this computer's by construction
    address = rest.partition("#")[0]
    host = address.rpartition(":")[0].strip("[]") if ":" in address else address
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name (or a wildcard written another way): not provably local


def exposure_warnings(conf: zenoh.Config) -> list[str]:
    """Why the listening side of ``conf`` lets unknown computers in, one line each.

    A listener beyond loopback is exposed unless it is TLS (or QUIC) with mutual TLS
    (the client proves who it is) and an access-control list (what it may do)."""
    tls = json.loads(conf.get_json("transport/link/tls"))
    mtls = bool(tls.get("enable_mtls"))
    acl = bool(json.loads(conf.get_json("access_control/enabled")))
    warnings = []
    for endpoint in endpoints(conf, "listen"):
        if is_loopback(endpoint):
            continue
        protocol = endpoint.partition("/")[0]
        if protocol not in SECURE_PROTOCOLS:
            risk = "no TLS: anyone who reaches it can command every ROV and forge frames"
        elif not mtls:
            risk = "no mutual TLS: any client can connect, unauthenticated"
        elif not acl:
            risk = "no access control: every client with a certificate may do everything"
        else:
            continue
        warnings.append(
            f"listening on {endpoint} beyond this computer with {risk}; secure the site "
            "(umci certs, docs/security.md) or listen on 127.0.0.1"
        )
    return warnings


def open_session(
    mode: str = "client",
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: Path | None = None,
) -> zenoh.Session:
    """Open a session; a router that cannot be reached or an endpoint in use is a UmciError."""
    conf = zenoh_config(mode, listen=listen, connect=connect, config_file=config_file)
    if connect:
        log.info("connecting to %s (waiting until it answers)", ", ".join(connect))
    return open_configured(conf, mode)


def open_configured(conf: zenoh.Config, mode: str) -> zenoh.Session:
    """Open a session on ``conf``; a failure is a UmciError naming the endpoints."""
    try:
        return zenoh.open(conf)
    except Exception as exc:
        where = ", ".join(endpoints(conf, "connect" if mode == "client" else "listen"))
        raise UmciError(
            f"cannot open a Zenoh {mode} session on {where or 'the configured endpoints'}: {exc}"
        ) from None
