"""Step cost per integrator and resolution: prints a markdown table.

    python benchmarks/step_cost.py [--scene one_pinch] [--resolutions 10 20 30 40 50] [--seconds 0.1]

Each run first simulates ``--warmup`` seconds (the pinch starts to lift), then
times ``--seconds`` of simulated time. "s / step" is wall time per solver step
(the symplectic step includes its substeps); "s / sim s" is wall time per
simulated second; "x real time" is the inverse.
"""

from __future__ import annotations

import argparse
import time

from wetcloth import Simulation


def measure(scene: str, integrator: str, resolution: int, seconds: float, warmup: float, extra: dict) -> dict:
    over = {"solver.integrator": integrator, "cloth.resolution": resolution, "pull.speed_m_s": 0.1, **extra}
    sim = Simulation.from_scene(scene, over)
    sim.advance(warmup, record=False)
    steps0, substeps = sim.state.steps, 0
    t0 = time.perf_counter()
    target = sim.state.t_s + seconds
    while sim.state.t_s < target - 1e-12:
        sim.step()
        substeps += getattr(sim.solver, "last_substeps", 1)
    wall = time.perf_counter() - t0
    steps = sim.state.steps - steps0
    return {"integrator": integrator, "n": resolution, "points": resolution**2, "dt_s": sim.model.dt_s,
            "steps": steps, "substeps_per_step": substeps / steps, "s_per_step": wall / steps,
            "s_per_sim_s": wall / seconds, "finite": sim.finite}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="one_pinch")
    p.add_argument("--integrators", nargs="+", default=["symplectic", "implicit"])
    p.add_argument("--resolutions", nargs="+", type=int, default=[10, 20, 30, 40, 50])
    p.add_argument("--seconds", type=float, default=0.1)
    p.add_argument("--warmup", type=float, default=0.2)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="extra scene overrides")
    args = p.parse_args()
    from wetcloth.scene import parse_override

    extra = {f"{s}.{k}": v for s, k, v in map(parse_override, args.set)}
    print(f"scene {args.scene} {extra or ''}; {args.seconds} s timed after {args.warmup} s")
    print("| integrator | n | points | dt (s) | substeps/step | s / step | s / sim s | x real time |")
    print("|---|---|---|---|---|---|---|---|")
    for integ in args.integrators:
        for n in args.resolutions:
            r = measure(args.scene, integ, n, args.seconds, args.warmup, extra)
            flag = "" if r["finite"] else " (NON-FINITE)"
            print(f"| {integ} | {n} | {r['points']} | {r['dt_s']:.2e} | {r['substeps_per_step']:.0f} | "
                  f"{r['s_per_step']:.2e} | {r['s_per_sim_s']:.2f} | {1 / r['s_per_sim_s']:.3f}{flag} |", flush=True)


if __name__ == "__main__":
    main()
