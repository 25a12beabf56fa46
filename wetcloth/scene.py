"""Scene files: TOML in, one validated, fully defaulted dictionary out.

A scene file names only what differs from the defaults below. Every key is
checked against this schema: an unknown key, a wrong type or a value out of
range raises :class:`SceneError` with a message that names the key, the value
and what is allowed. The schema is also the reference for what every key
means (``wetcloth scenes --keys`` prints it).
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
SCENES_DIR = ASSETS_DIR / "scenes"
MESHES_DIR = ASSETS_DIR / "meshes"

INF = math.inf

# The solver's defaults where the scene gives 0 (the keys' help below names them; docs/convergence.md
# and docs/benchmarks.md have the measurements they were chosen by).
DEFAULT_DT_S = {"symplectic": 1.0 / 600.0, "implicit": 1.0 / 1000.0, "xpbd": 1.0 / 60.0, "newton": 1.0 / 60.0}
DEFAULT_SUBSTEPS = {"xpbd": 120}  # xpbd: substeps per step
DEFAULT_ITERATIONS = {"xpbd": 4}  # xpbd: constraint passes per substep


class SceneError(ValueError):
    """A user's mistake in a scene file, an override or a command-line flag."""


class SceneWarning(UserWarning):
    """A scene that runs but whose numbers a physicist would question (the command line prints it
    as one line)."""


