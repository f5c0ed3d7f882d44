"""The operator console in a real headless Chromium, against a real MERBOTS swarm.

The console starts before the swarm (as an operator's laptop may), so the page first
waits for the operator; then the swarm's router, channel, plugins, nodes and
vehicle-sim run as real processes, and every check goes through the page: its DOM,
its own command function, mouse drags and clicks, an injected gamepad. What the
vehicle did is read from the vehicle-sim's true pose (``nav/pose``).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from tests.browser import chromium, console_fleet, open_console
from tests.conftest import free_port
from tests.helpers import ROOT, pids_with, wait_for
from umci import keys
from umci.runtime import messages
from umci.runtime.zsession import open_session

pytestmark = pytest.mark.realtime

UMCI = [sys.executable, "-m", "umci"]
MERBOTS = ROOT / "deploy" / "merbots.yaml"
ROV = "bluerov"


def fleet(url: str) -> dict[str, Any]:
    """``GET /api/fleet`` of a console that answers."""
    value = console_fleet(url)
    assert value, f"the console at {url} does not answer"
    return value


@dataclass
class Site:
    """A console, and the MERBOTS swarm it shows once started."""

    endpoint: str
    url: str
    logs: Path
    console: subprocess.Popen[str]
    swarm: subprocess.Popen[str] | None = None
    poses: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    orders: list[dict[str, Any]] = field(default_factory=list)
    _session: zenoh.Session | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def start_swarm(self) -> None:
        if self.swarm is not None:
            return
        self.swarm = subprocess.Popen(
            [*UMCI, "swarm", str(MERBOTS), "--no-console", "--listen", self.endpoint,
             "--logs", str(self.logs), "--duration", "600"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True, cwd=ROOT,
        )  # fmt: skip
        self._session = open_session(connect=[self.endpoint])
        self._session.declare_subscriber(keys.nav_pose("merbots", ROV), self._pose)
        self._session.declare_subscriber(keys.rov_orders("merbots", 1), self._order)
        assert wait_for(lambda: (fleet(self.url)["rovs"][ROV]["status"] or {}).get("ready"),
                        timeout=60)  # fmt: skip

    def _pose(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.poses.append((time.monotonic(), messages.unpack(sample.payload.to_bytes())))

    def _order(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.orders.append(messages.unpack(sample.payload.to_bytes()))

    def pose(self) -> dict[str, Any]:
        assert wait_for(lambda: self.poses, timeout=10)
        with self._lock:
            return self.poses[-1][1]

    def rov(self) -> dict[str, Any]:
        rov: dict[str, Any] = fleet(self.url)["rovs"][ROV]
        return rov

    def close(self) -> None:
        for proc in (self.swarm, self.console):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
        if self._session is not None:
            self._session.close()


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    port = free_port()
    console = subprocess.Popen(
        [*UMCI, "console", "--config", str(MERBOTS), "--connect", endpoint,
         "--listen", f"127.0.0.1:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}/"
    running = Site(endpoint, url, tmp_path_factory.mktemp("swarm"), console)
    try:
        assert wait_for(lambda: console_fleet(url), timeout=30)
        yield running
    finally:
        running.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as launched:
        yield launched


def test_the_page_waits_for_the_operator_then_shows_the_fleet_and_refining_images(
    site: Site, browser: Any
) -> None:
    page = open_console(browser, site.url)
    # No router yet: the page is up and says what it waits for.
    assert page.locator("#operator-banner").is_visible()
    assert "waiting for the operator" in page.locator("#operator-banner").inner_text()
    site.start_swarm()
    page.wait_for_selector("#operator-banner", state="hidden", timeout=30_000)
    # The ROV is on the map and has its card; its status's age ticks.
    assert page.locator(f"#map [data-rov='{ROV}']").count() == 1
    card = page.locator(f".card[data-rov='{ROV}']")
    card.click()
    ages = set()
    for _ in range(8):
        ages.add(card.locator(".age").inner_text())
        time.sleep(0.3)
    assert len(ages) > 1
    # An image refines (its bytes grow within one sequence), then completes.
    image = page.locator("#image")
    seen: dict[str, set[int]] = {}

    def refined_then_complete() -> bool:
        sequence, size = image.get_attribute("data-sequence"), image.get_attribute("data-bytes")
        if sequence and size:
            seen.setdefault(sequence, set()).add(int(size))
        done = image.get_attribute("data-complete") == "1"
        return done and any(len(sizes) > 1 for sizes in seen.values())

    assert wait_for(refined_then_complete, timeout=60, every=0.1), seen
    assert image.get_attribute("src", timeout=1000).startswith("data:image/png;base64,")
    assert page.errors == []
    page.context.close()


def test_an_operator_error_is_shown_and_arm_and_mode_need_a_confirmation(
    site: Site, browser: Any
) -> None:
    page = _on_the_rov(site, browser)
    # A value the operator agent refuses, sent through the page's own command function.
    reply = page.evaluate(f"window.umci.command('{ROV}', 'goto', {{x_m: 999, y_m: 0, z_m: 1}})")
    assert reply["ok"] is False
    assert "x_m" in reply["error"]
    page.wait_for_function(
        "document.querySelector('#last-error').textContent.includes('x_m')", timeout=5000
    )
    # Arm: nothing is sent until the dialog is confirmed.
    page.locator("button[data-action='arm']").click()
    assert page.locator("#confirm").is_visible()
    page.locator("#confirm-no").click()
    time.sleep(2.0)  # more than two status intervals
    assert site.rov()["status"]["armed"] is False
    page.locator("button[data-action='arm']").click()
    page.locator("#confirm-yes").click()
    assert wait_for(lambda: site.rov()["status"]["armed"] is True, timeout=20)
    page.locator("#mode-select").select_option("depth_hold")
    page.locator("button[data-action='mode']").click()
    page.locator("#confirm-yes").click()
    assert wait_for(lambda: site.rov()["status"]["mode"] == "depth_hold", timeout=20)
    page.context.close()


def test_a_rectangle_drawn_on_the_image_codes_the_next_one_with_that_roi(
    site: Site, browser: Any
) -> None:
    page = _on_the_rov(site, browser)
    page.wait_for_selector("#image[data-complete='1']", timeout=60_000)
    box = page.locator("#image").bounding_box()
    assert box is not None
    # The middle half of the image, in screen pixels.
    x0, y0 = box["x"] + box["width"] * 0.25, box["y"] + box["height"] * 0.25
    x1, y1 = box["x"] + box["width"] * 0.75, box["y"] + box["height"] * 0.75
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move((x0 + x1) / 2, (y0 + y1) / 2, steps=4)
    page.mouse.move(x1, y1, steps=4)
    page.mouse.up()

    def coded_with_roi() -> list[int] | None:
        image = site.rov()["image"] or {}
        rois = (image.get("coded") or {}).get("roi") or []
        return rois[0] if rois else None

    assert wait_for(coded_with_roi, timeout=60, every=0.25)
    roi = coded_with_roi()
    assert roi is not None
    # 320x240: about (80, 60)-(240, 180), within a few pixels of the drag.
    assert roi == pytest.approx([80, 60, 240, 180], abs=6)
    assert site.rov()["image"]["coded"]["roi_shift"] > 0
    page.context.close()


def test_a_click_on_the_map_makes_a_goto_that_the_vehicle_flies(site: Site, browser: Any) -> None:
    page = _on_the_rov(site, browser)
    _ready_to_fly(page, site)
    marker = page.locator(f"#map [data-rov='{ROV}']").bounding_box()
    assert marker is not None
    page.mouse.click(marker["x"] + marker["width"] / 2 + 30, marker["y"] + marker["height"] / 2)
    page.wait_for_selector("#goto-panel", state="visible", timeout=5000)
    status = site.rov()["status"]
    clicked = float(page.input_value("#goto-north")), float(page.input_value("#goto-east"))
    # East of the ROV on the screen is east of it on the map; depth and heading default
    # to its own.
    assert clicked[1] > status["y_m"]
    assert float(page.input_value("#goto-depth")) == pytest.approx(status["z_m"], abs=0.5)
    # A short flight: one metre east of where the ROV is.
    target = (round(status["x_m"], 2), round(status["y_m"] + 1.0, 2), 1.0)
    page.fill("#goto-north", str(target[0]))
    page.fill("#goto-east", str(target[1]))
    page.fill("#goto-depth", str(target[2]))
    page.fill("#goto-heading", "0")
    before = _tickets(page)
    page.locator("#goto-send").click()
    assert wait_for(lambda: max(_tickets(page), default=0) > max(before, default=0), timeout=10)
    ticket = max(_tickets(page))
    row = page.locator(f"#orders tr[data-ticket='{ticket}']")
    assert wait_for(lambda: row.get_attribute("data-state") == "done", timeout=90, every=0.2)
    states = [o["state"] for o in site.orders if o.get("ticket") == ticket]
    assert states[0] == "queued"
    assert {"sent", "accepted", "done"} <= set(states)
    pose = site.pose()
    assert pose["north_m"] == pytest.approx(target[0], abs=0.5)
    assert pose["east_m"] == pytest.approx(target[1], abs=0.5)
    assert pose["down_m"] == pytest.approx(target[2], abs=0.5)
    page.context.close()


def _on_the_rov(site: Site, browser: Any) -> Any:
    """A new tab on the console, the ROV selected (the swarm started if it was not)."""
    site.start_swarm()
    page = open_console(browser, site.url)
    page.locator(f".card[data-rov='{ROV}']").click()
    return page


def _tickets(page: Any) -> list[int]:
    """The tickets of the order list's rows."""
    rows = page.locator("#orders tr[data-ticket]")
    return [int(rows.nth(i).get_attribute("data-ticket")) for i in range(rows.count())]


