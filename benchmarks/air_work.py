"""The work the pressure force does on the cloth against the work the pockets' air does, interval by interval.

    python benchmarks/air_work.py                              # one_pinch, resolution 12, symplectic, 0.5 to 1.5 s
    python benchmarks/air_work.py --integrator implicit --from 1.0 --to 1.2 --every 0.05
    python benchmarks/air_work.py --set cloth.resolution=20 --set air.entry_pressure_pa=inf

An isothermal ideal gas does the work (P - P_o) dV on what encloses it, so a pressure force that is
the gradient of the gap volume does the same work over any motion of the cloth. This prints, for each
interval, the force's work (trapezoid over every force evaluation: 1/2 (F_k + F_k+1) . (x_k+1 - x_k)),
the sum of (P - P_o) dV over the sealed pockets (an evaluation at which their number changes, as a
pocket merges, splits or vents, adds none), the fastest point and the kinetic energy. Where the
force's work exceeds the air's, the force field has a curl and feeds the cloth's motion (issue 6:
the pressure force acts along the object's normal only; see the README's convergence section).

Symplectic and implicit Euler only: xpbd and projective dynamics apply the air inside their own
kernels, not through ``Forces.evaluate``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

AUDITED = ("symplectic", "implicit")


class AirWork:
    """Wraps one simulation's ``Forces.evaluate`` and accumulates the two works while ``on``."""

    def __init__(self, sim):
        self.forces = sim.solver.forces
        self.on = False
        self.force_j = 0.0
        self.air_j = 0.0
        self._last = None  # (x, pressure force, V and P - P_o of each sealed pocket)
        evaluate = self.forces.evaluate

        def audited(state, x, v, d, n, dt_s):
            f = evaluate(state, x, v, d, n, dt_s)
            self._account(state, x, n)
            return f

        self.forces.evaluate = audited

    def _account(self, state, x, n) -> None:
        air = self.forces.air
        f_air = air.point_scale[:, None] * n
        sealed = np.asarray(state.pocket_sealed, bool)
        volume = np.asarray(state.pocket_volume_m3, float)[sealed]
        dp = np.asarray(state.pocket_pressure_pa, float)[sealed] - air.P_o
        if self.on and self._last is not None:
            x0, f0, v0, dp0 = self._last
            self.force_j += 0.5 * float(((f0 + f_air) * (x - x0)).sum())
            if len(v0) == len(volume):  # the same sealed pockets: each one's (P - P_o) dV
                self.air_j += 0.5 * float(((dp0 + dp) * (volume - v0)).sum())
        self._last = (x.copy(), f_air, volume, dp)


def main(argv=None) -> int:
    from wetcloth import Simulation, observables
    from wetcloth.scene import SceneError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="one_pinch")
    ap.add_argument("--integrator", default="symplectic", choices=AUDITED)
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
    audit = AirWork(sim)
    sim.advance(args.t0, record=False)
    audit.on = True
    print(f"Work on the cloth, {args.scene} at {args.resolution} x {args.resolution}, {args.integrator} "
          f"(dt {sim.model.dt_s:g} s)\n")
    print("| from (s) | to (s) | pressure force's work (mJ) | air's work, sum (P - P_o) dV (mJ) | fastest point (m/s) "
          "| kinetic energy (mJ) | sealed pockets |")
    print("|---|---|---|---|---|---|---|")
    edges = np.append(np.arange(args.t0, args.t1 - 1e-9, args.every), args.t1)
    for a, b in zip(edges[:-1], edges[1:]):
        audit.force_j = audit.air_j = 0.0
        sim.advance(b - sim.state.t_s, record=False)
        st = sim.state
        speed = float(np.sqrt((st.v ** 2).sum(axis=1)).max())
        ke = observables.kinetic_energy_j(sim.model, st)
        print(f"| {a:.3f} | {b:.3f} | {1e3 * audit.force_j:+.3f} | {1e3 * audit.air_j:+.3f} | {speed:.3f} | "
              f"{1e3 * ke:.3f} | {int(np.sum(st.pocket_sealed))} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
