"""Shared fixtures (a real Zenoh router on a loopback port), and how the suite is split
between its two workers (pytest-xdist, ``-n 2 --dist loadgroup`` in pyproject.toml)."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator

import pytest
import zenoh

#: Modules whose tests all run in the real-time group: they hold numba's compile lock
#: (which every process loading DEBT's kernels waits on) or time what other processes do.
SERIAL_MODULES = {"test_cold_start.py"}


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The real-time tests form one group, run one at a time on one worker, so that no
    two swarms share the two cores; the other worker takes every other module whole
    (a module's fixtures are then built once)."""
    for item in items:
        serial = item.get_closest_marker("realtime") or item.path.name in SERIAL_MODULES
        item.add_marker(pytest.mark.xdist_group("realtime" if serial else item.path.stem))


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