def _ready_to_fly(page: Any, site: Site) -> None:
    """Armed in depth hold (the earlier test did it through the dialog)."""
    for command, args in (("mode", {"mode": "depth_hold"}), ("arm", {"arm": True})):
        reply = page.evaluate(f"window.umci.command('{ROV}', '{command}', {json.dumps(args)})")
        assert reply["ok"], reply
    assert wait_for(lambda: site.rov()["status"]["armed"] is True, timeout=20)


PAD = """
window.__pad = {
  id: 'test pad', index: 0, connected: true, mapping: 'standard', timestamp: 0,
  axes: [0, 0, 0, 0],
  buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0})),
};
navigator.getGamepads = () => [window.__pad];
window.dispatchEvent(new Event('gamepadconnected'));
"""


#: Half a stick forward: at full stick the vehicle-sim makes about 1 m/s, and a few
#: pushes away from the operator took it out of the S100's 5 m, where its link-loss
#: recovery drives it back on its own (GUIDED), which is not what this test looks at.
HALF = 0.5


def _deadman(page: Any, held: bool, forward: float = 0.0) -> None:
    page.evaluate(
        f"window.__pad.buttons[5] = {{pressed: {json.dumps(held)}, touched: false, "
        f"value: {1 if held else 0}}}; window.__pad.axes[1] = {-forward}; "
        "window.__pad.timestamp += 1;"
    )


