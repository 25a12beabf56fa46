"""The square grid cloth: points, triangles, springs and per-point areas.

Point (row r, column c) has index ``r * n + c`` and cloth coordinates
``u = c / (n - 1)``, ``v = r / (n - 1)``. Quads are split into two triangles
with alternating diagonals (a checkerboard), so the grid has no preferred
shear direction. All topology is returned as flat integer arrays.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def grid_uv(n: int) -> np.ndarray:
    """(n*n, 2) cloth coordinates of the grid points."""
    s = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(s, s, indexing="xy")
    return np.column_stack([u.ravel(), v.ravel()])


def splits_a_to_e(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether cell (row r, column c) is split along its diagonal a-e (triangles a b e, a e d) rather
    than b-d (a b d, b e d); a the cell's lower-left point, b right of it, d above it, e above b.
    The diagonals alternate in a checkerboard."""
    return (r + c) % 2 == 0


def triangles(n: int) -> np.ndarray:
    """(2 (n-1)^2, 3) counter-clockwise triangles with alternating diagonals (:func:`splits_a_to_e`)."""
    r, c = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    r, c = r.ravel(), c.ravel()
    a, b = r * n + c, r * n + c + 1
    d, e = (r + 1) * n + c, (r + 1) * n + c + 1  # d above a, e above b
    even = splits_a_to_e(r, c)
    t1 = np.where(even[:, None], np.column_stack([a, b, e]), np.column_stack([a, b, d]))
    t2 = np.where(even[:, None], np.column_stack([a, e, d]), np.column_stack([b, e, d]))
    return np.vstack([t1, t2]).astype(np.int64)


def _pairs(n: int, dr: int, dc: int) -> np.ndarray:
    """Index pairs (i, j) with j = i shifted by (dr rows, dc columns), inside the grid."""
    r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ok = (r + dr < n) & (c + dc < n) & (c + dc >= 0)
    i = (r * n + c)[ok]
    return np.column_stack([i, i + dr * n + dc])


def structural_springs(n: int) -> np.ndarray:
    return np.vstack([_pairs(n, 0, 1), _pairs(n, 1, 0)]).astype(np.int64)


def shear_springs(n: int) -> np.ndarray:
    return np.vstack([_pairs(n, 1, 1), _pairs(n, 1, -1)]).astype(np.int64)


def bending_stencils(n: int) -> np.ndarray:
    """(S, 3) point triples (i-1, i, i+1) along rows and columns: the bending springs' stencils."""
    out = []
    for dr, dc in ((0, 1), (1, 0)):
        p = _pairs(n, 2 * dr, 2 * dc)
        out.append(np.column_stack([p[:, 0], p[:, 0] + dr * n + dc, p[:, 1]]))
    return np.vstack(out).astype(np.int64) if n >= 3 else np.zeros((0, 3), np.int64)


def bending_matrix(n: int, spacing_m: float, rigidity_nm: float) -> sp.csr_matrix:
    """Scalar (N, N) stiffness of the linear bending springs: energy = x^T K x / 2 per coordinate.

    Each stencil (a, b, c) along a grid line measures the second difference
    D x = x_a - 2 x_b + x_c, which is h^2 times the curvature vector of the
    cloth there. The energy B / 2 * kappa^2 per area h^2 then reads
    B / (2 h^2) |D x|^2: a quadratic, resolution-independent bending energy
    (the isometric bending model of Bergou et al. 2006 on a grid). A spring
    on second neighbours instead would give an energy quartic in curvature
    and a rigidity that changes with the grid.
    """
    st = bending_stencils(n)
    N = n * n
    if len(st) == 0 or rigidity_nm == 0.0:
        return sp.csr_matrix((N, N))
    rows = np.repeat(np.arange(len(st)), 3)
    D = sp.csr_matrix((np.tile([1.0, -2.0, 1.0], len(st)), (rows, st.ravel())), shape=(len(st), N))
    return ((rigidity_nm / spacing_m**2) * (D.T @ D)).tocsr()


def point_areas(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Area each point represents: a third of its triangles' areas (thesis eq. 3.3's A_i)."""
    a = 0.5 * np.linalg.norm(np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]]), axis=1)
    return np.bincount(tris.ravel(), weights=np.repeat(a / 3.0, 3), minlength=len(x))


def mesh_edges(tris: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh, (E, 2) with i < j."""
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def boundary_mask(n: int) -> np.ndarray:
    """True for points on the cloth's free edge."""
    r, c = np.divmod(np.arange(n * n), n)
    return (r == 0) | (c == 0) | (r == n - 1) | (c == n - 1)
