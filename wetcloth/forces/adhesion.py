"""Adhesion of the water film (thesis eq. 3.6): a cohesive law with the film's work of adhesion.

A wet point near the surface is drawn onto it by a traction that falls
linearly from its peak t_0 at contact to zero at the cohesive range delta:

    t(g) = t_0 (1 - g / delta)  for 0 <= g <= delta,   t_0 = 2 W / delta,

over the point's area, along -n, so that separating a unit area costs
exactly the film's work of adhesion W = w gamma (1 + cos theta)
(Young-Dupre; 2 w gamma on a wetting surface), whatever the grid.

The range is regularised against the grid spacing h, as fracture mechanics
does for cohesive zones: delta = max(h_c, ``wet.adhesion_range_cells`` h), with
h_c the film's own capillary range. With delta = h_c (0.5 mm, far below any
grid spacing) a point would snap off only when pulled with t_0 h^2, so a peel
front of width b needs a tension of about t_0 h per width, which grows with h
and has nothing to do with W; the regularised zone spans a few cells, the
front advances smoothly, and the peel force follows the energy balance
(Kendall 1975: F (1 - cos phi) = W b). The price: over a coarse grid the
traction reaches up to delta above the surface and its peak t_0 is lower.

The film's Laplace suction at contact is what friction sees: a touching point
is pressed on with 2 W / h_c in all (the unregularised law's peak), of which
t_0 is the traction above and the rest, ``Forces.film_clamp_n``, is added to
the normal force of friction only (eq. 3.4, 3.5). So the wall cling does not
weaken on a coarse grid; the clamp does no work, the work of adhesion stays W.

The force is bounded and treated explicitly by all integrators; its stiffness
t_0 A / delta enters the symplectic integrator's stable step.
"""

import numpy as np


def work_of_adhesion_j_m2(wetness: float, surface_tension_n_m: float, contact_angle_deg: float) -> float:
    """W = w gamma (1 + cos theta): the energy per area to separate the wet cloth from the object."""
    return wetness * surface_tension_n_m * (1.0 + np.cos(np.radians(contact_angle_deg)))


def cohesive_range_m(capillary_range_m: float, range_cells: float, spacing_m: float) -> float:
    """delta = max(h_c, cells * h): the film's range, regularised against the grid spacing."""
    return max(capillary_range_m, range_cells * spacing_m)


def add_adhesion(adhesion_pa: float, range_m: float, area_m2: np.ndarray, d: np.ndarray, n: np.ndarray,
                 f: np.ndarray) -> None:
    """Add t(g) A n_into the object for every point (pinched ones too: the pull then carries their film)."""
    fade = np.clip(1.0 - d / range_m, 0.0, 1.0)
    f -= (adhesion_pa * area_m2 * fade)[:, None] * n


def adhesion_energy_j(adhesion_pa: float, range_m: float, area_m2: np.ndarray, d: np.ndarray) -> float:
    """Potential of the cohesive law, -sum A_i integral_g^delta t(s) ds (zero once every point is clear)."""
    g = np.clip(d, 0.0, range_m)
    rest = 0.5 * adhesion_pa * range_m * (1.0 - g / range_m) ** 2
    return float(-(area_m2 * rest).sum())
