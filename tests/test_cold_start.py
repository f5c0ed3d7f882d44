"""Cold start: DEBT's kernels are compiled once, never by two processes at the same time,
and ``umci swarm`` does it before any child starts; its report says when each ROV was
first heard and first seen.

Nothing here compiles from scratch (that is ``bench/cold_start.py``, a minute on a
fresh virtual environment): the tests warm the project's cache up once, then stand in
for a process that compiles by holding the compile lock themselves, and watch real
processes wait for it.
"""

from __future__ import annotations

import fcntl
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.conftest import free_port
from tests.helpers import ROOT, wait_for
from umci import config
from umci.codecs import compiled, debt
from umci.runtime.swarm import Swarm

MERBOTS = ROOT / "deploy" / "merbots.yaml"
WAITING = "waiting for another process"
#: Generous bounds on waits for real processes (a hang guard, not a speed figure).
PATIENCE_S = 60.0


@pytest.fixture(scope="module")
def warm_cache() -> None:
    """numba's cache of the coder, warm (compiled here if no test compiled it yet)."""
    debt.warm_up()
    assert compiled.is_warm()


@pytest.fixture
def compile_lock(warm_cache: None) -> Iterator[Callable[[], None]]:
    """The compile lock held exclusively, as a process that compiles holds it; yields
    its release."""
    with compiled.lock_path().open("ab") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        try:
            yield lambda: fcntl.flock(held, fcntl.LOCK_UN)
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)


