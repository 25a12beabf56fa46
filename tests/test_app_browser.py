"""The web app end to end in real headless Chromium (Debian's, driven by the PyPI playwright package).

What a user does: start the app and open the page (the run waits at t = 0
until the page is there, so the pull is seen from its start; the cloth is
drawn), move `Pull height (cm)` to the top on a wet cloth with no trapped air
(the cloth seals, so lifting it opens a gap below atmospheric pressure: the
pocket's P − P_o falls below 0 and `Gap volume (cm³)` rises above 0, within a
bounded time), watch a second tab follow a slider moved in the first, and close
a tab or kill a whole browser without hurting the server. And what the colours
say: on the default pull, untouched, the legend keeps its range and a flat
corner of the cloth keeps its colour (white: atmospheric) from one screenshot
to the next while the tent rises, and the sealed tent shows the suction colour
(blue) in the app and in a frame recorded from the same run.

Skipped where Chromium or playwright is missing, except under CI (env CI
set), where that is a failure: CI installs Chromium (.ci/run).
"""

from __future__ import annotations

import copy
import io
import os
import time

import numpy as np
import pytest

import browser_support as browser

TIMEOUT_S = 60.0  # software WebGL on two loaded cores: generous, but bounded
UNTOUCHED_S = 10.0  # the legend and a flat region are compared this far apart

_why = browser.missing()
if _why:
    if os.environ.get("CI"):
        pytest.fail(f"browser tests cannot run under CI: {_why}", pytrace=False)
    pytest.skip(f"browser tests skipped: {_why}", allow_module_level=True)


def rgb_of(png: bytes) -> np.ndarray:
    from PIL import Image

    view = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return view[:, : int(view.shape[1] * 0.7)]  # the 3D view, left of the control panel


def cloth_white(view: np.ndarray) -> np.ndarray:
    """Pixels of a cloth at atmospheric pressure: white under the light, so a neutral grey, neither the
    page's white background nor the wooden table's tan."""
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    return (np.abs(r - g) < 14) & (np.abs(g - b) < 14) & (r > 110) & (r < 248)


def suction_blue(view: np.ndarray) -> np.ndarray:
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    return (b - r > 50) & (b > g)


