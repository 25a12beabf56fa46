"""The web app end to end in real headless Chromium (Debian's, driven by the PyPI playwright package).

What a user does: open the page (it loads, the cloth is drawn: the
screenshot is not blank), move `Pull height (cm)` to the top on a wet cloth
with no trapped air (the cloth seals, so lifting it opens a gap at less than
atmospheric pressure: `Pocket pressure (kPa)` falls below 101.3 and `Gap
volume (cm³)` rises above 0, within a bounded time), watch a second tab
follow a slider moved in the first, and close a tab or kill a whole browser
without hurting the server.

Skipped where Chromium or playwright is missing, except under CI (env CI
set), where that is a failure: CI installs Chromium (.ci/run).
"""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest

import browser_support as browser

ATMOSPHERE_KPA = 101.325
TIMEOUT_S = 60.0  # software WebGL on two loaded cores: generous, but bounded

_why = browser.missing()
if _why:
    if os.environ.get("CI"):
        pytest.fail(f"browser tests cannot run under CI: {_why}", pytrace=False)
    pytest.skip(f"browser tests skipped: {_why}", allow_module_level=True)


@pytest.fixture(scope="module")
def app():
    from wetcloth_app.server import App

    # The default scene (wet, no trapped air) on a small grid, at rest on the table.
    a = App("one_pinch", {"cloth.resolution": 12, "pull.height_m": 0.0}, port=0, frame_hz=15.0,
            record_button=False)
    yield a
    a.stop()


@pytest.fixture(scope="module")
def context(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = browser.launch(p, str(tmp_path_factory.mktemp("chromium")))
        ctx.set_default_timeout(TIMEOUT_S * 1000)
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def page(app, context):
    return browser.open_app(context, app.url, TIMEOUT_S)


def test_page_loads_and_draws_the_cloth(page, app, tmp_path):
    from PIL import Image

    ok, _ = browser.wait_until(lambda: app.frames_sent > 3, TIMEOUT_S)
    assert ok, "the server sent no mesh frames"
    shot = {}

    def cloth_drawn() -> bool:
        png = browser.screenshot_png(page)
        (tmp_path / "app.png").write_bytes(png)  # kept by pytest for a look when this fails
        view = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
        view = view[:, : int(view.shape[1] * 0.7)]  # the 3D view, left of the control panel
        r, g, b = view[..., 0], view[..., 1], view[..., 2]
        # At rest every point has zero pressure difference: the colour map's low end, a dark
        # violet (R and B well above G), a hue neither the grey table nor the white background has.
        shot["cloth"] = int(((b - g > 25) & (r - g > 15)).sum())
        shot["std"] = float(view.std())
        return shot["cloth"] > 2000 and shot["std"] > 10

    ok, _ = browser.wait_until(cloth_drawn, TIMEOUT_S, poll_s=1.0)
    assert ok, f"{shot}: the cloth was not drawn (see {tmp_path / 'app.png'})"


def test_pull_height_to_the_top_lowers_the_pressure_and_opens_a_gap(page):
    ok, _ = browser.wait_until(lambda: browser.readout(page, "Simulated time (s)") > 0.02, TIMEOUT_S)
    assert ok, "the simulation does not run"
    assert browser.readout(page, "Pocket pressure (kPa)") >= 101.3  # at rest: no sealed gap, atmospheric
    assert browser.readout(page, "Gap volume (cm³)") == 0.0
    browser.press(page, "Pull height (cm)", "End")
    ok, _ = browser.wait_until(lambda: browser.slider_value(page, "Pull height (cm)") == 30.0, 10.0)
    assert ok, "the slider did not move to its top"
    ok, waited = browser.wait_until(
        lambda: browser.readout(page, "Pocket pressure (kPa)") < 101.3 and browser.readout(page, "Gap volume (cm³)") > 0,
        TIMEOUT_S)
    assert ok, (f"after {waited:.0f} s: pocket pressure {browser.readout(page, 'Pocket pressure (kPa)')} kPa, "
                f"gap volume {browser.readout(page, 'Gap volume (cm³)')} cm³")


def test_two_tabs_see_the_same_slider_value(page, app, context):
    other = browser.open_app(context, app.url, TIMEOUT_S)
    try:
        before = browser.slider_value(page, "Wetness")
        browser.press(page, "Wetness", "Home")
        ok, _ = browser.wait_until(lambda: browser.slider_value(page, "Wetness") == 0.0, 10.0)
        assert ok and before > 0.0
        ok, _ = browser.wait_until(lambda: browser.slider_value(other, "Wetness") == 0.0, TIMEOUT_S)
        assert ok, f"the second tab shows Wetness = {browser.slider_value(other, 'Wetness')}"
        ok, _ = browser.wait_until(lambda: app.runner.applied["wetness"] == 0.0, TIMEOUT_S)
        assert ok, "the simulation did not get the new wetness"
    finally:
        other.close()
    # A closed tab leaves the server healthy: the first tab still follows the simulation.
    t0 = browser.readout(page, "Simulated time (s)")
    ok, _ = browser.wait_until(lambda: browser.readout(page, "Simulated time (s)") > t0, TIMEOUT_S)
    assert ok and app.runner.alive and app._streamer.is_alive()


def test_killing_a_browser_leaves_the_server_healthy(page, app, tmp_path):
    import signal
    import subprocess

    before = len(app.server.get_clients())
    p = subprocess.Popen([browser.CHROMIUM, *browser.ARGS, "--remote-debugging-port=0",
                          f"--user-data-dir={tmp_path / 'killed'}", app.url],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        ok, _ = browser.wait_until(lambda: len(app.server.get_clients()) > before, TIMEOUT_S)
        assert ok, "the second browser did not connect"
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the whole browser, all its processes, at once
        p.wait()
    ok, _ = browser.wait_until(lambda: len(app.server.get_clients()) == before, TIMEOUT_S)
    assert ok, "the killed browser's connection was not dropped"
    t0 = browser.readout(page, "Simulated time (s)")
    ok, _ = browser.wait_until(lambda: browser.readout(page, "Simulated time (s)") > t0, TIMEOUT_S)
    assert ok and app.runner.alive and app._streamer.is_alive()