def _moved(site: Site, since: float) -> float:
    """How far the vehicle went (north and east) since ``since`` (monotonic)."""
    with site._lock:
        after = [pose for t, pose in site.poses if t >= since]
    if len(after) < 2:
        return 0.0
    first, last = after[0], after[-1]
    return math.hypot(last["north_m"] - first["north_m"], last["east_m"] - first["east_m"])


def _speed(site: Site, since: float) -> float:
    """The vehicle's mean speed (m/s) over its poses since ``since`` (monotonic): the
    vehicle-sim publishes its pose every 0.5 s."""
    with site._lock:
        after = [(t, pose) for t, pose in site.poses if t >= since]
    assert len(after) >= 2, after  # a loaded machine delivers them late, in bunches
    (t0, first), (t1, last) = after[0], after[-1]
    distance = math.hypot(last["north_m"] - first["north_m"], last["east_m"] - first["east_m"])
    return distance / (t1 - t0)


def _neutral_after(site: Site, released: float) -> float:
    """Seconds from ``released`` (wall time) to the neutral sticks the console sent."""

    def neutral() -> bool:
        sticks = site.rov()["sticks"] or {}
        moved = any(sticks.get(axis) for axis in "xyzr")
        return not moved and sticks.get("sent", 0) >= released

    assert wait_for(neutral, timeout=10, every=0.05)
    sent: float = site.rov()["sticks"]["sent"]
    return sent - released


