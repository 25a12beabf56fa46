"""Symplectic (semi-implicit) Euler with adaptive substeps.

v <- v + h F(x, v) / m, then contact and friction on v, then x <- x + h v.
The substep h is the largest stable one for the current stiffness
(:meth:`Solver.stable_dt`: springs, bending, adhesion and the air pockets'
Boyle stiffness, which grows as a pocket holding air is squeezed), so the
user's ``dt_s`` is only how often the state is reported: a step of
``dt_s`` takes ceil(dt_s / h) substeps. Explicit, so each substep is cheap,
but this cloth needs tens to hundreds of them per 1/60 s frame.
"""

from __future__ import annotations

import math

import numpy as np

from ..forces.contact import resolve_contact
from ..scene import SceneError
from .base import Solver


class SymplecticEuler(Solver):
    name = "symplectic"

    def __init__(self, model):
        super().__init__(model)
        self.last_substeps = 0
        self._last_air = None  # the last substep's pressure force and positions (the ledger's trapezoid)

    def substeps(self, dt_s: float) -> int:
        """Stable substeps for a step of ``dt_s``; refuses to run past the cap unstably."""
        need = max(1, math.ceil(dt_s / self.stable_dt() - 1e-9))
        if need > self.model.max_substeps:
            raise SceneError(
                f"solver.max_substeps = {self.model.max_substeps} is too few: a stable symplectic step of "
                f"{dt_s:g} s needs {need} substeps now; raise solver.max_substeps, lower solver.dt_s, "
                "or use solver.integrator = 'implicit'")
        return need

    def _step(self, state, control, dt_s: float) -> None:
        n_sub = self.substeps(dt_s)
        self.last_substeps = n_sub
        h = dt_s / n_sub
        reaction = np.zeros((len(self.pinned), 3))
        self._ratio = 0.0
        for k in range(n_sub):
            reaction += self._substep(state, control, h, state.t_s + k * h)
        state.friction_ratio_max = self._ratio
        self.store_pinch_forces(state, reaction / n_sub)

    def _substep(self, state, control, h: float, t_s: float) -> np.ndarray:
        m = self.model
        x, v = state.x, state.v
        targets = self.advance_pinches(state, control, h, t_s)
        d, n = self.contact_geometry(state)
        f = self.forces.evaluate(state, x, v, d, n, h)
        pin = self.pinned
        v_pin_old = v[pin].copy()
        v += (h / np.asarray(m.mass_kg))[:, None] * f
        v[pin] = (targets - x[pin]) / h
        reaction = np.asarray(m.mass_kg)[pin, None] * (v[pin] - v_pin_old) / h - f[pin]
        if self.contact:
            self._ratio = max(self._ratio, resolve_contact(v, d, n, self.free, h, m.friction_static,
                                                           m.friction_kinetic,
                                                           self.forces.film_clamp_n * (h / np.asarray(m.mass_kg))))
        if self.forces.air is not None:
            # The pressure force applied at this substep's start: its work along the path, by the
            # trapezoidal rule between consecutive substeps' forces.
            if self._last_air is not None and self._last_air[1].shape == x.shape:
                f0, x0 = self._last_air
                self.applied_air_work_j += 0.5 * float(((f0 + self.forces.air.force) * (x - x0)).sum())
            self._last_air = (self.forces.air.force.copy(), x.copy())
        x += h * v
        x[pin] = targets
        self.finish_positions(state)
        return reaction
