"""Recording and sweeps: ``wetcloth record`` and the app's Record button.

A *variant* is one point of the product of the ``--vary`` lists. Each variant
is one job: a plain, picklable description (the validated scene dictionary,
the duration, the snapshot times, the camera). :func:`run_job` turns a job into
a :class:`Result` made only of data (rows, snapshots, PNG and USD bytes), built
from nothing but the job, so the same job gives the same numbers in this
process, in a local worker process or on a Dask worker. Only the parent
process writes files, each one whole or not at all (a temporary name in the
same folder, then :func:`os.replace`), so a sweep on a remote cluster needs no
shared file system and an interrupted run leaves no partial file under a
final name.

Output folder::

    DIR/comparison.png           rows = variants, columns = the --at times
    DIR/curves.png               gap volume, pocket pressure, pull force per variant
    DIR/summary.csv              one row per variant: its values and final observables
    DIR/<variant>/timeseries.csv one row per 1/60 s (the fields of `wetcloth run`)
    DIR/<variant>/mesh.usdc      the cloth, points time-sampled at 60 per second
    DIR/<variant>/frame_t<T>s.png a shaded frame at each --at time
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import re
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .model import build_model
from .scene import SceneError, load_scene, parse_override, split_assignment
from .simulation import FRAME_S, Simulation

CONNECT_TIMEOUT_S = 3.0  # seconds to reach a Dask scheduler
MAX_DURATION_S = 1e5
FRAME_PX = (800, 600)
# wall_s is how long the run took, not an observable of the cloth: it differs between two
# runs of the same variant, so it stays in timeseries.csv (the fields of `wetcloth run`) but
# not in summary.csv, which is the same, byte for byte, however the sweep was run.
NOT_IN_SUMMARY = ("wall_s",)


class RecordError(SceneError):
    """A user's mistake in a record request (flags, output folder, scheduler): one line, exit status 2."""


class WorkerFailed(RuntimeError):
    """A worker process or a Dask worker died or raised: one line, exit status 1."""


# ---------------------------------------------------------------- the plan


