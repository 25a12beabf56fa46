"""A watertight triangle mesh as a collider: exact signed distance and normal.

``MeshCollider.query(x)`` returns, for every point, the distance to the
nearest point of the mesh surface, signed negative inside, and the unit
outward normal (the gradient of the distance). The triangle used is always a
nearest one; the distance is exact up to floating-point rounding.

How a query finds the nearest triangle, and why it never misses it
------------------------------------------------------------------
Every triangle ``T`` carries a few *anchor* points on it such that every point
of ``T`` lies within the anchor radius ``h_m`` (one number for the whole mesh)
of one of ``T``'s anchors: its centroid, which is within ``R_T`` (the largest
centroid-to-vertex distance) of every point of ``T``, or, where ``R_T > h_m``,
the centroids of the ``m^2`` congruent sub-triangles of a regular ``m x m``
subdivision (``m = ceil(R_T / h_m)``, each within ``R_T / m`` of its part). A
k-d tree holds all anchors.

Round 1. The tree gives each point ``x`` its ``k`` nearest anchors; the exact
distance to each of their triangles is computed (Ericson's closest point on a
triangle, *Real-Time Collision Detection* 5.1.5) and the smallest kept, ``U``.
A triangle none of whose anchors is among the ``k`` has all its anchors at
least ``D_k`` (the k-th anchor distance) away, so it is at least
``D_k - h_m`` away: where ``D_k > U + h_m``, the nearest triangle is found.
This settles most points within about a triangle size of the surface.

Round 2, for the other points. A bounding-volume tree (built by halving the
triangles at the median of their centroids' widest axis, down to leaves of at
most ``_LEAF_SIZE``) encloses each node's triangles in a box along the
principal axes of their vertices, and each triangle in a flat rectangle in its
plane along its longest edge. The distance from ``x`` to a box is a lower bound
on its distance to everything inside, so the descent drops every node and
triangle whose box is farther than ``U``; the survivors, which include the
nearest triangle, get the exact distance (and lower ``U`` for the rest of the
descent). These bounds stay tight for points far above nearly flat regions,
where the anchor test of round 1 is loose. Work grows only where many
triangles are nearly equidistant (at the centre of a sphere every triangle is
a candidate).

All comparisons carry a slack of 1e-9 of the mesh size against rounding; it
can only add candidates, never drop the nearest one.

Sign and normal
---------------
The sign is that of ``(x - c) . psi`` with ``c`` the closest point and ``psi``
the angle-weighted pseudonormal of the feature (vertex, edge or face) that
``c`` lies on (Baerentzen and Aanaes, IEEE TVCG 11(3), 2005). This is correct
for a closed, consistently outward-oriented manifold mesh, also near its edges
and vertices. The normal is ``sign * (x - c) / |x - c|``, or ``psi`` where
``|x - c| <= 1e-9 m`` (on the surface, where that direction is undefined).

Each connected piece of the mesh is taken to be a solid of its own (its faces
are oriented outward); nested or overlapping pieces are not supported.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .shapes import Collider
from .scene import MESHES_DIR, SceneError

# |x - c| below which the normal is the pseudonormal instead of the direction to x.
_ON_SURFACE_M = 1e-9
# Nearest anchors fetched per point in round 1.
_FIRST_K = 8
# Most triangles in a leaf of the round-2 tree.
_LEAF_SIZE = 8
# Tree levels above this one are not tested (their boxes hold nearly every point).
_FIRST_LEVEL = 3
# Most (point, node) pairs, or (point, triangle) pairs in leaves, handled at once in round 2.
_CHUNK_PAIRS = 1 << 16
# Ericson's seven regions of a triangle, in the order they are tested; the
# pseudonormal table holds one feature per region for every triangle.
_VERT_A, _VERT_B, _EDGE_AB, _VERT_C, _EDGE_AC, _EDGE_BC, _FACE = range(7)


def _resolve(path: str | Path, scene_dir: str | Path) -> Path:
    """The mesh file: an absolute path, else relative to the scene, the current folder, or assets/meshes."""
    p = Path(path).expanduser()
    candidates = [p] if p.is_absolute() else [Path(scene_dir) / p, Path.cwd() / p, MESHES_DIR / p]
    for c in candidates:
        if c.is_file():
            return c
    where = ", ".join(str(c) for c in candidates)
    raise SceneError(f"object.path = {str(path)!r}: mesh file not found (looked for {where})")


def _subtriangle_centroids(m: int) -> np.ndarray:
    """(m^2, 2) coordinates (s, t) along (b - a, c - a) of the centroids of an m x m subdivision."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up = (i + j <= m - 1).ravel()
    down = (i + j <= m - 2).ravel()
    ij = np.stack([i.ravel(), j.ravel()], axis=1).astype(float)
    return np.concatenate([ij[up] + 1.0 / 3.0, ij[down] + 2.0 / 3.0]) / m


