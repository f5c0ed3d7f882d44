"""A real headless Chromium for the console's tests: Debian's ``chromium`` (installed by
``.ci/run``) driven by Playwright, which never downloads a browser of its own here."""

from __future__ import annotations

import json
import shutil
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest


def chromium_path() -> str:
    """The system Chromium, or skip the test saying why."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("Debian's chromium is not installed (.ci/run installs it)")
    return path


@contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium (a Playwright ``Browser``), closed at the end."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is a test extra")
    path = chromium_path()
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=path, headless=True, args=["--no-sandbox", "--disable-gpu"]
        )
        try:
            yield browser
        finally:
            browser.close()


def open_console(browser: Any, url: str, *, width: int = 1400, height: int = 900) -> Any:
    """A new tab (its own context: its own WebSocket, a second client) on the console,
    once the page has drawn its first fleet."""
    context = browser.new_context(viewport={"width": width, "height": height})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.errors = errors
    page.goto(url)
    page.wait_for_selector("body[data-ready='1']", timeout=15_000)
    return page


def console_fleet(url: str) -> dict[str, Any]:
    """``GET /api/fleet`` of the console at ``url``; empty while it does not answer."""
    try:
        with urllib.request.urlopen(f"{url}api/fleet", timeout=5) as response:
            value: dict[str, Any] = json.load(response)
    except (urllib.error.URLError, ConnectionError):
        return {}
    return value
