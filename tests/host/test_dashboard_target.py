"""The dashboard in Debian's headless Chromium against the real target: `brahma target --ext`,
`brahma dashboard` and the browser each in their own process. The scopes update; an eigenvalue
set typed in the page becomes the target's K; a reference start time typed in the page switches
the reference off at its acked tick and the joints follow; the E-stop button drives every
voltage to exactly 0 V."""

import numpy as np
import pytest
from browser_tools import (
    blue_pixels,
    chromium_page,
    dashboard,
    reply,
    requires_chromium,
    series,
    wait_js,
)
from helpers.target_process import TargetProcess

from brahma.control.augmented import augment_model
from brahma.control.eigenstructure import assign_eigenstructure
from brahma.control.eigsets import parse_eigenvalues
from brahma.control.linear_model import load_linear_model
from brahma.hil.scenario import EQ_4_17_STEPS
from brahma.host.cli import main
from brahma.host.client import ExternalModeClient

pytestmark = requires_chromium
TOKEN = "dashboard-target-token"


@pytest.fixture
def model(tmp_path):
    path = tmp_path / "fingers.npz"
    assert main(["linearize", "--fingers", "III,IV,V", "--out", str(path)]) == 0
    return path


@pytest.fixture
def session(model):
    """(page, client): the dashboard page and a client of the same target."""
    with TargetProcess(TOKEN, "--no-rt", "--duration", "60", "--status-every", "0") as target, \
            ExternalModeClient.connect(target.endpoint, token=TOKEN) as client, \
            dashboard(target.endpoint, TOKEN, "--model", str(model)) as dash, \
            chromium_page(f"{dash.ready['url']}?token={TOKEN}") as page:
        yield page, client


def test_the_page_plots_tunes_and_estops_the_real_target(session, model, tmp_path):
    page, client = session
    p1 = wait_js(page, "window.dashboard.points > 0 && window.dashboard.points")
    assert wait_js(page, f"window.dashboard.points > {p1 + 500}")
    assert blue_pixels(page) > 100
    assert page.text_content("#runstate") == "running"
    wait_js(page, "document.querySelectorAll('#timing tbody tr').length === 2")

    # a gain: the eigenvalue set typed in the page, designed by the dashboard on the model
    page.fill("#eigs", "set1")
    page.click("#eigs-go")
    ack = reply(page, "K for set1")
    lm = load_linear_model(model)
    aug = augment_model(lm)
    K = assign_eigenstructure(aug.A, aug.B, parse_eigenvalues("set1")).K
    assert client.param("K").version == ack["versions"]["K"] == 1
    np.testing.assert_array_equal(client.get("K"), K)

    # a reference change: the step's start time typed in the page, far in the future
    t0 = page.locator('input[name="reference.t0"]')
    assert t0.input_value() == "0.5"
    t0.fill("1000")
    t0.press("Enter")
    tick = reply(page, "reference.t0")["tick"]
    assert client.get("reference.t0") == 1000.0
    wait_js(page, f"window.dashboard.series.joint_angle.k.at(-1) > {tick + 1500}", 20.0)
    k, ref = series(page, "reference")
    on, off = (k >= 500) & (k < tick), k >= tick
    assert on.sum() >= 5 and off.sum() >= 50
    assert np.all(ref[on] == EQ_4_17_STEPS) and np.all(ref[off] == 0.0)
    k, q = series(page, "joint_angle")
    before = q[(k >= tick - 100) & (k < tick)]
    late = q[k > tick + 1200]
    assert len(before) and len(late)  # the joints go back to 0 (within the coupling's sag)
    assert np.max(np.abs(late[-1])) < 0.05 < np.min(np.abs(before[-1]))
    page.screenshot(path=str(tmp_path / "dashboard_target.png"))

    page.click("#estop")
    tick = reply(page, "estop")["tick"]
    wait_js(page, f"window.dashboard.series.voltage.k.at(-1) > {tick + 200}")
    k, v = series(page, "voltage")
    assert np.any(v[k <= tick] != 0.0)
    after = k > tick + 4  # one controller period
    assert after.sum() >= 5 and np.all(v[after] == 0.0)
    wait_js(page, "document.querySelector('#runstate').textContent === 'estop'")
    assert client.status().text.startswith(f"E-stop latched at tick {tick}")
