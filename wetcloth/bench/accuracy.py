"""``wetcloth bench accuracy``: error against a converged reference, against cost.

1. A reference per scene and resolution: the newton integrator (backward
   Euler, solved to a tight tolerance) at a small step (1 ms), and the same at
   twice that step. Backward Euler is first order, so the change between the
   two estimates the reference's own error; the convergence table shows it
   beside the smallest error reported against it.
2. Every registered integrator over a range of steps (and of
   ``solver.iterations``, where the scene schema has that key and the
   integrator uses it), on the same scene and resolution: the error against
   the reference at the same times (sampled every 0.05 s, states linearly
   interpolated between steps): RMS distance of matching points as a
   percentage of the cloth's size, and the RMS errors of gap volume, pocket
   suction (P_o - P) and pull force relative to the reference's largest value
   of each; the cost is the integrator's wall seconds per simulated second.
   An integrator that substeps to its stable step (``symplectic``) runs at its
   default only: its ``solver.dt_s`` is a reporting interval, not an accuracy
   knob. One that declares ``accuracy_knobs`` (newton: its tolerance) runs at
   each of their values at each step.
3. The grid's share: each resolution against a finer grid (100 x 100) on the
   same observables and on the height field resampled (bilinearly, in cloth
   coordinates) at the coarse grid's points, all with the reference
   integrator at its default step (its time-step error, shown beside,
   is a fraction of the grid's).

References cost minutes, so they are cached on disk (``--cache``, default
``$XDG_CACHE_HOME/wetcloth`` or ``~/.cache/wetcloth``), keyed by the scene,
the settings and a hash of the library's physics sources: a change to the
physics recomputes them.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .. import observables
from ..files import writable_folder
from ..scene import SCHEMA, SceneError
from ..simulation import Simulation
from ..solvers import SOLVERS
from .common import (BenchError, Output, integrators, is_default, positive_float, positive_ints, pyplot, save_figure,
                     schema_accepts)

REFERENCE = "newton"
REFERENCE_TOLERANCE = {"solver.newton_tolerance_m": 1e-7}  # the reference solves each step this tightly
FULL = dict(scenes=["one_pinch", "thesis_one_pinch_400cm3"], resolutions=[20, 30, 50], seconds=0.5, sample_s=0.05,
            ref_dt_s=1e-3, ref_cg_tolerance=1e-7, steps=[1 / 1000, 1 / 240, 1 / 60, 1 / 30],
            grid_resolution=100, max_run_s=120.0)
QUICK = dict(scenes=["one_pinch"], resolutions=[10], seconds=0.1, sample_s=0.05, ref_dt_s=2e-3, ref_cg_tolerance=1e-7,
             steps=[1 / 240, 1 / 60], grid_resolution=14, max_run_s=20.0)
GRID_DT_S = 1.0 / 60.0  # the grid comparison: the reference integrator at its default step on every grid
OBSERVABLES = ("gap_volume_cm3", "suction_pa", "pull_force_n")
# below these the reference's observable is taken as absent (no relative error is reported)
OBSERVABLE_FLOORS = {"gap_volume_cm3": 0.01, "suction_pa": 1.0, "pull_force_n": 1e-4}
PHYSICS_SOURCES = ["model.py", "scene.py", "state.py", "control.py", "cloth.py", "colliders.py", "mesh_collider.py",
                   "simulation.py", "observables.py", "forces", "solvers/base.py"]


def _observe(model, state) -> np.ndarray:
    return np.array([observables.gap_volume_m3(model, state) * 1e6,
                     model.atmospheric_pressure_pa - observables.pocket_pressure_pa(model, state),
                     observables.pull_force_n(model, state)])


def sampled_run(scene: str, overrides: dict, times: np.ndarray, max_run_s: float | None = None) -> dict:
    """Run ``scene`` and record positions and observables at ``times`` (linear in time between steps).

    Stops early (status 'skipped') when the estimated wall time passes ``max_run_s``,
    or (status 'non-finite') when the state blows up.
    """
    sim = Simulation.from_scene(scene, overrides)
    m = sim.model
    S, N = len(times), m.n_points
    X = np.full((S, N, 3), np.nan)
    O = np.full((S, len(OBSERVABLES)), np.nan)
    px, po, pt = sim.state.x.copy(), _observe(m, sim.state), sim.state.t_s
    k, status, note = 0, "ok", ""
    t_end = float(times[-1])
    with np.errstate(all="ignore"):
        while k < S:
            sim.step()
            t = sim.state.t_s
            if not sim.finite:
                status, note = "non-finite", f"at t = {t:.4f} s"
                break
            cx, co = sim.state.x, _observe(m, sim.state)
            while k < S and times[k] <= t + 1e-9:
                a = (times[k] - pt) / (t - pt)
                X[k] = (1 - a) * px + a * cx
                O[k] = (1 - a) * po + a * co
                k += 1
            px, po, pt = cx.copy(), co, t
            if max_run_s is not None and sim.state.steps >= 3:
                estimate = sim.wall_s / t * t_end
                if estimate > max_run_s:
                    status, note = "skipped", f"estimated {estimate:.0f} s of wall time, over the {max_run_s:g} s cap"
                    break
    return {"times": times, "x": X, "obs": O, "wall_s": sim.wall_s, "sim_s": sim.state.t_s, "status": status,
            "note": note, "dt_s": m.dt_s, "size_m": m.size_m, "n": m.n,
            **{k: int(getattr(sim.solver, k)) for k in KNOBS if f"solver.{k}" in integrator_knobs(overrides["solver.integrator"])}}


# -- the reference cache ------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def physics_hash(integrator: str) -> str:
    """A hash of the physics sources, taken once per process: the code this process runs, even if the files
    change on disk while it does."""
    root = Path(__file__).resolve().parent.parent
    files = []
    for name in PHYSICS_SOURCES:
        p = root / name
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    files.append(Path(inspect.getfile(SOLVERS[integrator])))
    h = hashlib.sha256()
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    h.update(np.__version__.encode())
    return h.hexdigest()


def cache_dir(arg: str | None) -> Path:
    if arg:
        d = Path(arg)
    else:
        d = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wetcloth"
    return writable_folder(d, "--cache", BenchError)


def cached_run(cache: Path, scene: str, overrides: dict, times: np.ndarray, out: Output) -> dict:
    key = {"scene": scene, "overrides": overrides, "times": [round(float(t), 9) for t in times],
           "physics": physics_hash(overrides["solver.integrator"])}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    path = cache / f"accuracy-{scene}-{overrides['cloth.resolution']}-{digest}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                run = {k: z[k] for k in ("times", "x", "obs")}
                run.update(json.loads(str(z["meta"])))
            run["cached"] = True
            return run
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache file: compute it again
    out.note(f"  computing {scene} {overrides['cloth.resolution']}x{overrides['cloth.resolution']} "
             f"{overrides['solver.integrator']} dt {overrides['solver.dt_s']:g} s (cached in {cache})")
    run = sampled_run(scene, overrides, times)
    meta = {k: run[k] for k in ("wall_s", "sim_s", "status", "note", "dt_s", "size_m", "n")}
    fd, tmp = tempfile.mkstemp(dir=cache, prefix=f".{path.stem}.", suffix=".npz")
    os.close(fd)
    try:
        np.savez_compressed(tmp, times=run["times"], x=run["x"], obs=run["obs"], meta=json.dumps(meta))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    run["cached"] = False
    return run


# -- errors ---------------------------------------------------------------------------------------------------------
def position_error_pct(run: dict, ref: dict) -> float:
    d = run["x"] - ref["x"]
    return float(np.sqrt(np.mean((d * d).sum(axis=2)))) / ref["size_m"] * 100


def observable_errors_pct(run_obs: np.ndarray, ref_obs: np.ndarray) -> dict:
    out = {}
    for j, name in enumerate(OBSERVABLES):
        scale = float(np.max(np.abs(ref_obs[:, j])))
        out[name] = (float(np.sqrt(np.mean((run_obs[:, j] - ref_obs[:, j]) ** 2))) / scale * 100
                     if scale > OBSERVABLE_FLOORS[name] else None)
    return out


def height_field_error_pct(coarse: dict, fine: dict) -> float:
    """RMS height difference at the coarse grid's points, the fine grid's height field resampled there (bilinear)."""
    from scipy.interpolate import RegularGridInterpolator

    n, nf = int(coarse["n"]), int(fine["n"])
    s, sf = np.linspace(0, 1, n), np.linspace(0, 1, nf)
    v, u = np.meshgrid(s, s, indexing="ij")  # point r * n + c has u = c / (n - 1), v = r / (n - 1)
    q = np.column_stack([v.ravel(), u.ravel()])
    errs = []
    for k in range(len(coarse["times"])):
        hf = fine["x"][k][:, 2].reshape(nf, nf)
        resampled = RegularGridInterpolator((sf, sf), hf)(q)
        errs.append(coarse["x"][k][:, 2] - resampled)
    return float(np.sqrt(np.mean(np.square(errs)))) / coarse["size_m"] * 100


# -- the sweep --------------------------------------------------------------------------------------------------------
KNOBS = ("substeps", "iterations")  # integer solver keys an integrator may use besides solver.dt_s


def integrator_knobs(name: str) -> dict:
    try:
        return integrator_defaults(name)
    except SceneError:
        return {}


@functools.lru_cache(maxsize=None)
def integrator_defaults(name: str) -> dict:
    """An integrator's default settings: ``solver.dt_s`` and each integer knob of the solver schema it uses.

    A knob counts as used when setting it to 7 shows up as the solver's attribute of that name.
    """
    base = Simulation.from_scene("one_pinch", {"solver.integrator": name, "cloth.resolution": 4})
    out = {"solver.dt_s": base.model.dt_s}
    for knob in KNOBS:
        if knob not in SCHEMA["solver"]:
            continue
        try:
            probe = Simulation.from_scene("one_pinch", {"solver.integrator": name, "cloth.resolution": 4,
                                                        f"solver.{knob}": 7})
        except SceneError:
            continue
        value = getattr(base.solver, knob, None)
        if getattr(probe.solver, knob, None) == 7 and isinstance(value, (int, np.integer)) and value > 0:
            out[f"solver.{knob}"] = int(value)
    return out


def _levels(default: int, factors) -> list[int]:
    return sorted({max(1, int(round(default * f))) for f in factors})


def settings_for(name: str, steps: list[float]) -> list[dict]:
    """The settings an integrator is measured at (each a dict of scene overrides; {} = its defaults).

    * one that substeps to its stable step (a ``substeps`` method: ``symplectic``): its defaults only;
    * one with a ``solver.substeps`` knob: its default step with a tenth to twice the default
      substeps, the step halved and doubled, and two and four times its ``solver.iterations``;
    * otherwise the steps in ``steps`` (and its default step), times the ``solver.iterations`` levels
      (half, default, double) where it has that knob.
    """
    if callable(getattr(SOLVERS[name], "substeps", None)):
        return [{}]
    try:
        d = integrator_defaults(name)
    except SceneError:
        return [{}]
    dt = d["solver.dt_s"]
    out = []
    if "solver.substeps" in d:
        sub = d["solver.substeps"]
        out += [{"solver.substeps": s} for s in _levels(sub, (0.1, 0.25, 0.5, 1, 2))]
        out += [{"solver.dt_s": f * dt} for f in (0.5, 2.0) if f * dt <= SCHEMA["solver"]["dt_s"].hi]
        if "solver.iterations" in d:
            its = d["solver.iterations"]
            out += [{"solver.iterations": i} for i in _levels(its, (2, 4))]
        return out
    dts = sorted(set(list(steps) + [dt]))
    declared = getattr(SOLVERS[name], "accuracy_knobs", {})
    if declared:  # every step with each value of each declared knob (newton: its tolerance)
        return [{"solver.dt_s": t, key: v} for t in dts for key, values in declared.items() for v in values]
    if "solver.iterations" in d:
        its = d["solver.iterations"]
        return [{"solver.dt_s": t, "solver.iterations": i} for t in dts for i in _levels(its, (0.5, 1, 2))]
    return [{"solver.dt_s": t} for t in dts]


def label(run: dict) -> str:
    """The settings a run used, e.g. '1/60 s x 10 sub, 1 it'."""
    dt = run["dt_s"]
    inv = 1.0 / dt
    s = f"1/{inv:.0f} s" if abs(inv - round(inv)) < 1e-6 else f"{dt * 1e3:.3g} ms"
    if run.get("substeps"):
        s += f" x {run['substeps']} sub"
    if run.get("iterations"):
        s += f", {run['iterations']} it"
    if run.get("newton_tolerance_m"):
        s += f", tol {run['newton_tolerance_m'] * 1e3:g} mm"
    return s


def redraw(args, cfg: dict) -> int:
    """Tables and plot again from saved JSON lines (``--from``), e.g. of runs split by scene; nothing is run."""
    rows = []
    for path in args.from_jsonl:
        try:
            with open(path) as f:
                rows += [json.loads(line) for line in f if line.strip()]
        except (OSError, ValueError) as e:
            raise BenchError(f"--from {path}: cannot read JSON lines ({e})") from None
    for r in rows:
        if r.get("table") == "config":
            cfg.update({k: v for k, v in r.items() if k != "table"})
    pick = lambda t: [r for r in rows if r.get("table") == t]
    sweep = pick("accuracy")
    if not sweep:
        raise BenchError("--from: no accuracy rows in " + ", ".join(args.from_jsonl))
    cfg["scenes"] = list(dict.fromkeys(r["scene"] for r in sweep))
    cfg["resolutions"] = sorted({r["n"] for r in sweep})
    out = Output("accuracy", args.json, args.out, args.plot)
    for r in rows:
        out.row(r)
    _tables(out, cfg, pick("convergence"), sweep, pick("grid"))
    if out.plot_path is not None:
        _plot(sweep, pick("convergence"), out.plot_path)
        out.note(f"plot: {out.plot_path}")
    out.finish()
    return 0


def run(args) -> int:
    cfg = dict(QUICK if args.quick else FULL)
    if getattr(args, "from_jsonl", None):
        return redraw(args, cfg)
    if args.scenes:
        cfg["scenes"] = list(args.scenes)
    if args.resolutions:
        cfg["resolutions"] = positive_ints("--resolutions", args.resolutions, 3, 300)
    if args.seconds is not None:
        cfg["seconds"] = positive_float("--seconds", args.seconds, 100.0)
        if cfg["seconds"] < cfg["sample_s"]:
            raise BenchError(f"--seconds {args.seconds!r} is not allowed: expected at least {cfg['sample_s']} s")
    if args.grid_resolution is not None:
        if args.grid_resolution != 0 and not 3 <= args.grid_resolution <= 500:
            raise BenchError(f"--grid-resolution {args.grid_resolution} is not allowed: expected 0 or an integer in [3, 500]")
        cfg["grid_resolution"] = args.grid_resolution
    if args.max_run_s is not None:
        cfg["max_run_s"] = positive_float("--max-run-s", args.max_run_s, 1e5)
    for sc in cfg["scenes"]:
        try:
            Simulation.from_scene(sc, {"cloth.resolution": 4})
        except SceneError as e:
            raise BenchError(f"--scenes {sc}: {e}") from None
    names = [n for n in integrators(args.integrators) if schema_accepts(n)]
    physics_hash(REFERENCE)  # now, while the sources on disk are the ones imported
    cache = cache_dir(args.cache)
    out = Output("accuracy", args.json, args.out, args.plot)
    times = np.arange(1, int(round(cfg["seconds"] / cfg["sample_s"])) + 1) * cfg["sample_s"]
    h = cfg["ref_dt_s"]
    out.note(f"bench accuracy: scenes {', '.join(cfg['scenes'])}; resolutions {cfg['resolutions']}; {cfg['seconds']} s "
             f"sampled every {cfg['sample_s']} s; reference {REFERENCE} at {h * 1e3:g} ms (check at {2 * h * 1e3:g} ms), "
             f"{', '.join(f'{k} {v:g}' for k, v in REFERENCE_TOLERANCE.items())}")

    def ref_over(n, dt):
        return {"solver.integrator": REFERENCE, "cloth.resolution": n, "solver.dt_s": dt, **REFERENCE_TOLERANCE}

    for name in names:  # compile and load what an integrator needs (numba kernels) before anything is timed
        try:
            Simulation.from_scene(cfg["scenes"][0], {"solver.integrator": name, "cloth.resolution": 6}).step()
        except Exception:
            pass  # its own runs below report the problem
    out.row({"table": "config", **{k: cfg[k] for k in ("seconds", "sample_s", "ref_dt_s", "ref_cg_tolerance")}})
    refs, checks, conv_rows, sweep_rows = {}, {}, [], []
    for sc in cfg["scenes"]:
        for n in cfg["resolutions"]:
            ref = refs[sc, n] = cached_run(cache, sc, ref_over(n, h), times, out)
            chk = checks[sc, n] = cached_run(cache, sc, ref_over(n, 2 * h), times, out)
            if ref["status"] != "ok" or chk["status"] != "ok":
                raise BenchError(f"the reference of {sc} at {n}x{n} did not finish ({ref['status']} {ref['note']})")
            row = {"table": "convergence", "scene": sc, "n": n, "ref_dt_s": h, "check_dt_s": 2 * h,
                   "ref_wall_s": float(ref["wall_s"]), "position_change_pct": position_error_pct(chk, ref),
                   **{f"{k}_change_pct": v for k, v in observable_errors_pct(chk["obs"], ref["obs"]).items()}}
            conv_rows.append(row)
            out.row(row)
            for name in names:
                for setting in settings_for(name, cfg["steps"]):
                    over = {"solver.integrator": name, "cloth.resolution": n, **setting}
                    try:
                        r = sampled_run(sc, over, times, cfg["max_run_s"])
                    except SceneError as e:
                        r = {"status": "skipped", "note": str(e), "dt_s": setting.get("solver.dt_s")}
                    except Exception as e:  # an integrator's bug: reported in its row, and in the exit status
                        r = {"status": "error", "note": f"{type(e).__name__}: {e}", "dt_s": setting.get("solver.dt_s")}
                    eff = {**integrator_knobs(name), **setting}  # the settings this run uses
                    row = {"table": "accuracy", "scene": sc, "n": n, "n_points": n * n, "integrator": name,
                           "is_default": is_default(name), "status": r["status"], "note": r.get("note", ""),
                           "dt_s": r.get("dt_s") or eff.get("solver.dt_s"),
                           **{k: r.get(k, eff.get(f"solver.{k}")) for k in KNOBS if f"solver.{k}" in eff},
                           **{k.split(".")[1]: v for k, v in setting.items() if k != "solver.dt_s" and k.split(".")[1] not in KNOBS},
                           "default_settings": all(eff[k] == v for k, v in integrator_knobs(name).items())
                           and all(setting.get(k, SCHEMA["solver"][k.split(".")[1]].default) ==
                                   SCHEMA["solver"][k.split(".")[1]].default
                                   for k in getattr(SOLVERS[name], "accuracy_knobs", {}))}
                    if r["status"] == "ok":
                        row.update(s_per_sim_s=r["wall_s"] / r["sim_s"], position_error_pct=position_error_pct(r, ref),
                                   **{f"{k}_error_pct": v for k, v in observable_errors_pct(r["obs"], ref["obs"]).items()})
                    row["label"] = label(row) if row.get("dt_s") else "default"
                    sweep_rows.append(row)
                    out.row(row)
                    if not args.json:
                        out.note(f"  {sc} {n}x{n} {name} {row['label']}: {r['status']}"
                                 + (f", {row['position_error_pct']:.3g}% position error, "
                                    f"{row['s_per_sim_s']:.3g} s per sim s" if r["status"] == "ok" else f" ({row['note']})"))
    grid_rows = []
    nf = cfg["grid_resolution"]
    if nf:
        grid_over = lambda n: {"solver.integrator": REFERENCE, "cloth.resolution": n, "solver.dt_s": GRID_DT_S}
        for sc in cfg["scenes"]:
            fine = cached_run(cache, sc, grid_over(nf), times, out)
            if fine["status"] != "ok":
                out.note(f"  the {nf}x{nf} grid run of {sc} did not finish: {fine['status']} {fine['note']}")
                continue
            for n in cfg["resolutions"]:
                coarse = cached_run(cache, sc, grid_over(n), times, out)
                row = {"table": "grid", "scene": sc, "n": n, "fine_n": nf, "dt_s": GRID_DT_S,
                       "height_field_error_pct": height_field_error_pct(coarse, fine),
                       **{f"{k}_error_pct": v for k, v in observable_errors_pct(coarse["obs"], fine["obs"]).items()}}
                d = [r for r in sweep_rows if r["scene"] == sc and r["n"] == n and r["is_default"]
                     and r["default_settings"] and r["status"] == "ok"]
                row["default_integrator_position_error_pct"] = d[0]["position_error_pct"] if d else None
                e = [r for r in sweep_rows if r["scene"] == sc and r["n"] == n and r["integrator"] == REFERENCE
                     and r["status"] == "ok" and abs(r["dt_s"] - GRID_DT_S) < 1e-12]
                row["reference_integrator_position_error_pct"] = e[0]["position_error_pct"] if e else None
                grid_rows.append(row)
                out.row(row)
    _tables(out, cfg, conv_rows, sweep_rows, grid_rows)
    if out.plot_path is not None:
        _plot(sweep_rows, conv_rows, out.plot_path)
        out.note(f"plot: {out.plot_path}")
    out.finish()
    return 1 if any(r["status"] in ("error", "non-finite") for r in sweep_rows) else 0


POSITION_CRITERION_PCT = 1.0  # RMS position error, % of the cloth's size
OBSERVABLE_CRITERION_PCT = 5.0  # gap volume and pull force
FRAME_RATE = 60.0  # the frames a second of the app and of the targets


def within_criteria(row: dict) -> bool:
    """A run accurate enough to stand for the converged answer: within 1% position error and 5% in gap
    volume and pull force of the reference."""
    return (row["position_error_pct"] <= POSITION_CRITERION_PCT
            and all((row.get(k) or 0.0) <= OBSERVABLE_CRITERION_PCT
                    for k in ("gap_volume_cm3_error_pct", "pull_force_n_error_pct")))


def _tables(out, cfg, conv_rows, sweep_rows, grid_rows) -> None:
    ok = [r for r in sweep_rows if r["status"] == "ok"]
    header = ["scene", "points", "reference step", "position change on halving (%)", "gap volume (%)", "suction (%)",
              "pull force (%)", "smallest reported position error (%)", "reference wall (s)"]
    body = []
    for c in conv_rows:
        errs = [r["position_error_pct"] for r in ok if r["scene"] == c["scene"] and r["n"] == c["n"]]
        body.append([c["scene"], c["n"] ** 2, f"{c['ref_dt_s'] * 1e3:g} ms", c["position_change_pct"],
                     c["gap_volume_cm3_change_pct"], c["suction_pa_change_pct"], c["pull_force_n_change_pct"],
                     min(errs) if errs else None, c["ref_wall_s"]])
    out.table(f"Reference convergence ({REFERENCE}, cg tolerance {cfg['ref_cg_tolerance']:g}): the change from "
              f"{2 * cfg['ref_dt_s'] * 1e3:g} ms to {cfg['ref_dt_s'] * 1e3:g} ms, against the errors reported below",
              header, body)
    header = ["scene", "points", "integrator", "settings", "s / sim s", "position error (% of size)", "gap volume (%)",
              "suction (%)", "pull force (%)", "note"]
    body = [[r["scene"], r["n_points"], r["integrator"] + (" (default)" if r["is_default"] else ""),
             r["label"] + (" *" if r["default_settings"] else ""), r.get("s_per_sim_s"), r.get("position_error_pct"),
             r.get("gap_volume_cm3_error_pct"), r.get("suction_pa_error_pct"), r.get("pull_force_n_error_pct"),
             "" if r["status"] == "ok" else f"{r['status']}: {r['note']}"] for r in sweep_rows]
    out.table(f"Error against the reference over {cfg['seconds']} s (sampled every {cfg['sample_s']} s) and cost; "
              "* marks an integrator's default settings", header, body,
              note="Observable errors: RMS over the samples relative to the reference's largest value; "
                   "suction is P_o - P of the lowest sealed pocket.")
    header = ["integrator", "points", f"cheapest settings within the criteria ({len(cfg['scenes'])} scenes)",
              "s / sim s", "frames / s", "worst position error (%)", "worst gap volume error (%)",
              "worst pull force error (%)"]
    body = []
    for name in dict.fromkeys(r["integrator"] for r in sweep_rows):
        for n in cfg["resolutions"]:
            cand = {}
            for r in ok:
                if r["integrator"] == name and r["n"] == n:
                    cand.setdefault(r["label"], []).append(r)
            good = [(sum(x["s_per_sim_s"] for x in rs) / len(rs), lab, rs) for lab, rs in cand.items()
                    if len(rs) == len(cfg["scenes"]) and all(within_criteria(x) for x in rs)]
            best = min(good, key=lambda g: g[0]) if good else None
            if best is None:
                body.append([name, n * n, "none measured", None, None, None, None, None])
                continue
            cost, lab, rs = best
            body.append([name, n * n, lab, cost, FRAME_RATE / cost,
                         *(max(x.get(k) or 0.0 for x in rs) for k in
                           ("position_error_pct", "gap_volume_cm3_error_pct", "pull_force_n_error_pct"))])
    out.page_table("accuracy_choice",
                   f"The cheapest settings of each integrator within {POSITION_CRITERION_PCT:g}% RMS position error "
                   f"(of the cloth's size) and {OBSERVABLE_CRITERION_PCT:g}% in gap volume and pull force, on every "
                   f"scene, against the converged reference; frames / s counts frames of 1/{FRAME_RATE:g} s",
                   header, body)
    if grid_rows:
        header = ["scene", "points", f"vs {grid_rows[0]['fine_n'] ** 2} points: height field (% of size)",
                  "gap volume (%)", "suction (%)", "pull force (%)",
                  f"time-step error of {REFERENCE} at {GRID_DT_S * 1e3:g} ms here (position, %)",
                  "time-step error of the default integrator here (position, %)"]
        body = [[g["scene"], g["n"] ** 2, g["height_field_error_pct"], g.get("gap_volume_cm3_error_pct"),
                 g.get("suction_pa_error_pct"), g.get("pull_force_n_error_pct"),
                 g.get("reference_integrator_position_error_pct"), g.get("default_integrator_position_error_pct")]
                for g in grid_rows]
        out.table(f"The grid's share: each resolution against {grid_rows[0]['fine_n']} x {grid_rows[0]['fine_n']} "
                  f"({REFERENCE} at {grid_rows[0]['dt_s'] * 1e3:g} ms on every grid)", header, body)


def _plot(rows, conv_rows, path) -> None:
    plt = pyplot()
    ok = [r for r in rows if r["status"] == "ok" and r["position_error_pct"] > 0]
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.2 * len(scenes), 4.8), squeeze=False)
    names = list(dict.fromkeys(r["integrator"] for r in rows))
    res = sorted({r["n"] for r in rows})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D"]
    for ax, sc in zip(axes[0], scenes):
        for i, name in enumerate(names):
            for j, n in enumerate(res):
                pts = sorted(((r["s_per_sim_s"], r["position_error_pct"], r["label"], r["default_settings"])
                              for r in ok if r["scene"] == sc and r["integrator"] == name and r["n"] == n))
                if not pts:
                    continue
                # the Pareto front: points no other point beats on both cost and error
                front, best = [], math.inf
                for p in pts:
                    if p[1] < best:
                        front.append(p)
                        best = p[1]
                c = colors[i % len(colors)]
                ax.loglog([p[0] for p in pts], [p[1] for p in pts], markers[j % 4], color=c, ms=4, alpha=0.35)
                ax.loglog([p[0] for p in front], [p[1] for p in front], styles[j % 4], marker=markers[j % 4], color=c,
                          ms=5, label=f"{name}{' (default)' if is_default(name) else ''}, {n * n} points")
                for p in front:
                    ax.annotate(p[2] + (" *" if p[3] else ""), (p[0], p[1]), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
                for p in pts:
                    if p[3]:  # the integrator's defaults, on the front or not
                        ax.loglog([p[0]], [p[1]], "*", color=c, ms=11, mec="k", mew=0.5)
                        if p not in front:
                            ax.annotate(p[2] + " *", (p[0], p[1]), fontsize=6, xytext=(3, 3),
                                        textcoords="offset points")
        ax.axhline(1.0, color="grey", ls=":", lw=0.8)
        ax.axvline(1.0, color="grey", ls=":", lw=0.8)
        floor = [c["position_change_pct"] for c in conv_rows if c["scene"] == sc]
        if floor and max(floor) > 0:
            ax.axhline(max(floor), color="k", ls="--", lw=0.8)
            ax.annotate("reference's own error (change on halving its step)", (ax.get_xlim()[0], max(floor)),
                        fontsize=6, xytext=(2, -8), textcoords="offset points")
        ax.set_title(f"{sc}: error vs cost (Pareto front joined; star: defaults)", fontsize=9)
        ax.set_xlabel("wall s per simulated s (1 = real time)")
        ax.set_ylabel("RMS position error, % of cloth size")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=6)
    save_figure(fig, path)
