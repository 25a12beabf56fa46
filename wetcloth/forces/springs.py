"""Springs and their damping: F = k max(|d| - L0, 0) d/|d| plus c (dv . d^) d^ along each spring.

The structural (grid neighbours) and shear (diagonal) springs resist
stretching only. Woven fabric buckles instead of carrying compression (its
compressive resistance is its bending rigidity, :mod:`bending`), and a
spring that pushes when compressed has a negative transverse stiffness
k (1 - L0 / l) < 0: the buckling mode, which an implicit step of a few
milliseconds amplifies tenfold per step (seen here) unless its Jacobian is
dropped, which then leaves the same force explicit. With tension-only springs
the energy k/2 max(l - L0, 0)^2 is convex and its Hessian,
k [u u^T + (1 - L0 / l) (I - u u^T)] in tension and 0 in compression, is
exact and positive semi-definite: the implicit step is unconditionally
stable and needs no approximation. :meth:`Springs.blocks` gives those
blocks plus the damping block c u u^T.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class Springs:
    def __init__(self, pairs: np.ndarray, rest_m: np.ndarray, k_n_m: np.ndarray, c_n_s_m: np.ndarray, n_points: int):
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

    def geometry(self, x: np.ndarray) -> None:
        d = x[self.j] - x[self.i]
        self.length = np.sqrt((d * d).sum(axis=1))
        self.u = d / np.maximum(self.length, 1e-15)[:, None]

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray, damping: bool) -> None:
        """Add spring (and damping) forces; leaves ``self.u``/``self.length`` at ``x`` for :meth:`blocks`."""
        self.geometry(x)
        mag = self.k * np.maximum(self.length - self.rest, 0.0)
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
        H = (k * (1.0 - alpha))[:, None, None] * uu
        H += (k * alpha)[:, None, None] * np.eye(3)
        H += (dt_s * self.c)[:, None, None] * uu
        return H

    def energy_j(self, x: np.ndarray) -> float:
        d = x[self.j] - x[self.i]
        length = np.sqrt((d * d).sum(axis=1))
        return float(0.5 * (self.k * np.maximum(length - self.rest, 0.0) ** 2).sum())

    def max_strain(self, x: np.ndarray) -> float:
        d = x[self.j] - x[self.i]
        return float((np.sqrt((d * d).sum(axis=1)) / self.rest - 1.0).max()) if len(self.rest) else 0.0
