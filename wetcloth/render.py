"""Headless rendering of the cloth: matplotlib's Agg canvas, no display, no GPU.

A frame is a shaded :class:`~mpl_toolkits.mplot3d.art3d.Poly3DCollection` of
the cloth's triangles: each face's colour is the pressure colour map of the
mean P_in - P_o of its corners (kPa, a diverging map centred on zero, with a
colour bar) times a Lambert term |n . l| from a fixed light direction, plus an
ambient floor so faces turned away from the light stay readable.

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
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

CMAP = "coolwarm"  # blue: suction (P_in < P_o), red: overpressure
LIGHT_DIR = np.array([-1.0, -0.3, 0.9]) / np.linalg.norm([-1.0, -0.3, 0.9])  # towards the light
AMBIENT = 0.3  # share of the colour a face turned away from the light keeps
DPI = 100
ZOOM = 1.0  # matplotlib fits the whole box in the axes at 1; more clips the cloth's corners


@dataclass(frozen=True)
class Camera:
    """A fixed camera: elevation and azimuth in degrees, distance relative to matplotlib's default (1)."""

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


def shaded_colours(vertices: np.ndarray, triangles: np.ndarray, dp_pa: np.ndarray, norm: Normalize, cmap) -> np.ndarray:
    """(T, 4) RGBA per triangle: colour map of the corners' mean pressure difference times Lambert shading."""
    tri = vertices[triangles]  # (T, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    lambert = np.abs(n @ LIGHT_DIR)  # two-sided: the cloth has no inside
    shade = AMBIENT + (1.0 - AMBIENT) * lambert
    dp_kpa = np.nan_to_num(np.asarray(dp_pa, float)[triangles].mean(axis=1) / 1000.0)
    rgba = cmap(norm(dp_kpa))
    rgba[:, :3] *= shade[:, None]
    return rgba


def draw_cloth(ax, vertices, triangles, dp_pa, *, norm: Normalize, camera: Camera, box: np.ndarray, title: str = "") -> None:
    """Draw one shaded cloth into a 3-D axes with a fixed camera and box."""
    vertices = np.nan_to_num(np.asarray(vertices, float))
    triangles = np.asarray(triangles)
    colours = shaded_colours(vertices, triangles, dp_pa, norm, _cmap())
    # Edges in the face colour hide the antialiasing seams between triangles.
    poly = Poly3DCollection(vertices[triangles], facecolors=colours, edgecolors=colours, linewidths=0.3)
    ax.add_collection3d(poly)
    ax.set_xlim(box[0, 0], box[1, 0])
    ax.set_ylim(box[0, 1], box[1, 1])
    ax.set_zlim(box[0, 2], box[1, 2])
    ax.set_box_aspect(tuple(box[1] - box[0]), zoom=ZOOM / camera.dist)  # true proportions: heights to scale
    ax.view_init(elev=camera.elev_deg, azim=camera.azim_deg)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)


def _cmap():
    import matplotlib

    return matplotlib.colormaps[CMAP]


def pressure_norm(max_abs_dp_pa: float) -> Normalize:
    """A symmetric colour scale in kPa; at least +-0.1 kPa so a dry cloth is not all noise."""
    v = max(float(max_abs_dp_pa) / 1000.0, 0.1) if math.isfinite(max_abs_dp_pa) else 0.1
    return Normalize(-v, v)


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    FigureCanvasAgg(fig)
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def render_frame(vertices, triangles, dp_pa, *, camera: Camera = Camera(), box=None, norm: Normalize | None = None,
                 title: str = "", size_px: tuple[int, int] = (800, 600)) -> bytes:
    """One shaded frame with its colour bar, as PNG bytes."""
    vertices = np.asarray(vertices, float)
    box = bounds_of([vertices]) if box is None else np.asarray(box, float)
    norm = pressure_norm(np.nanmax(np.abs(dp_pa)) if len(dp_pa) else 0.0) if norm is None else norm
    fig = Figure(figsize=(size_px[0] / DPI, size_px[1] / DPI), dpi=DPI)
    ax = fig.add_axes((0.0, 0.0, 0.85, 0.95), projection="3d")
    draw_cloth(ax, vertices, triangles, dp_pa, norm=norm, camera=camera, box=box, title=title)
    cax = fig.add_axes((0.87, 0.2, 0.025, 0.6))
    fig.colorbar(ScalarMappable(norm=norm, cmap=_cmap()), cax=cax).set_label("P_in - P_o (kPa)")
    return png_bytes(fig)


PANEL_PX = (360, 280)


