"""Per-vertex colouring of the cloth: a colour map and the quantities the app can show."""

from __future__ import annotations

import math

import numpy as np

# Viridis at nine stops (dark blue, 0, to yellow, 1): perceptually uniform, readable in grey.
_STOPS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], float) / 255.0

CLOTH_RGB = (0.85, 0.55, 0.35)  # "none": one plain cloth colour
CONTACT_RGB = (0.20, 0.45, 0.85)  # touching the object
LIFTED_RGB = (0.95, 0.60, 0.15)  # lifted off it

MODES = ("pressure difference", "gap height", "contact / lifted", "none")


def colormap(t: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] (NaN and out-of-range clipped) to (N, 3) RGB floats."""
    t = np.clip(np.nan_to_num(np.asarray(t, float), nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    s = t * (len(_STOPS) - 1)
    i = np.minimum(s.astype(np.int64), len(_STOPS) - 2)
    f = (s - i)[:, None]
    return _STOPS[i] * (1.0 - f) + _STOPS[i + 1] * f


def colorbar_image(width: int = 256, height: int = 14) -> np.ndarray:
    """(height, width, 3) uint8 picture of the colour map, low values on the left."""
    row = (colormap(np.linspace(0.0, 1.0, width)) * 255 + 0.5).astype(np.uint8)
    return np.repeat(row[None], height, axis=0)


def nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= x (x > 0)."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * e >= x * (1 - 1e-12):
            return m * e
    return 10.0 * e


def vertex_colors(mode: str, values: np.ndarray | None, touching: np.ndarray | None, scale: tuple[float, float],
                  n: int) -> np.ndarray:
    """(n, 3) RGB floats for one colouring ``mode``.

    ``values`` is the scalar shown by the scalar modes (kPa for the pressure
    difference, mm for the gap height), mapped linearly from ``scale = (lo, hi)``
    to the colour map's ends.
    """
    if mode in ("pressure difference", "gap height") and values is not None:
        lo, hi = scale
        return colormap((np.asarray(values, float) - lo) / max(hi - lo, 1e-12))
    if mode == "contact / lifted" and touching is not None:
        return np.where(np.asarray(touching, bool)[:, None], CONTACT_RGB, LIFTED_RGB)
    return np.broadcast_to(np.asarray(CLOTH_RGB), (n, 3)).copy()
