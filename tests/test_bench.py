"""`wetcloth bench`: the benchmarks run, print what they promise, and refuse bad flags in one line.

Benchmarks, not timed tests: nothing here asserts on speed. Each command runs
at its smallest size (`--quick` or a tiny configuration).
"""

import json
import math
import sys

import pytest

from wetcloth.cli import main
from wetcloth.scene import SCHEMA
from wetcloth.solvers import SOLVERS

SPEED_FIELDS = ["n_points", "integrator", "is_default", "dt_s", "s_per_step", "frames_per_s", "realtime_factor"]


def cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def json_lines(out: str) -> list[dict]:
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def assert_user_error(rc, out, err, *fragments):
    """Exit 2, nothing on stdout, one stderr line starting 'wetcloth:', no traceback."""
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wetcloth: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def test_speed_quick_json_rows_and_files(capsys, tmp_path):
    """`bench speed --quick --json`: one JSON object per line; a speed row for every registered integrator
    at each quick resolution with the promised fields, positive and finite; exactly the schema's default
    integrator marked default; frames/s = 60 x real-time factor and real-time factor = dt / (s per step)
    (a frame is 1/60 s); per-effect rows for the default integrator whose costs are shares of the step
    that sum to at most the whole step. With --out, the plot, table and lines are written whole."""
    rc, out, err = cli(capsys, "bench", "speed", "--quick", "--json", "--out", str(tmp_path))
    assert rc == 0, err
    rows = json_lines(out)
    speed = [r for r in rows if r["table"] == "speed"]
    assert {r["integrator"] for r in speed} == set(SOLVERS)
    assert {r["n_points"] for r in speed} == {100, 400}
    for r in speed:
        assert r["status"] == "ok", r
        for f in SPEED_FIELDS:
            assert f in r, (f, r)
        for f in ("dt_s", "s_per_step", "frames_per_s", "realtime_factor"):
            assert math.isfinite(r[f]) and r[f] > 0, (f, r)
        assert r["frames_per_s"] == pytest.approx(60 * r["realtime_factor"], rel=1e-9)
        assert r["realtime_factor"] == pytest.approx(r["dt_s"] / r["s_per_step"], rel=1e-9)
        assert r["is_default"] == (r["integrator"] == SCHEMA["solver"]["integrator"].default)
    effects = [r for r in rows if r["table"] == "effects"]
    assert effects and all(r["is_default"] if "is_default" in r else True for r in effects)
    for n_points in {r["n_points"] for r in effects}:
        es = [r for r in effects if r["n_points"] == n_points]
        assert {r["effect"] for r in es if r["active"]} >= {"springs (+damping)", "air pockets: update"}
        assert all(0 <= r["share"] <= 1 for r in es)
        assert sum(r["share"] for r in es) <= 1 + 1e-9
    for name in ("speed.png", "speed.md", "speed.jsonl"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "speed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "speed.jsonl").read_text() == out
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_extremes_quick_every_corner_finite(capsys):
    """`bench extremes --quick` (what CI runs): every corner of wetness {0, 1} x trapped air {0, 2000 cm^3}
    x pull height {0, 0.30 m} at 10 x 10, for every integrator at its default and its largest accepted
    step, stays finite (or is refused by the integrator with its reason); exit status 0; Boyle's law
    P V = K holds in every sealed pocket holding air to 1e-9."""
    rc, out, err = cli(capsys, "bench", "extremes", "--quick", "--json")
    rows = json_lines(out)
    bad = [r for r in rows if r["status"] not in ("ok", "refused")]
    assert rc == 0 and not bad, bad
    assert len(rows) == len(SOLVERS) * 2 * 8
    assert {r["step"] for r in rows} == {"default", "largest"}
    for r in rows:
        if r["status"] == "ok":
            assert r["finite"] and math.isfinite(r["max_stretch_pct"])
            assert r["boyle_residual"] is None or r["boyle_residual"] < 1e-9


def test_accuracy_quick_reference_cache_and_first_order(capsys, tmp_path):
    """`bench accuracy --quick` on a tiny configuration: a convergence row, an error row per integrator
    setting, a grid row; newton's error, at its tightest tolerance, shrinks with its step (it is the
    reference's own backward Euler, first order: 1/240 s beats 1/60 s; implicit Euler's differs from the
    reference by its linearised contact at this size, under 0.1% at both steps); the references are cached, so a second run computes none; `--from`
    draws the same tables again from the saved lines without running anything."""
    cache = tmp_path / "cache"
    rc, out, err = cli(capsys, "bench", "accuracy", "--quick", "--json", "--cache", str(cache),
                       "--integrators", "newton", "--out", str(tmp_path / "run"))
    assert rc == 0, err
    rows = json_lines(out)
    conv = [r for r in rows if r["table"] == "convergence"]
    acc = [r for r in rows if r["table"] == "accuracy" and r["status"] == "ok"]
    grid = [r for r in rows if r["table"] == "grid"]
    assert len(conv) == 1 and acc and len(grid) == 1
    tightest = min(r["newton_tolerance_m"] for r in acc)
    err_at = {round(1 / r["dt_s"]): r["position_error_pct"] for r in acc if r["newton_tolerance_m"] == tightest}
    assert err_at[240] < err_at[60]
    for r in acc:
        assert math.isfinite(r["s_per_sim_s"]) and r["s_per_sim_s"] > 0
        assert 0 <= r["position_error_pct"] < 100
    assert 0 <= grid[0]["height_field_error_pct"] < 100
    assert (tmp_path / "run" / "accuracy.png").read_bytes()[:4] == b"\x89PNG"
    rc, _, err2 = cli(capsys, "bench", "accuracy", "--from", str(tmp_path / "run" / "accuracy.jsonl"),
                      "--out", str(tmp_path / "again"))
    assert rc == 0 and "computing" not in err2
    assert (tmp_path / "again" / "accuracy.md").read_text() == (tmp_path / "run" / "accuracy.md").read_text()
    files = sorted(p.name for p in cache.iterdir())
    assert len(files) == 4 and all(f.endswith(".npz") for f in files)  # reference, its check, coarse and fine grid
    assert "computing" in err
    rc, out, err = cli(capsys, "bench", "accuracy", "--quick", "--json", "--cache", str(cache),
                       "--integrators", "newton")
    assert rc == 0 and "computing" not in err
    assert sorted(p.name for p in cache.iterdir()) == files


def test_peer_against_bullet(capsys):
    """`bench peer` on a tiny cloth: both engines' seconds per simulated second are positive and finite,
    the ratio is theirs, and both pinches follow the same kinematics: lifted 1 cm in 0.2 s, the same height
    within 5 mm (Bullet's anchors are soft constraints: they lag or overshoot by a few mm)."""
    pytest.importorskip("pybullet", reason="pybullet is the optional extra 'peers' (a 130 MB wheel), not in 'test'")
    rc, out, err = cli(capsys, "bench", "peer", "--resolution", "8", "--seconds", "0.2", "--steps", "0.01",
                       "--rounds", "2", "--json")
    assert rc == 0, err
    (row,) = json_lines(out)
    for f in ("wetcloth_s_per_sim_s", "bullet_s_per_sim_s"):
        assert math.isfinite(row[f]) and row[f] > 0
    assert row["ratio_wetcloth_over_bullet"] == pytest.approx(row["wetcloth_s_per_sim_s"] / row["bullet_s_per_sim_s"])
    assert row["wetcloth_pinch_height_m"] == pytest.approx(0.05 * 0.2, abs=1e-9)  # one_pinch: 0.05 m/s
    assert row["bullet_pinch_height_m"] == pytest.approx(row["wetcloth_pinch_height_m"], abs=5e-3)
    assert row["wetcloth_finite"] and row["bullet_finite"]


def test_peer_without_pybullet_says_how_to_get_it(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pybullet", None)  # import pybullet now raises ImportError
    assert_user_error(*cli(capsys, "bench", "peer"), "pip install", "peers")


@pytest.mark.parametrize("argv,fragment", [
    (["bench"], "bench"),
    (["bench", "nope"], "nope"),
    (["bench", "speed", "--resolutions", "1"], "--resolutions 1"),
    (["bench", "speed", "--integrators", "nope"], "'nope'"),
    (["bench", "speed", "--max-wall-s", "nan"], "--max-wall-s"),
    (["bench", "speed", "--plot", "speed.txt"], ".png"),
    (["bench", "speed", "--repeats", "0"], "--repeats"),
    (["bench", "accuracy", "--seconds", "-1"], "--seconds"),
    (["bench", "accuracy", "--scenes", "no_such_scene"], "no_such_scene"),
    (["bench", "accuracy", "--grid-resolution", "1"], "--grid-resolution"),
    (["bench", "extremes", "--seconds", "inf"], "--seconds"),
    (["bench", "extremes", "--resolutions", "x"], "x"),
    (["bench", "peer", "--steps", "0"], "--steps"),
    (["bench", "peer", "--resolution", "1"], "--resolution"),
])
def test_bad_flags_exit_2_with_one_line(capsys, argv, fragment):
    assert_user_error(*cli(capsys, *argv), fragment)


def test_convergence_script_reports_each_instant():
    """`benchmarks/convergence.py --at`: one row per run and instant, and a row at an earlier
    instant is that run's state then (the same numbers as a run stopped there)."""
    import subprocess
    from pathlib import Path

    from wetcloth import Simulation

    script = Path(__file__).resolve().parent.parent / "benchmarks" / "convergence.py"
    out = subprocess.run([sys.executable, str(script), "--scenes", "one_pinch", "--resolutions", "6", "8",
                          "--steps", "1", "--step-resolution", "6", "--seconds", "0.1", "--at", "0.05",
                          "--workers", "1", "--json"], capture_output=True, text=True, timeout=300, check=True).stdout
    rows = json_lines(out)
    assert [(r["resolution"], r["t_s"]) for r in rows] == [
        (6, 0.05), (6, 0.1), (8, 0.05), (8, 0.1), (6, 0.05), (6, 0.1)]
    sim = Simulation.from_scene("one_pinch", {"solver.integrator": rows[2]["integrator"], "cloth.resolution": 8})
    sim.advance(0.05, record=False)
    s = sim.summary()
    for key in ("lifted_area_cm2", "gap_volume_cm3", "pull_force_n"):
        assert rows[2][key] == s[key], key
    bad = subprocess.run([sys.executable, str(script), "--seconds", "1", "--at", "2"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--at 2.0" in bad.stderr and "Traceback" not in bad.stderr


def test_air_work_script_prints_a_row_per_interval_and_refuses_bad_input():
    """`benchmarks/air_work.py`: one table row per interval, with both works finite; a bad override,
    a dry scene and a reversed interval exit 2 with one line that names what was wrong."""
    import subprocess
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "benchmarks" / "air_work.py"

    def run(*args):
        return subprocess.run([sys.executable, str(script), "--resolution", "6", *args], capture_output=True,
                              text=True, timeout=300)

    ok = run("--from", "0.05", "--to", "0.15", "--every", "0.05")
    assert ok.returncode == 0, ok.stderr
    rows = [line.split("|")[1:-1] for line in ok.stdout.splitlines() if line.startswith("| 0.")]
    assert [(float(r[0]), float(r[1])) for r in rows] == [(0.05, 0.1), (0.1, 0.15)]
    assert all(math.isfinite(float(r[2])) and math.isfinite(float(r[3])) for r in rows)
    for args, fragment in [(("--set", "cloth.wetness=2"), "cloth.wetness"), (("--scene", "dry_one_pinch"), "no air"),
                           (("--from", "1", "--to", "0.5"), "--from")]:
        bad = run(*args)
        assert bad.returncode == 2 and fragment in bad.stderr and "Traceback" not in bad.stderr, (args, bad.stderr)
