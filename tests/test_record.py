"""`wetcloth record`: its output files, the same numbers however a sweep runs, atomic writes, user mistakes."""

import csv
import io
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from wetcloth.cli import main
from wetcloth.render import PANEL_PX
from wetcloth.simulation import FRAME_S

REPO = Path(__file__).resolve().parent.parent
FAST = ["--set", "cloth.resolution=8"]


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def non_white_fraction(img: np.ndarray) -> float:
    """Share of pixels that differ visibly from white (the empty background of a panel)."""
    return float((img[..., :3].min(axis=2) < 0.9).mean())


def test_two_variants_write_every_output(tmp_path, capsys):
    """Two variants x three times: the grid, the curves, the summary, a CSV per variant, a USD that re-imports."""
    from pxr import Usd, UsdGeom

    out = tmp_path / "rec"
    seconds, at = 0.2, [0.0, 0.1, 0.2]
    rc, stdout, err = cli(capsys, "record", "one_pinch", *FAST, "--vary", "air.initial_volume_cm3=0,400",
                          "--seconds", seconds, "--at", ",".join(map(str, at)), "--out", out, "--workers", 1)
    assert rc == 0, err
    rows, cols = 2, len(at)

    # comparison.png: exactly one PANEL_PX cell per (variant, time) plus the colour bar strip on the right.
    img = imread(out / "comparison.png")
    h, w = img.shape[:2]
    assert h == rows * PANEL_PX[1]
    assert cols * PANEL_PX[0] < w < (cols + 1) * PANEL_PX[0]
    for i in range(rows):
        for j in range(cols):
            cell = img[i * PANEL_PX[1]:(i + 1) * PANEL_PX[1], j * PANEL_PX[0]:(j + 1) * PANEL_PX[0]]
            # A cloth 30 cm across fills a good part of its cell; an empty cell is white.
            assert non_white_fraction(cell) > 0.05, (i, j)
    assert imread(out / "curves.png").shape[0] > 100

    summary = read_csv(out / "summary.csv")
    assert [float(r["air.initial_volume_cm3"]) for r in summary] == [0.0, 400.0]
    assert all(r["finite"] == "True" for r in summary)
    assert "wall_s" not in summary[0]  # not an observable: it differs between runs

    n_frames = round(seconds / FRAME_S)  # one row per 1/60 s of simulated time
    for r in summary:
        d = out / r["variant"]
        ts = read_csv(d / "timeseries.csv")
        assert len(ts) == n_frames
        t = np.array([float(x["t_s"]) for x in ts])
        assert abs(t[-1] - seconds) < 1e-9
        assert np.all(np.abs(np.diff(t) - FRAME_S) < 2e-3)  # the step (1 ms) rounds each frame's time
        assert float(r["t_s"]) == t[-1]
        for a in at:
            assert imread(d / f"frame_t{a:.3f}s.png").shape[:2] == (600, 800)

        stage = Usd.Stage.Open(str(d / "mesh.usdc"))
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/wetcloth/cloth"))
        samples = mesh.GetPointsAttr().GetTimeSamples()
        assert len(samples) == n_frames + 1  # the start state and every row
        assert stage.GetTimeCodesPerSecond() == pytest.approx(60.0)
        assert samples == [float(k) for k in range(n_frames + 1)]  # whole frames, 60 per second
        points = np.array(mesh.GetPointsAttr().Get(samples[-1]))
        assert points.shape == (8 * 8, 3)
        last = ts[-1]
        assert points[:, 2].max() == pytest.approx(float(last["max_height_m"]), abs=1e-6)
        assert len(mesh.GetFaceVertexCountsAttr().Get()) == 2 * 7 * 7
    assert not [p for p in out.rglob(".*")]  # no temporary files left behind