def test_gamepad_teleop_has_a_deadman_and_goes_neutral_on_release_hide_and_close(
    site: Site, browser: Any
) -> None:
    page = _on_the_rov(site, browser)
    _ready_to_fly(page, site)
    # Facing the operator: forward then keeps the ROV within the S100's 5 m through
    # the test's pushes, so that its own link-loss recovery never takes over.
    reply = page.evaluate(f"window.umci.command('{ROV}', 'keep_heading', {{heading_deg: 180}})")
    assert reply["ok"], reply
    assert wait_for(lambda: abs(site.pose()["yaw_deg"] % 360 - 180) < 10, timeout=30)
    interval = site.rov()["status"]["interval_typical_s"]
    page.evaluate(PAD)
    page.locator("#take-control").click()
    assert wait_for(lambda: site.rov()["owner"] is not None, timeout=5)
    # Sticks without the deadman do nothing.
    _deadman(page, False, forward=HALF)
    time.sleep(1.5)
    assert not (site.rov()["sticks"] or {}).get("x")
    # Deadman held, half forward: the vehicle-sim moves.
    _deadman(page, True, forward=HALF)
    assert wait_for(lambda: (site.rov()["sticks"] or {}).get("x") == HALF, timeout=5)
    pushed = time.monotonic()
    assert wait_for(lambda: _moved(site, pushed) > 0.3, timeout=20)
    # Released: neutral within one poll interval, and the vehicle slows down (the
    # water's drag stops it; depth hold keeps only its depth): still pushed, its speed
    # would hold or grow.
    time.sleep(2.5)
    at_release = _speed(site, time.monotonic() - 2.5)
    released = time.time()
    _deadman(page, False, forward=HALF)
    assert _neutral_after(site, released) <= interval
    time.sleep(3.0)
    resting = time.monotonic()
    time.sleep(2.0)
    assert _speed(site, resting) < 0.5 * at_release
    # The tab hidden with the deadman held: neutral at once.
    _deadman(page, True, forward=HALF)
    assert wait_for(lambda: (site.rov()["sticks"] or {}).get("x") == HALF, timeout=5)
    hidden = time.time()
    page.evaluate(
        "Object.defineProperty(document, 'visibilityState', "
        "{value: 'hidden', configurable: true});"
        "Object.defineProperty(document, 'hidden', {value: true, configurable: true});"
        "document.dispatchEvent(new Event('visibilitychange'));"
    )
    assert _neutral_after(site, hidden) <= interval
    page.evaluate(
        "Object.defineProperty(document, 'visibilityState', "
        "{value: 'visible', configurable: true});"
        "Object.defineProperty(document, 'hidden', {value: false, configurable: true});"
        "document.dispatchEvent(new Event('visibilitychange'));"
    )
    # A second tab takes control: the first is told, and its sticks no longer count.
    _deadman(page, True, forward=HALF)
    assert wait_for(lambda: (site.rov()["sticks"] or {}).get("x") == HALF, timeout=5)
    other = open_console(browser, site.url)
    other.locator(f".card[data-rov='{ROV}']").click()
    taken = time.time()
    other.locator("#take-control").click()
    assert _neutral_after(site, taken) <= interval  # the new pilot starts from neutral
    page.wait_for_function(
        "document.querySelector('#control-state').textContent.includes('another console')",
        timeout=5000,
    )
    time.sleep(1.0)
    assert not (site.rov()["sticks"] or {}).get("x")
    # The pilot's tab closes with the deadman held: the server makes the sticks neutral.
    other.evaluate(PAD)
    _deadman(other, True, forward=HALF)
    assert wait_for(lambda: (site.rov()["sticks"] or {}).get("x") == HALF, timeout=5)
    closed = time.time()
    other.context.close()
    assert _neutral_after(site, closed) <= interval
    assert wait_for(lambda: site.rov()["owner"] is None, timeout=5)
    assert page.errors == []
    page.context.close()


