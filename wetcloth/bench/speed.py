"""``wetcloth bench speed``: the thesis's table 4.2 (frames per second against points) measured here.

Each integrator runs at its defaults on the default scene (``one_pinch``):
a warm-up first (the pinch is already lifting when the clock starts), then
several timed windows of steps; the table gives the median. A frame is
1/60 s of simulated time, so frames per second = 60 / (wall seconds per
simulated second), and the real-time factor is 1 / (wall seconds per simulated
second): 60 frames per second is real time.
Slow integrators at large sizes would take minutes: every measurement has a
wall-time cap; a timed window that would pass it is shortened (fewer steps,
said in the table) and an integrator whose single step passes it is skipped
with the reason.

The second table is the cost of each active effect per step of the default
integrator (see :mod:`wetcloth.bench.effects`): what a scene that does not
need an effect saves.
"""

from __future__ import annotations

import math
import statistics
import time

from ..scene import SceneError, load_scene, parse_override
from ..simulation import Simulation
from .common import (FRAME_S, BenchError, Output, default_integrator, integrators, is_default, positive_float,
                     positive_ints, save_figure, pyplot, schema_accepts)
from .effects import effect_costs

# Thesis table 4.2: points -> frames per second (C++ and Bullet, i7-3930K, 2013).
THESIS_FPS = {100: 1720, 400: 500, 900: 210, 1600: 115, 2500: 64}
# The project's targets for the default integrator, frames per second (target, stretch): real time at
# the app's 900 points, the thesis's rate at 2500, interactive at 10,000.
TARGET_FPS = {900: (60, 200), 2500: (64, 320), 10000: (15, 60)}

FULL = dict(resolutions=[10, 20, 30, 40, 50, 100, 200], warmup_s=0.2, window_s=0.1, repeats=3, min_steps=5,
            max_wall_s=30.0)
QUICK = dict(resolutions=[10, 20], warmup_s=0.02, window_s=0.02, repeats=3, min_steps=3, max_wall_s=1.5)