def print_scene_warnings_as_lines() -> None:
    """A scene's warning prints as one line on stderr, ``wetcloth: warning: ...``, once, like the errors
    (the command line and its worker processes install this)."""
    import sys
    import warnings

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, SceneWarning):
            print(f"wetcloth: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    warnings.simplefilter("once", SceneWarning)


@dataclass(frozen=True)
class Key:
    """One scene key: its type, default, allowed range and meaning."""

    kind: str  # "float", "int", "str", "bool", "vec3", "points"
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # True: value must be > lo
    choices: tuple[str, ...] | None = None
    words: tuple[str, ...] = ()  # a float key: strings it takes besides a number ("film")


def _f(default, lo, hi, doc, lo_open=False):
    return Key("float", default, doc, lo, hi, lo_open)


# The whole schema. Defaults follow ../shared/docs/wet-cloth-model.md,
# "Reasonable default material".
SCHEMA: dict[str, dict[str, Key]] = {
    "scene": {
        "description": Key("str", "", "one line shown by `wetcloth scenes`"),
    },
    "cloth": {
        "size_m": _f(0.30, 0.0, 10.0, "side length of the square cloth", lo_open=True),
        "resolution": Key("int", 30, "points per side (the cloth has resolution^2 mass points)", 2, 500),
        "start_gap_m": _f(0.0, 0.0, 1.0, "gap between the cloth and the object's top at the start"),
        "wetness": _f(0.0, 0.0, 1.0, "0 dry to 1 soaked"),
        "areal_density_kg_m2": _f(0.15, 0.0, 10.0, "dry mass per area", lo_open=True),
        "stretch_stiffness_n_m": _f(1000.0, 0.0, 1e6, "membrane stretch stiffness (structural springs)", lo_open=True),
        "compression_ratio": _f(0.3, 0.0, 1.0, "spring stiffness in compression relative to stretch (fabric buckles)"),
        "shear_stiffness_n_m": _f(100.0, 0.0, 1e6, "membrane stiffness of the diagonal (shear) springs"),
        "bending_rigidity_nm": _f(5e-6, 0.0, 1.0, "dry bending rigidity B, energy B/2 * curvature^2 per area"),
        "damping_s": _f(2e-5, 0.0, 1.0, "stiffness-proportional damping time of the springs (c = damping_s * k)"),
        "air_drag_kg_m2_s": _f(0.5, 0.0, 100.0, "linear air drag per area, F = -drag * area * v"),
        "friction_static": _f(0.4, 0.0, 10.0, "dry static friction coefficient against the object"),
        "friction_kinetic": _f(0.3, 0.0, 10.0, "dry kinetic friction coefficient"),
    },
    "wet": {
        "uptake": _f(2.0, 0.0, 10.0, "water mass held per dry mass at wetness 1 (thesis eq. 3.3)"),
        "bending_wet_factor": _f(0.25, 0.0, 1.0, "bending rigidity at wetness 1 relative to dry"),
        "friction_static": _f(0.8, 0.0, 10.0, "static friction coefficient at wetness 1"),
        "friction_kinetic": _f(0.6, 0.0, 10.0, "kinetic friction coefficient at wetness 1"),
        "surface_tension_n_m": _f(0.072, 0.0, 1.0, "surface tension of the water film"),
        "contact_angle_deg": _f(0.0, 0.0, 90.0, "contact angle of the water on the object"),
        "capillary_range_m": _f(5e-5, 0.0, 0.01, "the water film's thickness h_c (its menisci's size): its Laplace "
                                "suction 2 W / h_c (W = w gamma (1 + cos theta), the work of adhesion) clamps the "
                                "cloth onto the object (friction's normal force) and is the suction the wet rim "
                                "seals (air.entry_pressure_pa = 'film')", lo_open=True),
        "adhesion_range_cells": _f(2.0, 0.0, 100.0, "the cohesive range of the adhesion is at least this many grid spacings, "
                                   "so a peel front spans cells and costs W per area at any resolution (0: the film's range)"),
        "sealing_threshold": _f(0.3, 0.0, 1.0, "wetness from which the cloth seals air against the object"),
    },
    "object": {
        "kind": Key("str", "plane", "collider", choices=("none", "plane", "sphere", "box", "mesh")),
        "tilt_deg": _f(0.0, 0.0, 90.0, "plane: tilt about the x axis (90 = a vertical wall)"),
        "radius_m": _f(0.1, 0.0, 10.0, "sphere: radius", lo_open=True),
        "center_m": Key("vec3", [0.0, 0.0, 0.0], "sphere, box, mesh: centre of the object"),
        "size_m": Key("vec3", [0.15, 0.15, 0.1], "box: edge lengths along x, y, z"),
        "path": Key("str", "", "mesh: a watertight mesh file (absolute, relative to the scene, or in assets/meshes)"),
        "scale": _f(1.0, 0.0, 1e3, "mesh: uniform scale applied to the file's coordinates", lo_open=True),
    },
    "air": {
        "initial_volume_cm3": _f(0.0, 0.0, 1e5, "air trapped under the cloth at the start, at atmospheric pressure"),
        "dome_margin_m": _f(0.05, 0.0, 10.0, "the trapped air's dome rises inside a margin this wide, which lies flat on "
                            "the object and seals it (a coarser grid widens it to two spacings)", lo_open=True),
        "leak_conductance": _f(0.0, 0.0, 1.0, "m^3 per s per Pa: air seeps in at conductance * (P_o - P)"),
        "entry_pressure_pa": Key("float", "film", "suction at which air breaks in through the wet rim: 'film', the film's "
                                 "Laplace suction 2 W / wet.capillary_range_m; a measured value, at most that; inf, "
                                 "the thesis's rim that seals any suction", 0.0, INF, lo_open=True, words=("film",)),
        "atmospheric_pressure_pa": _f(101325.0, 0.0, 1e7, "outside pressure P_o", lo_open=True),
        "floor_film_m": _f(2e-5, 0.0, 1e-2, "volume floor: a film this thick over a pocket's area (Boyle's law stays finite)", lo_open=True),
        "pressure_force": Key("str", "gradient", "the air's force: 'gradient', (P - P_o) dV/dx, the exact gradient of the "
                              "gap volume (conservative); 'object_normal', its part along the object's normal only "
                              "(the older reading of eq. 3.7, which has a curl and does work the air does not)",
                              choices=("gradient", "object_normal")),
        "rim_opening_m": _f(5e-4, 0.0, 0.05, "a pocket triangle's share of its prism grows smoothly from 0 to 1 as its "
                            "corners rise this far above contact.lift_gap_m (the wet rim's water fills thinner gaps; "
                            "0: whole at once, and the volume jumps as the rim moves)"),
        "seal_width_m": _f(0.01, 0.0, 1.0, "a contact band narrower than this (and never less than two grid points) "
                           "does not seal: the lifted regions either side are one pocket"),
    },
    "contact": {
        "touch_gap_m": _f(2e-5, 0.0, 0.01, "a lifted point touches again when its gap falls below this", lo_open=True),
        "lift_gap_m": _f(5e-4, 0.0, 0.05, "a touching point counts as lifted when its gap rises above this", lo_open=True),
    },
    "pull": {
        "points": Key("points", [[0.5, 0.5]], "pinch positions in cloth coordinates [u, v] in [0, 1]^2"),
        "radius_m": _f(0.01, 0.0, 1.0, "radius of the fingertip (or plate) that holds the cloth (0: the nearest points, "
                       "held rigidly)"),
        "grip": Key("str", "fingertip", "how a pinch holds the cloth under it: 'fingertip' pulls its mean position with "
                    "a traction spread over pi r^2, the same on every grid; 'plate' carries every cell it touches "
                    "rigidly, as a bonded piston (the held patch follows the grid)", choices=("fingertip", "plate")),
        "grip_stiffness_n_m": _f(1e5, 0.0, 1e9, "stiffness of the grip's zero-length spring: on the mean of the cloth "
                                 "under a fingertip, shared by covered area among a plate's partly covered points",
                                 lo_open=True),
        "shape": Key("str", "disk", "what radius_m measures: a disk, or a square of half-side radius_m", choices=("disk", "square")),
        "height_m": _f(0.05, 0.0, 10.0, "target height of the pinched points above the object's surface"),
        "speed_m_s": _f(0.05, 0.0, 100.0, "speed at which the pinch approaches its target height", lo_open=True),
        "delay_s": _f(0.0, 0.0, 1e4, "time before the pinch starts to move"),
        "hold_edge": Key("bool", False, "hold the cloth's free edge where it starts (the rim of the sealed-piston experiment)"),
    },
    "solver": {
        "integrator": Key("str", "newton", "time integrator", choices=("newton", "xpbd", "implicit", "symplectic")),
        "dt_s": _f(0.0, 0.0, 0.1, "step size; 0 picks the integrator's default (newton and xpbd 1/60 s: one frame; "
                   "symplectic 1/600 s with stable substeps; implicit 1/1000 s)"),
        "substeps": Key("int", 0, "xpbd: substeps per step (0 picks the default, "
                        f"{DEFAULT_SUBSTEPS['xpbd']}); the cost grows in proportion, the error falls about in "
                        "proportion", 0, 10000),
        "iterations": Key("int", 0, "xpbd: constraint passes per substep (0 picks the default, "
                          f"{DEFAULT_ITERATIONS['xpbd']}); each costs about one substep", 0, 1000),
        "newton_tolerance_m": _f(1e-3, 0.0, 0.01, "newton: a step has converged when the full Newton step moves no "
                                 "point further than this (and the contact sets hold); the cheapest within the "
                                 "accuracy criteria of docs/benchmarks.md", lo_open=True),
        "newton_max_iterations": Key("int", 100, "newton: iterations per step at most (counting those after a "
                                     "contact set changed); past it the step is counted in solver_failures", 1, 10000),
        "gravity_m_s2": _f(9.8, 0.0, 100.0, "gravitational acceleration G (thesis eq. 3.3)"),
        "cg_tolerance": _f(1e-4, 0.0, 0.1, "implicit: relative residual at which conjugate gradients stops", lo_open=True),
        "cg_max_iterations": Key("int", 1000, "implicit: iteration cap of conjugate gradients", 1, 100000),
        "max_substeps": Key("int", 2000, "symplectic: cap on the stable substeps taken per step", 1, 1000000),
    },
}

OBJECT_KEYS = {
    "none": set(),
    "plane": {"tilt_deg"},
    "sphere": {"radius_m", "center_m"},
    "box": {"size_m", "center_m"},
    "mesh": {"path", "scale", "center_m"},
}


def defaults() -> dict[str, dict[str, Any]]:
    """A fresh dictionary of every key at its default."""
    return {sec: {k: copy.deepcopy(key.default) for k, key in keys.items()} for sec, keys in SCHEMA.items()}


def _allowed(key: Key) -> str:
    if key.choices:
        return "one of " + ", ".join(repr(c) for c in key.choices)
    if key.kind in ("float", "int"):
        lo = "(" if key.lo_open else "["
        if key.kind == "int":
            return f"an integer in [{key.lo:g}, {key.hi:g}]"
        return f"a number in {lo}{key.lo:g}, {key.hi:g}]" + "".join(f" or {w!r}" for w in key.words)
    return {
        "str": "a string",
        "bool": "true or false",
        "vec3": "a list of three numbers",
        "points": "a list of [u, v] pairs with u, v in [0, 1]",
    }[key.kind]


def _check(name: str, key: Key, value: Any) -> Any:
    """Validate one value; return it normalised (ints as float where a float is wanted)."""

    def fail() -> SceneError:
        return SceneError(f"{name} = {value!r} is not allowed: expected {_allowed(key)}")

    if key.kind == "float":
        if isinstance(value, str) and value in key.words:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail()
        try:
            value = float(value)
        except OverflowError:
            raise fail() from None
        if math.isnan(value) or value > key.hi or value < key.lo or (key.lo_open and value <= key.lo):
            raise fail()
        if math.isinf(value) and not math.isinf(key.hi):
            raise fail()
        return value
    if key.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not key.lo <= value <= key.hi:
            raise fail()
        return value
    if key.kind == "str":
        if not isinstance(value, str) or (key.choices and value not in key.choices):
            raise fail()
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise fail()
        return value
    if key.kind == "vec3":
        ok = isinstance(value, list) and len(value) == 3
        ok = ok and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in value)
        try:
            ok = ok and all(math.isfinite(float(c)) for c in value)
        except OverflowError:
            ok = False
        if not ok:
            raise fail()
        return [float(c) for c in value]
    if key.kind == "points":
        if not isinstance(value, list):
            raise fail()
        out = []
        for p in value:
            ok = isinstance(p, list) and len(p) == 2
            ok = ok and all(isinstance(c, (int, float)) and not isinstance(c, bool) and 0.0 <= c <= 1.0 for c in p)
            if not ok:
                raise fail()
            out.append([float(p[0]), float(p[1])])
        return out
    raise AssertionError(key.kind)


