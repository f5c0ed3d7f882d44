"""Opening Zenoh sessions the way every UMCI process does.

A process is a client of a router (``--connect``), a peer, or the router itself
(``umci router``). Multicast scouting is off unless asked for: on a vessel's network
a process should reach the router it was pointed at, not whatever answers, and tests
on loopback must not find each other's sessions. A client waits for its router
(retrying every 0.2 to 2 s) instead of failing, so the processes of a site can start
in any order. A Zenoh JSON5 file (``deploy/zenoh/*.json5``) can replace all of it.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import zenoh

from umci.errors import UmciError

log = logging.getLogger(__name__)

#: Where processes connect when not told otherwise, and where the router listens
#: (every interface: the other computers of the site reach it).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ROUTER_ENDPOINT = "tcp/0.0.0.0:7447"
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
    """A Zenoh configuration: from ``config_file`` if given, then the options on top."""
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
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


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
    try:
        return zenoh.open(conf)
    except Exception as exc:
        where = ", ".join(listen or connect or []) or "the configured endpoints"
        raise UmciError(f"cannot open a Zenoh {mode} session on {where}: {exc}") from None