def measure(scene: str, integrator: str, resolution: int, warmup_s: float, window_s: float, repeats: int,
            min_steps: int, max_wall_s: float, extra: dict | None = None) -> tuple[dict, Simulation | None]:
    """Time one integrator at one resolution; returns its row and the warmed-up simulation."""
    row = {"table": "speed", "scene": scene, "n": resolution, "n_points": resolution * resolution,
           "integrator": integrator, "is_default": is_default(integrator), "thesis_fps": THESIS_FPS.get(resolution**2)}
    if not schema_accepts(integrator):
        row.update(status="skipped", note=f"solver.integrator = {integrator!r} is registered but not in the scene schema")
        return row, None
    try:
        sim = Simulation.from_scene(scene, {"solver.integrator": integrator, "cloth.resolution": resolution, **(extra or {})})
    except SceneError as e:
        row.update(status="skipped", note=str(e))
        return row, None
    dt = sim.model.dt_s
    row["dt_s"] = dt
    notes = []
    # Warm-up: the pull under way, bounded in wall time; it also gives the first estimate of a step's cost.
    step_walls = []
    t_start = time.perf_counter()
    try:
        while sim.state.t_s < warmup_s - 1e-12 and sim.finite:
            t0 = time.perf_counter()
            sim.step()
            step_walls.append(time.perf_counter() - t0)
            if sim.state.t_s < warmup_s - 1e-12 and time.perf_counter() - t_start > max_wall_s:
                notes.append(f"warm-up cut at t = {sim.state.t_s:.3g} s (wall cap {max_wall_s:g} s)")
                break
        if not step_walls:
            t0 = time.perf_counter()
            sim.step()
            step_walls.append(time.perf_counter() - t0)
    except SceneError as e:  # e.g. the symplectic substep cap
        row.update(status="skipped", note=str(e))
        return row, None
    est = statistics.median(step_walls[-5:])
    if est > max_wall_s:
        row.update(status="skipped", note=f"one step takes {est:.1f} s of wall time, over the {max_wall_s:g} s cap")
        return row, sim
    target = max(min_steps, math.ceil(window_s / dt - 1e-9))
    per_repeat = max_wall_s / repeats
    steps = max(1, min(target, int(per_repeat / est)))
    if steps < target:
        notes.append(f"{steps} steps per window instead of {target} (wall cap {max_wall_s:g} s)")
    sub, its = [], []
    results = []
    solver = sim.solver
    cost0 = dict(getattr(solver, "cost_s", {}) or {})
    counts0 = {k: getattr(solver, k, None) for k in ("factorisations", "pcg_iterations")}
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(steps):
                sim.step()
                sub.append(getattr(sim.solver, "last_substeps", None))
                its.append(getattr(sim.solver, "last_iterations", None))
            results.append((time.perf_counter() - t0) / steps)
            if not sim.finite:
                break
    except SceneError as e:
        row.update(status="skipped", note=str(e))
        return row, None
    s_per_step = statistics.median(results)
    s_per_sim_s = s_per_step / dt
    timed = steps * len(results)
    if cost0:  # where the integrator says a step's wall time went (newton), per step of the timed windows
        row["cost_ms_per_step"] = {k: 1e3 * (v - cost0.get(k, 0.0)) / timed for k, v in solver.cost_s.items()}
    for k, v0 in counts0.items():
        if v0 is not None:
            row[f"{k}_per_step"] = (getattr(solver, k) - v0) / timed
    row.update(
        status="ok" if sim.finite else "non-finite",
        steps_timed=steps, repeats=len(results), s_per_step=s_per_step, s_per_sim_s=s_per_sim_s,
        frames_per_s=1.0 / (FRAME_S * s_per_sim_s),
        realtime_factor=1.0 / s_per_sim_s,
        substeps_per_step=_mean(sub), iterations_per_step=_mean(its),
        t_start_s=sim.state.t_s - dt * steps * len(results), finite=sim.finite,
        note="; ".join(notes),
    )
    return row, sim


def _mean(values):
    v = [x for x in values if isinstance(x, (int, float))]
    return sum(v) / len(v) if v else None


