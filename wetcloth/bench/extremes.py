"""``wetcloth bench extremes``: every corner of the parameter box, for every integrator and its largest step.

Corners: wetness {0, 1} x trapped air {0, 2000 cm^3} x pull height
{0, 0.30 m} x resolution {10, 50}, on the thesis's sealed one-pinch scene
(``thesis_one_pinch_0cm3``: no leak, no entry pressure, the harshest air).
The pinch rises at 1 m/s (3 m/s in ``--quick``, whose runs last 0.1 s) so
that it reaches 0.30 m within the run. Each integrator runs at its default
step and at its largest accepted one (its ``max_dt_s`` if it declares one,
else the largest ``solver.dt_s`` the schema accepts). Reported per run:
finite or not, the largest spring stretch, the deepest penetration into the
object (after each step) and the Boyle residual max |P V - K| / K over the
sealed pockets holding air, each the worst over the run. A run takes at
least three steps (two in ``--quick``). An integrator that refuses a step
(the symplectic substep cap) says so; that is not a failure. The command
exits 1 if any run goes non-finite.
"""

from __future__ import annotations

import time

import numpy as np

from .. import observables
from ..scene import SceneError
from ..simulation import Simulation
from .common import BenchError, Output, integrators, is_default, largest_accepted_dt_s, positive_float, positive_ints, schema_accepts

SCENE = "thesis_one_pinch_0cm3"
WETNESS = (0.0, 1.0)
AIR_CM3 = (0.0, 2000.0)
HEIGHT_M = (0.0, 0.30)
MIN_STEPS = 3  # a run at the largest step takes at least this many steps (--quick: 2)


def boyle_residual(state) -> float | None:
    """max |P V - K| / K over the sealed pockets holding air (None when there are none)."""
    s = observables.sealed(state)
    if not len(s) or not s.any():
        return None
    K = state.pocket_air_pa_m3[s]
    keep = K > 0
    if not keep.any():
        return None
    PV = state.pocket_pressure_pa[s][keep] * state.pocket_volume_m3[s][keep]
    return float(np.max(np.abs(PV - K[keep]) / K[keep]))


def corner(integrator: str, resolution: int, wetness: float, air_cm3: float, height_m: float, dt_s: float | None,
           seconds: float, speed_m_s: float, min_steps: int = MIN_STEPS) -> dict:
    over = {"solver.integrator": integrator, "cloth.resolution": resolution, "cloth.wetness": wetness,
            "air.initial_volume_cm3": air_cm3, "pull.height_m": height_m, "pull.speed_m_s": speed_m_s}
    if dt_s is not None:
        over["solver.dt_s"] = dt_s
    row = {"table": "extremes", "integrator": integrator, "is_default": is_default(integrator), "n": resolution,
           "wetness": wetness, "air_cm3": air_cm3, "pull_height_m": height_m, "step": "largest" if dt_s else "default"}
    t0 = time.perf_counter()
    try:
        sim = Simulation.from_scene(SCENE, over)
        m = sim.model
        row["dt_s"] = m.dt_s
        steps = max(min_steps, int(np.floor(seconds / m.dt_s + 1e-9)))
        free = ~np.asarray(m.pinned)
        stretch, pen, boyle = 0.0, 0.0, None
        with np.errstate(all="ignore"):
            for _ in range(steps):
                sim.step()
                if not sim.finite:
                    break
                # the worst over the run, not only at its end
                stretch = max(stretch, observables.max_stretch(m, sim.state))
                if m.has("contact") and free.any():
                    d, _ = m.collider.query(sim.state.x)
                    pen = max(pen, float(-d[free].min()))
                b = boyle_residual(sim.state)
                if b is not None:
                    boyle = b if boyle is None else max(boyle, b)
    except SceneError as e:  # the integrator refuses this step (e.g. the symplectic substep cap)
        row.update(status="refused", note=str(e), wall_s=time.perf_counter() - t0)
        return row
    s = sim.state
    finite = sim.finite
    row.update(status="ok" if finite else "NON-FINITE", finite=finite, t_s=s.t_s, steps=s.steps,
               wall_s=time.perf_counter() - t0)
    if finite:
        row.update(max_stretch_pct=stretch * 100, max_penetration_mm=pen * 1e3, boyle_residual=boyle,
                   sealed_pockets_end=int(observables.sealed(s).sum()),
                   reached_height=abs(observables.pull_height_m(m, s) - height_m) < 1e-6,
                   max_height_m=float(observables.heights_m(m, s).max()))
    return row


def run(args) -> int:
    quick = args.quick
    resolutions = positive_ints("--resolutions", args.resolutions) if args.resolutions else ([10] if quick else [10, 50])
    seconds = positive_float("--seconds", args.seconds, 100.0) if args.seconds is not None else (0.1 if quick else 0.5)
    speed = 3.0 if quick else 1.0
    names = [n for n in integrators(args.integrators) if schema_accepts(n)]
    if not names:
        raise BenchError("--integrators: none of them is accepted by the scene schema's solver.integrator")
    out = Output("extremes", args.json, args.out, None)
    out.note(f"bench extremes: scene {SCENE}, {seconds} s per corner, pull at {speed} m/s; integrators {', '.join(names)}")
    rows = []
    for name in names:
        for step in (None, largest_accepted_dt_s(name)):
            for n in resolutions:
                for w in WETNESS:
                    for a in AIR_CM3:
                        for h in HEIGHT_M:
                            try:
                                row = corner(name, n, w, a, h, step, seconds, speed, 2 if quick else MIN_STEPS)
                            except Exception as e:  # a bug in an integrator: reported, and the exit status says so
                                row = {"table": "extremes", "integrator": name, "n": n, "wetness": w, "air_cm3": a,
                                       "pull_height_m": h, "step": "largest" if step else "default", "dt_s": step,
                                       "status": "error", "note": f"{type(e).__name__}: {e}"}
                            rows.append(row)
                            out.row(row)
    header = ["integrator", "step", "dt (s)", "points", "wetness", "air (cm³)", "pull (m)", "status",
              "max stretch (%)", "deepest penetration (mm)", "Boyle |PV-K|/K", "wall (s)"]
    body = [[r["integrator"], r["step"], r.get("dt_s"), r["n"] ** 2, r["wetness"], r["air_cm3"], r["pull_height_m"],
             r["status"] + (f": {r['note']}" if r.get("note") else ""), r.get("max_stretch_pct"),
             r.get("max_penetration_mm"), r.get("boyle_residual"), r.get("wall_s")] for r in rows]
    bad = [r for r in rows if r["status"] in ("NON-FINITE", "error")]
    out.table(f"Extremes: scene `{SCENE}` for {seconds} s, pull at {speed} m/s", header, body,
              note=f"{len(rows)} runs: {len(bad)} non-finite or failed, "
                   f"{sum(r['status'] == 'refused' for r in rows)} refused by the integrator.")
    out.finish()
    return 1 if bad else 0