def test_serial_local_processes_and_dask_agree(tmp_path, capsys):
    """The simulation is deterministic: four variants give the same summary.csv, byte for byte, however run."""
    from distributed import LocalCluster

    args = ["record", "one_pinch", *FAST, "--vary", "air.initial_volume_cm3=0,400", "--vary", "cloth.wetness=0.5,1",
            "--seconds", "0.05", "--at", "0.05"]
    texts = {}
    assert cli(capsys, *args, "--out", tmp_path / "serial", "--workers", 1)[0] == 0
    texts["serial"] = (tmp_path / "serial" / "summary.csv").read_text()
    assert cli(capsys, *args, "--out", tmp_path / "local", "--workers", 2)[0] == 0
    texts["local"] = (tmp_path / "local" / "summary.csv").read_text()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert cli(capsys, *args, "--out", tmp_path / "dask", "--scheduler", cluster.scheduler_address)[0] == 0
    texts["dask"] = (tmp_path / "dask" / "summary.csv").read_text()
    summary = read_csv(tmp_path / "serial" / "summary.csv")
    assert len(summary) == 4
    assert texts["local"] == texts["serial"]
    assert texts["dask"] == texts["serial"]
    for row in summary:  # every frame agrees too, not only the last (wall_s aside: it is a stopwatch)
        series = {how: [{k: v for k, v in r.items() if k != "wall_s"}
                        for r in read_csv(tmp_path / how / row["variant"] / "timeseries.csv")]
                  for how in ("serial", "local", "dask")}
        assert series["local"] == series["serial"] and series["dask"] == series["serial"]


def _complete(path: Path) -> None:
    """Raise unless ``path`` is a whole file of its kind."""
    if path.suffix == ".png":
        imread(path)
    elif path.suffix == ".csv":
        rows = list(csv.reader(io.StringIO(path.read_text())))
        assert rows and all(len(r) == len(rows[0]) for r in rows), path
    elif path.suffix == ".usdc":
        from pxr import Usd

        assert Usd.Stage.Open(str(path)), path


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_leaves_no_partial_file(tmp_path, sig):
    """A signal while the comparison figure is being drawn: exit 130, only whole files under final names."""
    out = tmp_path / "rec"
    at = ",".join(f"{0.02 * k:.2f}" for k in range(1, 6))  # 10 panels: a drawing phase long enough to hit
    cmd = [sys.executable, "-m", "wetcloth.cli", "record", "one_pinch", *FAST, "--vary", "cloth.wetness=0.5,1",
           "--seconds", "0.1", "--at", at, "--out", str(out), "--workers", "1"]
    # A parallel test worker may ignore SIGINT, and a child inherits that: give it Ctrl-C back.
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    # summary.csv is written first of the three figures: from then on the parent is drawing.
    while not (out / "summary.csv").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.002)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "wetcloth: interrupted"
    assert not (out / "comparison.png").exists()  # the signal came while it was being drawn
    files = [p for p in out.rglob("*") if p.is_file()]
    assert not [p for p in files if p.name.startswith(".")], files  # no temporary files either
    for p in files:
        _complete(p)


def assert_one_line(rc, out, err, *fragments):
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wetcloth: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])


@pytest.mark.parametrize("flags, fragments", [
    (["--vary", "cloth.stickiness=1,2"], ["cloth.stickiness", "unknown key"]),
    (["--vary", "cloth.wetness=0.5,1.5"], ["cloth.wetness", "1.5", "[0, 1]"]),
    (["--vary", "cloth.wetness"], ["--vary", "SECTION.KEY=V1,V2"]),
    (["--at", "0.1,-1"], ["--at", "0.1,-1"]),
    (["--seconds", "0.1", "--at", "0.5"], ["--at", "[0, 0.1]"]),
    (["--camera", "30"], ["--camera", "ELEV,AZIM"]),
    (["--workers", "0"], ["--workers", "0"]),
    (["--scheduler", "tcp://127.0.0.1:1"], ["--scheduler", "tcp://127.0.0.1:1", "cannot reach"]),
])
def test_bad_arguments_one_line_exit_2(tmp_path, capsys, flags, fragments):
    out = tmp_path / "rec"
    assert_one_line(*cli(capsys, "record", "one_pinch", *FAST, "--seconds", "0.1", *flags, "--out", out), *fragments)
    assert not out.exists()  # refused before any work, the folder not even made


