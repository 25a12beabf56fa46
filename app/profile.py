"""The side view: the cloth's height against distance along a line through the pinch, over the object's surface.

The line is fixed when the model is built: in cloth coordinates it runs through
the pinch along the cloth's u direction (through both pinches when there are
two; through the centre with none), and in the world it is where that line lay
at the start. Each frame the cloth is sampled along the line in cloth
coordinates (bilinear in the grid), so the profile follows the material that
started on the line: its distance is measured horizontally along the line's
world direction from the first pinch's start position, its height along the
object's up direction from the surface point under the cloth's start centre (as
the readouts measure heights). The object's surface is where a vertical line
first meets it coming down, found once per model by bisection on the
collider's signed distance.
"""

from __future__ import annotations

import numpy as np

SURFACE_SAMPLES = 161
SCAN_STEP_M = 0.004  # the downward scan that brackets the surface before bisection


class ProfileLine:
    """One model's section line: ``cloth(x)`` gives the profile of positions ``x``, ``surface_at(s)`` the object's."""

    def __init__(self, model, points_uv=None):
        n, size = model.n, float(model.size_m)
        origin, eu, ev = model.collider.frame(size)
        self.up = np.asarray(model.up, float)
        self.ref = np.asarray(model.ref_point, float)
        pts = [np.asarray(p, float) for p in (points_uv if points_uv is not None else [p.uv for p in model.pinches])]
        p0 = pts[0] if pts else np.array([0.5, 0.5])
        d_uv = (pts[1] - pts[0]) if len(pts) > 1 and np.linalg.norm(pts[1] - pts[0]) > 1e-9 else np.array([1.0, 0.0])
        d_uv = d_uv / np.linalg.norm(d_uv)
        a, b = _clip_line(p0, d_uv)
        k = max(2 * n, 24)
        self.uv = a[None, :] + np.linspace(0.0, 1.0, k)[:, None] * (b - a)[None, :]  # (K, 2) along the line
        start = np.asarray(origin, float) + (p0[0] - 0.5) * size * np.asarray(eu) + (p0[1] - 0.5) * size * np.asarray(ev)
        world = d_uv[0] * np.asarray(eu) + d_uv[1] * np.asarray(ev)
        world = world - (world @ self.up) * self.up
        self.direction = world / max(np.linalg.norm(world), 1e-12)
        self.start = start
        self.n = n
        self.half_length_m = 0.6 * size * np.sqrt(2.0)
        self.surface_s_m, self.surface_h_m = self._surface(model.collider)

    # --- the cloth, every frame ---

    def cloth(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance along the line and height (m) of the cloth sampled on the line, from positions (N, 3)."""
        n = self.n
        grid = np.asarray(x, float).reshape(n, n, 3)  # [row = v index, column = u index]
        c = np.clip(self.uv[:, 0], 0.0, 1.0) * (n - 1)
        r = np.clip(self.uv[:, 1], 0.0, 1.0) * (n - 1)
        c0 = np.minimum(c.astype(np.int64), n - 2)
        r0 = np.minimum(r.astype(np.int64), n - 2)
        fc, fr = (c - c0)[:, None], (r - r0)[:, None]
        p = ((1 - fr) * ((1 - fc) * grid[r0, c0] + fc * grid[r0, c0 + 1])
             + fr * ((1 - fc) * grid[r0 + 1, c0] + fc * grid[r0 + 1, c0 + 1]))
        return (p - self.start) @ self.direction, (p - self.ref) @ self.up

    def surface_at(self, s_m: np.ndarray) -> np.ndarray | None:
        """The object's surface height (m) at distances ``s_m`` (where the line misses it: its lowest point); None without one."""
        if self.surface_s_m is None:
            return None
        return np.interp(np.asarray(s_m, float), self.surface_s_m, self.surface_h_m)

    # --- the object, once per model ---

    def _surface(self, collider):
        if collider.kind == "none":
            return None, None
        s = np.linspace(-self.half_length_m, self.half_length_m, SURFACE_SAMPLES)
        base = self.start[None, :] + s[:, None] * self.direction[None, :]
        base = base - ((base - self.ref) @ self.up)[:, None] * self.up[None, :]  # on the reference height
        top = 0.6
        heights = np.arange(top, -top - 1e-9, -SCAN_STEP_M)
        hit = np.full(len(s), np.nan)
        lo = np.zeros(len(s))
        hi = np.zeros(len(s))
        prev = None
        for h in heights:  # scan down: the first height below which the point is inside
            d, _ = collider.query(base + h * self.up)
            inside = d <= 0.0
            if prev is not None:
                new = inside & ~prev & np.isnan(hit)
                hit[new] = 1.0
                lo[new], hi[new] = h, h + SCAN_STEP_M
            prev = inside if prev is None else prev | inside
        found = ~np.isnan(hit)
        if not found.any():
            return None, None
        for _ in range(30):  # bisection inside each bracket
            mid = 0.5 * (lo + hi)
            d, _ = collider.query(base + mid[:, None] * self.up)
            below = d <= 0.0
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        h = np.where(found, 0.5 * (lo + hi), np.nan)
        h[~found] = np.nanmin(h)
        return s, h


def _clip_line(p: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two ends of the line p + t d inside the unit square [0, 1]^2."""
    t_lo, t_hi = -np.inf, np.inf
    for k in range(2):
        if abs(d[k]) > 1e-12:
            t1, t2 = (0.0 - p[k]) / d[k], (1.0 - p[k]) / d[k]
            t_lo, t_hi = max(t_lo, min(t1, t2)), min(t_hi, max(t1, t2))
    return p + t_lo * d, p + t_hi * d
