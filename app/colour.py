"""Per-vertex colouring of the cloth in the app: the quantities it can show and their colours.

The pressure is wetcloth's one convention (:mod:`wetcloth.colour`: P - P_o on the
cloth, blue suction, white atmospheric, red overpressure, a scale fixed for the
run), the same as `wetcloth record`'s frames and figures. The gap height uses a
sequential map (viridis) on a scale fixed from the scene's pull height.
"""

from __future__ import annotations

import numpy as np

from wetcloth.colour import PressureScale

# Viridis at nine stops (dark blue, 0, to yellow, 1): perceptually uniform, readable in grey.
_STOPS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], float) / 255.0

CLOTH_RGB = (0.85, 0.55, 0.35)  # "none": one plain cloth colour
CONTACT_RGB = (0.20, 0.45, 0.85)  # touching the object
LIFTED_RGB = (0.95, 0.60, 0.15)  # lifted off it

MODES = ("pressure P − P_o", "gap height", "contact / lifted", "none")
# The pressure scale: the scene's (wetcloth.colour.scene_scale) or a fixed one the user picks.
PRESSURE_SCALES = ("from the scene", "±0.5 kPa", "±1 kPa", "±2 kPa", "±5 kPa", "±10 kPa", "±20 kPa", "±50 kPa",
                   "±101.325 kPa (vacuum)")


def pressure_scale(choice: str, scene: PressureScale) -> PressureScale:
    """The scale a ``PRESSURE_SCALES`` choice stands for (``scene`` for the first)."""
    if choice == PRESSURE_SCALES[0]:
        return scene
    if choice not in PRESSURE_SCALES:
        raise ValueError(f"pressure scale = {choice!r} is not allowed: expected one of "
                         + ", ".join(repr(c) for c in PRESSURE_SCALES))
    limit = float(choice.lstrip("±").split()[0])
    return PressureScale(limit, limit, "your choice of scale")


def gap_scale_mm(pull_height_m: float) -> float:
    """The gap height's fixed scale (mm): the scene's pull height, at least 1 cm."""
    return max(10.0, round(float(pull_height_m) * 1000.0))


def colormap(t: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] (NaN and out-of-range clipped) to (N, 3) viridis RGB floats."""
    t = np.clip(np.nan_to_num(np.asarray(t, float), nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    s = t * (len(_STOPS) - 1)
    i = np.minimum(s.astype(np.int64), len(_STOPS) - 2)
    f = (s - i)[:, None]
    return _STOPS[i] * (1.0 - f) + _STOPS[i + 1] * f


def colorbar_image(width: int = 256, height: int = 14) -> np.ndarray:
    """(height, width, 3) uint8 picture of the gap height's map, low values on the left."""
    row = (colormap(np.linspace(0.0, 1.0, width)) * 255 + 0.5).astype(np.uint8)
    return np.repeat(row[None], height, axis=0)


def vertex_colors(mode: str, *, pressure_pa: np.ndarray | None = None, scale: PressureScale | None = None,
                  gap_mm: np.ndarray | None = None, gap_max_mm: float = 10.0, touching: np.ndarray | None = None,
                  n: int) -> np.ndarray:
    """(n, 3) sRGB floats for one colouring ``mode``."""
    if mode == MODES[0] and pressure_pa is not None and scale is not None:
        return scale.rgb(pressure_pa)
    if mode == "gap height" and gap_mm is not None:
        return colormap(np.asarray(gap_mm, float) / max(gap_max_mm, 1e-12))
    if mode == "contact / lifted" and touching is not None:
        return np.where(np.asarray(touching, bool)[:, None], CONTACT_RGB, LIFTED_RGB)
    return np.broadcast_to(np.asarray(CLOTH_RGB), (n, 3)).copy()