def validate(raw: dict[str, Any], source: str = "scene") -> dict[str, dict[str, Any]]:
    """Check a (possibly partial) scene dictionary and fill in every default."""
    if not isinstance(raw, dict):
        raise SceneError(f"{source}: a scene is a TOML table, got {type(raw).__name__}")
    scene = defaults()
    for sec, table in raw.items():
        if sec not in SCHEMA:
            raise SceneError(f"{source}: unknown section [{sec}]; allowed: {', '.join(SCHEMA)}")
        if not isinstance(table, dict):
            raise SceneError(f"{source}: [{sec}] must be a table, got {table!r}")
        for k, value in table.items():
            if k not in SCHEMA[sec]:
                raise SceneError(f"{source}: unknown key {sec}.{k}; allowed in [{sec}]: {', '.join(SCHEMA[sec])}")
            scene[sec][k] = _check(f"{sec}.{k}", SCHEMA[sec][k], value)
    kind = scene["object"]["kind"]
    given_obj = set(raw.get("object", {})) - {"kind"}
    foreign = given_obj - OBJECT_KEYS[kind]
    if foreign:
        k = sorted(foreign)[0]
        allowed = ", ".join(sorted(OBJECT_KEYS[kind])) or "no other keys"
        raise SceneError(f"{source}: object.{k} does not apply to object.kind = {kind!r} (it takes {allowed})")
    if kind == "mesh" and not scene["object"]["path"]:
        raise SceneError(f"{source}: object.kind = 'mesh' needs object.path, the mesh file")
    c = scene["contact"]
    if c["lift_gap_m"] <= c["touch_gap_m"]:
        raise SceneError(
            f"{source}: contact.lift_gap_m = {c['lift_gap_m']!r} must exceed contact.touch_gap_m = {c['touch_gap_m']!r}"
        )
    cl = scene["cloth"]
    for prefix, table in (("cloth", cl), ("wet", scene["wet"])):
        if table["friction_kinetic"] > table["friction_static"]:
            raise SceneError(
                f"{source}: {prefix}.friction_kinetic = {table['friction_kinetic']!r} must not exceed "
                f"{prefix}.friction_static = {table['friction_static']!r}"
            )
    return scene


