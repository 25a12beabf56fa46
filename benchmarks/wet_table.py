"""The thesis's one-pinch cases side by side: prints a markdown table.

    python benchmarks/wet_table.py [--resolution 30] [--heights 0.05 0.10] [--integrator implicit]

For each lift height: dry, wet with 0 cm^3 and 400 cm^3 of trapped air, each
sealed (the thesis's model) and with a 5 kPa entry pressure. The pull rises at
5 cm/s and the row is read 0.5 s after it reaches its height.
"""

from __future__ import annotations

import argparse
import time

from wetcloth import Simulation

CASES = [
    ("dry", {"cloth.wetness": 0.0}),
    ("wet 0 cm3 sealed", {}),
    ("wet 400 cm3 sealed", {"air.initial_volume_cm3": 400.0}),
    ("wet 0 cm3, 5 kPa entry", {"air.entry_pressure_pa": 5000.0}),
    ("wet 400 cm3, 5 kPa entry", {"air.initial_volume_cm3": 400.0, "air.entry_pressure_pa": 5000.0}),
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--resolution", type=int, default=30)
    p.add_argument("--heights", nargs="+", type=float, default=[0.05, 0.10])
    p.add_argument("--integrator", default="implicit")
    args = p.parse_args()
    print(f"thesis_one_pinch_0cm3 variants, {args.resolution} x {args.resolution}, {args.integrator}")
    print("| lift (cm) | case | lifted area (cm2) | pocket pressure (Pa) | gap volume (cm3) | sealed pockets "
          "| pull force (N) | largest stretch (%) | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for h in args.heights:
        for name, over in CASES:
            sim = Simulation.from_scene("thesis_one_pinch_0cm3", {"cloth.resolution": args.resolution,
                                                                  "pull.height_m": h, "pull.speed_m_s": 0.05,
                                                                  "solver.integrator": args.integrator, **over})
            t0 = time.perf_counter()
            sim.advance(sim.default_duration_s(), record=False)
            s = sim.summary()
            print(f"| {h * 100:.0f} | {name} | {s['lifted_area_cm2']:.0f} | {s['pocket_pressure_pa']:.0f} | "
                  f"{s['gap_volume_cm3']:.1f} | {s['sealed_pockets']} | {s['pull_force_n']:.2f} | "
                  f"{s['max_stretch_pct']:.0f} | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
