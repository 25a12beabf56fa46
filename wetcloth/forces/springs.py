"""Springs and their damping: F = k s(|d| - L0) d/|d| plus c (dv . d^) d^ along each spring.

The structural (grid neighbours) and shear (diagonal) springs. Woven fabric
carries compression poorly: it buckles. So a compressed spring is softer,
``compression_ratio`` times k (default 0.3; 0 makes tension-only springs).
For the implicit integrator, :meth:`Springs.blocks` gives each spring's 3x3
block: in tension the exact Hessian k [u u^T + (1 - L0/l) (I - u u^T)]
(positive semi-definite); in compression only the axial part
ratio * k u u^T. The dropped transverse part of a compressed spring,
ratio * k (1 - L0/l) < 0, is the buckling mode: treated implicitly it makes
the system indefinite, and with full compressive stiffness an implicit step
of 4 ms amplified it tenfold per step (seen here); softer compression and
1 ms steps keep its explicit growth near the physical buckling rate. The
damping block is c u u^T.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class Springs:
    def __init__(self, pairs: np.ndarray, rest_m: np.ndarray, k_n_m: np.ndarray, c_n_s_m: np.ndarray, n_points: int,
                 compression_ratio: float = 0.0):
        self.compression = compression_ratio
        self.i, self.j = pairs[:, 0], pairs[:, 1]
        self.rest = rest_m
        self.k = k_n_m
        self.c = c_n_s_m
        S = len(pairs)
        cols = np.concatenate([np.arange(S), np.arange(S)])
        # f_points = B @ f_springs with +1 at i and -1 at j (a force along d = x_j - x_i pulls i towards j).
        self.B = sp.csr_matrix((np.concatenate([np.ones(S), -np.ones(S)]), (np.concatenate([self.i, self.j]), cols)),
                               shape=(n_points, S))
        self.B_abs = abs(self.B).tocsr()
        self.u = np.zeros((S, 3))
        self.length = np.zeros(S)

    @classmethod
    def from_model(cls, model) -> "Springs":
        return cls(model.springs, model.rest_length_m, model.stiffness_n_m, model.damping_n_s_m, model.n_points,
                   model.scene["cloth"]["compression_ratio"])

    def geometry(self, x: np.ndarray) -> None:
        d = x[self.j] - x[self.i]
        self.length = np.sqrt((d * d).sum(axis=1))
        self.u = d / np.maximum(self.length, 1e-15)[:, None]

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray, damping: bool) -> None:
        """Add spring (and damping) forces; leaves ``self.u``/``self.length`` at ``x`` for :meth:`blocks`."""
        self.geometry(x)
        stretch = self.length - self.rest
        mag = self.k * np.where(stretch > 0, stretch, self.compression * stretch)
        if damping:
            mag = mag + self.c * ((v[self.j] - v[self.i]) * self.u).sum(axis=1)
        f += self.B @ (mag[:, None] * self.u)

    def blocks(self, dt_s: float) -> np.ndarray:
        """(S, 3, 3) blocks dt^2 K_e + dt C_e of the implicit system, at the last geometry."""
        u = self.u
        uu = u[:, :, None] * u[:, None, :]
        taut = self.length > self.rest
        alpha = np.where(taut, 1.0 - self.rest / np.maximum(self.length, 1e-15), 0.0)
        k = np.where(taut, dt_s * dt_s * self.k, 0.0)
        # Compressed: the axial stiffness only (its transverse part is negative: buckling).
        H = ((k * (1.0 - alpha)) + np.where(taut, 0.0, dt_s * dt_s * self.compression * self.k))[:, None, None] * uu
        H += (k * alpha)[:, None, None] * np.eye(3)
        H += (dt_s * self.c)[:, None, None] * uu
        return H

    def energy_j(self, x: np.ndarray) -> float:
        d = x[self.j] - x[self.i]
        length = np.sqrt((d * d).sum(axis=1))
        stretch = length - self.rest
        return float(0.5 * (self.k * np.where(stretch > 0, 1.0, self.compression) * stretch**2).sum())
