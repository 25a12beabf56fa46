"""Measure the web app in headless Chromium: mesh frame rate and slider-to-readout latency; take the README screenshot.

    python tests/browser_measure.py --resolutions 30,50            # the table in the issue note
    python tests/browser_measure.py --screenshot docs/app.png      # the README's picture (the app's default resolution)

Latency: the default scene with the pull at 0 (the cloth at rest, `Pinch
height (cm)` reads 0); press ArrowRight on `Pull height (cm)` and time until
the readout leaves 0 (the keypress travels to the server, through the control
channel into the next step, out in the next frame and back to the page),
then Home and wait for rest again; five times. Frame rate: mesh frames the
server streamed per second over the run, and the browser's own drawing rate
(requestAnimationFrame callbacks per second). Not a test: numbers depend on
the machine (shared, two cores, software WebGL).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import browser_support as browser  # noqa: E402

RAF_JS = """() => new Promise(done => { let n = 0; const t0 = performance.now();
  function tick() { n++; if (performance.now() - t0 < 3000) requestAnimationFrame(tick);
  else done(n / ((performance.now() - t0) / 1000)); } requestAnimationFrame(tick); })"""


def measure(resolution: int, integrator: str | None, trials: int, context) -> dict:
    from wetcloth_app.server import App

    overrides = {"cloth.resolution": resolution, "pull.height_m": 0.0}
    if integrator:
        overrides["solver.integrator"] = integrator
    app = App("one_pinch", overrides, port=0, record_button=False)
    try:
        page = browser.open_app(context, app.url, 120.0)
        browser.wait_until(lambda: app.frames_sent > 5, 60.0)
        time.sleep(2.0)
        f0, w0 = app.frames_sent, time.perf_counter()
        latencies = []
        for _ in range(trials):
            ok, _ = browser.wait_until(lambda: browser.readout(page, "Pinch height (cm)") == 0.0, 120.0, 0.05)
            time.sleep(0.5)
            browser.press(page, "Pull height (cm)", "ArrowRight")
            t0 = time.perf_counter()
            ok, _ = browser.wait_until(lambda: browser.readout(page, "Pinch height (cm)") > 0.0, 60.0, 0.01)
            if ok:
                latencies.append(time.perf_counter() - t0)
            browser.press(page, "Pull height (cm)", "Home")
        raf = page.evaluate(RAF_JS)
        fps = (app.frames_sent - f0) / (time.perf_counter() - w0)
        latest = app.runner.latest()  # the panel shows these only in slow motion
        rtf, sps = latest.realtime_factor, latest.steps_per_s
        page.close()
        return {"resolution": resolution, "integrator": app.runner.applied["integrator"], "mesh_fps": fps,
                "browser_fps": raf, "latency_median_s": statistics.median(latencies) if latencies else float("nan"),
                "latency_max_s": max(latencies) if latencies else float("nan"), "trials": len(latencies),
                "realtime_factor": rtf, "steps_per_s": sps}
    finally:
        app.stop()


def screenshot(path: Path, resolution: int | None, context) -> None:
    from wetcloth_app.server import App

    overrides = {"cloth.resolution": resolution} if resolution else {}
    app = App("one_pinch", overrides, port=0, record_button=False)
    try:
        page = browser.open_app(context, app.url, 120.0)
        ok, waited = browser.wait_until(lambda: browser.readout(page, "Pinch height (cm)") >= 4.9, 300.0, 0.5)
        time.sleep(3.0)
        browser.close_toasts(page)
        # The panel as it reads when the run keeps up (on a shared machine it may dip below real time a while).
        steady, _ = browser.wait_until(lambda: page.get_by_text("Playing in real time").count() > 0, 60.0, 0.2)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.png")
        tmp.write_bytes(browser.screenshot_png(page))
        tmp.replace(path)
        print(f"screenshot {path} (pinch at 5 cm: {ok}, after {waited:.0f} s; resolution "
              f"{app.runner.applied['resolution']}, {app.runner.applied['integrator']}; in real time: {steady}, "
              f"{app.runner.latest().realtime_factor:.2f} x)")
    finally:
        app.stop()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolutions", default="30,50")
    p.add_argument("--integrator", default=None)
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--screenshot", type=Path, default=None, help="take the README screenshot instead")
    p.add_argument("--resolution", type=int, default=None, help="for --screenshot (default: the app's)")
    args = p.parse_args()
    from wetcloth.cli import one_blas_thread

    one_blas_thread()  # as `wetcloth app` runs
    why = browser.missing()
    if why:
        print(f"browser_measure: {why}", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        size = (1400, 1300) if args.screenshot else (1280, 800)  # the picture shows the panel down to the side view
        ctx = browser.launch(pw, tempfile.mkdtemp(prefix="wetcloth-chromium-"), *size)
        ctx.set_default_timeout(120_000)
        try:
            if args.screenshot:
                screenshot(args.screenshot, args.resolution, ctx)
                return 0
            print("| resolution | integrator | mesh frames/s (server) | browser draws/s | slider-to-readout latency, "
                  "median (max) | real-time factor | steps/s |")
            print("|---|---|---|---|---|---|---|")
            for r in (int(x) for x in args.resolutions.split(",")):
                m = measure(r, args.integrator, args.trials, ctx)
                print(f"| {m['resolution']} | {m['integrator']} | {m['mesh_fps']:.1f} | {m['browser_fps']:.1f} | "
                      f"{m['latency_median_s'] * 1000:.0f} ms ({m['latency_max_s'] * 1000:.0f} ms, "
                      f"{m['trials']} trials) | {m['realtime_factor']:.2f} | {m['steps_per_s']:.0f} |", flush=True)
        finally:
            ctx.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
