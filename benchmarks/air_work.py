"""The energy ledger interval by interval: the pressure force's work on the cloth against the air's.

    python benchmarks/air_work.py                              # one_pinch, resolution 12, symplectic, 0.5 to 1.5 s
    python benchmarks/air_work.py --integrator newton --from 1.0 --to 1.2 --every 0.05
    python benchmarks/air_work.py --set air.pressure_force=object_normal --integrator implicit

An isothermal ideal gas does the work (P - P_o) dV on what encloses it; a pressure force that is the
gradient of the air's energy does the same work over any motion of the cloth. Every integrator's run
keeps that ledger (``pressure_force_work_j`` and ``air_work_j`` in its summary: each step's work
along the straight path from its start to its end, against the fall of the air's energy at fixed
air). This prints both per interval, with the fastest point and the kinetic energy. Where the force's
work exceeds the air's, the force field has a curl and feeds the cloth's motion (the object-normal
reading of eq. 3.7, ``air.pressure_force = "object_normal"``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    from wetcloth import Simulation, observables
    from wetcloth.scene import SceneError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="one_pinch")
    ap.add_argument("--integrator", default="symplectic", help="any of wetcloth's integrators")
    ap.add_argument("--resolution", type=int, default=12)
    ap.add_argument("--from", dest="t0", type=float, default=0.5, help="start of the audit (s)")
    ap.add_argument("--to", dest="t1", type=float, default=1.5, help="end of the audit (s)")
    ap.add_argument("--every", type=float, default=0.1, help="interval per row (s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override (TOML value)")
    args = ap.parse_args(argv)
    if not 0.0 <= args.t0 < args.t1 or args.every <= 0.0:
        ap.error(f"need 0 <= --from < --to and --every > 0 (got --from {args.t0}, --to {args.t1}, --every {args.every})")
    try:
        overrides = [*args.set, f"cloth.resolution={args.resolution}", f"solver.integrator='{args.integrator}'"]
        sim = Simulation.from_scene(args.scene, overrides)
    except SceneError as e:
        print(f"air_work: {e}", file=sys.stderr)
        return 2
    if sim.solver.forces.air is None:
        print(f"air_work: scene {args.scene!r} has no air pockets (wetness below wet.sealing_threshold)", file=sys.stderr)
        return 2
    sim.advance(args.t0, record=False)
    print(f"Work on the cloth, {args.scene} at {args.resolution} x {args.resolution}, {args.integrator} "
          f"(dt {sim.model.dt_s:g} s)\n")
    print("| from (s) | to (s) | pressure force's work (mJ) | air's work, -dE_air (mJ) | fastest point (m/s) "
          "| kinetic energy (mJ) | sealed pockets |")
    print("|---|---|---|---|---|---|---|")
    edges = np.append(np.arange(args.t0, args.t1 - 1e-9, args.every), args.t1)
    for a, b in zip(edges[:-1], edges[1:]):
        force0, air0 = sim.state.pressure_force_work_j, sim.state.air_work_j
        sim.advance(b - sim.state.t_s, record=False)
        st = sim.state
        force_j, air_j = st.pressure_force_work_j - force0, st.air_work_j - air0
        speed = float(np.sqrt((st.v ** 2).sum(axis=1)).max())
        ke = observables.kinetic_energy_j(sim.model, st)
        print(f"| {a:.3f} | {b:.3f} | {1e3 * force_j:+.3f} | {1e3 * air_j:+.3f} | {speed:.3f} | "
              f"{1e3 * ke:.3f} | {int(np.sum(st.pocket_sealed))} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
