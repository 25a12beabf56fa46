"""Convergence of the default scene and the thesis's 400 cm3 case against the grid and the step.

    python benchmarks/convergence.py                      # resolutions 20..50, then steps at 30
    python benchmarks/convergence.py --resolutions 20 30 --steps 1 0.5 --integrators implicit
    python benchmarks/convergence.py --json               # one JSON object per line
    python benchmarks/convergence.py --at 1.0             # also at 1 s, the end of the default scene's pull
    python benchmarks/convergence.py --integrators newton xpbd implicit --coarse-only symplectic --at 1.0 \
        --out docs/bench/convergence.md

Each run is ``wetcloth run SCENE --seconds 1.5`` with one override changed; the table gives the
lifted area, gap volume, pull force, sealed pockets and pocket pressure at 1.5 s, and the change
against the row before. Runs go to worker processes (``--workers``, default the number of cores).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

SCENES = ("one_pinch", "thesis_one_pinch_400cm3")
FIELDS = ("lifted_area_cm2", "gap_volume_cm3", "pull_force_n")


def run(job: tuple[str, dict, tuple[float, ...]]) -> list[dict]:
    """One run, summarised at each instant of ``times`` (seconds, ascending, the last the run's end)."""
    from wetcloth import Simulation

    scene, overrides, times = job
    sim = Simulation.from_scene(scene, overrides)
    t0 = time.perf_counter()
    out = []
    for t in times:
        sim.advance(t - sim.state.t_s, record=False)
        s = sim.summary()
        out.append({"scene": scene, **{k.split(".")[-1]: v for k, v in overrides.items()},
                    "integrator": sim.model.integrator, "dt_s": sim.model.dt_s, "t_s": t, **{k: s[k] for k in FIELDS},
                    "sealed_pockets": s["sealed_pockets"], "pocket_pressure_pa": s["pocket_pressure_pa"],
                    "max_stretch_pct": s["max_stretch_pct"], "finite": s["finite"],
                    "wall_s": time.perf_counter() - t0})
    return out


def change_pct(a: dict, b: dict) -> str:
    out = []
    for k in FIELDS:
        x, y = a[k], b[k]
        out.append(f"{100 * (y - x) / max(abs(x), 1e-12):+.1f}%" if x is not None and y is not None else "-")
    return " / ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolutions", type=int, nargs="*", default=[20, 30, 40, 50])
    ap.add_argument("--steps", type=float, nargs="*", default=[1.0, 0.5, 0.25],
                    help="step sizes as fractions of each integrator's default, at --step-resolution "
                         "(none: no step runs)")
    ap.add_argument("--step-resolution", type=int, default=30)
    ap.add_argument("--integrators", nargs="*", default=None, help="default: the scene's default integrator")
    ap.add_argument("--coarse-only", nargs="*", default=[], metavar="NAME",
                    help="integrators run on the grids up to --step-resolution only, and not against the step "
                         "(symplectic: its step is its stable substep, and a fine grid takes hours)")
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--at", type=float, nargs="*", default=[],
                    help="earlier instants (s) to report too, e.g. 1.0: the end of the default scene's pull")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out", metavar="FILE", help="also write the tables (Markdown) to FILE, whole or not at all")
    a = ap.parse_args(argv)

    from wetcloth.model import DEFAULT_DT_S
    from wetcloth.scene import SCHEMA

    integrators = list(dict.fromkeys((a.integrators or [SCHEMA["solver"]["integrator"].default]) + a.coarse_only))
    bad = [t for t in a.at if not 0.0 < t < a.seconds]
    if bad:
        ap.error(f"--at {bad[0]!r}: every instant must lie between 0 and --seconds = {a.seconds!r}")
    times = tuple(sorted(set(a.at))) + (a.seconds,)
    jobs, groups = [], []
    for scene in a.scenes:
        for integ in integrators:
            res = [n for n in a.resolutions if integ not in a.coarse_only or n <= a.step_resolution]
            g = [(scene, {"solver.integrator": integ, "cloth.resolution": n}, times) for n in res]
            groups.append(("resolution", scene, integ, len(jobs), len(g)))
            jobs += g
    for integ in [i for i in integrators if i not in a.coarse_only] if a.steps else ():
        g = [("one_pinch", {"solver.integrator": integ, "cloth.resolution": a.step_resolution,
                            "solver.dt_s": DEFAULT_DT_S[integ] * f}, times) for f in a.steps]
        groups.append(("step", "one_pinch", integ, len(jobs), len(g)))
        jobs += g
    results = [None] * len(jobs)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, a.workers)) as ex:
        futures = {ex.submit(run, job): k for k, job in enumerate(jobs)}
        for done, fut in enumerate(as_completed(futures), 1):  # progress on stderr, the table on stdout
            k = futures[fut]
            results[k] = fut.result()
            scene, overrides, _ = jobs[k]
            print(f"[{done}/{len(jobs)}] {scene} {' '.join(f'{o}={v}' for o, v in overrides.items())}: "
                  f"{results[k][-1]['wall_s']:.0f} s (elapsed {time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    if a.json:
        for run_rows in results:
            for r in run_rows:
                print(json.dumps(r))
        return 0
    text = []
    # One table per scene, kind (grid or step) and instant, a block of rows per integrator.
    for kind, scene in dict.fromkeys((g[0], g[1]) for g in groups):
        for k, t in enumerate(times):
            blocks = [(integ, [run_rows[k] for run_rows in results[start:start + count]])
                      for kd, sc, integ, start, count in groups if (kd, sc) == (kind, scene)]
            what = "the grid, each integrator at its default step" if kind == "resolution" else (
                f"the step at resolution {a.step_resolution}: the default, then fractions of it")
            text.append(table(blocks, f"{scene} at {t:g} s, against {what}"))
    command = "python benchmarks/convergence.py " + " ".join(sys.argv[1:] if argv is None else argv)
    from wetcloth.bench.common import made_by_text

    text.append(made_by_text([(command.strip(), os.cpu_count())]) + "\n")
    print("\n".join(text))
    if a.out:
        from wetcloth.files import atomic_write

        atomic_write(Path(a.out), "\n".join(text))
    return 0


def table(blocks: list[tuple[str, list[dict]]], title: str) -> str:
    from wetcloth.bench.common import markdown_table

    header = ["integrator", "resolution", "step (ms)", "lifted area (cm²)", "gap volume (cm³)", "pull force (N)",
              "sealed pockets", "pocket pressure (kPa)", "change (area / volume / force)"]
    rows = []
    for integ, runs in blocks:
        for i, r in enumerate(runs):
            rows.append([integ, str(r["resolution"]), f"{1e3 * r['dt_s']:.3g}", f"{r['lifted_area_cm2']:.1f}",
                         f"{r['gap_volume_cm3']:.1f}", f"{r['pull_force_n']:.2f}", str(r["sealed_pockets"]),
                         f"{r['pocket_pressure_pa'] / 1e3:.2f}", change_pct(runs[i - 1], r) if i else ""])
    return f"**{title}**\n\n" + markdown_table(header, rows) + "\n"


if __name__ == "__main__":
    sys.exit(main())