def _ericson(d1: np.ndarray, d2: np.ndarray, t: np.ndarray, with_region: bool):
    """Closest point a + s (b - a) + u (c - a) on a triangle, by Ericson's region tests.

    ``d1``, ``d2`` are (b - a) . (x - a) and (c - a) . (x - a); ``t`` holds the
    triangle rows 9.. of ``MeshCollider._tri``. Returns s, u and, if asked, the
    region of the closest point (``_VERT_A`` ... ``_FACE``).
    """
    abab, abac, acac, inv_abab, inv_acac, inv_bcbc, inv_area2 = t
    d3, d4 = d1 - abab, d2 - abac  # (b - a) . (x - b), (c - a) . (x - b)
    d5, d6 = d1 - abac, d2 - acac  # (b - a) . (x - c), (c - a) . (x - c)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    # Region tests in Ericson's order: the first that holds decides.
    tests = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 >= d3) & (d5 >= d6),
    ]
    on_bc = (d4 - d3) * inv_bcbc
    region_s = [0.0, 1.0, d1 * inv_abab, 0.0, 0.0, 1.0 - on_bc]
    region_u = [0.0, 0.0, 0.0, 1.0, d2 * inv_acac, on_bc]
    s, u = vb * inv_area2, vc * inv_area2  # the face
    for test, si, ui in zip(tests[::-1], region_s[::-1], region_u[::-1]):
        s = np.where(test, si, s)
        u = np.where(test, ui, u)
    region = np.select(tests, [_VERT_A, _VERT_B, _EDGE_AB, _VERT_C, _EDGE_AC, _EDGE_BC], _FACE) if with_region else None
    return s, u, region


def _box_dist2(x, box) -> np.ndarray:
    """Squared distance from points to solid oriented boxes (0 inside).

    ``x`` is (x, y, z) and ``box`` the 15 rows (centre x, y, z; three unit
    axes, x, y, z each; the three half-extents), all broadcast against each other.
    """
    px, py, pz = x[0] - box[0], x[1] - box[1], x[2] - box[2]
    out2 = 0.0
    for i in range(3):
        ex, ey, ez = box[3 + 3 * i : 6 + 3 * i]
        out = np.maximum(np.abs(px * ex + py * ey + pz * ez) - box[12 + i], 0.0)
        out2 = out2 + out * out
    return out2


