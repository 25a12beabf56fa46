"""Recording a live simulation from its current state: the app's Record button."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Callable

from ..simulation import Simulation
from .jobs import Job, check_duration, check_times, default_times
from .output import prepare_out_dir, write_figures, write_variant
from .variant import run_job


def record_simulation(sim: Simulation, duration_s: float, out_dir, *, at_s=None, force: bool = False,
                      progress: Callable[[float, str], None] | None = None) -> Path:
    """Record what a live simulation would do next: the app's Record button.

    Runs a deep copy of ``sim`` (``sim`` itself is not touched) forward from its current state,
    control included, for ``duration_s`` seconds, and writes the same files as ``wetcloth record``
    does for one variant into ``out_dir`` (the variant folder is ``00_base``). ``at_s`` are the
    snapshot times in seconds after the current time (default: a third, two thirds and the end).
    ``progress(fraction, message)`` is called as it goes, fraction from 0 to 1. Raises
    :class:`RecordError` (a :class:`~wetcloth.SceneError`) with one line for a bad duration, bad
    times or an output folder that is not empty (without ``force``) or not writable.
    """
    from ..render import Camera

    check_duration(duration_s, "duration_s")
    at = default_times(duration_s) if at_s is None else [float(t) for t in at_s]
    check_times(at, duration_s)
    out = prepare_out_dir(out_dir, force, flag="out_dir")
    report = progress or (lambda fraction, message: None)
    report(0.0, "copying the simulation")
    own = copy.deepcopy(sim)
    t_start = own.state.t_s
    # Figures give times since the recording's start (as the frames' file names do); the title says where it began.
    from ..render import time_text

    label = f"Recorded from t = {time_text(t_start)} of the live run" if t_start > 0 else "Recorded from the start"
    job = Job(0, "00_base", label, {}, None, float(duration_s), tuple(at), Camera())

    def sim_progress(fraction: float) -> None:
        report(0.85 * fraction, f"simulating t = {t_start + fraction * duration_s:.3f} s")

    result = run_job(job, sim=own, progress=sim_progress)
    report(0.88, "writing the variant's files")
    write_variant(out, result)
    report(0.92, "drawing the figures")
    write_figures(out, [result], job.camera)
    report(1.0, f"done: {out}")
    return out
