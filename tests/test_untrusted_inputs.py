"""Garbage on every key a real-time process listens to, through a real router.

Anyone on a site's Zenoh network can put anything on any key. Each process must
refuse what cannot be a sample of its key (counted on its state, or in the channel
service's ``simnet/stats``, and logged once per kind), and keep working: the
garbage below goes to running processes (``umci simnet``, ``umci link sim``, the
serial plugins on emulated modems on ptys, ``umci node`` with ``umci vehicle-sim``),
and afterwards every one is alive and a frame or a status still gets through.
The processes start once per scenario and serve every check of it.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import random
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import pytest
import zenoh

from tests.conftest import free_port
from tests.helpers import wait_for
from tests.test_runtime import MERBOTS, ROOT, TWINBOT, UMCI, Listener
from umci import keys
from umci.runtime import messages
from umci.runtime.clock import RealTimeClock
from umci.runtime.untrusted import BACKLOG, Handoff, Refusals
from umci.stack.frame import Frame, encode_frame

MEGABYTE = bytes(1_000_000)
#: A few thousand samples as fast as one client puts them.
BURST = 3000
RNG = random.Random(17)


def noise(size: int) -> bytes:
    return bytes(RNG.getrandbits(8) for _ in range(size))


#: Payloads that are not a sample of any structured key (and not a frame either).
GARBAGE = [
    b"",
    noise(1),
    noise(200),
    b"\xc1",  # never used in msgpack
    messages.pack({"north_m": 1.0, "east_m": 2.0, "down_m": 3.0})[:-4],  # truncated
    b"\x91" * 5000,  # nested 5,000 deep
    b"\xdd\xff\xff\xff\xff",  # an array that claims four billion items
    msgpack.packb([1.0, 2.0, 3.0]),
    messages.pack({"north_m": "1", "east_m": "2", "down_m": "3"}),
    messages.pack({"north_m": True, "east_m": 0.0, "down_m": 0.0}),
    messages.pack({"north_m": math.nan, "east_m": 0.0, "down_m": 0.0}),
    messages.pack({"north_m": math.inf, "east_m": -math.inf, "down_m": 0.0}),
    msgpack.packb({"north_m": msgpack.Timestamp(1, 0), "east_m": 0, "down_m": 0}),
]


class Children:
    """``umci`` processes whose output goes to files, so a test can read them while
    they run; all killed at the end."""

    def __init__(self, logs: Path):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.logs = logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.start("router", "router", "--listen", self.endpoint)

    def start(self, name: str, *args: str) -> None:
        with (self.logs / f"{name}.log").open("wb") as out:
            self.procs[name] = subprocess.Popen(
                [*UMCI, *args, *([] if name == "router" else ["--connect", self.endpoint])],
                stdout=out,
                stderr=subprocess.STDOUT,
                cwd=ROOT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def dead(self) -> dict[str, int]:
        """The children that exited, with their status."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, name: str) -> None:
        proc = self.procs[name]
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)

    def close(self) -> None:
        for proc in self.procs.values():
            proc.kill()
            proc.wait()


def put_all(session: zenoh.Session, key: str, payloads: list[bytes]) -> None:
    """Put every payload; blocking, not dropping, when the session's queue is full
    (Zenoh's default), so that a burst arrives whole."""
    for payload in payloads:
        session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def stats(session: zenoh.Session, swarm: str) -> dict[str, Any]:
    replies = list(session.get(keys.simnet_stats(swarm), timeout=10))
    assert len(replies) == 1, replies
    assert replies[0].ok is not None, replies
    return messages.unpack(replies[0].ok.payload.to_bytes())


def refused(state: dict[str, Any] | None) -> dict[str, int]:
    assert state is not None
    assert "refused" in state, state  # the counters are on the state key
    return dict(state["refused"])


# --- MERBOTS, live: operator and ROV nodes, a vehicle-sim, simulated S100 ------------

SWARM = "merbots"
OP_TX, ROV_TX = keys.gpli_tx(SWARM, "operator", "rf0"), keys.gpli_tx(SWARM, "bluerov", "rf0")
OP_RX, ROV_RX = keys.gpli_rx(SWARM, "operator", "rf0"), keys.gpli_rx(SWARM, "bluerov", "rf0")
OP_STATE = keys.gpli_state(SWARM, "operator", "rf0")
ROV_STATE = keys.gpli_state(SWARM, "bluerov", "rf0")
STATUS = keys.rov_status(SWARM, 1)
POSE_KEY = keys.nav_pose(SWARM, "bluerov")
FRAME_TO_ROV = encode_frame(Frame(b"hello, rov", 0, 1))


