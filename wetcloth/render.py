"""Headless rendering of the cloth and its object: matplotlib's Agg canvas, no display, no GPU.

A frame is an orthographic view from a fixed camera (elevation and azimuth, as
matplotlib's 3-D axes name them), drawn as a 2-D :class:`PolyCollection` in
depth order (the painter's algorithm): the cloth's triangles in the pressure
colours of :mod:`wetcloth.colour` (P - P_o, blue suction, white atmospheric;
each face the mean of its corners), the object's (table, sphere, box or mesh)
in grey, both times a Lambert term |n . l| from a fixed light plus an ambient
floor. The view is framed on the cloth: the region that holds every point of
the given frames (and the object's part near the cloth), so the cloth fills
the panel and panels that share a frame compare directly.

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas
directly (not pyplot): no global state, no backend selection, safe in worker
processes and threads. Everything returns PNG bytes; writing them (atomically)
is the caller's job.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import FuncNorm, LinearSegmentedColormap
from matplotlib.figure import Figure

from .colour import LABEL, STOPS, PressureScale, data_scale

CMAP = "wetcloth_pressure"  # wetcloth.colour.STOPS, registered with matplotlib under this name
LIGHT_DIR = np.array([-1.0, -0.3, 0.9]) / np.linalg.norm([-1.0, -0.3, 0.9])  # towards the light
AMBIENT = 0.45  # share of the colour a face turned away from the light keeps
OBJECT_RGB = (0.78, 0.68, 0.52)  # the object's colour, a light wood, on no colour map (the app draws it the same)
DPI = 100
TITLE_PX = 44  # the band above a panel that holds its two title lines
MARGIN = 0.03  # of the framed region's size, on each side


def _register_cmap():
    import matplotlib

    if CMAP not in matplotlib.colormaps:
        matplotlib.colormaps.register(LinearSegmentedColormap.from_list(CMAP, STOPS, N=1024), name=CMAP)
    return matplotlib.colormaps[CMAP]


_register_cmap()


@dataclass(frozen=True)
class Camera:
    """A fixed camera: elevation and azimuth in degrees; ``dist`` 1 frames the cloth tightly, 2 shows twice the width."""

    elev_deg: float = 28.0
    azim_deg: float = -60.0
    dist: float = 1.0

    @classmethod
    def parse(cls, text: str) -> "Camera":
        """``ELEV,AZIM[,DIST]`` as on the command line; raises ValueError with one line."""
        parts = [p.strip() for p in text.split(",")]
        allowed = "expected ELEV,AZIM[,DIST]: elevation in [-90, 90] deg, azimuth in [-360, 360] deg, distance in (0, 10]"
        if len(parts) not in (2, 3):
            raise ValueError(f"--camera {text!r} is not allowed: {allowed}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--camera {text!r} is not allowed: {allowed}") from None
        elev, azim = vals[0], vals[1]
        dist = vals[2] if len(vals) == 3 else 1.0
        if not (all(math.isfinite(v) for v in vals) and -90 <= elev <= 90 and -360 <= azim <= 360 and 0 < dist <= 10):
            raise ValueError(f"--camera {text!r} is not allowed: {allowed}")
        return cls(elev, azim, dist)

    def text(self) -> str:
        return f"{self.elev_deg:g},{self.azim_deg:g},{self.dist:g}"

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors of the view: screen right, screen up, and towards the eye (z up in the world)."""
        e, a = math.radians(self.elev_deg), math.radians(self.azim_deg)
        eye = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        right = np.array([-math.sin(a), math.cos(a), 0.0])
        up = np.cross(eye, right)
        return right, up, eye


# ---------------------------------------------------------------- colour scale and map


def _cmap():
    return _register_cmap()


def norm_for(scale: PressureScale) -> FuncNorm:
    """A matplotlib norm (kPa to [0, 1]) that places values as :meth:`PressureScale.position` does."""
    norm = FuncNorm((lambda v: scale.position(v), lambda p: scale.value(p)), vmin=-scale.limit_kpa,
                    vmax=scale.limit_kpa, clip=True)
    norm.wetcloth_scale = scale
    return norm