def test_after_a_warm_up_images_need_nothing_more_from_numba(warm_cache: None) -> None:
    """The warm-up calls every kernel an encode or decode can reach, so nothing loads
    (or, on a cold cache, compiles) later, outside the lock: numba logs every cache
    file it reads, and after the warm-up it reads none, whatever the image (grey or
    colour, a budget that runs out or one that codes every plane, a region of
    interest). The warm-up before this one never reached the encoder's flush."""
    code = """if True:
        import numpy as np
        from umci.codecs import debt
        debt.warm_up()
        print("warm", flush=True)
        rng = np.random.default_rng(1)
        grey = rng.integers(0, 256, (240, 320), dtype=np.uint8)
        colour = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
        for image in (grey, colour):
            for budget in (600, 1 << 20):
                debt.decode(debt.encode(image, budget))
                debt.decode(debt.encode(image, budget, roi=[(8, 8, 64, 48)], roi_shift=4))
        print("done", flush=True)
    """
    env = {**os.environ, "NUMBA_DEBUG_CACHE": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=PATIENCE_S,
        cwd=ROOT,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "warm" in lines, lines
    assert lines[-1] == "done", lines
    assert any("[cache] data loaded" in line for line in lines[: lines.index("warm")])
    assert [line for line in lines[lines.index("warm") :] if "[cache]" in line] == []


def test_a_process_that_finds_the_coder_being_compiled_waits_then_loads_it(
    compile_lock: Callable[[], None],
) -> None:
    """While another process compiles (the lock held), a process that warms up touches
    none of numba's cache: it says it waits, and once the lock goes it loads the
    cache the other wrote, compiling nothing."""
    code = (
        "import logging; logging.basicConfig(level=logging.INFO); "
        "from umci.codecs import debt; "
        "print('compiled' if debt.warm_up() else 'loaded')"
    )
    env = {**os.environ, "NUMBA_DEBUG_CACHE": "1", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=ROOT,
    )
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    before: list[str] = []
    try:
        while not any(WAITING in line for line in before):
            line = lines.get(timeout=PATIENCE_S)
            if line is None:
                break
            before.append(line)
        assert any(WAITING in line for line in before), before
        # numba logs every index and data file it reads or writes: none yet.
        assert not any("[cache]" in line for line in before), before
        assert proc.poll() is None
    finally:
        compile_lock()
    proc.wait(timeout=PATIENCE_S)
    after = []
    while (line := lines.get(timeout=PATIENCE_S)) is not None:
        after.append(line)
    assert proc.returncode == 0, after
    assert any("[cache] data loaded" in line for line in after), after
    assert not any("[cache] data saved" in line for line in after), after
    assert after[-1] == "loaded"


@pytest.mark.realtime
def test_the_nodes_run_while_the_coder_compiles_and_never_compile_it(
    tmp_path: Path, compile_lock: Callable[[], None]
) -> None:
    """``Swarm.start`` begins its warm-up child first and every other child with it; the
    nodes are told never to compile the coder. With the compile lock held (here, as by
    a process compiling) the ROV's statuses come and no image, and its node waits for
    the lock. Once the lock goes, the child and the node load the warm cache and the
    images come."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    swarm = Swarm(config.load_scenario(MERBOTS), MERBOTS, endpoint, tmp_path)
    nodes = [child for child in swarm.children if child.name.startswith("node ")]
    assert len(nodes) == 2
    assert all("--wait-for-coder" in child.args for child in nodes)
    said: list[str] = []
    try:
        swarm.start(said.append)
        assert all(child.proc is not None for child in swarm.children)
        rov_log = tmp_path / "node-bluerov.log"
        try:
            assert wait_for(lambda: swarm.rows()[0]["statuses"] >= 2, PATIENCE_S), swarm.rows()
            assert wait_for(lambda: WAITING in rov_log.read_text(), PATIENCE_S)
            assert wait_for(lambda: any(WAITING in line for line in said), PATIENCE_S), said
            assert swarm.rows()[0]["images"] == 0
            assert swarm.warm_up_s is None  # still waiting
        finally:
            compile_lock()
        assert wait_for(lambda: swarm.rows()[0]["images"] >= 1, 2 * PATIENCE_S), swarm.rows()
        assert wait_for(lambda: swarm.warm_up_s is not None, PATIENCE_S)
        assert not swarm.compiled  # it loaded the warm cache
        log = rov_log.read_text()
        assert log.index(WAITING) < log.index("DEBT's kernels loaded")
        assert "DEBT's kernels compiled" not in log
    finally:
        swarm.stop()
    log = (tmp_path / "compile.log").read_text()
    assert log.index(WAITING) < log.index("DEBT's kernels loaded")


def test_a_process_told_not_to_compile_waits_on_a_cold_cache_nobody_compiles(
    tmp_path: Path,
) -> None:
    """What a swarm's node does on a fresh install before the warm-up child has the
    lock: it finds the cache cold and the lock free, and still compiles nothing (numba
    writes no cache file), saying once that it waits."""
    cache = tmp_path / "numba-cache"  # empty: a cold cache
    code = (
        "import logging; logging.basicConfig(level=logging.INFO); "
        "from umci.codecs import debt; debt.warm_up(compile=False); print('loaded')"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert WAITING in first, first
        time.sleep(3 * compiled.WAIT_POLL_S)  # several looks at the cache
        assert proc.poll() is None
        assert not list(cache.rglob("*.nbi"))
        assert not list(cache.rglob("*.nbc"))
    finally:
        proc.kill()
        out = proc.communicate(timeout=PATIENCE_S)[0]
    assert out.count(WAITING) == 0  # said once, before the loop (the first line)


def test_the_report_gives_each_rovs_first_status_and_image_from_the_command() -> None:
    scenario = config.load_default()
    swarm = Swarm(
        scenario, Path("twinbot.yaml"), "tcp/127.0.0.1:1", Path("."), command_started=990.0
    )
    swarm.started, swarm.stopped = 1000.0, 1100.0  # 10 s compiling before the router
    first, second, *never = scenario.rovs
    for t in (1006.5, 1012.0):
        swarm.rovs[first.address].statuses.add(t)
    swarm.rovs[first.address].first_image = 1031.25
    swarm.rovs[second.address].statuses.add(1020.0)
    rovs = swarm.report()["rovs"]
    assert (rovs[first.name]["first_status_s"], rovs[first.name]["first_image_s"]) == (16.5, 41.25)
    assert (rovs[second.name]["first_status_s"], rovs[second.name]["first_image_s"]) == (30.0, None)
    for rov in never:
        assert (rovs[rov.name]["first_status_s"], rovs[rov.name]["first_image_s"]) == (None, None)
    # The fields it had are all still there.
    assert {"hops", "status_interval_s_mean", "status_interval_s_max", "images_delivered"} <= set(
        rovs[first.name]
    )


def test_the_first_image_is_the_first_whole_one(zenoh_router: str, tmp_path: Path) -> None:
    """A prefix of an image (``complete`` false) is not an image delivered; the first
    whole one sets the time, and later ones leave it."""
    import zenoh

    from tests.conftest import zenoh_config
    from umci import keys
    from umci.runtime import messages

    swarm = Swarm(config.load_scenario(MERBOTS), MERBOTS, zenoh_router, tmp_path)
    swarm.listen()
    image = keys.rov_image("merbots", 1)
    seen = swarm.rovs[1]
    client = zenoh.open(zenoh_config("client", connect=zenoh_router))
    try:
        time.sleep(0.5)  # the swarm's subscribers reach the router
        client.put(image, messages.pack({"sequence": 1, "complete": False, "debt": b"x"}))
        client.put(image, messages.pack({"sequence": 1, "complete": True, "debt": b"xy"}))
        assert wait_for(lambda: seen.images == 1, timeout=10)
        first = seen.first_image
        client.put(image, messages.pack({"sequence": 2, "complete": True, "debt": b"xyz"}))
        assert wait_for(lambda: seen.images == 2, timeout=10)
    finally:
        client.close()
        assert swarm._session is not None
        swarm._session.close()
    assert first is not None
    assert seen.first_image == first
    assert swarm.report()["rovs"]["bluerov"]["first_image_s"] == round(
        first - swarm.command_started, 3
    )


def test_the_decoders_half_of_a_parallel_compile_decodes_what_the_encoder_makes(
    warm_cache: None,
) -> None:
    """The decoder's helper decodes a stored stream, so it must stay the encoder's: the
    64-byte budget's stream is its prefix, and both decode to the warm-up image."""
    image = debt.warm_up_image()
    assert debt.encode(image, 4096) == debt.WARM_UP_STREAM
    assert debt.encode(image, 64) == debt.WARM_UP_STREAM[:64]
    assert debt.decode(debt.WARM_UP_STREAM).shape == image.shape


@pytest.mark.parametrize("part", compiled.PARTS)
def test_each_half_of_a_parallel_compile_runs_alone_without_the_lock(
    compile_lock: Callable[[], None], part: str
) -> None:
    """The helpers run while their parent holds the exclusive lock: they must not wait
    for it (they would wait for ever), nor say anything but their exit status."""
    result = subprocess.run(
        [sys.executable, "-m", "umci.codecs.warm_up", "--part", part],
        capture_output=True, text=True, timeout=PATIENCE_S, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert WAITING not in result.stderr
    assert result.stdout == ""


def test_the_warm_up_child_refuses_an_unknown_argument() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "umci.codecs.warm_up", "--part", "everything"],
        capture_output=True, text=True, timeout=PATIENCE_S, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2
    assert "usage:" in result.stderr
