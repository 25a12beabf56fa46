"""The pinches' grip: stiff zero-length springs on weighted means of the cloth's points.

The grip is a set of groups. Group q belongs to one pinch, acts on its points
i with weights w_i (summing to 1) and draws their mean m_q(x) = sum_i w_i x_i
to where the pinch carries it:

    F_q = k_q (T_q - m_q(x)),   T_q = m_q(x_start) + lift_p n_p,   f_i = w_i F_q.

What the groups are is the pinch's ``pull.grip`` (:class:`wetcloth.model.Pinch`):

* ``fingertip``: one group per pinch, over every point under the disk, w_i the
  integral of point i's shape function over the disk over its area. F_q is the
  pull, spread over the disk as a uniform traction: the same material, the same
  shares on every grid, changing smoothly as the disk crosses grid lines.
* ``plate``: one group per point the plate covers in part (w = 1), of stiffness
  K_grip a_i / sum a, a_i the covered part of the point's cell; the points under
  it whole are kinematic.

Linear in x with the constant stiffness sum_q k_q w_q w_q^T (rank one per
group and axis): implicit Euler applies it matrix-free, the newton integrator
assembles it in its matrix, xpbd projects one compliant constraint per group, and
the explicit integrator counts it in its stable step. The groups' forces, summed
per pinch, are part of the pull. A fingertip at the object's surface lets go (its k
is 0 until it is lifted again, :meth:`Grip.release_at_surface`).
"""

import numpy as np
import scipy.sparse as sp


