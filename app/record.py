"""The Record button: what the live simulation does next, written by :func:`wetcloth.record.record_simulation`.

The copy of the simulation is taken in the simulation thread between two
steps (a consistent state); the recording runs in its own worker thread, so
the live simulation and the browser keep going. One recording at a time; each
goes to a new folder ``recordings/<scene>_<time>/`` under the folder the app
was started from (the browser cannot choose a path on the server).
"""

from __future__ import annotations

import copy
import threading
import time
from pathlib import Path

from wetcloth.record import record_simulation  # ImportError: the app has no Record button

RECORDINGS_DIR = Path("recordings")


def add_record_button(app, gui) -> dict:
    """Add the Record folder to the GUI; returns its handles (duration, button, bar, status)."""
    state = {"busy": False, "last": 0.0}
    lock = threading.Lock()
    with gui.add_folder("Record"):
        duration = gui.add_number("Record duration (s)", 1.0, min=0.1, max=30.0, step=0.1)
        button = gui.add_button("Record", hint="Simulate a copy forward and write frames, figures, CSV and USD")
        bar = gui.add_progress_bar(0.0, visible=False)
        status = gui.add_markdown("")

    def report(fraction: float, message: str) -> None:
        now = time.monotonic()
        if now - state["last"] > 0.2 or fraction >= 1.0:  # do not flood the browser
            state["last"] = now
            bar.value = max(0.0, min(100.0, 100.0 * float(fraction)))
            status.content = message

    def work(sim, seconds: float, out: Path) -> None:
        message = "Recording failed"
        try:
            path = record_simulation(sim, seconds, out, progress=report)
            message = f"Recorded {seconds:g} s into `{path}`"
        except Exception as e:  # noqa: BLE001 -- a failed recording is reported, the app goes on
            message = f"Recording failed: {e}"
        finally:
            with lock:  # a click waits for all of it: the new run's status cannot be overwritten
                bar.visible = False
                button.disabled = False
                status.content = message  # after the button: whoever reads it finds the button ready
                state["busy"] = False

    @button.on_click
    def _(event) -> None:
        with lock:
            if state["busy"]:
                return
            state["busy"] = True
        seconds = float(duration.value)
        if not (0.0 < seconds <= 30.0):
            seconds = min(max(seconds, 0.1), 30.0) if seconds == seconds else 1.0
            duration.value = seconds
        button.disabled = True
        bar.value, bar.visible = 0.0, True
        scene = str(app.channel.get("scene")).replace("/", "_")
        out = RECORDINGS_DIR.resolve() / f"{Path(scene).stem}_{time.strftime('%Y%m%d-%H%M%S')}"
        status.content = f"Recording {seconds:g} s into `{out}` ..."

        def take_copy(runner) -> None:  # runs in the simulation thread, between two steps
            sim = copy.deepcopy(runner.sim)
            threading.Thread(target=work, args=(sim, seconds, out), name="wetcloth-record", daemon=True).start()

        app.channel.command("call", take_copy)

    return {"duration": duration, "button": button, "bar": bar, "status": status}
