"""The files of a recording: the output folder, each variant's files and the figures across variants.

Only the parent process writes, each file whole or not at all (:func:`wetcloth.files.atomic_write`),
so an interrupted run leaves no partial file under a final name.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..files import atomic_write, csv_text
from .jobs import RecordError
from .variant import Result, panel_caption

# wall_s is how long the run took, not an observable of the cloth: it differs between two
# runs of the same variant, so it stays in timeseries.csv (the fields of `wetcloth run`) but
# not in summary.csv, which is the same, byte for byte, however the sweep was run.
NOT_IN_SUMMARY = ("wall_s",)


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


def write_variant(out: Path, r: Result) -> None:
    d = out / r.name
    d.mkdir(exist_ok=True)
    atomic_write(d / "timeseries.csv", csv_text([for_people(row) for row in r.rows]))
    atomic_write(d / "mesh.usdc", r.usd)
    for name, png in r.frames.items():
        atomic_write(d / name, png)


def summary_rows(results: list[Result]) -> list[dict]:
    keys = list(dict.fromkeys(k for r in results for k in r.values))
    rows = []
    for r in results:
        row = {"variant": r.name}
        row.update({k: _csv_value(r.values.get(k, "")) for k in keys})
        row.update({k: v for k, v in for_people(r.summary).items() if k not in NOT_IN_SUMMARY})
        rows.append(row)
    return rows


TIME_DECIMALS = 9  # a nanosecond: far below any step, and t_s reads 1.5, not 1.4999999999999996


def for_people(row: dict) -> dict:
    """A summary row with its time rounded where it is written for people (the sum of steps is not exact)."""
    t = row.get("t_s")
    if isinstance(t, float) and math.isfinite(t):
        row = dict(row, t_s=round(t, TIME_DECIMALS) + 0.0)
    return row


def _csv_value(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def write_figures(out: Path, results: list[Result], camera) -> None:
    """summary.csv, curves.png and comparison.png (in that order; each written whole)."""
    from .. import render

    atomic_write(out / "summary.csv", csv_text(summary_rows(results)))
    by_height = all(_height_range(r.rows) > 1e-3 for r in results)
    x_key = "pull_height_m" if by_height else "t_s"
    series = [{"label": r.label, "rows": r.rows, "atmospheric_pressure_pa": r.atmospheric_pressure_pa} for r in results]
    atomic_write(out / "curves.png", render.curves_figure(series, x_key=x_key, title=curves_title(results, x_key),
                                                          caption=curves_caption(results, x_key)))
    # One scale for every panel, symmetric, from the pressures of all variants (logarithmic past the weakest
    # variant's peak when the variants differ by more than 20 times: a vacuum and a dome both show).
    norm = render.figure_norm([[s["dp_pa"] for s in r.snapshots] for r in results])
    panels = [[{"x": s["x"], "triangles": r.triangles, "dp_pa": s["dp_pa"], "objects": r.objects,
                "title": f"{r.label}\n{panel_caption(s)}"} for s in r.snapshots] for r in results]
    pts = [p for r in results for p in render.framing_points([s["x"] for s in r.snapshots], r.objects)]
    frame = render.view_frame(pts, camera)  # one view for every panel, tight on all their cloths
    atomic_write(out / "comparison.png", render.comparison_figure(panels, camera=camera, norm=norm, frame=frame))


def curves_title(results: list[Result], x_key: str) -> str:
    """``Trapped air compared: gap volume, pocket pressure and pull force against the pull height``."""
    from ..render import key_label

    keys = list(dict.fromkeys(k for r in results for k in r.values))
    what = "gap volume, pocket pressure and pull force against the " + (
        "pull height" if x_key == "pull_height_m" else "time")
    if not keys:
        return what[0].upper() + what[1:]
    return " and ".join(key_label(k)[0] for k in keys) + " compared: " + what


def curves_caption(results: list[Result], x_key: str) -> str:
    """A line under the curves: where lines start off zero, and why (the dome of trapped air lifts the pinch)."""
    if x_key != "pull_height_m":
        return "Time since each variant's start; the pocket pressure is P − P_o (suction negative)."
    notes = []
    for r in results:
        h = r.rows[0].get("pull_height_m") if r.rows else None
        if isinstance(h, (int, float)) and math.isfinite(h) and h > 1e-3:
            why = ("the dome of trapped air holds the pinch there at the start" if r.initial_air_cm3 > 0
                   else "the cloth starts that far above the object")
            name = r.label if r.label != "base" else "The line"
            notes.append(f"{name} starts at {100 * h:.1f} cm: {why}")
    head = "The pull height is the pinch's height above the object's surface; the pocket pressure is P − P_o."
    return head + ("\n" + "; ".join(notes) + "." if notes else "")


def _height_range(rows) -> float:
    h = [r.get("pull_height_m") for r in rows]
    h = [v for v in h if isinstance(v, (int, float)) and math.isfinite(v)]
    return (max(h) - min(h)) if len(h) == len(rows) and h else 0.0