def comparison_figure(panels: list[list[dict]], *, camera: Camera, box, norm: Normalize) -> bytes:
    """A grid of cloths, ``panels[row][col]`` = {"x": (N,3), "triangles": (T,3), "dp_pa": (N,), "title": str}.

    Every panel has the same camera, box and colour scale, so rows compare directly.
    The figure is exactly ``cols * PANEL_PX[0] + colour bar`` wide and ``rows * PANEL_PX[1]`` high.
    """
    rows, cols = len(panels), max(len(r) for r in panels)
    bar_px = 110
    w_px, h_px = cols * PANEL_PX[0] + bar_px, rows * PANEL_PX[1]
    fig = Figure(figsize=(w_px / DPI, h_px / DPI), dpi=DPI)
    plot_w = cols * PANEL_PX[0] / w_px
    axes = []
    for i, row in enumerate(panels):
        for j, p in enumerate(row):
            # Axes placed by hand in figure fractions, so each panel is one cell of a known pixel grid.
            left = j * PANEL_PX[0] / w_px
            bottom = 1.0 - (i + 1) / rows
            ax = fig.add_axes((left, bottom, PANEL_PX[0] / w_px, 0.84 / rows), projection="3d")  # room for the title
            draw_cloth(ax, p["x"], p["triangles"], p["dp_pa"], norm=norm, camera=camera, box=box, title=p["title"])
            axes.append(ax)
    cax = fig.add_axes((plot_w + 0.15 * bar_px / w_px, 0.15, 0.18 * bar_px / w_px, 0.7))
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=_cmap()), cax=cax)
    cb.set_label("P_in - P_o (kPa)")
    return png_bytes(fig)


def curves_figure(series: list[dict], *, x_key: str) -> bytes:
    """Gap volume, pocket gauge pressure and pull force against ``x_key`` ("pull_height_m" or "t_s"), a line per variant.

    ``series`` items: {"label": str, "rows": [summary dicts], "atmospheric_pressure_pa": float}.
    """
    fig = Figure(figsize=(13, 4.2), dpi=DPI)
    axes = fig.subplots(1, 3)
    xlabel = {"pull_height_m": "pull height (cm)", "t_s": "time (s)"}[x_key]
    xscale = 100.0 if x_key == "pull_height_m" else 1.0
    specs = [
        ("gap_volume_cm3", 1.0, 0.0, "gap volume (cm³)"),
        ("pocket_pressure_pa", 1e-3, None, "pocket pressure P - P_o (kPa)"),
        ("pull_force_n", 1.0, 0.0, "pull force (N)"),
    ]
    for ax, (key, scale, _, ylabel) in zip(axes, specs):
        for s in series:
            rows = s["rows"]
            x = np.array([_num(r.get(x_key)) for r in rows]) * xscale
            y = np.array([_num(r.get(key)) for r in rows])
            if key == "pocket_pressure_pa":
                y = y - s["atmospheric_pressure_pa"]
            ax.plot(x, y * scale, label=s["label"], lw=1.4)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.06, right=0.99, top=0.95, wspace=0.3,
                        bottom=0.16 + 0.045 * ((len(labels) + 3) // 4 if handles else 0))
    return png_bytes(fig)


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _benchmark(resolutions=(30, 50), repeats: int = 5) -> None:
    """``python -m wetcloth.render [N ...]``: seconds per rendered 800 x 600 PNG frame at each cloth resolution.

    The cloth is a one-pinch tent after 0.2 s of simulation (real relief and colours). The
    resolutions take turns, repeat after repeat, so a busy machine disturbs them alike.
    """
    import time

    from .simulation import Simulation

    cloths = {}
    for n in resolutions:
        sim = Simulation.from_scene("thesis_one_pinch_400cm3", {"cloth.resolution": n})
        sim.advance(0.2, record=False)
        cloths[n] = (*sim.mesh(), sim.pressure_difference_pa())
        render_frame(*cloths[n])  # warm-up: fonts, colour maps
    times = {n: [] for n in resolutions}
    for _ in range(repeats):
        for n in resolutions:
            t0 = time.perf_counter()
            render_frame(*cloths[n], title="benchmark")
            times[n].append(time.perf_counter() - t0)
    print(f"| resolution | triangles | s per frame, best of {repeats} | median |")
    print("|---|---|---|---|")
    for n in resolutions:
        t = sorted(times[n])
        print(f"| {n} | {len(cloths[n][1])} | {t[0]:.3f} | {t[len(t) // 2]:.3f} |")


if __name__ == "__main__":
    import sys

    _benchmark(tuple(int(a) for a in sys.argv[1:]) or (30, 50))