def split_assignment(text: str, flag: str, form: str, example: str,
                     error: type[SceneError] = SceneError) -> tuple[str, str]:
    """Split a ``SECTION.KEY=...`` flag value into the key and the text after ``=``; one line
    naming the flag (``--set``, ``--vary``) and the expected ``form`` otherwise."""
    if "=" not in text:
        raise error(f"{flag} {text!r}: expected {form}, e.g. {example}")
    name, value_text = text.split("=", 1)
    name = name.strip()
    if name.count(".") != 1:
        raise error(f"{flag} {text!r}: the key must be SECTION.KEY, e.g. cloth.wetness")
    return name, value_text


def parse_override(text: str) -> tuple[str, str, Any]:
    """Parse one ``--set section.key=VALUE`` (VALUE in TOML syntax)."""
    name, value_text = split_assignment(text, "--set", "SECTION.KEY=VALUE", "pull.height_m=0.1")
    sec, key = name.split(".")
    try:
        value = tomllib.loads(f"v = {value_text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        # A bare word is taken as a string: --set object.kind=sphere
        if re.fullmatch(r"[A-Za-z0-9_./~-]+", value_text.strip()):
            value = value_text.strip()
        else:
            raise SceneError(f"--set {text!r}: {value_text!r} is not a TOML value (strings in quotes, lists in [])") from None
    return sec, key, value


def scene_path(name_or_path: str | Path) -> Path:
    """Resolve a scene name (from assets/scenes) or a path to a file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return p
    candidate = SCENES_DIR / f"{p.stem if p.suffix == '.toml' else p.name}.toml"
    if candidate.is_file() and len(p.parts) == 1:
        return candidate
    if p.is_file():
        return p
    names = ", ".join(list_scenes())
    if len(p.parts) > 1 or p.suffix:  # given as a path: say so, and what is there instead
        folder = "this folder" if str(p.parent) == "." else repr(str(p.parent))
        where = f"no folder {folder}" if not p.parent.is_dir() else f"no {p.name!r} in {folder}"
        raise SceneError(f"scene file {str(name_or_path)!r} not found ({where}); "
                         f"a built-in scene is given by its name alone: {names}")
    raise SceneError(f"scene {str(name_or_path)!r} not found: it is neither a built-in scene ({names}) "
                     "nor a file in this folder")


def list_scenes() -> dict[str, str]:
    """Built-in scene names and their one-line descriptions."""
    out = {}
    for f in sorted(SCENES_DIR.glob("*.toml")):
        try:
            out[f.stem] = tomllib.loads(f.read_text()).get("scene", {}).get("description", "")
        except tomllib.TOMLDecodeError:
            out[f.stem] = "(unreadable)"
    return out


def load_scene(name_or_path: str | Path | None = None, overrides: dict[str, Any] | list[str] | None = None) -> dict:
    """Load a scene by name or path (or the defaults with None) and apply overrides.

    ``overrides`` is either a list of ``"section.key=VALUE"`` strings (as on the
    command line) or a dict ``{"section.key": value}``. The result carries the
    scene file's directory under ``["_dir"]`` for resolving relative mesh paths.
    """
    raw: dict[str, Any] = {}
    base_dir = Path.cwd()
    source = "scene"
    if name_or_path is not None:
        path = scene_path(name_or_path)
        source = str(path.name)
        try:
            raw = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{path}: not valid TOML: {e}") from None
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(f"{path}: cannot read the scene file: {e}") from None
        base_dir = path.parent
    items: list[tuple[str, str, Any]] = []
    if isinstance(overrides, dict):
        for name, value in overrides.items():
            if name.count(".") != 1:
                raise SceneError(f"override {name!r}: the key must be SECTION.KEY, e.g. cloth.wetness")
            sec, key = name.split(".")
            items.append((sec, key, value))
    else:
        items = [parse_override(t) for t in overrides or []]
    file_object = raw.get("object", {})
    file_kind = file_object.get("kind", SCHEMA["object"]["kind"].default) if isinstance(file_object, dict) else None
    if any(sec == "object" and key == "kind" and value != file_kind for sec, key, value in items):
        # Switching the object kind drops the file's keys for its old kind (not the overrides).
        raw["object"] = {}
    for sec, key, value in items:
        table = raw.setdefault(sec, {})
        if not isinstance(table, dict):
            raise SceneError(f"{source}: [{sec}] must be a table")
        table[key] = value
    scene = validate(raw, source)
    scene["_dir"] = str(base_dir)
    return scene


def describe_keys() -> str:
    """Every key with its default, range and meaning, as text."""
    lines = []
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, key in keys.items():
            lines.append(f"  {k:26s} default {key.default!r:14}  {_allowed(key)}: {key.doc}")
    return "\n".join(lines)