class Grip:
    def __init__(self, model):
        self.points = np.asarray(model.grip_points)
        self.owner = np.asarray(model.grip_group)  # (G,) the group of each entry
        self.weight = np.asarray(model.grip_weight)
        self.k = np.asarray(model.grip_group_k_n_m, float)  # (Q,)
        self.pinch = np.asarray(model.grip_group_pinch)  # (Q,) the pinch of each group
        self.n_groups = len(self.k)
        self.n_pinches = len(model.pinches)
        self.n_points = model.n_points
        # Every model builds disjoint groups of non-negative weights summing to 1 (a mean): a point
        # feels one group, a rigid lift carries a mean with it, and |w| sums to 1 in a row.
        assert len(np.unique(self.points)) == len(self.points) and (self.weight >= 0).all()
        dirs = np.array([p.direction for p in model.pinches]).reshape(-1, 3)
        start = np.array([p.start_height_m for p in model.pinches], float)
        self.dirs = dirs[self.pinch]  # (Q, 3) the direction each group's pinch lifts along
        self.start = start[self.pinch]  # (Q,)
        # (Q, N) the means as one sparse product.
        self._W = sp.csr_matrix((self.weight, (self.owner, self.points)), shape=(self.n_groups, self.n_points))
        self.base = self.means(np.asarray(model.x_start))
        self.k_n_m = self.k.copy()  # (Q,) each group's stiffness while it holds the cloth
        # A fingertip lowered to the object's surface lets the cloth go (release_at_surface); a plate is
        # bonded to the cloth and holds it at any height.
        self.releases = model.scene["pull"]["grip"] == "fingertip"
        self.surface_m = float(model.touch_gap_m)
        self.held = np.ones(self.n_groups, bool)
        self._stiffness_changed()
        size = np.bincount(self.owner, minlength=self.n_groups)
        self.shared = size[self.owner] > 1  # (G,) entries whose group holds several points (a fingertip)

    def _stiffness_changed(self) -> None:
        self.entry_k = self.k[self.owner]  # (G,) each entry's group stiffness
        self._kw = self.entry_k * self.weight  # (G,) k_q w_i

    def release_at_surface(self, x: np.ndarray, height_now_m: np.ndarray, height_next_m: np.ndarray) -> None:
        """A fingertip whose pinch ends the step at the object's surface (no higher than the contact's
        touch gap) has put the cloth down: its spring lets go (k = 0), so it neither holds the cloth
        against the object nor reads a push into it, and the object carries the cloth. Lifted off the
        surface again it grips the cloth where it lies: its target starts from the mean of ``x`` (the
        positions at the step's start) at the pinch's height there, ``height_now_m``."""
        if not self.releases:
            return
        held = np.asarray(height_next_m, float)[self.pinch] > self.surface_m
        if (held == self.held).all():
            return
        regrip = held & ~self.held
        if regrip.any():
            self.base[regrip] = self.means(x)[regrip] - self.lifts(height_now_m)[regrip, None] * self.dirs[regrip]
        self.held = held
        self.k = np.where(held, self.k_n_m, 0.0)
        self._stiffness_changed()

    def _scatter(self, values: np.ndarray) -> np.ndarray:
        """(N, ...) the entries' ``values`` at their points, zero elsewhere."""
        out = np.zeros((self.n_points,) + values.shape[1:])
        out[self.points] = values
        return out

    def means(self, x: np.ndarray) -> np.ndarray:
        """(Q, 3) each group's weighted mean of ``x`` (positions, or any per-point vectors)."""
        return self._W @ x

    def lifts(self, pinch_height_m: np.ndarray) -> np.ndarray:
        """(Q,) how far each group's pinch has carried it from the start."""
        return np.asarray(pinch_height_m, float)[self.pinch] - self.start

    def targets(self, pinch_height_m: np.ndarray) -> np.ndarray:
        """(Q, 3) each group's weighted mean of the start positions, lifted rigidly with its pinch."""
        return self.base + self.lifts(pinch_height_m)[:, None] * self.dirs

    def group_forces(self, x: np.ndarray, pinch_height_m: np.ndarray) -> np.ndarray:
        """(Q, 3) each group's spring force F_q; point i of the group feels w_i F_q."""
        return self.k[:, None] * (self.targets(pinch_height_m) - self.means(x))

    def per_pinch_n(self, x: np.ndarray, pinch_height_m: np.ndarray) -> np.ndarray:
        """(P, 3) the force each pinch's grip exerts on the cloth (its groups' F_q: the weights sum to 1)."""
        g = self.group_forces(x, pinch_height_m)
        return np.stack([np.bincount(self.pinch, weights=g[:, c], minlength=self.n_pinches) for c in range(3)], axis=1)

    def add_forces(self, x: np.ndarray, pinch_height_m: np.ndarray, f: np.ndarray) -> None:
        f[self.points] += self.weight[:, None] * self.group_forces(x, pinch_height_m)[self.owner]

    def stiffness_matvec(self, p: np.ndarray, out: np.ndarray, scale: float) -> None:
        """out += scale * sum_q k_q w_q w_q^T p (the grip's stiffness)."""
        out[self.points] += (scale * self._kw)[:, None] * self.means(p)[self.owner]

    def diagonal(self) -> np.ndarray:
        """(N,) the stiffness's diagonal k_q w_i^2, for preconditioners."""
        return self._scatter(self.entry_k * self.weight**2)

    def row_sums(self) -> np.ndarray:
        """(N,) the stiffness's absolute row sums k_q w_i sum_j w_j = k_q w_i: Gershgorin."""
        return self._scatter(self._kw)

    def target_load(self, pinch_height_m: np.ndarray) -> np.ndarray:
        """(N, 3) k_q w_i T_q: the targets' part of the grip force, for solvers that factor."""
        return self._scatter(self._kw[:, None] * self.targets(pinch_height_m)[self.owner])

    def matrix(self, n_points: int, shared: bool | None = None) -> sp.csr_matrix:
        """(N, N) scalar sum_q k_q w_q w_q^T, for solvers that factor their matrix; only the groups of
        several points (``shared=True``) or of one (``False``) if asked."""
        order = np.argsort(self.owner, kind="stable")
        bounds = np.searchsorted(self.owner[order], np.arange(self.n_groups + 1))
        rows, cols, vals = [], [], []
        for q in range(self.n_groups):
            if shared is not None and (bounds[q + 1] - bounds[q] > 1) != shared:
                continue
            sel = order[bounds[q]:bounds[q + 1]]
            pts, w = self.points[sel], self.weight[sel]
            r, c = np.meshgrid(pts, pts, indexing="ij")
            rows.append(r.ravel()), cols.append(c.ravel()), vals.append(self.k[q] * np.outer(w, w).ravel())
        if not rows:
            return sp.csr_matrix((n_points, n_points))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n_points, n_points))
