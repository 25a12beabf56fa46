"""Which point of the cloth a click hits: a ray against the cloth's triangles (Möller and Trumbore 1997)."""

from __future__ import annotations

import numpy as np


def ray_hit_uv(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, origin, direction) -> tuple[float, float] | None:
    """The cloth coordinates [u, v] where the ray first meets the mesh, or None if it misses.

    Vectorised over all triangles; ``uv`` (N, 2) is interpolated barycentrically.
    """
    o = np.asarray(origin, float)
    d = np.asarray(direction, float)
    if not (np.isfinite(o).all() and np.isfinite(d).all()) or not np.linalg.norm(d) > 0:
        return None
    f = np.asarray(faces, np.int64)
    a, b, c = vertices[f[:, 0]], vertices[f[:, 1]], vertices[f[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = (e1 * p).sum(axis=1)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - a
    u = (s * p).sum(axis=1) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = (e2 * q).sum(axis=1) * inv
    eps = 1e-9  # a ray through an edge or a vertex hits the triangles that share it
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 0)
    if not hit.any():
        return None
    k = np.flatnonzero(hit)[np.argmin(t[hit])]
    w = np.array([1.0 - u[k] - v[k], u[k], v[k]])
    cu, cv = w @ np.asarray(uv, float)[f[k]]
    return float(cu), float(cv)