def run(args) -> int:
    cfg = dict(QUICK if args.quick else FULL)
    if args.resolutions:
        cfg["resolutions"] = positive_ints("--resolutions", args.resolutions)
    if args.max_wall_s is not None:
        cfg["max_wall_s"] = positive_float("--max-wall-s", args.max_wall_s, 3600.0)
    if args.repeats is not None:
        if not 1 <= args.repeats <= 50:
            raise BenchError(f"--repeats {args.repeats} is not allowed: expected an integer in [1, 50]")
        cfg["repeats"] = args.repeats
    names = integrators(args.integrators)
    extra = {}
    for text in getattr(args, "set", None) or []:
        sec, key, value = parse_override(text)
        extra[f"{sec}.{key}"] = value
    if extra:
        load_scene(args.scene, {"cloth.resolution": cfg["resolutions"][0], **extra})  # a bad key or value: exit 2 now
    out = Output("speed", args.json, args.out, args.plot)
    out.note(f"bench speed: scene {args.scene}{f' {extra}' if extra else ''}, integrators {', '.join(names)} (default {default_integrator()}), "
             f"warm-up {cfg['warmup_s']} s, {cfg['repeats']} windows of {cfg['window_s']} s (median), "
             f"wall cap {cfg['max_wall_s']} s per measurement")
    rows, effect_rows = [], []
    too_slow = {}  # integrator -> the row at which one step already passed the cap
    for n in sorted(cfg["resolutions"]):
        for name in names:
            if name in too_slow:  # a larger grid costs more per step: do not start a step that cannot fit
                prev = too_slow[name]
                row = {"table": "speed", "scene": args.scene, "n": n, "n_points": n * n, "integrator": name,
                       "is_default": is_default(name), "thesis_fps": THESIS_FPS.get(n * n), "status": "skipped",
                       "note": f"one step at {prev['n_points']} points already passed the {cfg['max_wall_s']:g} s cap"}
                rows.append(row)
                out.row(row)
                continue
            try:
                row, sim = measure(args.scene, name, n, cfg["warmup_s"], cfg["window_s"], cfg["repeats"],
                                   cfg["min_steps"], cfg["max_wall_s"], extra)
            except Exception as e:  # an integrator's bug is reported in its row; the others still run
                row, sim = {"table": "speed", "scene": args.scene, "n": n, "n_points": n * n, "integrator": name,
                            "is_default": is_default(name), "thesis_fps": THESIS_FPS.get(n * n), "status": "error",
                            "note": f"{type(e).__name__}: {e}"}, None
            rows.append(row)
            out.row(row)
            if row.get("status") == "skipped" and "one step takes" in row.get("note", ""):
                too_slow[name] = row
            if not args.json:
                out.note(_progress(row))
            if is_default(name) and sim is not None and sim.finite and not args.no_effects:
                steps = max(cfg["min_steps"], math.ceil(cfg["window_s"] / sim.model.dt_s - 1e-9))
                try:
                    cost = effect_costs(sim, steps, cfg["max_wall_s"] / 2)
                except SceneError:
                    continue
                for effect, e in cost["effects"].items():
                    erow = {"table": "effects", "scene": args.scene, "n": n, "n_points": n * n, "integrator": name,
                            "effect": effect, "active": e["active"], "s_per_step": e["s_per_step"],
                            "calls_per_step": e["calls_per_step"], "share": e["s_per_step"] / cost["s_per_step"],
                            "step_s": cost["s_per_step"], "steps": cost["steps"]}
                    effect_rows.append(erow)
                    out.row(erow)
    _tables(out, rows, effect_rows, cfg)
    if out.plot_path is not None:
        _plot(rows, out.plot_path)
        out.note(f"plot: {out.plot_path}")
    out.finish()
    return 0 if all(r.get("status") not in ("non-finite", "error") for r in rows) else 1


def _progress(row: dict) -> str:
    if row.get("status") != "ok":
        return f"  {row['integrator']} {row['n']}x{row['n']}: {row.get('status')} ({row.get('note')})"
    return f"  {row['integrator']} {row['n']}x{row['n']}: {row['frames_per_s']:.3g} frames/s"


def _tables(out: Output, rows: list[dict], effect_rows: list[dict], cfg: dict) -> None:
    header = ["points", "integrator", "default", "dt (s)", "s / step", "frames / s", "target (stretch) frames / s",
              "x real time", "thesis frames / s", "note"]
    body = []
    for r in rows:
        ok = r.get("status") in ("ok", "non-finite")
        note = r.get("note", "")
        if r.get("status") == "non-finite":
            note = "NON-FINITE; " + note
        if r.get("status") in ("skipped", "error"):
            note = f"{r['status']}: {note}"
        sub = r.get("substeps_per_step")
        if ok and sub:
            note = f"{sub:.0f} substeps/step" + (f"; {note}" if note else "")
        target = TARGET_FPS.get(r["n_points"]) if r["is_default"] else None
        body.append([r["n_points"], r["integrator"], r["is_default"], r.get("dt_s"), r.get("s_per_step") if ok else None,
                     r.get("frames_per_s") if ok else None, f"{target[0]} ({target[1]})" if target else "",
                     r.get("realtime_factor") if ok else None, r.get("thesis_fps"), note])
    out.table(f"Speed on `{rows[0]['scene'] if rows else ''}` (a frame is 1/60 s simulated; median of "
              f"{cfg['repeats']} windows after a {cfg['warmup_s']} s warm-up)", header, body)
    _work_table(out, rows)
    if not effect_rows:
        return
    effects = list(dict.fromkeys(e["effect"] for e in effect_rows))
    by_n = {}
    for e in effect_rows:
        by_n.setdefault(e["n_points"], {})[e["effect"]] = e
    cols = list(by_n)
    header = ["effect"] + [f"{n} points: ms per step (share)" for n in cols]

    def cell(e):
        if not e["active"] and not e["calls_per_step"]:
            return "–"
        if not e["calls_per_step"]:
            return "in its own kernels"
        return f"{e['s_per_step'] * 1e3:.3g} ({100 * e['share']:.0f}%)"

    body = [[name] + [cell(by_n[n][name]) for n in cols] for name in effects]
    own = []
    for n in cols:
        step = next(iter(by_n[n].values()))["step_s"]
        rest = step - sum(by_n[n][name]["s_per_step"] for name in effects)
        own.append(f"{rest * 1e3:.3g} ({100 * rest / step:.0f}%)")
    body.append(["integrator's own work (solve, bookkeeping)"] + own)
    body.append(["whole step"] + [f"{next(iter(by_n[n].values()))['step_s'] * 1e3:.3g}" for n in cols])
    name = effect_rows[0]["integrator"]
    out.table(f"Cost of each effect per step ({name}, the default integrator; '–': not active in this scene; "
              "'in its own kernels': computed inside the integrator, counted in its own work)",
              header, body, note="Measured inside real steps, each effect's functions wrapped in a timer "
                                 "(about 1 µs per call); a call made inside another timed call counts with it.")