def _halvings(n: int, levels: int) -> list[np.ndarray]:
    """Start offsets of the nodes at each level when ``n`` items are halved ``levels`` times.

    Level ``l`` has ``2**l`` nodes; node ``i`` there has children ``2i`` and
    ``2i + 1``. Entry ``l`` is the ``2**l + 1`` offsets (the last is ``n``).
    """
    out = [np.array([0, n])]
    for _ in range(levels):
        lo, hi = out[-1][:-1], out[-1][1:]
        out.append(np.append(np.stack([lo, (lo + hi) // 2], axis=1).ravel(), n))
    return out


def _bounding_tree(tri_verts_m: np.ndarray):
    """The round-2 tree over triangles given as (F, 3, 3) vertex coordinates.

    Returns the boxes of each level from ``_FIRST_LEVEL`` down (rows as in
    ``_box_dist2``, one column per node) and the leaves' triangles (one
    row per leaf, padded by repeating its last triangle).
    """
    n_tri = len(tri_verts_m)
    depth = max(0, math.ceil(math.log2(n_tri / _LEAF_SIZE)))
    offsets = _halvings(n_tri, depth)
    # Order the triangles so that every node is a contiguous range, split at the
    # median of its centroids along their widest axis.
    centroid = tri_verts_m.mean(axis=1)
    order = np.arange(n_tri)
    for level in range(depth):
        starts, sizes = offsets[level][:-1], np.diff(offsets[level])
        node = np.repeat(np.arange(len(sizes)), sizes)
        c = centroid[order]
        axis = np.argmax(np.maximum.reduceat(c, starts) - np.minimum.reduceat(c, starts), axis=1)
        order = order[np.lexsort((c[np.arange(n_tri), axis[node]], node))]
    # Boxes along the principal axes of each node's vertices (covariance eigenvectors).
    shift = centroid.mean(axis=0)  # coordinates near 0 keep the covariance accurate
    verts = tri_verts_m[order] - shift
    vert_sum = verts.sum(axis=1)
    vert_outer = np.einsum("fvi,fvj->fij", verts, verts)
    levels = []
    for level in range(min(_FIRST_LEVEL, depth), depth + 1):
        starts, sizes = offsets[level][:-1], np.diff(offsets[level])
        node = np.repeat(np.arange(len(sizes)), sizes)
        count = 3.0 * sizes
        mean = np.add.reduceat(vert_sum, starts) / count[:, None]
        cov = np.add.reduceat(vert_outer, starts) / count[:, None, None] - mean[:, :, None] * mean[:, None, :]
        axes = np.linalg.eigh(cov)[1]  # columns
        coords = np.einsum("fvi,fij->fvj", verts, axes[node])
        lo = np.minimum.reduceat(coords.min(axis=1), starts)
        hi = np.maximum.reduceat(coords.max(axis=1), starts)
        centre = np.einsum("nij,nj->ni", axes, 0.5 * (lo + hi)) + shift
        axis_rows = axes.transpose(0, 2, 1).reshape(-1, 9).T  # e1 x, y, z, e2 x, y, z, e3 x, y, z
        levels.append(np.ascontiguousarray(np.concatenate([centre.T, axis_rows, 0.5 * (hi - lo).T])))
    starts, sizes = offsets[depth][:-1], np.diff(offsets[depth])
    members = starts[:, None] + np.minimum(np.arange(sizes.max()), sizes[:, None] - 1)
    return levels, order[members]


class MeshCollider(Collider):
    """A closed triangle mesh (metres), queried for exact signed distance and normal."""

    kind = "mesh"

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        scale: float = 1.0,
        center_m=(0.0, 0.0, 0.0),
        scene_dir: str | Path = ".",
    ) -> "MeshCollider":
        """Load a mesh file, scale it, and move its bounding-box centre to ``center_m``.

        ``path`` is absolute, relative to ``scene_dir``, or a file in assets/meshes.
        """
        if not (math.isfinite(scale) and scale > 0):
            raise SceneError(f"object.scale = {scale!r} is not allowed: it must be a finite number > 0")
        file = _resolve(path, scene_dir)
        try:
            mesh = trimesh.load(file, force="mesh")
        except Exception as e:  # trimesh raises many kinds for unreadable files
            raise SceneError(f"object.path = {str(path)!r}: trimesh cannot read {file}: {e}") from None
        if not isinstance(mesh, trimesh.Trimesh):
            raise SceneError(f"object.path = {str(path)!r}: {file} holds no triangle mesh")
        if len(mesh.faces):
            mesh.apply_scale(scale)
            mesh.apply_translation(np.asarray(center_m, float) - mesh.bounds.mean(axis=0))
        return cls(mesh, source=str(path))

    def __init__(self, mesh: trimesh.Trimesh, source: str | None = None):
        """Check and orient ``mesh`` (not modified: a copy is kept) and build the query structures.

        ``source`` names where the mesh came from (the scene's object.path) in error messages.
        """
        label = f"object.path = {source!r}" if source is not None else "mesh"
        if len(mesh.faces) == 0:
            raise SceneError(f"{label}: the mesh is empty (no faces)")
        if not np.all(np.isfinite(mesh.vertices)):
            raise SceneError(f"{label}: the mesh has non-finite (NaN or infinite) vertex coordinates")
        mesh = mesh.copy()
        # Zero-area faces have no normal; a closed mesh stays closed without them
        # unless they fill a crack, which the watertightness test below then reports.
        keep = mesh.nondegenerate_faces(height=1e-9 * mesh.scale)
        n_degenerate = int((~keep).sum())
        if n_degenerate:
            mesh.update_faces(keep)
            mesh.remove_unreferenced_vertices()
        removed = f" (after removing {n_degenerate} zero-area faces)" if n_degenerate else ""
        if len(mesh.faces) == 0:
            raise SceneError(f"{label}: the mesh is empty{removed}")
        if not mesh.is_watertight:
            _, uses = np.unique(np.sort(mesh.edges, axis=1), axis=0, return_counts=True)
            raise SceneError(
                f"{label}: the mesh is not watertight{removed}: {int((uses == 1).sum())} boundary edges "
                f"(used by one face) and {int((uses > 2).sum())} non-manifold edges (used by more than two); "
                "a collider needs a closed surface to tell inside from outside"
            )
        mesh.fix_normals(multibody=True)
        if mesh.volume < 0:
            mesh.invert()
        self.mesh = mesh
        self._build(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64))

    def _build(self, verts_m: np.ndarray, faces: np.ndarray) -> None:
        """Precompute triangle data, pseudonormals, the anchor k-d tree and the bounding tree."""
        a, b, c = verts_m[faces[:, 0]], verts_m[faces[:, 1]], verts_m[faces[:, 2]]
        ab, ac, bc = b - a, c - a, c - b
        abab, abac, acac = (ab * ab).sum(1), (ab * ac).sum(1), (ac * ac).sum(1)
        n_tri = len(faces)
        # Per triangle, one row each (gathered in one go per query): a, b - a, c - a,
        # (b-a).(b-a), (b-a).(c-a), (c-a).(c-a) and the reciprocals of |b-a|^2, |c-a|^2,
        # |c-b|^2 and |(b-a) x (c-a)|^2, which Ericson's method divides by (all > 0,
        # zero-area faces having been removed).
        self._tri = np.ascontiguousarray(
            np.concatenate(
                [
                    a.T,
                    ab.T,
                    ac.T,
                    [abab, abac, acac, 1.0 / abab, 1.0 / acac, 1.0 / (bc * bc).sum(1), 1.0 / (abab * acac - abac**2)],
                ]
            )
        )
        n_face = np.cross(ab, ac)
        n_face /= np.linalg.norm(n_face, axis=1, keepdims=True)

        # Edge pseudonormals: the sum of the two adjacent face normals.
        face_edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, edge_of = np.unique(face_edges, axis=0, return_inverse=True)
        edge_of = edge_of.reshape(-1, 3)  # columns: edges ab, bc, ca
        n_edges = int(edge_of.max()) + 1
        n_edge = np.zeros((n_edges, 3))
        for col in range(3):
            np.add.at(n_edge, edge_of[:, col], n_face)
        # Vertex pseudonormals: face normals weighted by the face's angle at the vertex.
        n_vert = np.zeros((len(verts_m), 3))
        angles = trimesh.triangles.angles(np.stack([a, b, c], axis=1))
        for col in range(3):
            np.add.at(n_vert, faces[:, col], angles[:, col, None] * n_face)
        table = np.concatenate([n_vert, n_edge, n_face])
        self._pseudonormal = table / np.linalg.norm(table, axis=1, keepdims=True)
        # Row of the pseudonormal table for each (triangle, Ericson region).
        e0, f0 = len(verts_m), len(verts_m) + n_edges
        self._feature = np.stack(
            [
                faces[:, 0],
                faces[:, 1],
                e0 + edge_of[:, 0],
                faces[:, 2],
                e0 + edge_of[:, 2],
                e0 + edge_of[:, 1],
                f0 + np.arange(n_tri),
            ],
            axis=1,
        )

        # Anchors (module docstring). The anchor radius h_m is the 90th percentile
        # of the triangles' centroid radii, raised where needed so that there are
        # at most 4F + 10000 anchors (sum over T of (R_T / h + 1)^2 is at most
        # 2 sum R_T^2 / h^2 + 2F).
        centroid = (a + b + c) / 3.0
        radius_m = np.sqrt(np.max([((p - centroid) ** 2).sum(1) for p in (a, b, c)], axis=0))
        h_budget_m = math.sqrt(2.0 * float((radius_m**2).sum()) / (2 * n_tri + 10000))
        self.anchor_radius_m = max(float(np.quantile(radius_m, 0.9)), h_budget_m)
        subdiv = np.maximum(np.ceil(radius_m / self.anchor_radius_m - 1e-12), 1).astype(np.int64)
        anchors, anchor_tri = [centroid[subdiv == 1]], [np.flatnonzero(subdiv == 1)]
        for m in np.unique(subdiv[subdiv > 1]):
            tris = np.flatnonzero(subdiv == m)
            st = _subtriangle_centroids(int(m))
            pts = a[tris, None] + st[None, :, :1] * ab[tris, None] + st[None, :, 1:] * ac[tris, None]
            anchors.append(pts.reshape(-1, 3))
            anchor_tri.append(np.repeat(tris, len(st)))
        self._anchor_tri = np.concatenate(anchor_tri)
        self._tree = cKDTree(np.concatenate(anchors))

        # Round 2: each triangle's bounding rectangle in its plane (a box of no
        # thickness, one side along its longest edge), and the tree.
        edge = np.stack([ab, bc, a - c], axis=1)
        e1 = edge[np.arange(n_tri), np.argmax((edge * edge).sum(axis=2), axis=1)]
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(n_face, e1)
        rel = np.stack([a, b, c], axis=1) - centroid[:, None, :]
        u1, u2 = np.einsum("fvi,fi->fv", rel, e1), np.einsum("fvi,fi->fv", rel, e2)
        mid = centroid + 0.5 * ((u1.min(1) + u1.max(1))[:, None] * e1 + (u2.min(1) + u2.max(1))[:, None] * e2)
        half = [0.5 * (u1.max(1) - u1.min(1)), 0.5 * (u2.max(1) - u2.min(1)), np.zeros(n_tri)]
        self._tri_box = np.ascontiguousarray(np.concatenate([mid.T, e1.T, e2.T, n_face.T, half]))
        self._levels, self._leaf_tris = _bounding_tree(np.stack([a, b, c], axis=1))
        self._slack_m = 1e-9 * float(self.mesh.scale)

    def _dist2(self, x: np.ndarray, tris: np.ndarray, with_region: bool = False):
        """Squared distance from points to triangles, with x - c for the closest point c.

        ``x`` is (M, 3) and ``tris`` (M,) or (M, k) triangle indices (row i for
        point i). Returns dist2 and (dx, dy, dz), shaped like ``tris``, and the
        Ericson region of c when asked.
        """
        t = np.take(self._tri, tris, axis=1)  # (16, *tris.shape), contiguous rows
        xt = np.ascontiguousarray(x.T).reshape((3, len(x)) + (1,) * (tris.ndim - 1))
        px, py, pz = xt[0] - t[0], xt[1] - t[1], xt[2] - t[2]
        d1 = t[3] * px + t[4] * py + t[5] * pz  # (b - a) . (x - a)
        d2 = t[6] * px + t[7] * py + t[8] * pz  # (c - a) . (x - a)
        s, u, region = _ericson(d1, d2, t[9:], with_region)
        dx = px - s * t[3] - u * t[6]
        dy = py - s * t[4] - u * t[7]
        dz = pz - s * t[5] - u * t[8]
        return dx * dx + dy * dy + dz * dz, (dx, dy, dz), region

    def _search(self, x: np.ndarray) -> np.ndarray:
        """Index of the nearest triangle of every point (module docstring)."""
        n_tri = self._tri.shape[1]
        rows = np.arange(len(x))
        if n_tri <= _FIRST_K:  # a tiny mesh: compare with every triangle
            cand = np.broadcast_to(np.arange(n_tri), (len(x), n_tri))
            return cand[rows, self._dist2(x, cand)[0].argmin(axis=1)]
        anchor_dist_m, anchor = self._tree.query(x, k=_FIRST_K)
        cand = self._anchor_tri[anchor]
        dist2 = self._dist2(x, cand)[0]
        best = dist2.argmin(axis=1)
        tri, dist2 = cand[rows, best], dist2[rows, best]
        # Round 1 is decided where the k anchors cover every triangle that could be nearer.
        todo = np.flatnonzero(anchor_dist_m[:, -1] <= np.sqrt(dist2) + self.anchor_radius_m + self._slack_m)
        if len(todo):
            tri[todo] = self._descend(x[todo], tri[todo], dist2[todo])
        return tri

    def _descend(self, x: np.ndarray, tri: np.ndarray, dist2: np.ndarray) -> np.ndarray:
        """Round 2: the nearest triangle of each point, given one at squared distance ``dist2``.

        The (point, node) pairs still in the running are handled in batches of at
        most ``_CHUNK_PAIRS``; each batch can only lower a point's best distance.
        """
        tri, dist2 = tri.copy(), dist2.copy()
        limit2 = (np.sqrt(dist2) + self._slack_m) ** 2
        xt = np.ascontiguousarray(x.T)
        n_first = self._levels[0].shape[1]
        batches = [(0, np.repeat(np.arange(len(x)), n_first), np.tile(np.arange(n_first), len(x)))]
        while batches:
            level, owner, node = batches.pop()
            near = _box_dist2(xt[:, owner], np.take(self._levels[level], node, axis=1)) <= limit2[owner]
            owner, node = owner[near], node[near]
            if level + 1 == len(self._levels):  # leaves: on to their triangles
                step = _CHUNK_PAIRS // self._leaf_tris.shape[1]
                for start in range(0, len(owner), step):
                    piece = owner[start : start + step], node[start : start + step]
                    self._nearest_in_leaves(x, xt, *piece, tri, dist2, limit2)
                continue
            # On to the children 2i and 2i + 1 of every node i still in the running.
            owner = np.repeat(owner, 2)
            node = 2 * np.repeat(node, 2) + np.tile([0, 1], len(node))
            for start in range(0, len(owner), _CHUNK_PAIRS):
                batches.append((level + 1, owner[start : start + _CHUNK_PAIRS], node[start : start + _CHUNK_PAIRS]))
        return tri

    def _nearest_in_leaves(self, x, xt, owner, leaf, tri, dist2, limit2) -> None:
        """Lower ``tri``, ``dist2`` and ``limit2`` (per point) to the nearest triangle in the given leaves.

        ``owner`` is the point of each (point, leaf) pair, in ascending order.
        """
        cand = self._leaf_tris[leaf]
        near = _box_dist2(xt[:, owner, None], np.take(self._tri_box, cand, axis=1)) <= limit2[owner, None]
        row, col = np.nonzero(near)
        owner, cand = owner[row], cand[row, col]  # still in ascending point order
        if not len(owner):
            return
        d2 = self._dist2(x[owner], cand)[0]
        # Per point, the first candidate attaining its minimum; taken if nearer than tri.
        pts, starts = np.unique(owner, return_index=True)
        low = np.minimum.reduceat(d2, starts)
        is_low = d2 == np.repeat(low, np.diff(np.append(starts, len(d2))))
        first = np.minimum.reduceat(np.where(is_low, np.arange(len(d2)), len(d2)), starts)
        better = low < dist2[pts]
        pts, low = pts[better], low[better]
        tri[pts], dist2[pts] = cand[first[better]], low
        limit2[pts] = (np.sqrt(low) + self._slack_m) ** 2

    def query(self, x):
        """Signed distance (m, negative inside) and unit outward normal for (N, 3) points ``x`` (m)."""
        x = np.asarray(x, float)
        ok = np.isfinite(x).all(axis=1)
        if not ok.all():
            # A blown-up state is reported by the caller, not turned into a k-d tree error here.
            d = np.full(len(x), np.nan)
            n = np.zeros_like(x)
            n[:, 2] = 1.0
            if ok.any():
                d[ok], n[ok] = self.query(x[ok])
            return d, n
        tri = self._search(x)
        dist2, diff, region = self._dist2(x, tri, with_region=True)
        dist = np.sqrt(dist2)
        diff = np.stack(diff, axis=1)
        psi = self._pseudonormal[self._feature[tri, region]]
        sign = np.where((diff * psi).sum(1) >= 0, 1.0, -1.0)
        off = dist > _ON_SURFACE_M
        n = psi.copy()
        n[off] = diff[off] * (sign[off] / dist[off])[:, None]
        return sign * dist, n

    def frame(self, size_m):
        """The top of the bounding box above its xy centre, with the cloth along x and y."""
        lo, hi = self.mesh.bounds
        origin = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2]])
        return origin, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
