"""FLEET14, the whole 4-bit address space, in virtual time at reduced duration.

Fourteen ROVs behind one acoustic trunk, two RF cells and three optical links: the
scenario ``umci swarm`` must carry on one laptop (issue 13). Here the multi-hop world
runs five minutes of its mission, enough for every ROV's image settings to go down
and its images to come back from five hops out.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from umci import config
from umci.config import Medium
from umci.simnet.world import SimOptions, simulate

ROOT = Path(__file__).resolve().parent.parent
FLEET14 = config.load_scenario(ROOT / "deploy" / "fleet14.yaml")
#: The modules of the processes a fleet runs by the dozen (the channel service once,
#: but it is the same rule) and the command line every process starts through: none
#: of them codes images, so none may load DEBT's numba (and its LLVM) or OpenCV, 30
#: to 60 MB each in every one of 50 processes.
LEAN = (
    "umci.cli",
    "umci.simnet.report",
    "umci.runtime.channel_service",
    "umci.links.sim",
    "umci.links.s100",
    "umci.links.s2cr",
    "umci.vehicle.sim",
)


@pytest.fixture(scope="module")
def mission() -> dict[str, Any]:
    return simulate(FLEET14, SimOptions(duration_s=300, seed=1))


def test_fourteen_rovs_over_every_medium() -> None:
    assert sorted(rov.address for rov in FLEET14.rovs) == list(range(1, 15))
    media = [FLEET14.modem_of(link.name).medium for link in FLEET14.links]
    assert sorted(m.value for m in media) == sorted(
        [Medium.ACOUSTIC.value] + [Medium.RF.value] * 2 + [Medium.OPTICAL.value] * 3
    )


def test_every_rov_starts_within_range_of_its_master() -> None:
    for link in FLEET14.links:
        model = FLEET14.modem_of(link.name)
        master = FLEET14.node(link.master).pose
        for name in link.nodes:
            if name == link.master:
                continue
            pose = FLEET14.node(name).pose
            distance = math.dist(
                (master.north_m, master.east_m, master.down_m),
                (pose.north_m, pose.east_m, pose.down_m),
            )
            assert model.min_range_m <= distance <= model.effective_max_range_m, (link.name, name)


def test_every_rov_is_heard_and_sends_images(mission: dict[str, Any]) -> None:
    rovs = mission["rovs"]
    assert set(rovs) == {rov.name for rov in FLEET14.rovs}
    assert max(r["hops"] for r in rovs.values()) >= 4
    for name, rov in rovs.items():
        assert rov["status_interval_s_max"] <= rov["status_interval_bound_s"], name
        assert rov["images_delivered"] > 0, name
    for name, entry in mission["orders"].items():
        assert entry["failed"] == 0, name
        assert entry["accepted"] == entry["done"] >= 1, name


def test_every_rov_is_first_heard_within_twelve_simulated_seconds(
    mission: dict[str, Any],
) -> None:
    """A ROV's first reply carries its status alone (the default profile), so the
    fleet's first statuses climb the acoustic trunk together, not a few ROVs an
    exchange: the last is heard 9.1 s into the mission (seed 1), against 16.9 s when
    the first replies carried an image trunk too."""
    for name, rov in mission["rovs"].items():
        assert rov["first_status_s"] is not None, name
        assert rov["first_status_s"] <= 12.0, (name, rov["first_status_s"])


def test_no_collision_nor_loss_on_any_link(mission: dict[str, Any]) -> None:
    links = mission["links"]
    assert {entry["link"] for entry in links.values()} == {link.name for link in FLEET14.links}
    for name, entry in links.items():
        assert entry["collisions"] == 0, name
        assert entry["lost"] == {"ber": 0, "collision": 0, "range": 0, "overflow": 0}, name
    assert all(drops == 0 for drops in mission["queue_drops"].values())
    assert all(r["losses"] == 0 for r in mission["recovery"].values())


@pytest.mark.parametrize("module", LEAN)
def test_processes_that_code_no_images_load_neither_numba_nor_opencv(module: str) -> None:
    probe = (
        f"import sys, {module}; "
        "print(' '.join(m for m in ('numba', 'llvmlite', 'cv2') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=60
    )
    assert result.stdout.split() == [], module