def split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` at commas outside brackets and quotes (so list values keep their commas)."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_vary(texts: list[str]) -> list[tuple[str, list[str]]]:
    """``--vary KEY=V1,V2,...`` flags to (key, [value texts]); the texts are TOML, as for --set."""
    out: list[tuple[str, list[str]]] = []
    for text in texts or []:
        key, values = split_assignment(text, "--vary", "SECTION.KEY=V1,V2,...", "air.initial_volume_cm3=0,400",
                                       RecordError)
        vals = split_values(values)
        if not values.strip() or any(v == "" for v in vals):
            raise RecordError(f"--vary {text!r}: expected a comma-separated list of values, none empty")
        if any(k == key for k, _ in out):
            raise RecordError(f"--vary {key}: given twice; give each key once with all its values")
        out.append((key, vals))
    return out


def parse_times(text: str | None, flag: str = "--at") -> list[float] | None:
    if text is None:
        return None
    try:
        times = [float(v) for v in text.split(",")]
    except ValueError:
        raise RecordError(f"{flag} {text!r} is not allowed: expected times in seconds, e.g. 0.5,1,1.5") from None
    if not times or any(not math.isfinite(t) or t < 0 or t > MAX_DURATION_S for t in times):
        raise RecordError(f"{flag} {text!r} is not allowed: expected times in seconds in [0, {MAX_DURATION_S:g}]")
    return times


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "-", text).strip("-")[:100]


def _value_text(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, dict, bool)):
        return json.dumps(v)
    return str(v)


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to run one variant; plain data, nothing that depends on the worker."""

    index: int
    name: str  # folder name under DIR
    label: str  # shown in figure titles and legends
    values: dict  # varied key -> value, as validated by the scene schema
    scene: dict | None  # the validated scene (None: record_simulation passes a Simulation)
    duration_s: float
    at_s: tuple  # snapshot times, seconds after the start of the recording
    camera: Any  # render.Camera
    frame_px: tuple = FRAME_PX


def plan_variants(scene: str | None, sets: list[str] | None, varies: list[str] | None) -> list[tuple[dict, dict]]:
    """Every variant's (values, validated scene), in the order of the product of the --vary lists.

    Each one goes through :func:`wetcloth.scene.load_scene` and :func:`build_model`, so an unknown
    key, a value out of range or a broken mesh stops the run before any simulation starts.
    """
    sets = list(sets or [])
    axes = parse_vary(varies or [])
    set_keys = {parse_override(s)[0] + "." + parse_override(s)[1] for s in sets}
    for key, _ in axes:
        if key in set_keys:
            raise RecordError(f"--vary {key}: also given with --set; give it once")
    out = []
    for combo in itertools.product(*[[(key, v) for v in vals] for key, vals in axes]):
        overrides = sets + [f"{k}={v}" for k, v in combo]
        try:
            sc = load_scene(scene, overrides)
        except SceneError as e:
            flag = "--vary " + ", ".join(f"{k}={v}" for k, v in combo) if combo else "--set"
            raise RecordError(f"{flag}: {e}") from None
        values = {}
        for k, _ in combo:
            sec, key = k.split(".")
            values[k] = sc[sec][key]
        out.append((values, sc))
    return out


def make_jobs(planned: list[tuple[dict, dict]], duration_s: float | None, at_s: list[float] | None,
              camera) -> list[Job]:
    """Jobs with a common duration (default: the longest variant's default run, or the last --at time)."""
    if duration_s is None:
        if at_s:
            duration_s = max(at_s)
        else:
            duration_s = max(Simulation(build_model(sc)).default_duration_s() for _, sc in planned)
    check_duration(duration_s, "--seconds")
    at = default_times(duration_s) if at_s is None else list(at_s)
    check_times(at, duration_s)
    jobs = []
    for i, (values, sc) in enumerate(planned):
        label = ", ".join(f"{k} = {_value_text(v)}" for k, v in values.items()) or "base"
        name = f"{i:02d}_" + (_slug("_".join(f"{k}={_value_text(v)}" for k, v in values.items())) or "base")
        jobs.append(Job(i, name, label, values, sc, float(duration_s), tuple(at), camera))
    return jobs


def check_duration(duration_s, flag: str) -> None:
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        raise RecordError(f"{flag} {duration_s!r} is not allowed: expected a number of seconds in (0, {MAX_DURATION_S:g}]")


def check_times(at_s, duration_s: float) -> None:
    bad = [t for t in at_s if not (isinstance(t, (int, float)) and math.isfinite(t) and 0 <= t <= duration_s + 1e-9)]
    if bad or not at_s:
        raise RecordError(f"--at {','.join(f'{t:g}' for t in at_s) if at_s else '(none)'} is not allowed: "
                          f"expected one or more times in [0, {duration_s:g}] s (the recorded duration)")


def default_times(duration_s: float) -> list[float]:
    """Three columns: a third, two thirds and the end of the recording, on the 1/60 s frames."""
    return [round(duration_s * k / 3 / FRAME_S) * FRAME_S if k < 3 else duration_s for k in (1, 2, 3)]


# ---------------------------------------------------------------- one variant (runs in a worker)


@dataclass
class Result:
    index: int
    name: str
    label: str
    values: dict
    rows: list  # summary dicts, one per 1/60 s
    summary: dict
    finite: bool
    atmospheric_pressure_pa: float
    triangles: np.ndarray
    box: np.ndarray  # (2, 3) holding the cloth throughout
    snapshots: list  # per --at time: {"at_s", "t_s", "x", "dp_pa", "pull_height_m"}
    frames: dict  # file name -> PNG bytes
    usd: bytes
    wall_s: float = 0.0
    render_s: list = field(default_factory=list)  # seconds per rendered frame


def run_job(job: Job, sim: Simulation | None = None, progress: Callable[[float], None] | None = None) -> Result:
    """Simulate one variant and render its frames and animated mesh; returns data, writes nothing.

    ``sim`` (already a private copy) starts from its current state; otherwise a fresh simulation
    is built from ``job.scene``. ``progress(fraction)`` is called once per 1/60 s frame.
    """
    from . import render

    t_wall = time.perf_counter()
    if sim is None:
        sim = Simulation(build_model(job.scene))
    t0 = sim.state.t_s
    frames_t = [t0]
    frames_x = [sim.state.x.astype(np.float32)]
    frames_dp = [np.nan_to_num(sim.pressure_difference_pa()).astype(np.float32)]
    frames_h = [_pull_height(sim)]

    def on_frame(t_s: float) -> None:
        frames_t.append(t_s)
        frames_x.append(sim.state.x.astype(np.float32))
        frames_dp.append(np.nan_to_num(sim.pressure_difference_pa()).astype(np.float32))
        frames_h.append(_pull_height(sim))
        if progress is not None:
            progress(min(1.0, (t_s - t0) / job.duration_s))

    with np.errstate(all="ignore"):  # a blow-up is reported as finite = False, not as warnings
        rows = sim.advance(job.duration_s, record=True, progress=on_frame) or [sim.summary()]
    summary = sim.summary()
    triangles = np.asarray(sim.model.triangles)
    box = render.bounds_of(frames_x)
    t_rel = np.array(frames_t) - t0
    snapshots = []
    for at in job.at_s:
        k = int(np.argmin(np.abs(t_rel - at)))
        snapshots.append({"at_s": float(at), "t_s": float(frames_t[k]), "x": frames_x[k].astype(float),
                          "dp_pa": frames_dp[k].astype(float), "pull_height_m": frames_h[k]})
    norm = render.pressure_norm(max(float(np.max(np.abs(s["dp_pa"]))) for s in snapshots))
    frames, render_s = {}, []
    for s in snapshots:
        t_r = time.perf_counter()
        frames[f"frame_t{s['at_s']:.3f}s.png"] = render.render_frame(
            s["x"], triangles, s["dp_pa"], camera=job.camera, box=box, norm=norm,
            title=f"{job.label}\n{panel_caption(s)}", size_px=job.frame_px)
        render_s.append(time.perf_counter() - t_r)
    usd_bytes = animated_mesh_bytes(triangles, time_codes(t_rel), frames_x, frames_dp, norm=norm)
    return Result(job.index, job.name, job.label, dict(job.values), rows, summary, bool(summary["finite"]),
                  float(sim.model.atmospheric_pressure_pa), triangles, box, snapshots, frames, usd_bytes,
                  time.perf_counter() - t_wall, render_s)


def time_codes(t_rel_s) -> list[float]:
    """USD time codes (60 per second) for frames at ``t_rel_s`` seconds after the start.

    A row is taken at the first solver step on or after each 1/60 s, so its time is up to one
    step past the frame: it gets the frame's whole number, which a 3-D package plays without
    interpolating. A time further from a whole frame (a last, partial frame) keeps its exact code.
    """
    codes: list[float] = []
    for t in t_rel_s:
        exact = float(t) / FRAME_S
        whole = float(round(exact))
        code = whole if abs(exact - whole) < 0.25 else exact
        codes.append(code if not codes or code > codes[-1] else exact)
    return codes


def animated_mesh_bytes(triangles, time_codes, points, dp_pa, *, norm) -> bytes:
    """The cloth as a USD crate file (.usdc): one Mesh whose points are time-sampled, 60 codes per second.

    Each sample also carries ``primvars:pressureDifferencePa`` (P_in - P_o per point) and a
    ``displayColor`` in the frames' colour map, so a 3-D package shows the suction without a shader.
    Written in a private temporary folder and returned as bytes: the caller writes the final file.
    """
    from pxr import Sdf, Usd, UsdGeom, Vt

    from . import render

    cmap = render._cmap()
    tris = np.asarray(triangles, np.int32)
    with tempfile.TemporaryDirectory(prefix="wetcloth-usd-") as tmp:
        path = os.path.join(tmp, "mesh.usdc")
        stage = Usd.Stage.CreateNew(path)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / FRAME_S)
        stage.SetFramesPerSecond(1.0 / FRAME_S)
        stage.SetStartTimeCode(float(time_codes[0]))
        stage.SetEndTimeCode(float(time_codes[-1]))
        root = UsdGeom.Xform.Define(stage, "/wetcloth")
        stage.SetDefaultPrim(root.GetPrim())
        mesh = UsdGeom.Mesh.Define(stage, "/wetcloth/cloth")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(tris)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        pts_attr, ext_attr = mesh.CreatePointsAttr(), mesh.CreateExtentAttr()
        primvars = UsdGeom.PrimvarsAPI(mesh)
        dp_var = primvars.CreatePrimvar("pressureDifferencePa", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        colour_var = mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        for tc, x, dp in zip(time_codes, points, dp_pa):
            x = np.nan_to_num(np.asarray(x, np.float32))
            code = Usd.TimeCode(float(tc))
            pts_attr.Set(Vt.Vec3fArray.FromNumpy(x), code)
            ext_attr.Set(Vt.Vec3fArray.FromNumpy(np.array([x.min(axis=0), x.max(axis=0)], np.float32)), code)
            dp = np.asarray(dp, np.float32)
            dp_var.Set(Vt.FloatArray.FromNumpy(dp), code)
            colour_var.Set(Vt.Vec3fArray.FromNumpy(cmap(norm(dp / 1000.0))[:, :3].astype(np.float32)), code)
        stage.GetRootLayer().Save()
        del stage
        with open(path, "rb") as f:
            return f.read()


def _pull_height(sim: Simulation) -> float | None:
    return float(np.mean(sim.state.pinch_height_m)) if len(sim.state.pinch_height_m) else None


def panel_caption(s: dict) -> str:
    text = f"t = {s['t_s']:.2f} s"
    if s.get("pull_height_m") is not None and math.isfinite(s["pull_height_m"]):
        text += f", pull {100 * s['pull_height_m']:.1f} cm"
    return text


def _job_in_worker(job: Job) -> Result:
    """The entry point in a local worker process: progress goes back through the queue."""
    q = _WORKER.get("queue")
    last = [0.0]

    def progress(fraction: float) -> None:
        now = time.perf_counter()
        if q is not None and (now - last[0] > 0.2 or fraction >= 1.0):
            last[0] = now
            q.put((job.index, fraction))

    return run_job(job, progress=progress)


_WORKER: dict = {}


def _init_worker(queue) -> None:
    # Ctrl-C reaches the whole process group; the parent handles it and ends the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["queue"] = queue


# ---------------------------------------------------------------- running the jobs


def run_jobs(jobs: list[Job], *, workers: int = 1, client=None,
             on_progress: Callable[[int, float], None] | None = None,
             on_result: Callable[[Result], None] | None = None) -> list[Result]:
    """Run jobs serially (workers 1), in local processes, or on a dask.distributed ``client``.

    Results come back in job order whatever order they finish in.
    """
    results: dict[int, Result] = {}

    def done(r: Result) -> None:
        results[r.index] = r
        if on_progress is not None:
            on_progress(r.index, 1.0)
        if on_result is not None:
            on_result(r)

    if client is not None:
        from distributed import as_completed

        futures = client.map(run_job, jobs, pure=False)
        try:
            for fut in as_completed(futures, loop=client.loop):
                try:
                    r = fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. wetcloth missing on a worker
                    raise WorkerFailed(f"a Dask worker failed: {type(e).__name__}: {_first_line(e)} "
                                       "(every worker needs the same wetcloth installed)") from e
                done(r)
        except BaseException:
            client.cancel(futures)
            raise
    elif workers <= 1 or len(jobs) == 1:
        for job in jobs:
            done(run_job(job, progress=(lambda f, i=job.index: on_progress(i, f)) if on_progress else None))
    else:
        _run_local(jobs, min(workers, len(jobs)), on_progress, done)
    return [results[j.index] for j in jobs]


def _run_local(jobs, workers, on_progress, done) -> None:
    import concurrent.futures as cf
    import multiprocessing as mp
    import queue as queue_mod

    # spawn, not fork: a worker starts from a fresh interpreter, so nothing it computes can
    # depend on what this process had set up (the same as a Dask worker).
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q,))
    try:
        pending = {pool.submit(_job_in_worker, j) for j in jobs}
        while pending:
            finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            while True:
                try:
                    i, f = q.get_nowait()
                except queue_mod.Empty:
                    break
                if on_progress is not None:
                    on_progress(i, f)
            for fut in finished:
                try:
                    r = fut.result()
                except cf.process.BrokenProcessPool as e:
                    raise WorkerFailed(f"a worker process died ({_first_line(e)}); a script that calls "
                                       "run_jobs needs `if __name__ == '__main__':`") from e
                done(r)
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        q.close()
        q.join_thread()


def connect(address: str):
    """A dask.distributed Client for ``address``, or one line saying why not.

    The scheduler is probed first (a TCP connection, then Dask's handshake, each within
    CONNECT_TIMEOUT_S): a Client that fails to connect hangs for seconds in its clean-up.
    """
    try:
        from distributed import Client
    except ImportError:
        raise RecordError("--scheduler needs dask.distributed: pip install 'wetcloth[cluster]' "
                          "(or pip install 'dask[distributed]')") from None
    import logging

    # distributed logs each failed connection attempt; the one line below says it all.
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    _probe(address)
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except Exception as e:  # noqa: BLE001 - any failure here is the scheduler's, told in one line
        raise RecordError(f"--scheduler {address}: cannot reach the Dask scheduler ({_first_line(e)})") from None


def _probe(address: str) -> None:
    import asyncio
    import socket

    from distributed.comm import connect as comm_connect

    def fail(reason: str) -> RecordError:
        return RecordError(f"--scheduler {address}: cannot reach the Dask scheduler ({reason}); "
                           "expected the address of a running scheduler, e.g. tcp://HOST:8786")

    m = re.fullmatch(r"tcp://\[?([^\]]+?)\]?:(\d+)", address.strip())
    if m:
        try:
            socket.create_connection((m.group(1), int(m.group(2))), timeout=CONNECT_TIMEOUT_S).close()
        except (OSError, OverflowError, ValueError) as e:
            raise fail(getattr(e, "strerror", None) or _first_line(e)) from None

    async def handshake():
        comm = await comm_connect(address, timeout=CONNECT_TIMEOUT_S)
        await comm.close()

    try:
        asyncio.run(handshake())
    except (OSError, ValueError, TypeError) as e:
        raise fail(_first_line(e)) from None
    except Exception:  # noqa: BLE001 - something answered, but not a Dask scheduler
        raise fail("something answered, but not a Dask scheduler") from None


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


# ---------------------------------------------------------------- writing


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write a file whole or not at all: a temporary file in the same folder, then a rename."""
    if isinstance(data, str):
        data = data.encode()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def prepare_out_dir(out: str | Path, force: bool, flag: str = "--out") -> Path:
    """Create ``out`` (or accept an empty one); refuse a non-empty one without force; check it is writable."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RecordError(f"{flag} {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise RecordError(f"{flag} {out}: the folder is not empty; give --force to write into it anyway")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".wetcloth-write-test.")  # root ignores mode bits: try it
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise RecordError(f"{flag} {out}: cannot write there ({e.strerror or e})") from None
    return out


def csv_text(rows: list[dict]) -> str:
    from .cli import csv_text as run_csv_text  # the writer of `wetcloth run`'s timeseries.csv

    return run_csv_text(rows)


def write_variant(out: Path, r: Result) -> None:
    d = out / r.name
    d.mkdir(exist_ok=True)
    atomic_write(d / "timeseries.csv", csv_text(r.rows))
    atomic_write(d / "mesh.usdc", r.usd)
    for name, png in r.frames.items():
        atomic_write(d / name, png)


def summary_rows(results: list[Result]) -> list[dict]:
    keys = list(dict.fromkeys(k for r in results for k in r.values))
    rows = []
    for r in results:
        row = {"variant": r.name}
        row.update({k: _csv_value(r.values.get(k, "")) for k in keys})
        row.update({k: v for k, v in r.summary.items() if k not in NOT_IN_SUMMARY})
        rows.append(row)
    return rows


def _csv_value(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def write_figures(out: Path, results: list[Result], camera) -> None:
    """summary.csv, curves.png and comparison.png (in that order; each written whole)."""
    from . import render

    atomic_write(out / "summary.csv", csv_text(summary_rows(results)))
    by_height = all(_height_range(r.rows) > 1e-3 for r in results)
    series = [{"label": r.label, "rows": r.rows, "atmospheric_pressure_pa": r.atmospheric_pressure_pa} for r in results]
    atomic_write(out / "curves.png", render.curves_figure(series, x_key="pull_height_m" if by_height else "t_s"))
    box = np.array([np.min([r.box[0] for r in results], axis=0), np.max([r.box[1] for r in results], axis=0)])
    norm = render.pressure_norm(max(float(np.max(np.abs(s["dp_pa"]))) for r in results for s in r.snapshots))
    panels = [[{"x": s["x"], "triangles": r.triangles, "dp_pa": s["dp_pa"], "title": f"{r.label}\n{panel_caption(s)}"}
               for s in r.snapshots] for r in results]
    atomic_write(out / "comparison.png", render.comparison_figure(panels, camera=camera, box=box, norm=norm))


def _height_range(rows) -> float:
    h = [r.get("pull_height_m") for r in rows]
    h = [v for v in h if isinstance(v, (int, float)) and math.isfinite(v)]
    return (max(h) - min(h)) if len(h) == len(rows) and h else 0.0


# ---------------------------------------------------------------- the two fronts


def record_simulation(sim: Simulation, duration_s: float, out_dir, *, at_s=None, force: bool = False,
                      progress: Callable[[float, str], None] | None = None) -> Path:
    """Record what a live simulation would do next: the app's Record button.

    Runs a deep copy of ``sim`` (``sim`` itself is not touched) forward from its current state,
    control included, for ``duration_s`` seconds, and writes the same files as ``wetcloth record``
    does for one variant into ``out_dir`` (the variant folder is ``00_base``). ``at_s`` are the
    snapshot times in seconds after the current time (default: a third, two thirds and the end).
    ``progress(fraction, message)`` is called as it goes, fraction from 0 to 1. Raises
    :class:`RecordError` (a :class:`~wetcloth.SceneError`) with one line for a bad duration, bad
    times or an output folder that is not empty (without ``force``) or not writable.
    """
    from .render import Camera

    check_duration(duration_s, "duration_s")
    at = default_times(duration_s) if at_s is None else [float(t) for t in at_s]
    check_times(at, duration_s)
    out = prepare_out_dir(out_dir, force, flag="out_dir")
    report = progress or (lambda fraction, message: None)
    report(0.0, "copying the simulation")
    own = copy.deepcopy(sim)
    job = Job(0, "00_base", "base", {}, None, float(duration_s), tuple(at), Camera())
    t_start = own.state.t_s

    def sim_progress(fraction: float) -> None:
        report(0.85 * fraction, f"simulating t = {t_start + fraction * duration_s:.3f} s")

    result = run_job(job, sim=own, progress=sim_progress)
    report(0.88, "writing the variant's files")
    write_variant(out, result)
    report(0.92, "drawing the figures")
    write_figures(out, [result], job.camera)
    report(1.0, f"done: {out}")
    return out


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that the same cleanup runs."""


def cmd_record(args) -> int:
    """``wetcloth record``: everything is checked before the first simulation starts."""
    from .render import Camera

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
