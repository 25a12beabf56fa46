"""Force terms, one physical effect per module, and :class:`Forces`, which sums the active ones.

| effect     | module        | thesis          |
|------------|---------------|-----------------|
| gravity    | gravity.py    | eq. 3.3         |
| springs    | springs.py    | (mass-spring)   |
| damping    | springs.py    | along springs   |
| bending    | bending.py    | bending springs |
| drag       | drag.py       | air drag        |
| grip       | grip.py       | the pinch       |
| contact    | contact.py    | eq. 3.4         |
| friction   | contact.py    | eq. 3.5         |
| adhesion   | adhesion.py   | eq. 3.6         |
| air        | pressure.py   | eq. 3.7 - 3.10  |

A scene turns on only what it needs (``Model.effects``): a dry scene builds
no air pockets and computes no adhesion.
"""

from __future__ import annotations

import numpy as np

from .adhesion import add_adhesion
from .bending import add_bending
from .drag import add_drag
from .gravity import add_gravity
from .grip import Grip
from .pressure import AirPockets
from .springs import Springs


class Forces:
    """The active force terms of one model, with their precomputed data and buffers."""

    def __init__(self, model):
        self.m = model
        self.springs = Springs.from_model(model)
        self.air = AirPockets(model) if model.has("air") else None
        self.free = ~np.asarray(model.pinned)
        self.f = np.zeros((model.n_points, 3))
        # Gravity and the control's body acceleration (Solver.step sets it each step).
        self.gravity_m_s2 = np.asarray(model.gravity_m_s2, float).copy()
        self.damping = model.has("damping")
        self.grip = Grip(model) if model.has("grip") else None
        # The film's suction at contact beyond the cohesive traction: friction's normal force
        # only (forces/adhesion.py). Solvers add it at their contact points.
        self.film_clamp_n = (model.film_clamp_pa * np.asarray(model.area_m2) if model.has("adhesion")
                             else np.zeros(model.n_points))

    def evaluate(self, state, x: np.ndarray, v: np.ndarray, d: np.ndarray, n: np.ndarray, dt_s: float) -> np.ndarray:
        """Total force on every point at (x, v); ``state.touching`` must already be current.

        Updates the air pockets in ``state`` (their air carries over by ``dt_s``).
        Returns a buffer owned by this object: copy it to keep it.
        """
        m, f = self.m, self.f
        f[:] = 0.0
        add_gravity(m.mass_kg, self.gravity_m_s2, f)
        self.springs.add_forces(x, v, f, self.damping)
        if m.has("bending"):
            add_bending(m.bending, x, f)
        if m.has("drag"):
            add_drag(m.drag_n_s_m, v, f)
        if self.grip is not None:
            self.grip.add_forces(x, state.pinch_height_m, f)
        if m.has("adhesion"):
            add_adhesion(m.adhesion_pa, m.capillary_range_m, m.area_m2, d, n, f)
        if self.air is not None:
            self.air.update(state, x, d, n, dt_s)
            self.air.add_forces(f)
        return f
