"""Bending: linear (isometric) bending springs on second neighbours, F = -K_b x.

K_b is constant (see :func:`wetcloth.cloth.bending_matrix`), so the implicit
solver adds it to its system matrix once per time step size, and the
force is one sparse product per step.
"""

import numpy as np
import scipy.sparse as sp


def add_bending(K_bend: sp.csr_matrix, x: np.ndarray, f: np.ndarray) -> None:
    f -= K_bend @ x


def bending_energy_j(K_bend: sp.csr_matrix, x: np.ndarray) -> float:
    return float(0.5 * (x * (K_bend @ x)).sum())