def test_an_order_is_cancelled_from_its_row(site: Site, browser: Any) -> None:
    page = _on_the_rov(site, browser)
    _ready_to_fly(page, site)
    status = site.rov()["status"]
    far = {"x_m": status["x_m"] + 30.0, "y_m": status["y_m"], "z_m": 1.0, "heading_deg": 0}
    reply = page.evaluate(f"window.umci.command('{ROV}', 'goto', {json.dumps(far)})")
    assert reply["ok"], reply
    row = page.locator(f"#orders tr[data-ticket='{reply['reply']['ticket']}']")
    assert wait_for(lambda: row.get_attribute("data-state") == "accepted", timeout=20)
    row.locator("button.cancel").click()
    assert wait_for(lambda: row.get_attribute("data-state") == "cancelled", timeout=20)
    page.context.close()


def test_the_operator_node_restarting_is_shown_and_the_page_recovers(
    site: Site, browser: Any
) -> None:
    site.start_swarm()
    page = open_console(browser, site.url)
    (operator,) = pids_with("umci", "node", "--name", "operator", site.endpoint)
    before = site.rov()["received"]
    os.kill(operator, signal.SIGKILL)
    page.wait_for_selector("#operator-banner", state="visible", timeout=20_000)
    assert page.locator("#alerts li[data-event='operator']").count() >= 1
    # umci swarm starts it again; the same page carries on, no reload.
    page.wait_for_selector("#operator-banner", state="hidden", timeout=60_000)
    assert wait_for(lambda: site.rov()["received"] > before + 1, timeout=30)
    card = page.locator(f".card[data-rov='{ROV}'] .age")
    assert wait_for(lambda: float(card.inner_text().split()[0]) < 5, timeout=30)
    assert page.errors == []
    page.context.close()


def test_off_loopback_the_console_needs_its_token_and_refuses_other_sites(
    tmp_path: Path,
) -> None:
    port = free_port()
    console = subprocess.Popen(
        [*UMCI, "console", "--config", str(MERBOTS), "--connect", "tcp/127.0.0.1:1",
         "--listen", f"0.0.0.0:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        assert console.stdout is not None
        line = console.stdout.readline()
        assert line.startswith("umci console: http://0.0.0.0:"), line
        url = line.split()[2]
        token = url.split("?token=")[1]
        assert len(token) >= 20
        base = f"http://127.0.0.1:{port}/"

        def status(path: str, headers: dict[str, str] | None = None) -> int:
            request = urllib.request.Request(base + path, headers=headers or {})
            try:
                with urllib.request.urlopen(request, timeout=5) as response:
                    return int(response.status)
            except urllib.error.HTTPError as exc:
                return exc.code

        assert status("api/fleet") == 403
        assert status("api/fleet?token=wrong") == 403
        assert status("ws") == 403
        assert status(f"api/fleet?token={token}") == 200
        # The page's assets need no token (they hold nothing); the page itself does.
        assert status("static/console.js") == 200
        assert status("") == 403
        # A page of another site in the operator's own browser is refused.
        evil = {"Origin": "http://evil.example"}
        assert status(f"api/fleet?token={token}", evil) == 403
        with urllib.request.urlopen(f"{base}api/fleet?token={token}", timeout=5) as response:
            assert json.load(response)["operator_alive"] is False  # no router at all
    finally:
        console.send_signal(signal.SIGINT)
        console.wait(timeout=20)
    assert console.returncode == 0
