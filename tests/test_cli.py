"""The command line: `wetcloth scenes`, `wetcloth run`, its output files and its handling of user mistakes."""

import csv
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from wetcloth.cli import main
from wetcloth.scene import SCENES_DIR, SCHEMA

REPO = Path(__file__).resolve().parent.parent

SUMMARY_FIELDS = [
    "t_s", "steps", "wall_s", "n_points", "integrator", "dt_s", "finite", "kinetic_energy_j", "min_height_m",
    "max_height_m", "lifted_area_cm2", "contact_area_cm2", "pull_height_m", "pull_force_n", "gap_volume_cm3",
    "pocket_pressure_pa", "sealed_pockets", "air_amount_pa_m3", "max_stretch_pct",
]

FAST = ["--set", "cloth.resolution=8"]


def cli(capsys, *argv):
    """Run `wetcloth ARGV` in-process; return (exit status, stdout, stderr)."""
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def assert_user_error(rc, out, err, *fragments):
    """Exit 2, nothing on stdout, exactly one stderr line starting 'wetcloth:', no traceback."""
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("wetcloth: "), err
    assert out == ""
    for f in fragments:
        assert f in lines[0], (f, lines[0])


# --- wetcloth scenes ---------------------------------------------------------------------------------


def test_scenes_lists_every_file_with_its_description(capsys):
    """`wetcloth scenes` prints one line per assets/scenes/*.toml: its name and its description."""
    rc, out, err = cli(capsys, "scenes")
    assert rc == 0 and err == ""
    lines = out.strip().splitlines()
    files = sorted(SCENES_DIR.glob("*.toml"))
    assert len(files) >= 2 and len(lines) == len(files)
    by_name = {line.split()[0]: line for line in lines}
    for f in files:
        desc = tomllib.loads(f.read_text())["scene"]["description"]
        assert desc, f"{f.name} has no description"
        assert f.stem in by_name, f"{f.stem} not listed"
        assert by_name[f.stem].rstrip().endswith(desc)


def test_scenes_keys_prints_every_key(capsys):
    """`wetcloth scenes --keys` prints every section and, under it, every key of the schema."""
    rc, out, err = cli(capsys, "scenes", "--keys")
    assert rc == 0 and err == ""
    printed = set()
    section = None
    for line in out.splitlines():
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
        elif line.strip():
            assert section is not None, line
            printed.add((section, line.split()[0]))
    expected = {(sec, k) for sec, keys in SCHEMA.items() for k in keys}
    assert printed == expected
    assert "0 dry to 1 soaked" in out  # the meaning of each key is printed too


# --- wetcloth run ------------------------------------------------------------------------------------


def test_run_prints_a_json_summary_as_the_last_line(capsys):
    """`wetcloth run one_pinch --seconds 0.05` ends stdout with one JSON object holding every summary field."""
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.05", *FAST)
    assert rc == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert isinstance(summary, dict)
    missing = [k for k in SUMMARY_FIELDS if k not in summary]
    assert not missing, missing
    assert summary["n_points"] == 64
    assert summary["finite"] is True
    assert summary["dt_s"] > 0
    assert abs(summary["t_s"] - 0.05) <= summary["dt_s"] + 1e-12
    assert summary["steps"] == round(summary["t_s"] / summary["dt_s"])
    from wetcloth.solvers import SOLVERS

    assert summary["integrator"] in SOLVERS
    assert summary["min_height_m"] <= summary["max_height_m"]
    assert summary["wall_s"] >= 0
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for v in summary.values())


def test_run_with_set_changes_the_scene(capsys):
    """--set solver.integrator=symplectic (a bare word) reaches the simulation."""
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.02", *FAST, "--set", "solver.integrator=symplectic")
    assert rc == 0, err
    assert json.loads(out.strip().splitlines()[-1])["integrator"] == "symplectic"


def test_run_accepts_a_scene_file_path(capsys, tmp_path):
    """`wetcloth run PATH.toml` runs a scene file outside assets/scenes."""
    path = tmp_path / "mine.toml"
    path.write_text("[cloth]\nresolution = 6\nwetness = 0.5\n")
    rc, out, err = cli(capsys, "run", str(path), "--seconds", "0.01")
    assert rc == 0, err
    assert json.loads(out.strip().splitlines()[-1])["n_points"] == 36


