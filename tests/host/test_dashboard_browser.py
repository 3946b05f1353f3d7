"""The dashboard in Debian's headless Chromium (Playwright): target, dashboard and browser each
in their own process. The scopes update, a gain typed in the page reaches the target and shows
in the streamed signals from its tick on, and the E-stop button drives the voltage to 0 V."""

import numpy as np
import pytest
from browser_tools import blue_pixels, chromium_page, dashboard, reply, requires_chromium, wait_js
from helpers.demo_target import U_MAX, motor_model

from brahma.control.linear_model import save_linear_model

pytestmark = requires_chromium


@pytest.fixture
def page(fresh, target, tmp_path):
    save_linear_model(tmp_path / "motor.npz", motor_model())
    with dashboard(target.endpoint, target.token, "--model", str(tmp_path / "motor.npz")) as dash, \
            chromium_page(f"{dash.ready['url']}?token={target.token}") as pg:
        yield pg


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
    ack = reply(page, "kp")
    tick = ack["tick"]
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
    ack = reply(page, "estop")
    wait_js(page, f"window.dashboard.series.voltage.k.at(-1) > {ack['tick'] + 100}")
    k, _, u = samples_since(page, ack["tick"] + 1)
    assert len(k) >= 3 and np.all(u == 0.0)
    wait_js(page, "document.querySelector('#runstate').textContent === 'estop'")
