"""Driving the web app from real headless Chromium (Debian's /usr/bin/chromium through PyPI playwright).

Used by tests/test_app_browser.py and tests/browser_measure.py. Facts this
relies on are in ../shared/docs/viser-notes.md: viser's sliders have
role="slider" under the element its label points at; a disabled number
readout is found by its label and read with ``input_value()``.
"""

from __future__ import annotations

import os
import shutil
import time

CHROMIUM = os.environ.get("WETCLOTH_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def missing() -> str | None:
    """Why the browser tests cannot run here (None when they can)."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)) and not shutil.which(CHROMIUM):
        return f"{CHROMIUM} not found (apt-get install -y chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install -e '.[test]')"
    return None


def launch(playwright, user_dir: str, width: int = 1280, height: int = 800):
    return playwright.chromium.launch_persistent_context(
        user_dir, executable_path=CHROMIUM, headless=True, args=ARGS, viewport={"width": width, "height": height})


def open_app(context, url: str, timeout_s: float = 60.0):
    """A new tab on the app, once its readouts are there and the software-WebGL toast is closed."""
    page = context.new_page()
    page.goto(url)
    page.get_by_label("Pocket pressure P − P_o (kPa)", exact=True).wait_for(timeout=timeout_s * 1000)
    close_toasts(page)
    return page


def close_toasts(page) -> None:
    buttons = page.locator(".mantine-Notification-closeButton")
    for k in range(buttons.count()):
        try:
            buttons.nth(k).dispatch_event("click")
        except Exception:  # noqa: BLE001 -- a toast that went away by itself
            pass


def slider(page, label: str):
    uid = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f"[id='{uid}'] [role=slider]")


def slider_value(page, label: str) -> float:
    return float(slider(page, label).get_attribute("aria-valuenow"))


def press(page, label: str, key: str) -> None:
    s = slider(page, label)
    s.focus()
    s.press(key)


def readout(page, label: str) -> float:
    text = page.get_by_label(label, exact=True).input_value()
    return float(text.replace(",", "")) if text.strip() else float("nan")


def wait_until(predicate, timeout_s: float, poll_s: float = 0.1):
    """Poll ``predicate`` until true; return (ok, seconds waited)."""
    t0 = time.monotonic()
    while True:
        try:
            if predicate():
                return True, time.monotonic() - t0
        except Exception:  # noqa: BLE001 -- an element re-rendering under us
            pass
        if time.monotonic() - t0 > timeout_s:
            return False, time.monotonic() - t0
        time.sleep(poll_s)


def screenshot_png(page) -> bytes:
    """The page as PNG bytes, through the DevTools protocol.

    (Playwright's ``page.screenshot`` first waits for web fonts, which on a
    loaded machine with software WebGL can take longer than its timeout.)
    """
    import base64

    cdp = page.context.new_cdp_session(page)
    try:
        return base64.b64decode(cdp.send("Page.captureScreenshot", {"format": "png"})["data"])
    finally:
        cdp.detach()
