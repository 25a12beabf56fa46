"""One variant, run in a worker: simulate a job and render its frames and animated mesh, as data only.

:func:`run_job` builds its :class:`Result` from nothing but the job (no files, nothing of the worker),
so the same job gives the same numbers wherever it runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..model import build_model
from ..simulation import Simulation
from .jobs import Job
from .usd import animated_mesh_bytes, time_codes



@dataclass
class Result:
    index: int
    name: str
    label: str
    values: dict
    rows: list  # summary dicts, one per 1/60 s
    summary: dict
    finite: bool
    atmospheric_pressure_pa: float
    triangles: np.ndarray
    box: np.ndarray  # (2, 3) holding the cloth throughout
    snapshots: list  # per --at time: {"at_s", "t_s", "x", "dp_pa", "pull_height_m"}
    frames: dict  # file name -> PNG bytes
    usd: bytes
    wall_s: float = 0.0
    render_s: list = field(default_factory=list)  # seconds per rendered frame
    objects: dict | None = None  # the object as drawn under the cloth: {"vertices", "faces", "kind"}
    initial_air_cm3: float = 0.0  # the dome of trapped air at the start (it lifts the pinch: curves.png says so)
    start_t_s: float = 0.0  # the simulated time the variant started from (the app's Record button: not 0)


def run_job(job: Job, sim: Simulation | None = None, progress: Callable[[float], None] | None = None) -> Result:
    """Simulate one variant and render its frames and animated mesh; returns data, writes nothing.

    ``sim`` (already a private copy) starts from its current state; otherwise a fresh simulation
    is built from ``job.scene``. ``progress(fraction)`` is called once per 1/60 s frame.
    """
    from .. import render

    from ..colour import pressure_on_cloth_pa, scene_scale

    t_wall = time.perf_counter()
    if sim is None:
        sim = Simulation(build_model(job.scene))
    t0 = sim.state.t_s
    frames_t = [t0]
    frames_x = [sim.state.x.astype(np.float32)]
    frames_dp = [pressure_on_cloth_pa(sim.model, sim.state).astype(np.float32)]  # the app's quantity (wetcloth.colour)
    frames_h = [_pull_height(sim)]

    def on_frame(t_s: float) -> None:
        frames_t.append(t_s)
        frames_x.append(sim.state.x.astype(np.float32))
        frames_dp.append(pressure_on_cloth_pa(sim.model, sim.state).astype(np.float32))
        frames_h.append(_pull_height(sim))
        if progress is not None:
            progress(min(1.0, (t_s - t0) / job.duration_s))

    with np.errstate(all="ignore"):  # a blow-up is reported as finite = False, not as warnings
        rows = sim.advance(job.duration_s, record=True, progress=on_frame) or [sim.summary()]
    summary = sim.summary()
    model = sim.model
    triangles = np.asarray(model.triangles)
    box = render.bounds_of(frames_x)
    surface = render.object_surface(model, around=box, max_edge_m=2.0 * model.spacing_m)
    objects = None if surface is None else {"vertices": surface[0], "faces": surface[1], "kind": model.collider.kind}
    t_rel = np.array(frames_t) - t0
    snapshots = []
    for at in job.at_s:
        k = int(np.argmin(np.abs(t_rel - at)))
        snapshots.append({"at_s": float(at), "t_s": float(frames_t[k]), "t_rel_s": float(t_rel[k]),
                          "x": frames_x[k].astype(float), "dp_pa": frames_dp[k].astype(float),
                          "pull_height_m": frames_h[k]})
    # The frames look as the app does: the scene's fixed scale, one view that holds the cloth all run long.
    norm = render.norm_for(scene_scale(model))
    frame = render.view_frame(render.framing_points(frames_x, objects), job.camera)
    frames, render_s = {}, []
    for s in snapshots:
        t_r = time.perf_counter()
        frames[f"frame_t{s['at_s']:.3f}s.png"] = render.render_frame(
            s["x"], triangles, s["dp_pa"], camera=job.camera, norm=norm, frame=frame, objects=objects,
            title=f"{job.label}\n{panel_caption(s)}", size_px=job.frame_px)
        render_s.append(time.perf_counter() - t_r)
    usd_bytes = animated_mesh_bytes(triangles, time_codes(t_rel), frames_x, frames_dp, norm=norm)
    return Result(job.index, job.name, job.label, dict(job.values), rows, summary, bool(summary["finite"]),
                  float(model.atmospheric_pressure_pa), triangles, box, snapshots, frames, usd_bytes,
                  time.perf_counter() - t_wall, render_s, objects, float(model.initial_air_m3 * 1e6), float(t0))


def _pull_height(sim: Simulation) -> float | None:
    return float(np.mean(sim.state.pinch_height_m)) if len(sim.state.pinch_height_m) else None


def panel_caption(s: dict) -> str:
    """``t = 0.50 s, pull 2.5 cm``: the time since the variant's start (rounded for people) and the pinch's height."""
    from ..render import time_text

    t = s.get("t_rel_s", s.get("at_s", s["t_s"]))
    text = f"t = {time_text(t)}"
    if s.get("pull_height_m") is not None and math.isfinite(s["pull_height_m"]):
        text += f", pull {100 * s['pull_height_m']:.1f} cm"
    return text
