"""The peer codecs find the largest output within a budget, or say that none fits."""

from __future__ import annotations

import importlib

import cv2
import numpy as np
import pytest

from tests.helpers import ROOT
from umci.codecs import peers
from umci.codecs.peers import PEERS, Peer, available_peers
from umci.codecs.quality import prepare, psnr

SHARED_IMAGES = ROOT.parent / "shared" / "underwater-images"


def scene(seed: int = 7) -> np.ndarray:
    """A smooth 320x240 grey scene (blurred noise and waves), easy enough for every peer
    to fit in 2000 bytes, as hazy underwater frames are."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (240, 320)), (0, 0), 10)
    yy, xx = np.mgrid[0:240, 0:320]
    waves = 30 * np.sin(xx / 23.0) * np.cos(yy / 31.0)
    return np.clip(128 + 40 * noise / noise.std() + waves, 0, 255).astype(np.uint8)


def usable(name: str) -> Peer:
    peer = PEERS[name]
    reason = peer.unavailable_reason()
    if reason is not None:
        pytest.skip(f"{name}: {reason}")
    return peer


def test_registry_names_and_availability() -> None:
    assert set(PEERS) == {"jpeg", "jp2", "j2k", "webp", "avif"}
    ok, skipped = available_peers()
    assert set(ok) | set(skipped) == set(PEERS)
    assert not set(ok) & set(skipped)
    assert all(PEERS[name].available() for name in ok)
    assert all(reason for reason in skipped.values())
    # What every OpenCV wheel can write.
    assert {"jpeg", "jp2"} <= set(ok)


@pytest.mark.parametrize("name", sorted(PEERS))
def test_fits_2000_bytes(name: str) -> None:
    peer = usable(name)
    image = scene()
    found = peer.fit(image, 2000)
    assert found is not None
    assert len(found.data) <= 2000
    assert found.decoded.shape == image.shape
    assert found.decoded.dtype == np.uint8
    assert psnr(image, found.decoded) > 25
    within = peer.encode_within(image, 2000)
    assert within is not None
    assert within[0] == found.data
    assert np.array_equal(within[1], found.decoded)


@pytest.mark.parametrize("name", sorted(n for n, p in PEERS.items() if p.integer))
def test_the_fit_is_the_largest(name: str) -> None:
    peer = usable(name)
    image = scene()
    found = peer.fit(image, 2000)
    assert found is not None
    if found.knob < peer.high:
        assert len(peer.encode(image, found.knob + 1)) > 2000


def test_j2k_uses_most_of_the_budget() -> None:
    peer = usable("j2k")
    for budget in (500, 1000, 2000):
        found = peer.fit(scene(), budget)
        assert found is not None
        assert 0.9 * budget <= len(found.data) <= budget


@pytest.mark.parametrize("name", sorted(PEERS))
def test_an_impossible_budget_gives_none(name: str) -> None:
    # Every one of them spends more than 50 bytes on headers alone.
    assert usable(name).encode_within(scene(), 50) is None


@pytest.mark.parametrize("name", ["jpeg", "jp2", "j2k"])
def test_colour_stays_colour(name: str) -> None:
    peer = usable(name)
    image = cv2.cvtColor(scene(), cv2.COLOR_GRAY2BGR)
    image[:, :, 0] = 255 - image[:, :, 0]
    found = peer.fit(image, 4000)
    assert found is not None
    assert found.decoded.shape == image.shape
    # Channels come back in BGR order, not swapped.
    assert psnr(image, found.decoded) > 25


def test_webp_decodes_back_to_grey() -> None:
    found = usable("webp").fit(scene(), 2000)
    assert found is not None
    assert found.decoded.ndim == 2


def test_j2k_is_unavailable_without_glymur(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = importlib.import_module

    def no_glymur(name: str, package: str | None = None) -> object:
        if name == "glymur":
            raise ImportError(name)
        return real_import(name, package)

    monkeypatch.setattr(peers.importlib, "import_module", no_glymur)
    assert not PEERS["j2k"].available()
    assert "glymur" in str(PEERS["j2k"].unavailable_reason())
    assert "j2k" in available_peers()[1]


@pytest.mark.parametrize(("name", "expected_db"), [("j2k", 38.49), ("jpeg", 35.38)])
def test_reproduces_the_anchor_figures(name: str, expected_db: float) -> None:
    """Anchor note table 4.3, suim_d_r_47 at 1000 bytes."""
    path = SHARED_IMAGES / "suim_d_r_47.jpg"
    if not path.is_file():
        pytest.skip(f"the shared underwater photos are not at {SHARED_IMAGES}")
    image = prepare(cv2.imread(str(path)))
    found = usable(name).fit(image, 1000)
    assert found is not None
    assert psnr(image, found.decoded) == pytest.approx(expected_db, abs=0.3)
