"""Shared fixtures: a real Zenoh router on a loopback port."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator

import pytest
import zenoh


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def zenoh_config(
    mode: str, *, listen: str | None = None, connect: str | None = None
) -> zenoh.Config:
    """A Zenoh config that stays on loopback: no multicast scouting."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    return conf


@pytest.fixture
def zenoh_router() -> Iterator[str]:
    """A Zenoh session in router mode on a loopback port; yields its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config("router", listen=endpoint))
    try:
        yield endpoint
    finally:
        router.close()


@pytest.fixture
def zenoh_client(zenoh_router: str) -> Iterator[zenoh.Session]:
    """A client session connected to :func:`zenoh_router`."""
    session = zenoh.open(zenoh_config("client", connect=zenoh_router))
    try:
        yield session
    finally:
        session.close()