def test_run_out_writes_timeseries_mesh_and_summary(capsys, tmp_path):
    """--out creates the folder and writes timeseries.csv (a row per 1/60 s), final.obj and summary.json only."""
    out_dir = tmp_path / "nested" / "run"
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.1", *FAST, "--out", str(out_dir))
    assert rc == 0, err
    summary = json.loads(out.strip().splitlines()[-1])

    assert sorted(os.listdir(out_dir)) == ["final.obj", "summary.json", "timeseries.csv"]  # no stray temporaries

    with open(out_dir / "timeseries.csv", newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames
        rows = list(reader)
    assert header == list(summary)
    assert not [k for k in SUMMARY_FIELDS if k not in header]
    assert len(rows) in (6, 7)
    t = [float(r["t_s"]) for r in rows]
    assert all(b > a for a, b in zip(t, t[1:]))
    dt = summary["dt_s"]
    assert abs(t[0] - 1 / 60) <= dt + 1e-12
    assert abs(t[-1] - summary["t_s"]) < 1e-12
    assert all(r["n_points"] == "64" for r in rows)

    lines = (out_dir / "final.obj").read_text().splitlines()
    verts = [ln for ln in lines if ln.startswith("v ")]
    faces = [ln for ln in lines if ln.startswith("f ")]
    assert len(verts) == 64
    assert len(faces) == 2 * 7 * 7
    assert all(len(v.split()) == 4 and all(math.isfinite(float(c)) for c in v.split()[1:]) for v in verts)
    idx = [int(i) for fl in faces for i in fl.split()[1:]]
    assert min(idx) == 1 and max(idx) == 64

    assert json.loads((out_dir / "summary.json").read_text()) == summary


def test_run_out_into_an_existing_folder_overwrites(capsys, tmp_path):
    """A second run into the same --out folder replaces the files and leaves nothing else there."""
    for seconds in ("0.05", "0.02"):
        rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", seconds, "--set", "cloth.resolution=6",
                           "--out", str(tmp_path))
        assert rc == 0, err
    assert sorted(os.listdir(tmp_path)) == ["final.obj", "summary.json", "timeseries.csv"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert abs(summary["t_s"] - 0.02) <= summary["dt_s"]  # the second run's, to within a step


# --- user mistakes -----------------------------------------------------------------------------------

MISTAKES = [
    (["run", "no_such_scene"], ["'no_such_scene'", "one_pinch"]),
    (["run", "one_pinch", "--set", "cloth.wetness"], ["cloth.wetness", "SECTION.KEY=VALUE"]),
    (["run", "one_pinch", "--set", "cloth.wetness=2"], ["cloth.wetness", "2", "[0, 1]"]),
    (["run", "one_pinch", "--set", "nosuchsection.x=1"], ["nosuchsection"]),
    (["run", "one_pinch", "--set", "cloth.nosuchkey=1"], ["cloth.nosuchkey"]),
    (["run", "one_pinch", "--set", "cloth.resolution=6", "--seconds", "-1"], ["--seconds", "-1"]),
    (["run", "one_pinch", "--set", "cloth.resolution=6", "--seconds", "nan"], ["--seconds", "nan"]),
    (["run", "one_pinch", "--set", "cloth.resolution=6", "--seconds", "inf"], ["--seconds", "inf"]),
    (["run", "one_pinch", "--seconds", "abc"], ["--seconds", "abc"]),
    (["run"], ["scene"]),
    (["frobnicate"], ["frobnicate"]),
    ([], ["command"]),
    (["scenes", "--bogus"], ["--bogus"]),
]


@pytest.mark.parametrize("argv,fragments", MISTAKES, ids=[" ".join(a) or "<none>" for a, _ in MISTAKES])
def test_user_mistake_exits_2_with_one_line(capsys, argv, fragments):
    """A user mistake exits 2 with one 'wetcloth:' line on stderr naming what was wrong, no traceback."""
    rc, out, err = cli(capsys, *argv)
    assert_user_error(rc, out, err, *fragments)


def test_out_pointing_to_a_regular_file(capsys, tmp_path):
    """--out naming an existing regular file exits 2 saying the folder cannot be created; the file is untouched."""
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("keep me\n")
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.01", "--set", "cloth.resolution=6",
                       "--out", str(blocker))
    assert_user_error(rc, out, err, "--out", str(blocker), "cannot create")
    assert blocker.read_text() == "keep me\n"
    assert os.listdir(tmp_path) == ["not_a_folder"]