def test_unwritable_or_non_empty_out_dir(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # A folder under a regular file cannot be made, even by root (whom mode bits do not stop).
    assert_one_line(*cli(capsys, "record", "one_pinch", *FAST, "--out", blocker / "rec"), "--out", "cannot write")
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    assert_one_line(*cli(capsys, "record", "one_pinch", *FAST, "--out", full), "not empty", "--force")
    assert (full / "keep.txt").read_text() == "mine"


def test_scheduler_without_dask_says_how_to_get_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if dask.distributed were not installed
    assert_one_line(*cli(capsys, "record", "one_pinch", *FAST, "--scheduler", "tcp://127.0.0.1:8786",
                         "--out", tmp_path / "rec"), "wetcloth[cluster]")


def test_record_simulation_continues_a_live_simulation(tmp_path):
    """The app's Record button: from the current state, the simulation itself untouched, progress to 1."""
    from wetcloth import Simulation
    from wetcloth.record import RecordError, record_simulation

    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 8})
    sim.advance(0.05, record=False)
    t0, x0 = sim.state.t_s, sim.state.x.copy()
    seen = []
    path = record_simulation(sim, 0.1, tmp_path / "app", progress=lambda f, m: seen.append(f))
    assert sim.state.t_s == t0 and np.array_equal(sim.state.x, x0)
    assert seen[0] == 0.0 and seen[-1] == 1.0 and all(b >= a for a, b in zip(seen, seen[1:]))
    ts = read_csv(path / "00_base" / "timeseries.csv")
    assert float(ts[-1]["t_s"]) == pytest.approx(t0 + 0.1, abs=1e-9)
    assert math.isclose(float(read_csv(path / "summary.csv")[0]["t_s"]), t0 + 0.1, abs_tol=1e-9)
    for name in ("comparison.png", "curves.png", "00_base/mesh.usdc"):
        assert (path / name).stat().st_size > 0
    with pytest.raises(RecordError, match="not empty"):
        record_simulation(sim, 0.1, path)
    with pytest.raises(RecordError, match="duration_s"):
        record_simulation(sim, -1.0, tmp_path / "other")
    assert not os.path.exists(tmp_path / "other")


def test_lambert_shading_and_pressure_colour():
    """A face's colour is the colour map of its corners' mean P_in - P_o times AMBIENT + (1 - AMBIENT) |n . l|."""
    import matplotlib

    from wetcloth.render import AMBIENT, CMAP, LIGHT_DIR, pressure_norm, shaded_colours

    # Two triangles: one facing the light, one whose normal is perpendicular to it.
    side = np.cross(LIGHT_DIR, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, LIGHT_DIR)  # side and up span the plane normal to the light: face 0 faces it
    v = np.array([[0, 0, 0], side, up, [0, 0, 0], LIGHT_DIR, side], float)
    tris = np.array([[0, 1, 2], [3, 4, 5]])
    dp = np.array([-30e3, -30e3, -30e3, 10e3, 10e3, 10e3])  # Pa
    norm = pressure_norm(50e3)
    rgba = shaded_colours(v, tris, dp, norm, matplotlib.colormaps[CMAP])
    base = matplotlib.colormaps[CMAP](norm(np.array([-30.0, 10.0])))  # kPa
    np.testing.assert_allclose(rgba[0, :3], base[0, :3] * 1.0, atol=1e-12)  # n = l: full light
    np.testing.assert_allclose(rgba[1, :3], base[1, :3] * AMBIENT, atol=1e-12)  # n . l = 0: ambient only
    assert norm.vmin == -50.0 and norm.vmax == 50.0