@pytest.fixture(scope="module")
def merbots(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Children, Listener]]:
    kids = Children(tmp_path_factory.mktemp("merbots"))
    config = ["--config", str(MERBOTS)]
    kids.start("simnet", "simnet", *config)
    for node in ("operator", "bluerov"):
        kids.start(f"link-{node}", "link", "sim", *config, "--node", node, "--link", "rf0")
    kids.start("vehicle", "vehicle-sim", *config, "--name", "bluerov")
    for node in ("operator", "bluerov"):
        kids.start(f"node-{node}", "node", *config, "--name", node)
    watch = Listener(kids.endpoint, STATUS, OP_STATE, ROV_STATE)
    try:
        assert wait_for(lambda: len(watch.got[STATUS]) >= 2, timeout=90), kids.dead()
        yield kids, watch
    finally:
        watch.close()
        kids.close()


def statuses_keep_coming(watch: Listener, kids: Children, more: int = 2) -> None:
    seen = len(watch.got[STATUS])
    assert wait_for(lambda: len(watch.got[STATUS]) >= seen + more, timeout=30), kids.dead()


@pytest.mark.realtime
def test_a_megabyte_tx_is_refused_and_the_link_carries_on(
    merbots: tuple[Children, Listener],
) -> None:
    """The issue's case: 1 MB on the operator's GPLI tx held the simulated S100 for
    over an hour of air time; it is refused by the plugin, and what a simulated modem
    puts on the air beyond one transmission is refused by the channel service."""
    kids, watch = merbots
    for key in (OP_TX, ROV_TX):
        put_all(watch.session, key, [MEGABYTE, b""])
    put_all(watch.session, keys.simnet_air(SWARM, "rf0", "operator"), [MEGABYTE])
    for state in (OP_STATE, ROV_STATE):
        assert wait_for(lambda s=state: refused(watch.last_state(s)).get("tx_too_large") == 1)
        assert refused(watch.last_state(state))["tx_empty"] == 1
    assert stats(watch.session, SWARM)["refused"]["air_too_large"] == 1
    statuses_keep_coming(watch, kids)
    assert kids.dead() == {}


@pytest.mark.realtime
def test_garbage_and_bursts_on_every_key_kind_are_refused_and_survived(
    merbots: tuple[Children, Listener],
) -> None:
    kids, watch = merbots
    session = watch.session
    before: dict[str, int] = stats(session, SWARM)["refused"]
    burst = [noise(100) for _ in range(BURST)]
    # The channel service: poses and air from anyone.
    put_all(session, POSE_KEY, [*GARBAGE, MEGABYTE, *burst])
    put_all(session, keys.nav_pose(SWARM, "ghost"), GARBAGE[:3])
    put_all(session, keys.simnet_air(SWARM, "rf0", "ghost"), [FRAME_TO_ROV, MEGABYTE])
    put_all(session, keys.simnet_air(SWARM, "rf9", "operator"), [FRAME_TO_ROV])
    # The plugins: what the nodes would transmit, and what the water would bring.
    put_all(session, OP_TX, GARBAGE[1:])
    put_all(session, keys.simnet_heard(SWARM, "rf0", "bluerov"), [MEGABYTE, *GARBAGE])
    # The nodes: what their plugins would hand up.
    for key in (OP_RX, ROV_RX):
        put_all(session, key, [*GARBAGE, MEGABYTE, *burst])
    # Liveliness tokens under odd names: the nodes watch every <node>/alive.
    tokens = [
        session.liveliness().declare_token(f"umci/{SWARM}/{name}/alive")
        for name in ("ghost", "rov", "operator")
    ]
    for token in tokens:
        token.undeclare()

    def counted() -> bool:
        now: dict[str, int] = stats(session, SWARM)["refused"]
        grew = {kind: now.get(kind, 0) - before.get(kind, 0) for kind in now}
        # Each garbage pose is refused on its size (the megabyte and the 5,000-deep
        # nesting), as undecodable, or (in a flood) as one too many waiting: none is taken.
        poses = grew.get("pose_invalid", 0) + grew.get("backlog", 0)
        return (
            poses >= len(GARBAGE) - 1 + BURST
            and grew.get("pose_too_large", 0) == 2
            and grew.get("pose_unknown", 0) == 3
            and grew.get("air_unknown", 0) == 3
        )

    assert wait_for(counted), stats(session, SWARM)["refused"]
    # The megabyte and the 5,000-byte nesting: nothing on the water sends that much.
    assert wait_for(lambda: refused(watch.last_state(ROV_STATE)).get("heard_too_large") == 2)
    statuses_keep_coming(watch, kids)
    # The ROV's position is still its vehicle's (no NaN or garbage pose was taken):
    # statuses keep coming because the ROV stays in range.
    assert kids.dead() == {}
    # Each node logged the refusals of a kind once, not once per sample.
    for node in ("node-operator", "node-bluerov"):
        log = kids.log(node)
        assert log.count("refused (rx_too_large)") == 1, log[-2000:]
        assert log.count("refused (rx_empty)") == 1, log[-2000:]
    assert kids.log("simnet").count("refused (pose_invalid)") == 1


# --- TWINBOT: the serial plugins on emulated modems on ptys ---------------------------

