"""The plan of a recording: the variants (the product of the ``--vary`` lists) and one job per variant.

A :class:`Job` is plain, picklable data (the validated scene dictionary, the duration, the snapshot
times, the camera), so it runs the same in this process, in a local worker process or on a Dask worker.
Every variant's scene is validated here, before any simulation starts.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass
from typing import Any

from ..model import build_model
from ..scene import SceneError, load_scene, parse_override, split_assignment
from ..simulation import FRAME_S, Simulation

MAX_DURATION_S = 1e5
FRAME_PX = (800, 600)


class RecordError(SceneError):
    """A user's mistake in a record request (flags, output folder, scheduler): one line, exit status 2."""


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
    label: str  # shown in figure titles and legends: the varied keys' plain names, values and units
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
    from ..render import value_label

    jobs = []
    for i, (values, sc) in enumerate(planned):
        label = ", ".join(value_label(k, v) for k, v in values.items()) or "base"  # "Trapped air: 400 cm³"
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
