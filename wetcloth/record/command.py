"""``wetcloth record``: its flags, the checks before the first simulation, the progress bar."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .jobs import Job, RecordError, check_duration, make_jobs, parse_times, plan_variants
from .output import prepare_out_dir, write_figures, write_variant
from .schedule import WorkerFailed, connect, run_jobs
from .variant import Result


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that the same cleanup runs."""


def cmd_record(args) -> int:
    """``wetcloth record``: everything is checked before the first simulation starts."""
    from ..render import Camera

    try:
        camera = Camera.parse(args.camera) if args.camera else Camera()
    except ValueError as e:
        raise RecordError(str(e)) from None
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise RecordError(f"--workers {args.workers} is not allowed: expected an integer in [1, 1024]")
    if args.seconds is not None:
        check_duration(args.seconds, "--seconds")
    at = parse_times(args.at)
    planned = plan_variants(args.scene, args.set, args.vary)
    jobs = make_jobs(planned, args.seconds, at, camera)
    client = connect(args.scheduler) if args.scheduler else None
    try:
        out = prepare_out_dir(args.out, args.force)
    except RecordError:
        if client is not None:
            client.close()
        raise
    workers = args.workers or os.cpu_count() or 1

    old_term = signal.signal(signal.SIGTERM, _raise_terminated) if _main_thread() else None
    t0 = time.perf_counter()
    try:
        results = _run_with_bar(jobs, out, workers, client)
    except WorkerFailed as e:
        print(f"wetcloth: {e}", file=sys.stderr)
        return 1
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if client is not None:
            client.close()
    wall_s = time.perf_counter() - t0
    finite = all(r.finite for r in results)
    for r in results:
        if not r.finite:
            print(f"wetcloth: variant {r.name} became non-finite at t = {r.summary['t_s']:.4f} s; stopped there",
                  file=sys.stderr)
    print(json.dumps({"out": str(out), "variants": len(results), "finite": finite, "wall_s": round(wall_s, 3),
                      "sim_wall_s": round(sum(r.wall_s for r in results), 3),
                      "render_s_per_frame": round(float(np.mean([s for r in results for s in r.render_s])), 4)}))
    return 0 if finite else 1


def _run_with_bar(jobs: list[Job], out: Path, workers: int, client) -> list[Result]:
    from tqdm import tqdm

    duration = jobs[0].duration_s
    fractions = [0.0] * len(jobs)
    done = [0]
    with tqdm(total=round(len(jobs) * duration, 3), unit="sim s", desc="record", file=sys.stderr,
              disable=None, bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}]{postfix}") as bar:
        bar.set_postfix_str(f"0/{len(jobs)} variants")

        def on_progress(i: int, f: float) -> None:
            fractions[i] = max(fractions[i], f)
            bar.n = round(sum(fractions) * duration, 3)
            bar.refresh()

        def on_result(r: Result) -> None:
            write_variant(out, r)
            r.usd, r.frames = b"", {}  # written: a long sweep need not hold every variant's files
            done[0] += 1
            bar.set_postfix_str(f"{done[0]}/{len(jobs)} variants")

        results = run_jobs(jobs, workers=workers, client=client, on_progress=on_progress, on_result=on_result)
        bar.set_postfix_str(f"{len(jobs)}/{len(jobs)} variants, drawing figures")
        write_figures(out, results, jobs[0].camera)
    return results


def _raise_terminated(signum, frame):
    raise _Terminated()


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def add_parser(sub) -> None:
    """The ``record`` subcommand for wetcloth/cli.py."""
    r = sub.add_parser("record", help="run variants of a scene headless: frames, comparison figure, curves, USD")
    r.add_argument("scene", help="a scene name (see `wetcloth scenes`) or a path to a .toml file")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key for every variant (TOML value); repeatable")
    r.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="values of one key; repeatable, the variants are the product of the lists")
    r.add_argument("--at", metavar="T1,T2,...",
                   help="snapshot times in s: the comparison's columns and the PNG frames (default: 1/3, 2/3, end)")
    r.add_argument("--seconds", type=float, default=None,
                   help="simulated seconds per variant (default: the last --at time, else until the pull reaches "
                        "its height plus 0.5 s, for the slowest variant)")
    r.add_argument("--out", default="record", help="output folder (default: ./record)")
    r.add_argument("--force", action="store_true", help="write into a folder that is not empty")
    r.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of cores; 1 runs in this process)")
    r.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the variants on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (needs .[cluster]; "
                        "--workers is then ignored)")
    r.add_argument("--camera", metavar="ELEV,AZIM[,DIST]",
                   help="fixed camera: elevation and azimuth in degrees, distance relative to the default 1 "
                        "(default 28,-60,1)")
    r.set_defaults(func=cmd_record)