TW = "twinbot"
#: (link, sender, receiver) of each serial link under test: an S100 and an S2CR.
SERIAL = [("rf1", "relay", "iv1", "s100"), ("ac0", "operator", "relay", "s2cr")]


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Children, Listener]]:
    logs = tmp_path_factory.mktemp("serial")
    kids = Children(logs)
    config = ["--config", str(TWINBOT)]
    kids.start("simnet", "simnet", *config)
    for link, sender, receiver, kind in SERIAL:
        for node in (sender, receiver):
            where = ["--node", node, "--link", link]
            pty = str(logs / f"{kind}-{node}")
            kids.start(f"emu-{link}-{node}", "modem-emu", kind, *config, *where, "--pty", pty)
            kids.start(f"{kind}-{link}-{node}", "link", kind, *config, *where, "--port", pty)
    watch_keys = [keys.gpli_state(TW, s, link) for link, s, _, _ in SERIAL]
    watch_keys += [keys.gpli_rx(TW, r, link) for link, _, r, _ in SERIAL]
    watch = Listener(kids.endpoint, *watch_keys)
    try:
        for link, sender, _, _ in SERIAL:
            state = keys.gpli_state(TW, sender, link)
            assert wait_for(
                lambda s=state: (watch.last_state(s) or {}).get("state") == "up", timeout=60
            ), kids.dead()
        yield kids, watch
    finally:
        watch.close()
        kids.close()


def crosses(watch: Listener, link: str, sender: str, receiver: str, payload: bytes) -> bool:
    """Whether a frame put on the sender's tx comes up on the receiver's rx, put again
    every few seconds while the plugin's outbox may still be full of a burst."""
    frame = encode_frame(Frame(payload, 0, 1))
    rx = keys.gpli_rx(TW, receiver, link)
    for _ in range(8):
        watch.session.put(keys.gpli_tx(TW, sender, link), frame)
        if wait_for(lambda: any(data == frame for _, data in watch.got[rx]), timeout=4):
            return True
    return False


@pytest.mark.realtime
@pytest.mark.parametrize(("link", "sender", "receiver", "kind"), SERIAL)
def test_the_serial_plugins_refuse_a_megabyte_tx_and_survive_a_burst(
    serial: tuple[Children, Listener], link: str, sender: str, receiver: str, kind: str
) -> None:
    kids, watch = serial
    state = keys.gpli_state(TW, sender, link)
    put_all(watch.session, keys.gpli_tx(TW, sender, link), [MEGABYTE, b""])
    assert wait_for(lambda: refused(watch.last_state(state)).get("tx_too_large") == 1)
    assert refused(watch.last_state(state))["tx_empty"] == 1
    assert crosses(watch, link, sender, receiver, f"after a megabyte on {kind}".encode())
    # A burst: the outbox takes a few, refuses the rest, and drains.
    put_all(watch.session, keys.gpli_tx(TW, sender, link), [noise(8) for _ in range(BURST)])
    assert wait_for(lambda: (watch.last_state(state) or {}).get("tx_overflow", 0) > 0)
    # Garbage the emulated modems hear from the water, and one too large to be a packet.
    heard = keys.simnet_heard(TW, link, receiver)
    put_all(watch.session, heard, [MEGABYTE, *GARBAGE, *[noise(50) for _ in range(BURST)]])
    assert crosses(watch, link, sender, receiver, f"after a burst on {kind}".encode())
    assert kids.dead() == {}
    assert kids.log(f"emu-{link}-{receiver}").count("refused (heard_too_large)") == 1


def test_a_flood_handed_to_the_loop_is_bounded_and_a_failing_sample_does_not_stop_it() -> None:
    """What a Zenoh callback hands to the loop waits in a bounded backlog: past it,
    samples are refused (counted), not queued; one whose handling raises is counted
    and the loop goes on with the next."""
    loop = asyncio.new_event_loop()
    try:
        refusals = Refusals(logging.getLogger("test"))
        handoff = Handoff(RealTimeClock(loop).call_soon, refusals)
        done: list[int] = []
        taken = [handoff.submit("a sample", done.append, n) for n in range(BACKLOG + 5)]
        assert taken == [True] * BACKLOG + [False] * 5
        assert refusals.counts() == {"backlog": 5}
        loop.run_until_complete(asyncio.sleep(0))
        assert done == list(range(BACKLOG))
        # The loop took them all: there is room again.
        assert handoff.submit("a bad sample", lambda: 1 / 0)
        assert handoff.submit("a sample", done.append, -1)
        loop.run_until_complete(asyncio.sleep(0))
        assert done[-1] == -1
        assert refusals.counts() == {"backlog": 5, "failed": 1}
    finally:
        loop.close()


def test_a_transmission_is_taken_within_one_to_its_bound_and_refused_by_kind_outside() -> None:
    """Every relayed transmission (a plugin's tx, the channel's air, a node's rx) is
    checked by one rule: empty and oversize ones are refused under their own kinds."""
    refusals = Refusals(logging.getLogger("test"))
    taken = [refusals.within("tx", size, 10, f"a {size}-byte tx") for size in (0, 1, 10, 11)]
    assert taken == [False, True, True, False]
    assert refusals.counts() == {"tx_empty": 1, "tx_too_large": 1}