def scale_of(norm_or_scale) -> PressureScale:
    """The :class:`PressureScale` of a norm made by :func:`norm_for` (a plain symmetric norm: linear)."""
    if isinstance(norm_or_scale, PressureScale):
        return norm_or_scale
    scale = getattr(norm_or_scale, "wetcloth_scale", None)
    if scale is not None:
        return scale
    limit = max(abs(float(norm_or_scale.vmin)), abs(float(norm_or_scale.vmax)))
    return PressureScale(limit, limit, "given")


def pressure_norm(max_abs_dp_pa: float) -> FuncNorm:
    """A linear symmetric colour scale in kPa; at least +-0.1 kPa so a dry cloth is not all noise."""
    v = max(float(max_abs_dp_pa) / 1000.0, 0.1) if math.isfinite(max_abs_dp_pa) else 0.1
    return norm_for(PressureScale(v, v, "the data"))


def figure_norm(pressures_per_variant) -> FuncNorm:
    """The shared scale of figures that compare variants (:func:`wetcloth.colour.data_scale`)."""
    return norm_for(data_scale(pressures_per_variant))


# ---------------------------------------------------------------- geometry


def bounds_of(point_sets) -> np.ndarray:
    """(2, 3) lower and upper corner of a box holding every (N, 3) array given, padded a little."""
    pts = np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in point_sets])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return np.array([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = float(np.max(hi - lo)) or 1.0
    pad = 0.03 * span
    lo, hi = lo - pad, hi + pad
    # A flat cloth still gets some height, so the box (and the shading) is not degenerate.
    hi[2] = max(hi[2], lo[2] + 0.08 * span)
    return np.array([lo, hi])


def object_surface(model, *, around=None, max_edge_m: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Triangles (vertices in m, faces) that draw the model's object, or None for no object.

    Set back from the real surface by :func:`draw_clearance_m`, so the cloth lying on it (whose
    flat triangles cut chords through a curved surface) is never drawn behind it. A table is a
    square around ``around`` (a (2, 3) box; default 80 cm across the cloth's start centre).
    ``max_edge_m`` subdivides the faces (the figures' depth sort needs small faces).
    """
    import trimesh

    c = model.collider
    gap = draw_clearance_m(model)
    if c.kind == "none":
        return None
    if c.kind == "plane":
        o, eu, ev = c.frame(model.size_m)
        if around is not None:
            a = np.asarray(around, float)
            centre, half = 0.5 * (a[0] + a[1]), 0.5 * float(np.max(a[1] - a[0])) * 1.25
            o = o + ((centre - o) @ eu) * eu + ((centre - o) @ ev) * ev
        else:
            half = 0.4  # an 80 cm table around the 30 cm cloth
        k = max(1, int(math.ceil(2 * half / max_edge_m))) if max_edge_m else 1
        s = np.linspace(-half, half, k + 1)
        a, b = np.meshgrid(s, s, indexing="ij")
        v = o + a.reshape(-1, 1) * eu + b.reshape(-1, 1) * ev - gap * c.up
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        p = (i * (k + 1) + j).ravel()
        f = np.vstack([np.c_[p, p + k + 1, p + k + 2], np.c_[p, p + k + 2, p + 1]])
        return v, f
    if c.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=4, radius=c.radius - gap)
        v, f = np.asarray(m.vertices) + c.center, np.asarray(m.faces)
    elif c.kind == "box":
        m = trimesh.creation.box(extents=np.maximum(2 * c.half - 2 * gap, 1e-6))
        v, f = np.asarray(m.vertices) + c.center, np.asarray(m.faces)
    elif c.kind == "mesh":
        m = c.mesh
        v, f = np.asarray(m.vertices) - gap * np.asarray(m.vertex_normals), np.asarray(m.faces)
    else:
        return None
    if max_edge_m:
        v, f = trimesh.remesh.subdivide_to_size(v, f, max_edge=max_edge_m, max_iter=8)
    return np.asarray(v, float), np.asarray(f, np.int64)


def draw_clearance_m(model) -> float:
    """How far the drawn object sits inside the real one: 1 mm plus the sag of a cloth cell's diagonal over
    the object's curvature (h^2 / (4 R) for a sphere of radius R, h the grid spacing)."""
    c = model.collider
    h = float(model.spacing_m)
    if c.kind == "sphere":
        return 1e-3 + h * h / (4.0 * c.radius)
    if c.kind == "mesh":
        return 1e-3 + 0.1 * h
    return 1e-3


def view_frame(point_sets, camera: Camera) -> np.ndarray:
    """(4,) x_lo, x_hi, y_lo, y_hi of the view region that holds every point given, seen by ``camera``."""
    right, up, _ = camera.axes()
    pts = np.concatenate([np.asarray(p, float).reshape(-1, 3) for p in point_sets])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return np.array([-0.2, 0.2, -0.15, 0.15])
    sx, sy = pts @ right, pts @ up
    lo, hi = np.array([sx.min(), sy.min()]), np.array([sx.max(), sy.max()])
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * (1 + 2 * MARGIN)
    half = np.maximum(half, 0.01) * camera.dist
    return np.array([centre[0] - half[0], centre[0] + half[0], centre[1] - half[1], centre[1] + half[1]])


def framing_points(cloth_point_sets, objects=None) -> list[np.ndarray]:
    """The points a view is framed on: the cloth's, and the object's vertices near the cloth (a table's are not)."""
    pts = [np.asarray(p, float).reshape(-1, 3) for p in cloth_point_sets]
    if objects is not None and objects.get("kind") != "plane":
        box = bounds_of(pts)
        v = np.asarray(objects["vertices"], float)
        near = np.all((v >= box[0] - 0.02) & (v <= box[1] + 0.02), axis=1)
        pts.append(v[near])
    return pts


# ---------------------------------------------------------------- drawing


def _lambert(tri_xyz: np.ndarray) -> np.ndarray:
    n = np.cross(tri_xyz[:, 1] - tri_xyz[:, 0], tri_xyz[:, 2] - tri_xyz[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return AMBIENT + (1.0 - AMBIENT) * np.abs(n @ LIGHT_DIR)  # two-sided: the cloth has no inside


def shaded_colours(vertices: np.ndarray, triangles: np.ndarray, dp_pa: np.ndarray, norm, cmap) -> np.ndarray:
    """(T, 4) RGBA per triangle: colour map of the corners' mean P - P_o (kPa) times Lambert shading."""
    tri = np.asarray(vertices, float)[np.asarray(triangles)]  # (T, 3, 3)
    dp_kpa = np.nan_to_num(np.asarray(dp_pa, float)[triangles].mean(axis=1) / 1000.0)
    rgba = np.array(cmap(norm(dp_kpa)), float)
    rgba[:, :3] *= _lambert(tri)[:, None]
    return rgba


def draw_scene(ax, vertices, triangles, dp_pa, *, norm, camera: Camera, frame: np.ndarray, objects=None) -> None:
    """Draw the shaded cloth (and ``objects``: {"vertices", "faces"}) into a 2-D axes, framed on ``frame``."""
    right, up, eye = camera.axes()
    x = np.nan_to_num(np.asarray(vertices, float))
    tris = np.asarray(triangles)
    polys = [x[tris]]
    colours = [shaded_colours(x, tris, dp_pa, norm, _cmap())]
    depth = [x[tris].mean(axis=1) @ eye]
    if objects is not None and len(objects["faces"]):
        ov = np.asarray(objects["vertices"], float)
        of = np.asarray(objects["faces"])
        tri = ov[of]
        rgba = np.ones((len(of), 4))
        rgba[:, :3] = np.asarray(OBJECT_RGB) * _lambert(tri)[:, None]
        polys.append(tri)
        colours.append(rgba)
        # The object's faces sort as if a little further away than they are: a cloth lying on it is drawn
        # over it, whatever the two triangulations' centroids say; an object in front of the cloth still hides it.
        edge = float(np.max(np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1)))
        cell = float(np.median(np.linalg.norm(x[tris[:, 1]] - x[tris[:, 0]], axis=1))) if len(tris) else 0.0
        depth.append(tri.mean(axis=1) @ eye - 1.5 * max(edge, cell, 0.005))
    tri3 = np.concatenate(polys)
    order = np.argsort(np.concatenate(depth), kind="stable")  # far to near
    xy = np.stack([tri3 @ right, tri3 @ up], axis=-1)[order]
    rgba = np.concatenate(colours)[order]
    # Edges in the face colour hide the antialiasing seams between triangles.
    ax.add_collection(PolyCollection(xy, facecolors=rgba, edgecolors=rgba, linewidths=0.3))
    x0, x1, y0, y1 = _fit_aspect(frame, ax)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()


def _fit_aspect(frame, ax) -> tuple[float, float, float, float]:
    """``frame`` grown about its centre to the axes' shape in pixels, so that one metre is as long across as up."""
    fig = ax.get_figure()
    pos = ax.get_position()
    w_px, h_px = pos.width * fig.get_figwidth(), pos.height * fig.get_figheight()
    x0, x1, y0, y1 = (float(v) for v in frame)
    cx, cy, hw, hh = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)
    if hw / hh < w_px / h_px:
        hw = hh * w_px / h_px
    else:
        hh = hw * h_px / w_px
    return cx - hw, cx + hw, cy - hh, cy + hh


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    FigureCanvasAgg(fig)
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _colorbar(fig, cax, norm, orientation: str = "vertical", label: str = LABEL):
    scale = scale_of(norm)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=_cmap()), cax=cax, orientation=orientation)
    cb.set_ticks(scale.ticks_kpa())
    cb.set_ticklabels([_tick_text(t) for t in scale.ticks_kpa()])
    cb.set_label(label, fontsize=9)
    cb.ax.tick_params(labelsize=8)
    return cb


def _tick_text(v: float) -> str:
    return "0" if v == 0 else f"{v:+.3g}".replace("-", "−")


def render_frame(vertices, triangles, dp_pa, *, camera: Camera = Camera(), box=None, norm=None, title: str = "",
                 size_px: tuple[int, int] = (800, 600), objects=None, frame=None) -> bytes:
    """One shaded frame with its colour bar, as PNG bytes.

    ``frame`` (see :func:`view_frame`) is the view region, shared by the frames of one run; by default
    the one that holds this cloth (or the 8 corners of ``box``). ``title`` takes one or two lines, in a
    band of its own above the picture.
    """
    vertices = np.asarray(vertices, float)
    if frame is None:
        pts = [vertices] if box is None else [_corners(box)]
        frame = view_frame(framing_points(pts, objects), camera)
    norm = pressure_norm(np.nanmax(np.abs(dp_pa)) if len(dp_pa) else 0.0) if norm is None else norm
    w, h = size_px
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    top = 1.0 - (TITLE_PX + 8) / h
    ax = fig.add_axes((0.01, 0.02, 0.80, top - 0.02))
    draw_scene(ax, vertices, triangles, dp_pa, norm=norm, camera=camera, frame=frame, objects=objects)
    if title:
        fig.text(0.41, 1.0 - 6 / h, title, ha="center", va="top", fontsize=10)
    cax = fig.add_axes((0.85, 0.15, 0.025, top - 0.25))
    _colorbar(fig, cax, norm)
    return png_bytes(fig)


def _corners(box) -> np.ndarray:
    b = np.asarray(box, float)
    return np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


PANEL_PX = (360, 280)
BAR_PX = 130


def comparison_figure(panels: list[list[dict]], *, camera: Camera, box=None, norm, objects=None, frame=None) -> bytes:
    """A grid of cloths, ``panels[row][col]`` = {"x": (N,3), "triangles": (T,3), "dp_pa": (N,), "title": str}.

    Every panel has the same camera, view region and colour scale, so rows compare directly; the
    region holds every panel's cloth (``frame`` overrides it; ``box`` is not used for framing) and
    ``objects`` (or a panel's own "objects") is drawn under each. The figure is exactly
    ``cols * PANEL_PX[0] + BAR_PX`` wide and ``rows * PANEL_PX[1]`` high; each panel's title sits in
    the top TITLE_PX of its cell.
    """
    rows, cols = len(panels), max(len(r) for r in panels)
    w_px, h_px = cols * PANEL_PX[0] + BAR_PX, rows * PANEL_PX[1]
    fig = Figure(figsize=(w_px / DPI, h_px / DPI), dpi=DPI)
    if frame is None:
        pts = framing_points([p["x"] for row in panels for p in row], objects)
        frame = view_frame(pts, camera)
    for i, row in enumerate(panels):
        for j, p in enumerate(row):
            # Axes placed by hand in figure fractions, so each panel is one cell of a known pixel grid.
            left = (j * PANEL_PX[0] + 4) / w_px
            bottom = ((rows - 1 - i) * PANEL_PX[1] + 4) / h_px
            ax = fig.add_axes((left, bottom, (PANEL_PX[0] - 8) / w_px, (PANEL_PX[1] - TITLE_PX - 8) / h_px))
            draw_scene(ax, p["x"], p["triangles"], p["dp_pa"], norm=norm, camera=camera, frame=frame,
                       objects=p.get("objects", objects))
            if p.get("title"):
                fig.text((j + 0.5) * PANEL_PX[0] / w_px, ((rows - i) * PANEL_PX[1] - 4) / h_px, p["title"],
                         ha="center", va="top", fontsize=9)
    bar_h = min(0.7, max(0.3, 1.0 - 2 * 50 / h_px))
    cax = fig.add_axes(((cols * PANEL_PX[0] + 0.12 * BAR_PX) / w_px, 0.5 - bar_h / 2, 0.12 * BAR_PX / w_px, bar_h))
    _colorbar(fig, cax, norm)
    return png_bytes(fig)


def colorbar_image(norm_or_scale, width_px: int = 300, height_px: int = 64) -> np.ndarray:
    """(H, W, 3) uint8 picture of a horizontal colour bar with its ticks and :data:`LABEL` (the app's legend)."""
    scale = scale_of(norm_or_scale)
    norm = norm_for(scale)
    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    cax = fig.add_axes((0.04, 0.62, 0.92, 0.3))
    cb = _colorbar(fig, cax, norm, orientation="horizontal")
    cb.set_label(LABEL, fontsize=7)
    cb.ax.tick_params(labelsize=7, pad=1)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


# ---------------------------------------------------------------- words on figures

# Plain names of the scene keys a sweep varies: (label, unit shown, factor from the key's unit).
KEY_LABELS = {
    "air.initial_volume_cm3": ("Trapped air", "cm³", 1.0),
    "air.entry_pressure_pa": ("Entry pressure", "kPa", 1e-3),
    "air.leak_conductance": ("Leak conductance", "m³/(s Pa)", 1.0),
    "air.atmospheric_pressure_pa": ("Outside pressure", "kPa", 1e-3),
    "cloth.wetness": ("Wetness", "", 1.0),
    "cloth.resolution": ("Resolution", "points per side", 1.0),
    "cloth.size_m": ("Cloth size", "cm", 100.0),
    "cloth.areal_density_kg_m2": ("Areal density", "g/m²", 1000.0),
    "cloth.stretch_stiffness_n_m": ("Stretch stiffness", "N/m", 1.0),
    "cloth.bending_rigidity_nm": ("Bending rigidity", "N m", 1.0),
    "pull.height_m": ("Pull height", "cm", 100.0),
    "pull.speed_m_s": ("Pull speed", "cm/s", 100.0),
    "pull.radius_m": ("Fingertip radius", "cm", 100.0),
    "pull.points": ("Pinches", "", 1.0),
    "pull.grip": ("Grip", "", 1.0),
    "object.kind": ("Object", "", 1.0),
    "object.radius_m": ("Sphere radius", "cm", 100.0),
    "object.tilt_deg": ("Tilt", "°", 1.0),
    "solver.integrator": ("Integrator", "", 1.0),
    "solver.dt_s": ("Time step", "ms", 1000.0),
    "solver.substeps": ("Substeps", "", 1.0),
    "solver.iterations": ("Passes per substep", "", 1.0),
}
_UNIT_SUFFIXES = (("_cm3", "cm³"), ("_cm2", "cm²"), ("_m_s2", "m/s²"), ("_m_s", "m/s"), ("_kg_m2", "kg/m²"),
                  ("_n_m", "N/m"), ("_pa", "Pa"), ("_deg", "°"), ("_m", "m"), ("_s", "s"), ("_n", "N"))


def key_label(key: str) -> tuple[str, str, float]:
    """(plain name, unit, factor) of a scene key: from :data:`KEY_LABELS`, else read off the key's name."""
    if key in KEY_LABELS:
        return KEY_LABELS[key]
    name = key.split(".", 1)[-1]
    unit = ""
    for suffix, text in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            name, unit = name[: -len(suffix)], text
            break
    return name.replace("_", " ").capitalize(), unit, 1.0


def value_label(key: str, value) -> str:
    """``"Trapped air: 400 cm³"`` for ``("air.initial_volume_cm3", 400.0)``: what a figure's title says."""
    name, unit, factor = key_label(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        text = ", ".join(f"({a:g}, {b:g})" for a, b in value) if key == "pull.points" else str(value)
    else:
        text = f"{float(value) * factor:.4g}"
    return f"{name}: {text}" + (f" {unit}" if unit else "")


def time_text(t_s: float) -> str:
    """A time for people: to the hundredth of a second (never 1.4999999999999996)."""
    t = float(t_s)
    return f"{0.0 if abs(t) < 0.005 else t:.2f} s"


def curves_figure(series: list[dict], *, x_key: str, title: str = "", caption: str = "") -> bytes:
    """Gap volume, pocket pressure P - P_o and pull force against ``x_key`` ("pull_height_m" or "t_s"), a line per variant.

    ``series`` items: {"label": str, "rows": [summary dicts], "atmospheric_pressure_pa": float}. ``title``
    goes above the three plots and ``caption`` (a line or two) under the legend.
    """
    fig = Figure(figsize=(13, 4.8), dpi=DPI)
    axes = fig.subplots(1, 3)
    xlabel = {"pull_height_m": "pull height (cm)", "t_s": "time since the start (s)"}[x_key]
    xscale = 100.0 if x_key == "pull_height_m" else 1.0
    specs = [
        ("gap_volume_cm3", 1.0, "gap volume (cm³)"),
        ("pocket_pressure_pa", 1e-3, "pocket pressure P − P_o (kPa)"),
        ("pull_force_n", 1.0, "pull force (N)"),
    ]
    for ax, (key, scale, ylabel) in zip(axes, specs):
        for s in series:
            rows = s["rows"]
            x = np.array([_num(r.get(x_key)) for r in rows]) * xscale
            if x_key == "t_s" and len(x):
                x = x - x[0]
            y = np.array([_num(r.get(key)) for r in rows])
            if key == "pocket_pressure_pa":
                y = y - s["atmospheric_pressure_pa"]
            ax.plot(x, y * scale, label=s["label"], lw=1.4)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    legend_rows = (len(labels) + 3) // 4 if handles else 0
    caption_lines = caption.count("\n") + 1 if caption else 0
    bottom_px = 58 + 20 * legend_rows + 16 * caption_lines
    h_px = 4.8 * DPI
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=9, frameon=False,
                   bbox_to_anchor=(0.5, (6 + 16 * caption_lines) / h_px))
    if caption:
        fig.text(0.5, 6 / h_px, caption, ha="center", va="bottom", fontsize=9, color="0.25")
    if title:
        fig.suptitle(title, fontsize=12, y=1.0 - 8 / h_px, va="top")
    fig.subplots_adjust(left=0.06, right=0.99, top=1.0 - (42 if title else 12) / h_px, wspace=0.3,
                        bottom=bottom_px / h_px)
    return png_bytes(fig)


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _benchmark(resolutions=(30, 50), repeats: int = 5) -> None:
    """``python -m wetcloth.render [N ...]``: seconds per rendered 800 x 600 PNG frame at each cloth resolution.

    The cloth is a one-pinch tent after 0.2 s of simulation (real relief and colours) on its table. The
    resolutions take turns, repeat after repeat, so a busy machine disturbs them alike.
    """
    import time

    from .colour import pressure_on_cloth_pa, scene_scale
    from .simulation import Simulation

    cloths = {}
    for n in resolutions:
        sim = Simulation.from_scene("thesis_one_pinch_400cm3", {"cloth.resolution": n})
        sim.advance(0.2, record=False)
        x, tris = sim.mesh()
        v, f = object_surface(sim.model, around=bounds_of([x]), max_edge_m=2 * sim.model.spacing_m)
        cloths[n] = dict(vertices=x, triangles=tris, dp_pa=pressure_on_cloth_pa(sim.model, sim.state),
                         norm=norm_for(scene_scale(sim.model)), objects={"vertices": v, "faces": f, "kind": "plane"})
        render_frame(**cloths[n])  # warm-up: fonts, colour maps
    times = {n: [] for n in resolutions}
    for _ in range(repeats):
        for n in resolutions:
            t0 = time.perf_counter()
            render_frame(**cloths[n], title="benchmark")
            times[n].append(time.perf_counter() - t0)
    print(f"| resolution | triangles | s per frame, best of {repeats} | median |")
    print("|---|---|---|---|")
    for n in resolutions:
        t = sorted(times[n])
        print(f"| {n} | {len(cloths[n]['triangles'])} | {t[0]:.3f} | {t[len(t) // 2]:.3f} |")


if __name__ == "__main__":
    import sys

    _benchmark(tuple(int(a) for a in sys.argv[1:]) or (30, 50))
