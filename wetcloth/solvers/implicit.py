"""Implicit (backward) Euler, linearised once per step (Baraff & Witkin 1998).

(M - dt dF/dv - dt^2 dF/dx) dv = dt (F + dt dF/dx v),  v += dv,  x += dt v.

The system matrix holds the springs' stiffness and damping blocks (assembled
into a CSR pattern fixed at start-up: only its values change per step), the
constant bending matrix, the air drag, and, applied matrix-free, the grip's
rank-one stiffness k w w^T per pinch and the rank-one
Boyle stiffness (K / V^2) g g^T of each sealed pocket, g = dV/dx: the stiff
part of the pressure when a pocket holding air is squeezed, and the rim's
normal stiffness (a rim triangle's suction grows with its gap over
``air.rim_opening_m``, forces/pressure.py). The pressure difference times the
volume's curvature, adhesion and friction stay explicit (they are bounded).

Constraints enter the conjugate-gradient solve through Baraff & Witkin's
filter: pinched points are fully prescribed, and points in contact (those
the explicit forces would carry into the object within the step) have their
normal velocity prescribed so that they land on the surface. After a solve
the constraint forces are read from the residual: contact points that the
object would have to pull are released, free points that would still
penetrate are added, and the system is solved again from that solution until
the contact set is consistent (at most ``MAX_PASSES`` solves). Coulomb
friction (eq. 3.5) is part of the same solve: a contact point that stuck is
held (its tangential velocity prescribed zero), and the constraint's force
read from the residual is its friction and normal force (eq. 3.4), so a
stuck point's friction never exceeds mu_s F_n; past it the point slides
with kinetic friction mu_k F_n against its slip, F_n from the last pass.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .base import Solver

FREE, NORMAL, FULL = 0, 1, 2
MAX_PASSES = 12
STICK_SPEED_M_S = 1e-3  # a contact point that slides slower than this sticks in the next step


class ImplicitEuler(Solver):
    name = "implicit"

    def __init__(self, model):
        super().__init__(model)
        self._build_pattern()
        self._base_dt = None
        self.last_iterations = 0
        self.dv_guess = np.zeros((model.n_points, 3))
        self.stuck = np.ones(model.n_points, bool)  # which contact points stuck in the last step


    # -- the sparse pattern ---------------------------------------------------------
    def _build_pattern(self) -> None:
        m = self.model
        N = m.n_points
        n3 = 3 * N
        sp_i, sp_j = self.forces.springs.i, self.forces.springs.j
        a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        a, b = a.ravel(), b.ravel()  # block entry order (a, b) row-major, as H.reshape(S, 9)
        key = lambda r, c: r.astype(np.int64) * n3 + c.astype(np.int64)
        k_ij = key(3 * sp_i[:, None] + a, 3 * sp_j[:, None] + b).ravel()
        k_ji = key(3 * sp_j[:, None] + a, 3 * sp_i[:, None] + b).ravel()
        pts = np.arange(N)
        k_diag = key(3 * pts[:, None] + a, 3 * pts[:, None] + b).ravel()
        Kb = m.bending.tocoo()
        k_bend = key(3 * Kb.row[:, None] + np.arange(3), 3 * Kb.col[:, None] + np.arange(3)).ravel()
        keys = np.unique(np.concatenate([k_ij, k_ji, k_diag, k_bend]))
        rows, cols = np.divmod(keys, n3)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n3))])
        self.data = np.zeros(len(keys))
        self.A = sp.csr_matrix((self.data, cols.astype(np.int32), indptr.astype(np.int32)), shape=(n3, n3))
        self.data = self.A.data  # the matrix's own buffer: written in place each step
        self.s_ij = np.searchsorted(keys, k_ij)
        self.s_ji = np.searchsorted(keys, k_ji)
        self.s_diag = np.searchsorted(keys, k_diag)
        self.s_bend = np.searchsorted(keys, k_bend)
        self.bend_vals = np.repeat(Kb.data, 3)
        self.s_dof_diag = np.searchsorted(keys, key(np.arange(n3), np.arange(n3)))

    def _base(self, dt_s: float) -> np.ndarray:
        """The step-independent part: M + dt * drag + dt^2 K_bend (cached per dt; the grip's rank-one
        stiffness is applied matrix-free)."""
        if self._base_dt != dt_s:
            m = self.model
            base = np.zeros_like(self.data)
            base[self.s_dof_diag] += np.repeat(np.asarray(m.mass_kg) + dt_s * np.asarray(m.drag_n_s_m), 3)
            if m.has("bending"):
                base[self.s_bend] += dt_s * dt_s * self.bend_vals
            self._base_data, self._base_dt = base, dt_s
        return self._base_data

    def _assemble(self, dt_s: float) -> None:
        H = self.forces.springs.blocks(dt_s).reshape(-1, 9)
        self.data[:] = self._base(dt_s)
        self.data[self.s_ij] -= H.ravel()
        self.data[self.s_ji] -= H.ravel()  # the blocks are symmetric
        self.data[self.s_diag] += (self.forces.springs.B_abs @ H).ravel()
        if self.forces.air is not None:  # the rim's normal stiffness, 3 x 3 blocks on the diagonal
            pts, blocks = self.forces.air.rim_blocks()
            if len(pts):
                self.data[self.s_diag.reshape(-1, 9)[pts]] += dt_s * dt_s * blocks.reshape(-1, 9)

    def _matvec(self, p: np.ndarray, dt_s: float) -> np.ndarray:
        out = (self.A @ p.ravel()).reshape(-1, 3)
        if self.forces.grip is not None:
            self.forces.grip.stiffness_matvec(p, out, dt_s * dt_s)
        if self.forces.air is not None:
            self.forces.air.rank_one_matvec(p, out, dt_s * dt_s)
        return out

    # -- the step -------------------------------------------------------------------
    def _step(self, state, control, dt_s: float) -> None:
        m = self.model
        mass = np.asarray(m.mass_kg)
        x, v = state.x, state.v
        targets = self.advance_pinches(state, control, dt_s, state.t_s)
        d, n = self.contact_geometry(state)
        f = self.forces.evaluate(state, x, v, d, n, dt_s).copy()
        self._assemble(dt_s)
        # b = dt (F + dt dF/dx v) with dF/dx = -(K_springs + K_bend + rank one); the damping part of A is not in it.
        Kv = self._matvec(v, dt_s) - mass[:, None] * v - dt_s * np.asarray(m.drag_n_s_m)[:, None] * v
        Kv -= dt_s * self._damping_matvec(v)
        b = dt_s * f - Kv  # Kv here is dt^2 K v
        # Constraints.
        ctype = np.zeros(m.n_points, np.int8)
        z = np.zeros_like(v)
        pin = self.pinned
        ctype[pin] = FULL
        z[pin] = (targets - x[pin]) / dt_s - v[pin]
        if self.contact:
            v_land = -np.maximum(d, 0.0) / dt_s
            v_pred = v + dt_s * f / mass[:, None]
            cand = self.free & np.isfinite(d) & ((v_pred * n).sum(axis=1) < v_land)
        else:
            cand = np.zeros(m.n_points, bool)
            v_land = np.zeros(m.n_points)
        # Coulomb friction inside the solve (eq. 3.4, 3.5): a contact point that stuck is held, tangential
        # velocity zero; the constraint's force r is read from the residual, its normal part the normal
        # force F_n (what presses the point on, the pockets' suction included), and the film's clamp adds
        # to it for friction. A held point whose tangential constraint force passes mu_s (F_n + clamp)
        # slides, feeling kinetic friction mu_k (F_n + clamp) against its slip, that F_n from the last pass;
        # a sliding point whose slip would turn against its friction sticks again.
        clamp = self.forces.film_clamp_n
        stick = self.stuck.copy()
        friction = np.zeros_like(v)  # kinetic friction on the sliding points (N)
        slide_dir = np.zeros_like(v)  # and its direction
        if self.contact:
            vt = v - (v * n).sum(axis=1)[:, None] * n
            speed = np.sqrt((vt * vt).sum(axis=1))
            moving = speed > STICK_SPEED_M_S
            slide_dir[moving] = -vt[moving] / speed[moving, None]
        fn = np.zeros(m.n_points)
        restuck = np.zeros(m.n_points, bool)
        released = np.zeros(m.n_points, bool)
        frictionless = np.zeros(m.n_points, bool)  # released in this step and back on the object
        self.last_iterations = 0
        self.last_passes = 0
        for attempt in range(MAX_PASSES + 1):
            ctype[self.free] = FREE
            ctype[cand & ~stick] = NORMAL
            ctype[cand & stick] = FULL
            self._contact_targets(z, v, n, v_land, cand)
            full = cand & stick
            z[full] = v_land[full, None] * n[full] - v[full]
            b_eff = b + dt_s * np.where((cand & ~stick & ~frictionless)[:, None], friction, 0.0)
            dv = self._pcg(b_eff, z, ctype, n, dt_s)
            self.dv_guess = dv
            self.last_passes += 1
            if not self.contact or attempt == MAX_PASSES:
                break
            # The constraint forces; contact points the object would have to pull are released; free
            # points that would still penetrate are added; the sets of stuck and sliding points follow
            # the cone; then the system is solved again from this solution. A point held one step too
            # long while the pinch rises stores tension that snaps back, so the passes go on until the
            # sets are consistent (as a lifted tent peels a ring a pass). Each change is one way within a
            # step, so the passes end: a point released that comes back is held on the object without
            # friction; one that slid and stopped sticks, and slides again if it must.
            r = (self._matvec(dv, dt_s) - b_eff) / dt_s
            fn_new = (r * n).sum(axis=1)
            ft = r - fn_new[:, None] * n
            ft_norm = np.sqrt((ft * ft).sum(axis=1))
            load = np.maximum(fn_new, 0.0) + clamp
            slip = cand & stick & (fn_new >= 0.0) & (ft_norm > m.friction_static * load * (1 + 1e-9))
            if attempt == MAX_PASSES - 1:
                # The last pass: only what Coulomb's bound needs, stuck points past their cone slide.
                release = pen = stop = np.zeros(m.n_points, bool)
                changed_load = False
            else:
                release = cand & ~frictionless & (fn_new < 0.0)
                pen = self.free & ~cand & np.isfinite(d) & (((v + dv) * n).sum(axis=1) < v_land - 1e-9)
                vn = v + dv
                vt_new = vn - (vn * n).sum(axis=1)[:, None] * n
                # Friction would drive a sliding point back: it sticks (once a step).
                stop = cand & ~stick & ~restuck & ~frictionless & ((vt_new * slide_dir).sum(axis=1) > 0.0)
                changed_load = (cand & ~stick & (np.abs(fn_new - fn) > 0.01 * load)).any()
            slide_dir[slip] = ft[slip] / ft_norm[slip, None]  # the friction takes over the hold's direction
            restuck |= stop
            fn = fn_new
            friction = m.friction_kinetic * load[:, None] * slide_dir
            if not (release.any() or pen.any() or slip.any() or stop.any() or changed_load):
                break
            released |= release
            back = pen & released
            frictionless |= back
            stick = (stick & ~slip & ~release) | stop | (pen & ~back)
            cand = (cand & ~release) | pen
        v += dv
        if self.contact:
            on = cand
            vt = v - (v * n).sum(axis=1)[:, None] * n
            self.stuck = ~on | (stick & on) | (np.sqrt((vt * vt).sum(axis=1)) < STICK_SPEED_M_S)
            held = on & stick
            if held.any():
                r = (self._matvec(dv, dt_s) - b_eff) / dt_s
                fn_h = np.maximum((r[held] * n[held]).sum(axis=1), 0.0) + clamp[held]
                ft = r[held] - (r[held] * n[held]).sum(axis=1)[:, None] * n[held]
                state.friction_ratio_max = float((np.sqrt((ft * ft).sum(axis=1))
                                                  / np.maximum(m.friction_static * fn_h, 1e-300)).max())
        x_old = x.copy()
        f_air = self.forces.air.force.copy() if self.forces.air is not None else None
        x += dt_s * v
        x[pin] = targets
        self.finish_positions(state)
        if f_air is not None:
            # The pressure force as the step applies it: its value at the start less the pockets' Boyle and
            # the rim's stiffness times the motion (taken implicitly), linear over the step.
            dx = x - x_old
            s_dx = np.zeros_like(dx)
            self.forces.air.rank_one_matvec(dx, s_dx, 1.0)
            pts, blocks = self.forces.air.rim_blocks()
            if len(pts):
                s_dx[pts] += np.einsum("kij,kj->ki", blocks, dx[pts])
            self.applied_air_work_j += float((f_air * dx).sum() - 0.5 * (s_dx * dx).sum())
        if len(pin):
            r = (self._matvec(dv, dt_s) - b_eff) / dt_s  # the pinches' constraint forces
            self.store_pinch_forces(state, r[pin])

    def _damping_matvec(self, p: np.ndarray) -> np.ndarray:
        """C p for the spring damping blocks c u u^T (already inside A; needed to form b and residuals)."""
        if not self.forces.damping:
            return np.zeros_like(p)
        s = self.forces.springs
        rel = ((p[s.j] - p[s.i]) * s.u).sum(axis=1) * s.c
        return -(s.B @ (rel[:, None] * s.u))

    @staticmethod
    def _contact_targets(z, v, n, v_land, cand) -> None:
        z[cand] = (v_land[cand] - (v[cand] * n[cand]).sum(axis=1))[:, None] * n[cand]

    def _pcg(self, b, z, ctype, n, dt_s) -> np.ndarray:
        """Baraff & Witkin's modified preconditioned conjugate gradients with the constraint filter.

        The filter zeroes fully constrained points and the normal component of
        normal-constrained ones. Stops when the preconditioned residual is below
        ``cg_tolerance`` times that of the right-hand side, or of the impulse gravity
        gives the cloth in one step if that is larger (a floor that keeps the solve
        from chasing round-off in a cloth at rest).
        """
        keep = (ctype != FULL).astype(float)[:, None]
        w = np.where((ctype == NORMAL)[:, None], n, 0.0)

        def filt(p):
            p -= (p * w).sum(axis=1)[:, None] * w
            p *= keep
            return p

        diag = self.data[self.s_dof_diag].reshape(-1, 3).copy()
        if self.forces.grip is not None:
            diag += (dt_s * dt_s) * self.forces.grip.diagonal()[:, None]
        inv_diag = 1.0 / diag
        precond = lambda r: inv_diag * r
        dv = filt(self.dv_guess.copy()) + z
        r = filt(b - self._matvec(dv, dt_s))
        bf = filt(b.copy())
        m = self.model
        gravity_impulse2 = float((np.asarray(m.mass_kg) * (np.linalg.norm(m.gravity_m_s2) * dt_s) ** 2).sum())
        delta0 = max(float((bf * inv_diag * bf).sum()), gravity_impulse2 * float(inv_diag.mean()) * float(np.mean(m.mass_kg)))
        c = filt(precond(r))
        delta = float((r * c).sum())
        tol2 = m.cg_tolerance**2 * delta0
        it = 0
        while delta > tol2 and it < m.cg_max_iterations:
            q = filt(self._matvec(c, dt_s))
            alpha = delta / float((c * q).sum())
            dv += alpha * c
            r -= alpha * q
            s = precond(r)
            delta_old, delta = delta, float((r * s).sum())
            c = filt(s + (delta / delta_old) * c)
            it += 1
        self.last_iterations += it
        return dv