def test_out_below_a_regular_file(capsys, tmp_path):
    """--out FILE/sub (a parent is a regular file) exits 2 as well."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.01", "--set", "cloth.resolution=6",
                       "--out", str(blocker / "sub"))
    assert_user_error(rc, out, err, "--out")


def test_model_level_mistake_exits_2(capsys):
    """A mistake found only when building the model (overlapping pinches) also exits 2 with one line."""
    rc, out, err = cli(capsys, "run", "one_pinch", "--set", "cloth.resolution=6",
                       "--set", "pull.points=[[0.5,0.5],[0.5,0.5]]")
    assert_user_error(rc, out, err, "pull.points", "overlaps")


def test_subprocess_user_mistake_has_no_traceback():
    """As a real process, `python -m wetcloth.cli run one_pinch --set cloth.wetness=2` exits 2, one line, no traceback."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-m", "wetcloth.cli", "run", "one_pinch", "--set", "cloth.wetness=2"],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=60,
    )
    assert_user_error(proc.returncode, proc.stdout, proc.stderr, "cloth.wetness")


# --- regressions: bugs found while writing these tests, now fixed -------


def test_bad_seconds_creates_no_output_folder(capsys, tmp_path):
    """--seconds -1 with --out is rejected before the output folder is created."""
    out_dir = tmp_path / "should_not_exist"
    rc, out, err = cli(capsys, "run", "one_pinch", "--set", "cloth.resolution=6", "--seconds", "-1",
                       "--out", str(out_dir))
    assert_user_error(rc, out, err, "--seconds")
    assert not out_dir.exists()


def test_zero_seconds_still_writes_a_csv_header(capsys, tmp_path):
    """--seconds 0 --out writes a timeseries.csv that has at least the header."""
    rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0", "--set", "cloth.resolution=6",
                       "--out", str(tmp_path))
    assert rc == 0, err
    with open(tmp_path / "timeseries.csv", newline="") as f:
        header = csv.DictReader(f).fieldnames
    assert "t_s" in header  # header is None (TypeError) for an empty file


def test_huge_integer_value_is_a_user_error(capsys):
    """--set cloth.wetness=<400-digit integer> exits 2 instead of crashing."""
    rc, out, err = cli(capsys, "run", "one_pinch", "--set", "cloth.wetness=1" + "0" * 400)
    assert_user_error(rc, out, err, "cloth.wetness")


def test_binary_scene_file_is_a_user_error(capsys, tmp_path):
    """`wetcloth run FILE` on a file that is not UTF-8 text exits 2 instead of crashing."""
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\x80\xff\x00")
    rc, out, err = cli(capsys, "run", str(path))
    assert_user_error(rc, out, err, "binary.toml")


def test_too_few_substeps_is_a_clear_error_not_a_blow_up(capsys):
    """A symplectic step that would need more stable substeps than solver.max_substeps stops with
    exit 2 and a message naming the key and the substeps needed, instead of running unstably."""
    rc, out, err = cli(capsys, "run", "dry_one_pinch", "--seconds", "0.01", "--set", "cloth.resolution=8",
                       "--set", "solver.integrator=symplectic", "--set", "solver.max_substeps=2")
    assert_user_error(rc, out, err, "solver.max_substeps")
    assert "substeps" in err


def test_output_files_are_readable_by_others(capsys, tmp_path):
    """Files written with --out get the usual permissions (not mkstemp's 0600)."""
    umask = os.umask(0o022)
    try:
        rc, out, err = cli(capsys, "run", "one_pinch", "--seconds", "0.02", *FAST, "--out", str(tmp_path))
    finally:
        os.umask(umask)
    assert rc == 0, err
    assert (tmp_path / "summary.json").stat().st_mode & 0o777 == 0o644