@pytest.fixture(scope="module")
def context(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = browser.launch(p, str(tmp_path_factory.mktemp("chromium")))
        ctx.set_default_timeout(TIMEOUT_S * 1000)
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def app():
    from wetcloth_app.server import App

    # The default scene (wet, no trapped air) on a small grid, at rest on the table.
    a = App("one_pinch", {"cloth.resolution": 12, "pull.height_m": 0.0}, port=0, frame_hz=15.0,
            record_button=False)
    yield a
    a.stop()


@pytest.fixture(scope="module")
def page(app, context):
    time.sleep(1.0)
    app.before_page = (app.runner.sim.state.t_s, app.runner.waiting)  # what the first test checks
    return browser.open_app(context, app.url, TIMEOUT_S)


def test_the_run_waits_at_t_zero_until_a_browser_connects(page, app):
    t_before, waiting = app.before_page
    assert t_before == 0.0 and waiting, f"the run did not wait for a browser (t = {t_before} s)"
    ok, _ = browser.wait_until(lambda: browser.readout(page, "Simulated time (s)") > 0.02, TIMEOUT_S)
    assert ok, "the run did not start once the page was open"


def test_page_loads_and_draws_the_cloth(page, app, tmp_path):
    ok, _ = browser.wait_until(lambda: app.frames_sent > 3, TIMEOUT_S)
    assert ok, "the server sent no mesh frames"
    shot = {}

    def cloth_drawn() -> bool:
        png = browser.screenshot_png(page)
        (tmp_path / "app.png").write_bytes(png)  # kept by pytest for a look when this fails
        view = rgb_of(png)
        # At rest every point reads P − P_o = 0: white, lit to a neutral grey, on the wooden table.
        shot["cloth"] = int(cloth_white(view).sum())
        shot["table"] = int(((view[..., 0] - view[..., 2]) > 30).sum())
        return shot["cloth"] > 2000 and shot["table"] > 2000

    ok, _ = browser.wait_until(cloth_drawn, TIMEOUT_S, poll_s=1.0)
    assert ok, f"{shot}: the cloth was not drawn (see {tmp_path / 'app.png'})"


def test_pull_height_to_the_top_lowers_the_pressure_and_opens_a_gap(page):
    pocket = "Pocket pressure P − P_o (kPa)"
    ok, _ = browser.wait_until(lambda: browser.readout(page, "Simulated time (s)") > 0.02, TIMEOUT_S)
    assert ok, "the simulation does not run"
    assert browser.readout(page, pocket) == 0.0  # at rest: no sealed gap, atmospheric
    assert browser.readout(page, "Gap volume (cm³)") == 0.0
    browser.press(page, "Pull height (cm)", "End")
    ok, _ = browser.wait_until(lambda: browser.slider_value(page, "Pull height (cm)") == 30.0, 10.0)
    assert ok, "the slider did not move to its top"
    ok, waited = browser.wait_until(
        lambda: browser.readout(page, pocket) < 0.0 and browser.readout(page, "Gap volume (cm³)") > 0, TIMEOUT_S)
    assert ok, (f"after {waited:.0f} s: pocket pressure P − P_o {browser.readout(page, pocket)} kPa, "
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
    assert ok and app.runner.alive and app._streamer.is_alive(), app.runner.latest().message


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


def test_an_untouched_pull_keeps_its_legend_and_a_flat_corner_its_colour_and_shows_suction_blue(context, tmp_path):
    """The default pull, untouched: the legend's range and a flat corner's colour do not change while the tent
    rises (the scale is the scene's, fixed), and the sealed tent is blue, the suction colour, in the app and in
    a frame `wetcloth record` draws of the same state."""
    from wetcloth.colour import scene_scale
    from wetcloth.record import record_simulation
    from wetcloth_app.server import App

    app = App("one_pinch", {"cloth.resolution": 12}, port=0, frame_hz=15.0, record_button=False)
    app.channel.set("follow_camera", False)  # the same view in both screenshots
    try:
        page = browser.open_app(context, app.url, TIMEOUT_S)
        legend = page.get_by_text("Pressure on the cloth", exact=False)
        ok, _ = browser.wait_until(lambda: app.frames_sent > 3 and app.runner.sim.state.t_s > 0.1, TIMEOUT_S)
        assert ok, "the run did not start"
        first_png = browser.screenshot_png(page)
        (tmp_path / "first.png").write_bytes(first_png)
        first_legend = legend.inner_text()
        scale = scene_scale(app.runner.sim.model)  # from the scene: its entry pressure
        assert scale.range_text() in first_legend and "entry pressure" in first_legend, first_legend
        time.sleep(UNTOUCHED_S)
        assert legend.inner_text() == first_legend
        last_png = browser.screenshot_png(page)
        (tmp_path / "last.png").write_bytes(last_png)
        first, last = rgb_of(first_png), rgb_of(last_png)

        # A flat corner: cloth-white in both shots, a window a fifth of the cloth's width in from its left end.
        both = cloth_white(first) & cloth_white(last)
        rows, cols = np.nonzero(both)
        assert len(rows) > 2000, f"no flat cloth in view (see {tmp_path})"
        c = int(cols.min() + 0.2 * (cols.max() - cols.min()))
        r = int(np.median(rows[np.abs(cols - c) < 3]))
        a, b = first[r - 4:r + 5, c - 4:c + 5].reshape(-1, 3), last[r - 4:r + 5, c - 4:c + 5].reshape(-1, 3)
        assert np.abs(a.mean(axis=0) - b.mean(axis=0)).max() < 6, (a.mean(axis=0), b.mean(axis=0), (r, c), tmp_path)

        # The sealed tent, held still (from the start again, paused while sealed, so the page has drawn it).
        app.channel.command("reset")
        ok, _ = browser.wait_until(lambda: app.runner.sim.state.t_s < 0.3, TIMEOUT_S, 0.02)
        ok, _ = browser.wait_until(lambda: app.runner.latest().summary["sealed_pockets"] > 0
                                   and app.runner.sim.state.t_s > 0.4, TIMEOUT_S, 0.02)
        app.channel.set("playing", False)
        assert ok, "the tent did not seal"
        assert browser.wait_until(lambda: not app.runner.latest().playing, TIMEOUT_S)[0]
        assert app.runner.latest().summary["sealed_pockets"] > 0, "the tent vented before the pause"
        time.sleep(1.5)
        sealed_png = browser.screenshot_png(page)
        (tmp_path / "sealed.png").write_bytes(sealed_png)
        blue_app = int(suction_blue(rgb_of(sealed_png)).sum())
        assert blue_app > 300, f"{blue_app} suction-blue pixels in the app (see {tmp_path / 'sealed.png'})"
        frames = []
        app.channel.command("call", lambda runner: frames.append(copy.deepcopy(runner.sim)))
        assert browser.wait_until(lambda: frames, TIMEOUT_S)[0]
        out = record_simulation(frames[0], 1 / 30, tmp_path / "recorded", at_s=[0.0])
        (png,) = sorted(out.rglob("frame_*.png"))
        from PIL import Image

        view = np.asarray(Image.open(png).convert("RGB")).astype(int)[:, :640]  # left of the colour bar
        blue_frame = int(suction_blue(view).sum())
        red_frame = int((((view[..., 0] - view[..., 1]) > 80) & ((view[..., 0] - view[..., 2]) > 80)).sum())
        assert blue_frame > 300, f"{blue_frame} suction-blue pixels in the recorded frame {png}"
        assert red_frame < blue_frame, f"the recorded frame is red (overpressure) where the app is blue: {png}"
        page.close()
    finally:
        app.stop()
