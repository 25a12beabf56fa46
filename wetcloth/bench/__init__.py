"""``wetcloth bench``: benchmarks that print tables (or JSON lines) and draw plots; not timed tests.

    wetcloth bench speed [--quick]     thesis table 4.2 here: s per step, frames/s, x real time; effect costs
    wetcloth bench peer                the same cloth in Bullet (pybullet), A/B interleaved, 1/60 and 1/240 s
    wetcloth bench accuracy [--quick]  error against a converged reference vs cost; Pareto plot; grid's share
    wetcloth bench extremes [--quick]  every corner of the parameter box, each integrator, its largest step
    wetcloth bench docs [--docs DIR]   copy the tables written with --out into the docs pages that include them

Every integrator registered in :data:`wetcloth.solvers.SOLVERS` is measured;
the default is the scene schema's ``solver.integrator`` default. A table
written with ``--out`` says the command line that made it and the machine's
core count.
"""

from __future__ import annotations


def add_parser(sub) -> None:
    """Add the ``bench`` subcommand to the ``wetcloth`` command line's subparsers."""
    b = sub.add_parser("bench", help="benchmarks: speed, peer (Bullet), accuracy, extremes")
    bs = b.add_subparsers(dest="bench_command", required=True, parser_class=type(b))

    def common(p, plot=True):
        p.add_argument("--json", action="store_true", help="one JSON object per line on stdout instead of tables")
        p.add_argument("--out", metavar="DIR", help="also write the tables (.md), JSON lines (.jsonl) and plot here")
        if plot:
            p.add_argument("--plot", metavar="PATH", help="write the plot to this file (.png, .svg, .pdf)")
        p.add_argument("--integrators", nargs="+", metavar="NAME",
                       help="integrators to measure (default: every registered one)")

    s = bs.add_parser("speed", help="seconds per step, frames per second, real-time factor; cost of each effect")
    common(s)
    s.add_argument("--quick", action="store_true", help="resolutions 10 and 20, short windows: runs in seconds")
    s.add_argument("--resolutions", nargs="+", type=int, metavar="N", help="points per side (default 10 20 30 40 50 100 200)")
    s.add_argument("--scene", default="one_pinch", help="scene (default one_pinch)")
    s.add_argument("--max-wall-s", type=float, default=None,
                   help="wall-time cap per measurement (default 30 s, --quick 1.5 s)")
    s.add_argument("--repeats", type=int, default=None, help="timed windows per measurement (median; default 3)")
    s.add_argument("--no-effects", action="store_true", help="skip the per-effect cost table")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="extra scene override for every run (TOML value), e.g. cloth.wetness=0; repeatable")
    s.set_defaults(func=_lazy("speed"))

    p = bs.add_parser("peer", help="the same cloth in Bullet through pybullet (optional extra 'peers')")
    common(p)
    p.add_argument("--resolution", type=int, default=50, help="points per side (default 50: the thesis's 2500)")
    p.add_argument("--scene", default="one_pinch", help="the wetcloth scene (default one_pinch; dry_one_pinch: no wet physics)")
    p.add_argument("--seconds", type=float, default=1.5, help="simulated seconds per engine and step (default 1.5)")
    p.add_argument("--steps", nargs="+", type=float, metavar="DT", default=None,
                   help="time steps in seconds (default 1/60 and 1/240)")
    p.add_argument("--rounds", type=int, default=6, help="A/B interleaved chunks the run is split into (default 6)")
    p.set_defaults(func=_lazy("peer"))

    a = bs.add_parser("accuracy", help="error against a converged reference vs cost; Pareto plot; grid's share")
    common(a)
    a.add_argument("--quick", action="store_true", help="a tiny configuration (10 x 10, 0.1 s) that runs in seconds")
    a.add_argument("--scenes", nargs="+", metavar="SCENE", help="scenes (default one_pinch thesis_one_pinch_400cm3)")
    a.add_argument("--resolutions", nargs="+", type=int, metavar="N", help="points per side (default 20 30 50)")
    a.add_argument("--seconds", type=float, default=None, help="simulated seconds compared (default 0.5)")
    a.add_argument("--grid-resolution", type=int, default=None,
                   help="the fine grid the resolutions are compared with (default 100; 0: no grid comparison)")
    a.add_argument("--cache", metavar="DIR", help="cache for the references (default ~/.cache/wetcloth)")
    a.add_argument("--max-run-s", type=float, default=None,
                   help="skip a run whose estimated wall time passes this (default 120 s)")
    a.add_argument("--from", dest="from_jsonl", nargs="+", metavar="JSONL",
                   help="run nothing: draw the tables and plot again from saved --json/--out lines (several merge)")
    a.set_defaults(func=_lazy("accuracy"))

    e = bs.add_parser("extremes", help="every corner of the parameter box: finite, stretch, penetration, Boyle")
    common(e, plot=False)
    e.add_argument("--quick", action="store_true", help="resolution 10 only, short runs (what CI runs)")
    e.add_argument("--resolutions", nargs="+", type=int, metavar="N", help="points per side (default 10 50)")
    e.add_argument("--seconds", type=float, default=None, help="simulated seconds per corner (default 0.5, --quick 0.1)")
    e.set_defaults(func=_lazy("extremes"))

    d = bs.add_parser("docs", help="copy the tables written with --out into the docs pages that include them")
    d.add_argument("--docs", default="docs", metavar="DIR",
                   help="the folder of Markdown pages whose <!-- bench: FILE --> blocks are filled (default docs)")
    d.set_defaults(func=_lazy("docs"))


def _lazy(module: str):
    def run(args) -> int:
        import importlib
        import shlex

        from .common import COMMAND

        token = COMMAND.set("wetcloth " + shlex.join(getattr(args, "argv", None) or ["bench", module]))
        try:
            return importlib.import_module(f"{__name__}.{module}").run(args)
        finally:
            COMMAND.reset(token)

    return run


__all__ = ["add_parser"]
