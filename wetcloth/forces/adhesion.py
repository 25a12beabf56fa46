"""Adhesion of the water film (thesis eq. 3.6).

A wet point within the capillary range of the surface is drawn onto it by the
film's Laplace suction p_cap = w 2 gamma cos(theta_c) / h_c acting on the
point's area, fading linearly from full strength at contact to zero at the
capillary range h_c. It points into the object (along -n), so it adds to the
normal force and, through it, to friction: it is what holds a wet cloth on a
vertical wall. The force is bounded (at most p_cap A per point) and is
treated explicitly by both integrators; its stiffness p_cap A / h_c enters
the symplectic integrator's stable step.
"""

import numpy as np


def add_adhesion(adhesion_pa: float, range_m: float, area_m2: np.ndarray, d: np.ndarray, n: np.ndarray,
                 free: np.ndarray, f: np.ndarray) -> None:
    fade = np.clip(1.0 - d / range_m, 0.0, 1.0)
    fade[~free] = 0.0
    f -= (adhesion_pa * area_m2 * fade)[:, None] * n
