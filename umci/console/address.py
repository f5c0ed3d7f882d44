"""Where a console listens, and whether it needs a token: no heavy imports, since
``umci swarm`` checks this before it starts anything."""

from __future__ import annotations

import secrets
from dataclasses import dataclass

#: Where a console listens unless told (``umci console``, ``umci swarm``): this computer only.
DEFAULT_LISTEN = "127.0.0.1:8080"
#: Addresses that only this computer reaches: no token is needed there.
LOOPBACK = frozenset({"127.0.0.1", "::1", "localhost"})
#: The access token a parent (``umci swarm``, which prints the URL) chose for its console.
TOKEN_ENV = "UMCI_CONSOLE_TOKEN"


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8080`` for IPv6); ValueError saying what is wrong."""
    host, sep, port = text.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--listen {text!r} is not HOST:PORT (e.g. 127.0.0.1:8080)")
    return host, int(port)


@dataclass(frozen=True)
class ConsoleAddress:
    """Where a console listens, and the token it asks for (None on loopback)."""

    host: str
    port: int
    token: str | None

    @classmethod
    def for_listen(cls, host: str, port: int, token: str | None = None) -> ConsoleAddress:
        """A console on ``host:port``: off loopback, with ``token`` or a new one."""
        if host in LOOPBACK:
            return cls(host, port, None)
        return cls(host, port, token or secrets.token_urlsafe(18))

    @property
    def listen(self) -> str:
        """``HOST:PORT``, as ``--listen`` takes it."""
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"

    @property
    def url(self) -> str:
        shown = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{shown}:{self.port}/" + (f"?token={self.token}" if self.token else "")