def _work_table(out: Output, rows: list[dict]) -> None:
    """An integrator's work per frame, where it reports it (newton): its iterations, factorisations and
    conjugate-gradient iterations, the split of the frame's wall time, and how the cost grows with the
    points (the exponent p of cost ~ points^p from the row before)."""
    split = [r for r in rows if r.get("cost_ms_per_step") and r.get("status") == "ok"]
    for name in dict.fromkeys(r["integrator"] for r in split):
        mine = sorted((r for r in split if r["integrator"] == name), key=lambda r: r["n_points"])
        parts = list(mine[0]["cost_ms_per_step"])
        header = ["points", "iterations / frame", "factorisations / frame", "CG iterations / frame", "ms / frame",
                  "growth exponent"] + [f"{p} (ms)" for p in parts]
        body, prev = [], None
        for r in mine:
            frames = FRAME_S / r["dt_s"]  # steps per frame
            growth = (math.log(r["s_per_step"] / prev["s_per_step"]) / math.log(r["n_points"] / prev["n_points"])
                      if prev else None)
            body.append([r["n_points"], (r.get("iterations_per_step") or 0) * frames,
                         (r.get("factorisations_per_step") or 0) * frames, (r.get("pcg_iterations_per_step") or 0) * frames,
                         1e3 * r["s_per_step"] * frames, growth]
                        + [r["cost_ms_per_step"][p] * frames for p in parts])
            prev = r
        out.table(f"{name}: a frame's work (the timed windows' mean; the split is the integrator's own timers; the "
                  "growth exponent p: cost ~ points^p from the row above)", header, body)


def _plot(rows: list[dict], path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name in dict.fromkeys(r["integrator"] for r in rows):
        pts = [(r["n_points"], r["frames_per_s"]) for r in rows
               if r["integrator"] == name and r.get("status") == "ok"]
        if pts:
            x, y = zip(*pts)
            ax.loglog(x, y, "o-", label=name + (" (default)" if is_default(name) else ""))
    tx, ty = zip(*sorted(THESIS_FPS.items()))
    ax.loglog(tx, ty, "k--s", label="thesis table 4.2 (2013, C++)")
    ax.axhline(60, color="grey", lw=0.8, ls=":")
    ax.text(min(r["n_points"] for r in rows), 62, "real time (60 frames/s)",
            fontsize=8, color="grey")
    ax.set_xlabel("points")
    ax.set_ylabel("frames per second (1/60 s simulated each)")
    ax.set_title(f"wetcloth bench speed (scene {rows[0]['scene'] if rows else ''})")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)
