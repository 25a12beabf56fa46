"""Objects the cloth lies on: the collider interface and the analytic shapes (plane, sphere, box).

Every collider answers ``query(x) -> (d, n)`` for an ``(N, 3)`` array of
points: ``d`` the signed distance to the surface in metres (negative inside)
and ``n`` the unit outward normal of the nearest surface point (the gradient
of ``d``). ``frame`` gives where the cloth is placed at the start (its
centre on the object's top: for a mesh, the top of its bounding box above
the box's centre) and ``up`` the direction the cloth is lifted along. All
queries are vectorised; nothing allocates per point. The triangle mesh is in
:mod:`wetcloth.mesh_collider`; :func:`wetcloth.colliders.make_collider` builds
either from a scene.
"""

from __future__ import annotations

import numpy as np

from .scene import SceneError


class Collider:
    kind = "none"
    up = np.array([0.0, 0.0, 1.0])

    def query(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def frame(self, size_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Origin and in-plane axes (eu, ev) of the cloth lying on this object at the start."""
        return np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


class NoCollider(Collider):
    """Free space: no contact (free fall, hanging cloth)."""

    kind = "none"

    def query(self, x):
        n = np.zeros_like(x)
        n[:, 2] = 1.0
        return np.full(len(x), np.inf), n


class Plane(Collider):
    """An infinite plane through the origin (the table), tilted about the x axis by ``tilt_deg``."""

    kind = "plane"

    def __init__(self, tilt_deg: float = 0.0):
        t = np.radians(tilt_deg)
        self.normal = np.array([0.0, -np.sin(t), np.cos(t)])
        self.up = self.normal
        self.ev = np.array([0.0, np.cos(t), np.sin(t)])  # up the slope

    def query(self, x):
        d = x @ self.normal
        return d, np.broadcast_to(self.normal, x.shape)

    def frame(self, size_m):
        return np.zeros(3), np.array([1.0, 0.0, 0.0]), self.ev


class Sphere(Collider):
    kind = "sphere"

    def __init__(self, center_m, radius_m):
        self.center = np.asarray(center_m, float)
        self.radius = float(radius_m)

    def query(self, x):
        r = x - self.center
        dist = np.linalg.norm(r, axis=1)
        safe = np.where(dist > 1e-12, dist, 1.0)
        n = r / safe[:, None]
        n[dist <= 1e-12] = (0.0, 0.0, 1.0)
        return dist - self.radius, n

    def frame(self, size_m):
        o = self.center + np.array([0.0, 0.0, self.radius])
        return o, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


class Box(Collider):
    """An axis-aligned box given by its centre and edge lengths."""

    kind = "box"

    def __init__(self, center_m, size_m):
        self.center = np.asarray(center_m, float)
        self.half = 0.5 * np.asarray(size_m, float)
        if np.any(self.half <= 0):
            raise SceneError(f"object.size_m = {list(size_m)!r} is not allowed: every edge length must be > 0")

    def query(self, x):
        p = x - self.center
        q = np.abs(p) - self.half
        outside = np.maximum(q, 0.0)
        out_len = np.linalg.norm(outside, axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        d = out_len + inside
        sign = np.where(p >= 0, 1.0, -1.0)
        n = np.empty_like(x)
        is_out = out_len > 1e-12
        n[is_out] = outside[is_out] * sign[is_out] / out_len[is_out, None]
        # Inside (or on) the box: the normal of the nearest face.
        ins = ~is_out
        if ins.any():
            axis = q[ins].argmax(axis=1)
            ni = np.zeros((ins.sum(), 3))
            ni[np.arange(len(axis)), axis] = sign[ins][np.arange(len(axis)), axis]
            n[ins] = ni
        return d, n

    def frame(self, size_m):
        o = self.center + np.array([0.0, 0.0, self.half[2]])
        return o, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
