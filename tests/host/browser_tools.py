"""Shared by the browser tests: Debian's headless Chromium through Playwright, `brahma dashboard`
in its own process, and reading the page's state (`window.dashboard`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from brahma.hil.spawn import ReadyProcess
from brahma.wire.link import free_local_port

CHROMIUM = "/usr/bin/chromium"
requires_chromium = pytest.mark.skipif(
    not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} is missing (scripts/browser.sh installs it)")


def dashboard(endpoint: str, token: str, *args: str) -> ReadyProcess:
    """`brahma dashboard --connect endpoint ARGS` on a free port, the token in its environment
    (as the launcher passes it: never on a command line); its ready line has the page's "url"."""
    return ReadyProcess([sys.executable, "-m", "brahma.host.cli", "dashboard", "--connect",
                         endpoint, "--port", str(free_local_port()), *args],
                        env=dict(os.environ, BRAHMA_TOKEN=token))


@contextmanager
def chromium_page(url: str) -> Iterator:
    """A page at `url` in headless Chromium; a script error in the page fails the test."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking"])
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        try:
            yield page
        finally:
            browser.close()
        assert errors == []


def wait_js(page, expr: str, timeout_s: float = 15.0):
    """Wait until the expression is truthy in the page; returns its value."""
    page.wait_for_function(expr, timeout=timeout_s * 1000)
    return page.evaluate(expr)


def reply(page, prefix: str):
    """Wait for the page's last reply to be a successful one whose text starts with `prefix`."""
    return wait_js(page, f"(r => r && r.ok && r.text.startsWith({prefix!r}) && r)"
                         "(window.dashboard.lastReply)")


def series(page, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(ticks, values) of one signal as the page holds it (values (N,) or (N, n))."""
    k, v = page.evaluate("(n) => [window.dashboard.series[n].k, window.dashboard.series[n].v]",
                         name)
    return np.array(k), np.array(v, dtype=float)


def blue_pixels(page) -> int:
    """Pixels of the first scope drawn in the first line colour (#2563eb)."""
    return page.evaluate("""() => {
        const c = document.querySelector('.scope canvas');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4)
            if (d[i + 3] > 200 && d[i] < 90 && d[i + 1] < 140 && d[i + 2] > 200) n++;
        return n; }""")
