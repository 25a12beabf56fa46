"""Step cost per integrator and resolution: now part of ``wetcloth bench speed`` (kept as a shortcut).

    python benchmarks/step_cost.py [--resolutions 10 20 30 40 50] [--integrators implicit] [--set KEY=VALUE] ...

takes the same flags as ``wetcloth bench speed`` (see ``wetcloth bench speed --help``)
and defaults to the thesis's sizes 10 to 50 points per side.
"""

from __future__ import annotations

import sys

from wetcloth.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--resolutions" not in argv and "--quick" not in argv:
        argv = ["--resolutions", "10", "20", "30", "40", "50", *argv]
    sys.exit(main(["bench", "speed", *argv]))
