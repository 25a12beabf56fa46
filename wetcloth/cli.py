"""The command line: ``wetcloth run``, ``scenes`` and ``app`` here; ``record`` and ``bench`` from their packages.

A user's mistake (an unknown scene, a bad key or value, an unwritable output
folder) exits with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
import time

import numpy as np

from .bench import add_parser as add_bench_parser
from .files import atomic_write, csv_text, writable_folder
from .model import build_model
from .record import add_parser as add_record_parser
from .scene import SceneError, describe_keys, list_scenes, load_scene, print_scene_warnings_as_lines
from .simulation import Simulation


class UserError(Exception):
    pass


def obj_text(vertices, faces) -> str:
    out = io.StringIO()
    out.write("# wetcloth final mesh (metres)\n")
    for v in vertices:
        out.write(f"v {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}\n")
    for f in faces:
        out.write(f"f {f[0] + 1} {f[1] + 1} {f[2] + 1}\n")
    return out.getvalue()


def _json_safe(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def cmd_run(args) -> int:
    scene = load_scene(args.scene, args.set)
    if args.seconds is not None and not (math.isfinite(args.seconds) and 0 <= args.seconds <= 1e5):
        raise UserError(f"--seconds {args.seconds!r} is not allowed: expected a number of seconds in [0, 100000]")
    out_dir = None
    if args.out:
        out_dir = writable_folder(args.out, "--out", UserError)
    sim = Simulation(build_model(scene))
    seconds = args.seconds if args.seconds is not None else sim.default_duration_s()
    last = [time.perf_counter()]

    def progress(t_s):
        now = time.perf_counter()
        if (args.progress or sys.stderr.isatty()) and now - last[0] > 2.0:
            print(f"t = {t_s:.3f} / {seconds:.3f} s", file=sys.stderr, flush=True)
            last[0] = now

    # A run shorter than one frame still gets a row: the state it ends in.
    with np.errstate(all="ignore"):  # a blow-up is reported once below, not as numpy warnings
        rows = sim.advance(seconds, record=out_dir is not None, progress=progress) or [sim.summary()]
    summary = sim.summary()
    if out_dir is not None:
        atomic_write(out_dir / "timeseries.csv", csv_text(rows))
        if sim.finite:
            atomic_write(out_dir / "final.obj", obj_text(*sim.mesh()))
        elif (out_dir / "final.obj").exists():
            (out_dir / "final.obj").unlink()  # not a previous run's mesh beside this run's summary
        atomic_write(out_dir / "summary.json", json.dumps(_json_safe(summary), indent=2) + "\n")
    if not summary["finite"]:
        print(f"wetcloth: the state became non-finite at t = {summary['t_s']:.4f} s; stopped there", file=sys.stderr)
    print(json.dumps(_json_safe(summary)))
    return 0 if summary["finite"] else 1


def cmd_scenes(args) -> int:
    if args.keys:
        print(describe_keys())
        return 0
    scenes = list_scenes()
    width = max((len(k) for k in scenes), default=0)
    for name, desc in scenes.items():
        print(f"{name:{width}s}  {desc}")
    return 0


def cmd_app(args) -> int:
    from wetcloth_app.server import serve  # imported here: the library never imports viser

    return serve(args.scene, args.set, host=args.host, port=args.port)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UserError(message)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="wetcloth", description="Wet cloth simulation: sealed air pockets under Boyle's law.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene headless and print a JSON summary")
    r.add_argument("scene", help="a scene name (see `wetcloth scenes`) or a path to a .toml file")
    r.add_argument("--seconds", type=float, default=None,
                   help="simulated seconds (default: until the pull reaches its height, plus 0.5 s)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, value in TOML syntax (e.g. pull.points=[[0.5,0.5]]); repeatable")
    r.add_argument("--out", help="folder for timeseries.csv, final.obj and summary.json")
    r.add_argument("--progress", action="store_true", help="print progress to stderr every 2 s (always on in a terminal)")
    r.set_defaults(func=cmd_run)
    a = sub.add_parser("app", help="start the web app (a viser server on 127.0.0.1) around a running simulation")
    a.add_argument("scene", nargs="?", default="one_pinch", help="a scene name or a .toml path (default: one_pinch)")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, value in TOML syntax; repeatable")
    a.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; 0.0.0.0 shares it)")
    a.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if busy)")
    a.set_defaults(func=cmd_app)
    s = sub.add_parser("scenes", help="list the built-in scenes")
    s.add_argument("--keys", action="store_true", help="list every scene key with its default and range")
    s.set_defaults(func=cmd_scenes)
    add_record_parser(sub)
    add_bench_parser(sub)
    return p


def one_blas_thread() -> None:
    """Let BLAS and LAPACK (OpenBLAS, numpy's and scipy's) run on one thread, unless the environment says
    how many (OPENBLAS_NUM_THREADS, MKL_NUM_THREADS, OMP_NUM_THREADS). The newton integrator's band
    factorisations are too small to share: a second OpenBLAS thread spins beside them, and the app's cost
    per simulated second at resolution 30 was 1.67 wall s with OpenBLAS's two threads on two cores, 1.36
    with one (8.35 against 6.36 at 50; wetcloth_app.measure_cost). The app's browser and streamer need the
    other core anyway. (A dask worker of ``record --scheduler`` keeps its own setting.)"""
    if any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")):
        return
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, so that the limit reaches it)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


def main(argv: list[str] | None = None) -> int:
    print_scene_warnings_as_lines()
    one_blas_thread()
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        args = parser().parse_args(argv)
        args.argv = argv  # what the user typed: a benchmark's tables say the command that made them
        return args.func(args)
    except (SceneError, UserError) as e:
        print(f"wetcloth: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wetcloth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
