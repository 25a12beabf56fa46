"""What every solver shares: the step interface, the pinches' kinematics and the stable explicit step."""

from __future__ import annotations

import math

import numpy as np

from ..forces import Forces
from ..forces.contact import project_out, update_touching


class Solver:
    """``step(state_in, state_out, control, dt)`` advances a state by ``dt`` seconds.

    ``state_out`` may be ``state_in`` (advanced in place). Every integrator
    takes the same model, state and control, so swapping one is one argument.
    """

    name = "base"

    def __init__(self, model):
        self.model = model
        self.forces = Forces(model)
        self.free = ~np.asarray(model.pinned)
        self.contact = model.has("contact")
        # Pinned points: their pinch (-1: the held edge), base positions and lift direction.
        pinned = np.flatnonzero(model.pinned)
        self.pinned = pinned
        owner = np.full(model.n_points, -1, np.int64)
        for k, p in enumerate(model.pinches):
            owner[p.indices] = k
        self.pinned_owner = owner[pinned]
        self.pinned_base = np.asarray(model.x_start)[pinned]
        self.pinned_dir = np.array([model.pinches[k].direction if k >= 0 else np.zeros(3) for k in self.pinned_owner]).reshape(-1, 3)
        self.pinch_start = np.array([p.start_height_m for p in model.pinches] + [0.0])
        self.omega2_model, self.zeta_rate = self._model_frequencies()
        self._geometry = None  # (positions, d, n) of the last collider query

    # -- interface ------------------------------------------------------------
    def step(self, state_in, state_out, control, dt_s: float | None = None) -> None:
        dt = self.model.dt_s if dt_s is None else dt_s
        if state_out is not state_in:
            state_out.assign(state_in)
        state_out.pinch_force_n = np.zeros((len(self.model.pinches), 3))  # the step stores its own
        state_out.friction_ratio_max = 0.0
        self.forces.gravity_m_s2 = np.asarray(self.model.gravity_m_s2, float) + np.asarray(
            getattr(control, "body_acceleration_m_s2", np.zeros(3)), float)
        self.applied_air_work_j = 0.0  # the step's integrator adds the work of the pressure force it applies
        if self.forces.grip is not None and self.contact:
            self.forces.grip.release_at_surface(state_out.x, state_out.pinch_height_m,
                                                self.pinch_heights_after(state_out, control, dt, state_out.t_s))
        self._step(state_out, control, dt)
        state_out.t_s += dt
        state_out.steps += 1
        self._observe(state_out)

    def _observe(self, state) -> None:
        """Bring the contact flags and the pockets' volume and pressure up to the final positions.

        The air carried over is unchanged (no time passes), so a state's observables
        all describe the same instant: P V = K holds for the positions it reports; and the
        energy ledger adds the step's work.
        """
        if self.contact:
            d, n = self.contact_geometry(state)
            if self.forces.air is not None:
                self._ledger(state)
                self.forces.air.update(state, state.x, d, n, 0.0)
        if self.forces.grip is not None:
            # The grip's pull at the final positions adds to the rigidly held points' reaction.
            state.pinch_force_n = state.pinch_force_n + self.forces.grip.per_pinch_n(state.x, state.pinch_height_m)

    def _step(self, state, control, dt_s: float) -> None:
        raise NotImplementedError

    def _ledger(self, state) -> None:
        """Add the step's work of the pressure force the integrator applied (``self.applied_air_work_j``,
        which each integrator adds up as it moves the cloth) to the energy ledger. The air's side, the fall
        of its energy at the air it held, AirPockets.update adds at each relabelling; a force that is the
        gradient of the air's energy does the air's work, up to the integrator's own error of order its
        step."""
        state.pressure_force_work_j += self.applied_air_work_j

    # -- shared pieces -----------------------------------------------------------
    def pinch_heights_after(self, state, control, dt_s: float, t_s: float) -> np.ndarray:
        """Each pinch's height after a step of ``dt_s`` from ``t_s``: towards its target at the bounded speed."""
        if len(state.pinch_height_m) and t_s + dt_s > self.model.pull_delay_s:
            move = control.pull_speed_m_s * dt_s
            gap = control.pull_height_m - state.pinch_height_m
            return state.pinch_height_m + np.clip(gap, -move, move)
        return state.pinch_height_m

    def advance_pinches(self, state, control, dt_s: float, t_s: float) -> np.ndarray:
        """Move every pinch towards its target height at the bounded speed; return the pinned points' targets."""
        state.pinch_height_m = self.pinch_heights_after(state, control, dt_s, t_s)
        lift = np.append(state.pinch_height_m, 0.0) - self.pinch_start
        return self.pinned_base + lift[self.pinned_owner][:, None] * self.pinned_dir

    def query(self, x: np.ndarray):
        """The collider's signed distance and normal at ``x``, remembered for the same positions.

        A step's final projection, its end-of-step observation and the next step's start
        ask at the same positions: one query answers them all (it matters for meshes).
        """
        cached = self._geometry
        if cached is not None and cached[0].shape == x.shape and np.array_equal(cached[0], x):
            return cached[1], cached[2]
        d, n = self.model.collider.query(x)
        self._geometry = (x.copy(), d, n)
        return d, n

    def contact_geometry(self, state):
        """Signed distance and normal at the current positions; updates the touching flags."""
        d, n = self.query(state.x)
        if self.contact:
            update_touching(state.touching, d, self.model.touch_gap_m, self.model.lift_gap_m)
        return d, n

    def store_pinch_forces(self, state, reaction: np.ndarray) -> None:
        """Sum the pinned points' reaction forces (N, each (k, 3)) per pinch."""
        P = len(self.model.pinches)
        own = self.pinned_owner
        sel = own >= 0
        out = np.zeros((P, 3))
        for c in range(3):
            out[:, c] = np.bincount(own[sel], weights=reaction[sel, c], minlength=P)
        state.pinch_force_n = out

    def finish_positions(self, state) -> None:
        if self.contact:
            project_out(*self.query(state.x), state.x, state.v, self.free)

    def _model_frequencies(self) -> tuple[float, float]:
        """Gershgorin bound on omega^2 of M^-1 K for springs, bending and adhesion; damping rate per omega^2."""
        m = self.model
        mass = np.asarray(m.mass_kg)
        k_sum = np.abs(self.forces.springs.B_abs) @ np.asarray(m.stiffness_n_m)
        omega2 = 2.0 * k_sum / mass
        if m.has("bending"):
            omega2 = omega2 + np.asarray(abs(m.bending).sum(axis=1)).ravel() / mass
        if m.has("adhesion"):
            omega2 = omega2 + m.adhesion_pa * np.asarray(m.area_m2) / (m.capillary_range_m * mass)
        if m.has("grip"):
            grip = self.forces.grip
            omega2 = omega2 + grip.row_sums() / mass
        free = self.free
        w2 = float(omega2[free].max()) if free.any() else 0.0
        beta = m.scene["cloth"]["damping_s"]
        drag_rate = float((np.asarray(m.drag_n_s_m) / mass).max())
        return w2, (beta, drag_rate)

    def stable_dt(self) -> float:
        """Largest stable symplectic Euler step for the current stiffness (half the Gershgorin bound: at 0.8 of it an undamped swing gained energy)."""
        w2 = self.omega2_model
        if self.forces.air is not None:
            w2 += self.forces.air.stable_omega2(np.asarray(self.model.mass_kg))
        if w2 <= 0:
            return math.inf
        w = math.sqrt(w2)
        beta, drag_rate = self.zeta_rate
        zeta = (beta * w2 + drag_rate) / (2.0 * w)
        # 2 / w * (sqrt(1 + zeta^2) - zeta), written without the cancellation at large zeta.
        return 0.5 * 2.0 / (w * (math.sqrt(1.0 + zeta * zeta) + zeta))
