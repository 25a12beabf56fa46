"""The pressure colour convention, in one place: what the app, `wetcloth record` and the README's figures show.

- **Quantity**: P - P_o on the cloth, in kPa, negative under suction: the pressure of
  the sealed pocket under a point minus the outside pressure, over the share of the
  cloth's area around the point that the pocket's air loads (:func:`pressure_on_cloth_pa`).
  Where the air presses on the whole of a point's triangles this is the pocket's
  P - P_o; off sealed pockets it is 0; at a rim, where the wet rim's water fills the
  thinnest gaps and the air loads only part of a triangle (the force's own rule,
  ``wetcloth/forces/pressure.py``, its module doc's point 7), it is that part's share.
- **Map**: one diverging map (:data:`STOPS`: ColorBrewer's RdBu with a pure white
  centre): blue is suction, white is atmospheric pressure, red is overpressure.
- **Legend**: :data:`LABEL` on every colour bar, :func:`legend_line` in words.
- **Scale**: symmetric, -limit to +limit. For a live run it is fixed from the scene
  and never re-scaled by what was seen (:func:`scene_scale`); a figure drawn after
  its runs takes it from the data of all of them (:func:`data_scale`). Past
  ``linear_kpa`` it is logarithmic, so a near vacuum and a dome's few hundred pascals
  show in one picture; a flat cloth at atmospheric pressure is always white.

Only NumPy here: the app (no matplotlib) and :mod:`wetcloth.render` (matplotlib) both
colour through :meth:`PressureScale.rgb`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# ColorBrewer RdBu (11 classes), suction (blue) first, its centre made pure white: a cloth at
# atmospheric pressure is white in the app and in every figure.
STOPS = np.array([
    [5, 48, 97], [33, 102, 172], [67, 147, 195], [146, 197, 222], [209, 229, 240], [255, 255, 255],
    [253, 219, 199], [244, 165, 130], [214, 96, 77], [178, 24, 43], [103, 0, 31]], float) / 255.0
SUCTION_RGB = tuple(STOPS[1])  # the colour of strong suction (for tests and docs)
LABEL = "P − P_o (kPa), suction < 0"  # on every colour bar: the app's, the frames', the figures'
DEFAULT_LIMIT_KPA = 1.0  # a scene without sealed air: every point reads 0
LINEAR_KPA_UNCAPPED = 0.1  # a sealed scene without an entry pressure: linear to 0.1 kPa, logarithmic to vacuum


def map_rgb(t: np.ndarray) -> np.ndarray:
    """(N,) positions in [-1, 1] (clipped; NaN is 0) to (N, 3) sRGB floats in [0, 1]; 0 is white."""
    t = np.clip(np.nan_to_num(np.asarray(t, float).reshape(-1), nan=0.0, posinf=1.0, neginf=-1.0), -1.0, 1.0)
    s = (t + 1.0) * 0.5 * (len(STOPS) - 1)
    i = np.minimum(s.astype(np.int64), len(STOPS) - 2)
    f = (s - i)[:, None]
    return STOPS[i] * (1.0 - f) + STOPS[i + 1] * f


@dataclass(frozen=True)
class PressureScale:
    """A symmetric scale from -``limit_kpa`` to +``limit_kpa``, linear within ±``linear_kpa`` and
    logarithmic beyond (linear throughout when ``linear_kpa >= limit_kpa``); ``source`` says where
    the limit came from (shown in the app's legend)."""

    limit_kpa: float
    linear_kpa: float
    source: str = ""

    def __post_init__(self):
        for name in ("limit_kpa", "linear_kpa"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"pressure scale {name} = {v!r} is not allowed: expected a finite number > 0 (kPa)")

    @property
    def linear(self) -> bool:
        return self.linear_kpa >= self.limit_kpa

    def _f(self, a: np.ndarray) -> np.ndarray:
        """The transform of |v| (kPa): a / linear below linear, 1 + ln(a / linear) above (continuous, with its slope)."""
        lin = min(self.linear_kpa, self.limit_kpa)
        a = np.asarray(a, float)
        return np.where(a <= lin, a / lin, 1.0 + np.log(np.maximum(a, lin) / lin))

    def position(self, values_kpa) -> np.ndarray:
        """Where each value sits on the colour map, in [-1, 1] (beyond the limit: clipped to the end colour)."""
        v = np.nan_to_num(np.asarray(values_kpa, float), nan=0.0, posinf=self.limit_kpa, neginf=-self.limit_kpa)
        v = np.clip(v, -self.limit_kpa, self.limit_kpa)
        return np.sign(v) * self._f(np.abs(v)) / float(self._f(self.limit_kpa))

    def value(self, position) -> np.ndarray:
        """The inverse of :meth:`position` (kPa), for colour-bar axes."""
        p = np.clip(np.asarray(position, float), -1.0, 1.0)
        lin = min(self.linear_kpa, self.limit_kpa)
        f = np.abs(p) * float(self._f(self.limit_kpa))
        return np.sign(p) * np.where(f <= 1.0, f * lin, lin * np.exp(f - 1.0))

    def rgb(self, values_pa) -> np.ndarray:
        """(N, 3) sRGB floats of pressures in Pa."""
        return map_rgb(self.position(np.asarray(values_pa, float) / 1000.0))

    def ticks_kpa(self) -> list[float]:
        """Colour-bar ticks: 0 and the ends, and between them round values (linear) or the linear part's
        end and the decades (logarithmic), none crowding an end."""
        L = self.limit_kpa
        if self.linear:
            step = nice_down(L / 2.0)
            inner = [k * step for k in range(1, int(L / step) + 1) if k * step < L - 0.6 * step]
        else:
            lin = self.linear_kpa
            inner = [lin] + [10.0 ** k for k in range(math.ceil(math.log10(lin)), math.floor(math.log10(L)) + 1)
                             if 2.5 * lin < 10.0 ** k < L / 2.5]
        pos = sorted(set(round(h, 12) for h in inner if 0 < h < L)) + [L]
        return [-p for p in reversed(pos)] + [0.0] + pos

    def range_text(self) -> str:
        text = f"±{kpa_text(self.limit_kpa)} kPa"
        return text if self.linear else f"{text}, linear to ±{kpa_text(self.linear_kpa)} kPa and logarithmic beyond"


def kpa_text(v: float) -> str:
    """A pressure in kPa for people: 3 significant digits, no trailing zeros."""
    return f"{float(v):.3g}"


def nice_up(x: float) -> float:
    """``x`` rounded up to two significant digits (0.663 -> 0.67, 101.3 -> 110); 1 for nothing usable."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / e * (1 - 1e-12)) * e


def nice_down(x: float) -> float:
    """``x`` rounded down to one of 1, 2, 5 times a power of ten."""
    e = 10.0 ** math.floor(math.log10(x))
    return max(m * e for m in (1.0, 2.0, 5.0) if m * e <= x * (1 + 1e-12))


def scene_scale(model, limit_kpa: float | None = None) -> PressureScale:
    """The scale a live run keeps from start to end, from the scene (or the user's ``limit_kpa``).

    The capillary entry pressure (``air.entry_pressure_pa``) bounds the suction when it is finite;
    a sealed scene without one can reach a vacuum, so its scale runs to P_o, logarithmic past
    0.1 kPa (a dome's hundreds of pascals stay visible); a scene without sealed air shows 0 everywhere.
    Raises ValueError naming the setting for a limit that is not a finite number > 0.
    """
    if limit_kpa is not None:
        if isinstance(limit_kpa, bool) or not isinstance(limit_kpa, (int, float)) or not (
                math.isfinite(limit_kpa) and limit_kpa > 0):
            raise ValueError(f"pressure scale = {limit_kpa!r} kPa is not allowed: expected a finite number > 0")
        return PressureScale(float(limit_kpa), float(limit_kpa), "set by hand")
    if not model.has("air"):
        return PressureScale(DEFAULT_LIMIT_KPA, DEFAULT_LIMIT_KPA, "no sealed air in this scene")
    entry = float(model.entry_pressure_pa)
    if math.isfinite(entry) and entry > 0:
        return PressureScale(entry / 1000.0, entry / 1000.0, "the scene's entry pressure")
    p_o = float(model.atmospheric_pressure_pa) / 1000.0
    return PressureScale(p_o, min(LINEAR_KPA_UNCAPPED, p_o), "vacuum: the scene has no entry pressure")


def data_scale(variants_pa) -> PressureScale:
    """One scale for figures that compare runs: symmetric, from the largest |P - P_o| of all of them.

    ``variants_pa`` holds, per variant, an iterable of pressure arrays (Pa). When the weakest variant's
    peak is under a twentieth of the strongest's, the scale turns logarithmic past a tenth of that peak
    (rounded down), so both show: a near vacuum and a dome at a few hundred pascals in one figure.
    """
    peaks = []
    for arrays in variants_pa:
        vals = [np.abs(np.nan_to_num(np.asarray(a, float))).max(initial=0.0) for a in arrays]
        peaks.append(max(vals, default=0.0) / 1000.0)
    top = max(peaks, default=0.0)
    if not top > 1e-3:  # under a pascal everywhere: nothing sealed
        return PressureScale(0.1, 0.1, "the data: no sealed air")
    limit = nice_up(top)
    weakest = min((p for p in peaks if p > 1e-3), default=top)
    if weakest < limit / 20.0:
        return PressureScale(limit, nice_down(0.1 * weakest), "the data of every variant")
    return PressureScale(limit, limit, "the data of every variant")


def legend_line(scale: PressureScale) -> str:
    """The legend in words (the app's panel, the docs)."""
    return (f"Pressure on the cloth, P − P_o, {scale.range_text()}: blue is suction, white atmospheric "
            f"pressure, red overpressure. Scale fixed from {scale.source}.")


def pressure_on_cloth_pa(model, state) -> np.ndarray:
    """(N,) P - P_o on the cloth (Pa, suction negative): what the pockets' air applies around each point.

    Per point: the sum over its pocket triangles of (P - P_o) times the triangle's loaded area (the
    force's own rule: under suction a rim triangle is loaded as its highest corner rises past
    ``contact.lift_gap_m`` over ``air.rim_opening_m``), over the projected area of all its triangles.
    A point inside a sealed pocket reads the pocket's P - P_o; a point of a pocket whose triangles the
    air does not load (one barely off the table, joined to the pocket across a narrow contact band)
    reads 0, as its force is 0; a point off the pockets reads 0.
    """
    n_pts = model.n_points
    out = np.zeros(n_pts)
    label = np.asarray(state.pocket_label)
    sealed = np.asarray(state.pocket_sealed, bool)
    if not model.has("air") or len(label) != n_pts or not sealed.any():
        return out
    from .forces.pressure import prism_terms

    x = np.nan_to_num(np.asarray(state.x, float))
    tris = np.asarray(model.triangles)
    d, n = model.collider.query(x)
    area_t, _ = prism_terms(x, tris, np.maximum(d, 0.0), n)  # projected onto the object (eq. 3.10)
    tri_label = label[tris].max(axis=1)  # the corners of a pocket triangle share one pocket (as the force has it)
    dp_pocket = np.where(sealed, np.asarray(state.pocket_pressure_pa, float) - float(model.atmospheric_pressure_pa), 0.0)
    dp_t = np.where(tri_label >= 0, dp_pocket[np.maximum(tri_label, 0)], 0.0)
    # The share of a triangle the air loads (forces/pressure.py, module doc point 7): under suction it
    # grows from 0 to 1 as the triangle's highest corner rises from lift_gap_m by rim_opening_m.
    if model.rim_opening_m > 0:
        rise = (d[tris].max(axis=1) - model.lift_gap_m) / model.rim_opening_m
        share = np.where(dp_t < 0.0, np.clip(rise, 0.0, 1.0), 1.0)
    else:
        share = np.ones(len(tris))
    load = np.bincount(tris.ravel(), weights=np.repeat(dp_t * share * area_t / 3.0, 3), minlength=n_pts)
    around = np.bincount(tris.ravel(), weights=np.repeat(area_t / 3.0, 3), minlength=n_pts)
    ok = around > 1e-15
    out[ok] = load[ok] / around[ok]
    return np.nan_to_num(out)


__all__ = ["STOPS", "LABEL", "SUCTION_RGB", "PressureScale", "map_rgb", "scene_scale", "data_scale", "legend_line",
           "pressure_on_cloth_pa", "kpa_text", "nice_up"]
