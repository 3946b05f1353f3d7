"""The dashboard in Debian's headless Chromium (Playwright): target, dashboard and browser each
in their own process. The scopes update, a gain typed in the page reaches the target and shows
in the streamed signals from its tick on, and the E-stop button drives the voltage to 0 V."""

import os
import sys

import numpy as np
import pytest

from brahma.control.linear_model import save_linear_model
from brahma.hil.demo_target import U_MAX, ReadyProcess, motor_model
from brahma.hil.link import free_local_port

CHROMIUM = "/usr/bin/chromium"
pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM),
                                reason=f"{CHROMIUM} is missing (scripts/browser.sh installs it)")


@pytest.fixture
def page(fresh, target, tmp_path):
    from playwright.sync_api import sync_playwright

    save_linear_model(tmp_path / "motor.npz", motor_model())
    port = free_local_port()
    with ReadyProcess([sys.executable, "-m", "brahma.host.cli", "dashboard", "--connect",
                       target.endpoint, "--token", target.token, "--port", str(port),
                       "--model", str(tmp_path / "motor.npz")]) as dash, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking"])
        pg = browser.new_page(viewport={"width": 1500, "height": 950})
        errors = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(f"{dash.ready['url']}?token={target.token}")
        yield pg
        browser.close()
        assert errors == []


def wait_js(page, expr, timeout_s=15.0):
    page.wait_for_function(expr, timeout=timeout_s * 1000)
    return page.evaluate(expr)


def samples_since(page, tick):
    """(k, error, voltage) of the page's series from `tick` on (same ticks in both)."""
    k, e, u = page.evaluate("""(tick) => {
        const e = window.dashboard.series.error, u = window.dashboard.series.voltage;
        const at = new Map(e.k.map((k, i) => [k, e.v[i]]));
        const out = [[], [], []];
        u.k.forEach((k, i) => { if (k >= tick && at.has(k)) {
            out[0].push(k); out[1].push(at.get(k)); out[2].push(u.v[i]); } });
        return out; }""", tick)
    return np.array(k), np.array(e), np.array(u)


def blue_pixels(page):
    """Pixels of the first scope drawn in the first line colour (#2563eb)."""
    return page.evaluate("""() => {
        const c = document.querySelector('.scope canvas');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4)
            if (d[i + 3] > 200 && d[i] < 90 && d[i + 1] < 140 && d[i + 2] > 200) n++;
        return n; }""")


def test_the_page_plots_tunes_and_stops_the_target(page, fresh, tmp_path):
    p1 = wait_js(page, "window.dashboard.points > 0 && window.dashboard.points")
    assert wait_js(page, f"window.dashboard.points > {p1 + 100}")
    assert "token" not in page.url  # taken from the address bar once
    assert page.input_value("#token") != ""
    assert blue_pixels(page) > 100
    assert page.text_content("#runstate") == "running"
    wait_js(page, "document.querySelectorAll('#timing tbody tr').length === 2")

    kp = page.locator("input[name=kp]")
    assert kp.input_value() == "0.85"
    kp.fill("2.5")
    kp.press("Enter")
    reply = wait_js(page, "(r => r && r.ok && r.text.startsWith('kp') && r)"
                          "(window.dashboard.lastReply)")
    tick = reply["tick"]
    assert fresh.get("kp") == 2.5
    wait_js(page, f"window.dashboard.series.voltage.k.at(-1) > {tick + 200}")
    k, e, u = samples_since(page, tick)
    assert len(k) >= 5
    np.testing.assert_array_equal(u, np.clip(2.5 * e, -U_MAX, U_MAX))
    k0, e0, u0 = samples_since(page, 0)
    before = k0 < tick
    assert before.sum() >= 5
    np.testing.assert_array_equal(u0[before], np.clip(0.85 * e0[before], -U_MAX, U_MAX))
    wait_js(page, "document.querySelector('tr[data-name=kp] td:last-child').textContent !== ''")
    page.screenshot(path=str(tmp_path / "dashboard.png"))

    page.click("#estop")
    reply = wait_js(page, "(r => r && r.ok && r.text.startsWith('estop') && r)"
                          "(window.dashboard.lastReply)")
    wait_js(page, f"window.dashboard.series.voltage.k.at(-1) > {reply['tick'] + 100}")
    k, _, u = samples_since(page, reply["tick"] + 1)
    assert len(k) >= 3 and np.all(u == 0.0)
    wait_js(page, "document.querySelector('#runstate').textContent === 'estop'")
