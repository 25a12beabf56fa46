"""The fingertip's grip: a stiff zero-length spring on each point a pinch covers in part.

A pinch of radius r holds pi r^2 of cloth (:class:`wetcloth.model.Pinch`):
the points wholly under the fingertip are kinematic, and each point whose
cell it covers in part is drawn to where the fingertip carries it,

    F_i = k_i (x_start_i + lift_p n_p - x_i),   k_i = K_grip a_i / (pi r^2),

with a_i the covered part of the point's cell, so the grip's stiffness per
held area is the same on every grid. Linear with a constant stiffness: the
implicit integrator puts k_i on its matrix diagonal, the explicit one counts
it in its stable step. The reaction, summed per pinch, is part of the pull.
"""

import numpy as np


class Grip:
    def __init__(self, model):
        self.points = np.asarray(model.grip_points)
        self.owner = np.asarray(model.grip_owner)
        self.k = np.asarray(model.grip_k_n_m)
        self.base = np.asarray(model.x_start)[self.points]
        self.dirs = np.array([p.direction for p in model.pinches]).reshape(-1, 3)
        self.start = np.array([p.start_height_m for p in model.pinches], float)
        self.n_pinches = len(model.pinches)

    def targets(self, pinch_height_m: np.ndarray) -> np.ndarray:
        lift = (np.asarray(pinch_height_m) - self.start)[self.owner]
        return self.base + lift[:, None] * self.dirs[self.owner]

    def forces(self, x: np.ndarray, pinch_height_m: np.ndarray) -> np.ndarray:
        """(G, 3) the grip's force on each gripped point."""
        return self.k[:, None] * (self.targets(pinch_height_m) - x[self.points])

    def add_forces(self, x: np.ndarray, pinch_height_m: np.ndarray, f: np.ndarray) -> None:
        np.add.at(f, self.points, self.forces(x, pinch_height_m))

    def per_pinch_n(self, x: np.ndarray, pinch_height_m: np.ndarray) -> np.ndarray:
        """(P, 3) the force each pinch's grip exerts on the cloth."""
        g = self.forces(x, pinch_height_m)
        return np.stack([np.bincount(self.owner, weights=g[:, c], minlength=self.n_pinches) for c in range(3)], axis=1)
