"""How much wall time one simulated second costs per resolution: where the app can run in real time.

``python -m wetcloth_app.measure_cost [--integrator NAME ...] [--resolutions 12,16,20] [--seconds 0.3]``
prints a table (default scene one_pinch, pulled as in the app) and, per integrator,
the finest resolution within REALTIME_BUDGET (the share of real time the
simulation may take with a browser on the same two cores). Copy the table into
runner.MEASURED_COST_S_PER_S: the app's default resolution is chosen from it
(runner.realtime_resolution), so a faster integrator's table moves the default.
"""

from __future__ import annotations

import argparse
import time

from wetcloth import Simulation
from wetcloth.cli import one_blas_thread
from wetcloth.solvers import SOLVERS

from .runner import REALTIME_BUDGET, RESOLUTIONS, realtime_resolution


def cost_s_per_s(scene: str, resolution: int, integrator: str | None, seconds: float) -> float:
    overrides = {"cloth.resolution": resolution}
    if integrator:
        overrides["solver.integrator"] = integrator
    sim = Simulation.from_scene(scene, overrides)
    sim.advance(0.02, record=False)  # first steps: caches, factorisations
    t0, w0 = sim.state.t_s, time.perf_counter()
    sim.advance(seconds, record=False)
    return (time.perf_counter() - w0) / max(sim.state.t_s - t0, 1e-12)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m wetcloth_app.measure_cost", description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="one_pinch")
    p.add_argument("--integrator", action="append", choices=list(SOLVERS),
                   help="repeatable; default: the scene's own integrator")
    p.add_argument("--resolutions", default=",".join(str(r) for r in RESOLUTIONS))
    p.add_argument("--seconds", type=float, default=0.3, help="simulated seconds timed per cell")
    args = p.parse_args(argv)
    one_blas_thread()  # as the app runs (wetcloth app)
    names = args.integrator or [None]
    res = [int(r) for r in args.resolutions.split(",")]
    print(f"wall s per simulated s, scene {args.scene}, {args.seconds:g} s simulated after 0.02 s warm-up")
    print("| resolution | " + " | ".join(n or "scene default" for n in names) + " |")
    print("|---" * (len(names) + 1) + "|")
    costs = {n: {} for n in names}
    for r in res:
        for n in names:
            costs[n][r] = cost_s_per_s(args.scene, r, n, args.seconds)
        print(f"| {r} | " + " | ".join(f"{costs[n][r]:.2f}" for n in names) + " |", flush=True)
    for n in names:
        print(f"{n or 'scene default'}: real time (cost <= {REALTIME_BUDGET:g}) up to resolution "
              f"{realtime_resolution(costs[n])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
