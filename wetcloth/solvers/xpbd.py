"""Small-steps XPBD: a frame in substeps of a few Gauss-Seidel passes over the constraints (Macklin et al. 2016, 2019).

Each substep of h = dt / substeps predicts the positions from the explicit
forces, then projects them onto the constraints, each along its own current
gradient, with its compliance (XPBD): the stiff springs become nearly exact
constraints and, unlike a solver with one isotropic matrix, a spring resists
only its own stretching, so the cloth bends and drapes freely at any step.
Macklin et al. (2019) show that for a fixed cost many substeps of one pass
beat few substeps of many passes; ``solver.substeps`` is that knob
(``solver.iterations`` more passes per substep).

What each effect becomes:

* springs: the constraint C = |x_j - x_i| - L with compliance 1/k, or
  1/(compression_ratio k) in compression (ratio 0: tension only); their
  damping c along the spring is XPBD's constraint damping (Macklin 2016
  eq. 26). On the grid the springs fall into eight families of disjoint
  springs (rows, columns and both diagonals, each by parity), so a pass is
  eight vectorised Gauss-Seidel sweeps over strided slices.
* bending: the linear second-difference constraints of
  :func:`wetcloth.cloth.bending_matrix` with compliance h_s^2 / B, projected
  together (Jacobi, with a denominator that keeps it stable when stiff).
* drag: implicit per point; gravity and adhesion (bounded) explicit.
* pockets: each sealed pocket is one more constraint in every pass, on its
  volume V (its gradient g = dV/dx, linearised from the last relabelling):
  its multiplier lam = h^2 q (q = P - P_o) takes a Newton step towards Boyle's
  h^2 (K / V - P_o) at the volume the pass has reached, against the points'
  inertia, and the points move by g dlam / m. Iterated alone the passes solve
  Boyle's law implicitly, (q + P_o) (V* + c q) = K with c = h^2 sum |g|^2 / m
  (tested); interleaved with the springs they balance the suction against the
  cloth's tension within the substep, as backward Euler does. The rim's valve
  (the entry pressure) bounds q; an open pocket, or one on its volume floor,
  pushes with its current pressure; suction draws a point at most onto the
  object.
* pinches and the held edge: kinematic (zero inverse mass); the fingertip's
  grip: one zero-length constraint of compliance 1/k per grip group, on its weighted mean position.
* contact: points are projected out of the object along the tangent plane at
  their nearest surface point (the object is queried exactly once per step;
  one exact projection at the end); the projection depth per substep is the
  normal force (m depth / h^2), and Coulomb friction (eq. 3.5) acts on the
  substep's tangential motion with it (Macklin 2014).

The pull is the pinched points' reaction in the step's last substep: their mass
times acceleration minus gravity, pressure, adhesion and the constraints' forces
on them (each constraint's correction over h^2: XPBD's impulses conserve
momentum, so this is the force that holds the cloth).

With numba the substeps run in one compiled loop (:func:`_xpbd_kernels.substeps`),
the NumPy path below being its reference; the loop hands back for the pockets'
update (AirPockets.update, itself compiled in forces/_pocket_kernels.py) at each
step's start and wherever a point touches or lifts.

Its cost (measured, README): the suction of a sealed pocket accelerates a light cloth
at thousands of g (5 kPa on 0.13 kg/m^2 would move a point 2.7 cm in a substep of
1/1200 s, whatever the grid), and a pass carries a correction only a spring or two,
so the tent needs small substeps: at the default of 120 substeps of 4 passes a frame
(h = 1/7200 s) the default scene converges with the step at resolution 30 through the
hold (within 4.6% from 1/60 to 1/240 s, a pull 6 to 12% below implicit Euler's: the
hold rings a little, and the ringing lets air in at the cap). At 20 substeps of one
pass (the default until 17 December 2026) the pressure was one implicit step against
inertia before the springs' pass, which biased its suction low: the tent's pull was a
tenth of implicit's. With the pockets in the passes, that substep narrows the tent to a
spike (25.6 cm^2 lifted, 684 N at 1.5 s).
"""

from __future__ import annotations

import numpy as np

from .. import cloth
from ..forces.contact import apply_friction, update_touching
from . import _xpbd_kernels as kernels
from .base import Solver


# The pockets are relabelled and measured (AirPockets.update) at the start of each step and whenever a
# point touches or lifts; in between their volumes follow their gradients (exact over a plane while
# the projected areas hold), which is all Boyle's law needs, and the rim's valve (the entry pressure)
# bounds the pressure in each pass as the update does.


class _Family:
    """One family of springs that share no point: two strided views of the (n, n, 3) positions."""

    def __init__(self, sl_i, sl_j, rest, k, c):
        self.sl_i, self.sl_j = sl_i, sl_j
        self.rest = rest[..., None]
        self.k = k[..., None]
        self.c = c[..., None]


class SmallStepsXPBD(Solver):
    name = "xpbd"

    def __init__(self, model):
        super().__init__(model)
        m = model
        n = m.n
        self.n = n
        expected = np.vstack([cloth.structural_springs(n), cloth.shear_springs(n)])
        if m.springs.shape != expected.shape or not np.array_equal(m.springs, expected):
            raise ValueError("the xpbd integrator needs the grid cloth's spring order")
        self.mass = np.asarray(m.mass_kg)
        inv = np.where(np.asarray(m.pinned), 0.0, 1.0 / self.mass)
        self.W = inv.reshape(n, n, 1)
        self.inv_mass = inv
        self.ratio = float(m.scene["cloth"]["compression_ratio"])
        rest, k = np.asarray(m.rest_length_m), np.asarray(m.stiffness_n_m)
        c = np.asarray(m.damping_n_s_m) if self.forces.damping else np.zeros_like(k)
        sizes = [n * (n - 1), (n - 1) * n, (n - 1) ** 2, (n - 1) ** 2]
        off = np.concatenate([[0], np.cumsum(sizes)])
        shapes = [(n, n - 1), (n - 1, n), (n - 1, n - 1), (n - 1, n - 1)]
        fam = lambda a, q: a[off[q]:off[q + 1]].reshape(shapes[q])
        self.families = []
        for p in (0, 1):
            s = slice(p, None, 2)
            # rows (0, 1), by column parity
            self.families.append(_Family((slice(None), slice(p, n - 1, 2)), (slice(None), slice(p + 1, n, 2)),
                                         fam(rest, 0)[:, s], fam(k, 0)[:, s], fam(c, 0)[:, s]))
            # columns (1, 0), by row parity
            self.families.append(_Family((slice(p, n - 1, 2), slice(None)), (slice(p + 1, n, 2), slice(None)),
                                         fam(rest, 1)[s], fam(k, 1)[s], fam(c, 1)[s]))
            # diagonals (1, 1) and (1, -1), by row parity
            self.families.append(_Family((slice(p, n - 1, 2), slice(0, n - 1)), (slice(p + 1, n, 2), slice(1, n)),
                                         fam(rest, 2)[s], fam(k, 2)[s], fam(c, 2)[s]))
            self.families.append(_Family((slice(p, n - 1, 2), slice(1, n)), (slice(p + 1, n, 2), slice(0, n - 1)),
                                         fam(rest, 3)[s], fam(k, 3)[s], fam(c, 3)[s]))
        # The same sweep order as flat arrays, for the compiled sweep.
        I = np.arange(m.n_points).reshape(n, n)
        self.sweep = tuple(np.ascontiguousarray(np.concatenate(a)) for a in zip(*[
            (I[f.sl_i].ravel(), I[f.sl_j].ravel(), f.rest.ravel(), f.k.ravel(), f.c.ravel()) for f in self.families]))
        self.compiled = kernels.AVAILABLE
        # XPBD's multipliers, accumulated over a substep's passes (zeroed at each substep): the
        # compliance term alpha * lambda makes repeated passes converge to the compliant spring,
        # not to a rigid rod.
        self.lam_flat = np.zeros(len(self.sweep[0]))
        sizes = [f.rest.size for f in self.families]
        offs = np.concatenate([[0], np.cumsum(sizes)])
        self.lam_fam = [self.lam_flat[offs[q]:offs[q + 1]].reshape(f.rest.shape) for q, f in enumerate(self.families)]
        self._dummy = np.zeros((1, 3))
        self._ratio = np.zeros(1)  # the largest F_t / (mu_s F_n) of a point that stuck in the step
        # Bending: stencils (a, b, c) along rows and columns, stiffness B / h_s^2 each.
        self.bending = m.has("bending")
        if self.bending:
            st = cloth.bending_stencils(n)
            self.st = st
            self.kb = float(m.bending[st[0, 0], st[0, 2]])  # B / h_s^2: the product of a stencil's two ends
            self.st_w = inv[st[:, 0]] + 4.0 * inv[st[:, 1]] + inv[st[:, 2]]
            self.lam_bend = np.zeros((len(st), 3))
        self.g_norm = float(np.linalg.norm(m.gravity_m_s2))
        self.substeps = max(1, int(m.substeps))
        self.iterations = max(1, int(m.iterations))
        self.last_iterations = 0
        self.last_contacts = 0
        self._air_age = 0.0  # time since the pockets were last updated

    # -- constraint passes --------------------------------------------------------------
    def _spring_pass(self, x: np.ndarray, x_prev: np.ndarray, h: float, fc=None) -> None:
        """One Gauss-Seidel sweep over the springs; ``fc`` (N, 3) collects corrections times h^2 / force."""
        if self.compiled:
            si, sj, rest, k, c = self.sweep
            kernels.spring_sweep(x, x_prev, self.inv_mass, si, sj, rest, k, c, self.ratio, h, self.lam_flat,
                                 self._dummy if fc is None else fc, fc is not None)
            return
        X = x.reshape(self.n, self.n, 3)
        FC = fc.reshape(self.n, self.n, 3) if fc is not None else None
        Xp = x_prev.reshape(self.n, self.n, 3)
        W = self.W
        ratio = self.ratio
        for f, lam in zip(self.families, self.lam_fam):
            xi, xj = X[f.sl_i], X[f.sl_j]
            wi, wj = W[f.sl_i], W[f.sl_j]
            d = xj - xi
            length = np.sqrt((d * d).sum(axis=-1, keepdims=True))
            u = d / np.maximum(length, 1e-15)
            C = length - f.rest
            k = np.where(C > 0, f.k, ratio * f.k)
            active = k > 0
            alpha = np.where(active, 1.0 / (np.where(active, k, 1.0) * h * h), 0.0)
            gamma = np.where(active, f.c / (np.where(active, k, 1.0) * h), 0.0)
            rate = ((xj - Xp[f.sl_j] - xi + Xp[f.sl_i]) * u).sum(axis=-1, keepdims=True)
            wsum = wi + wj
            dlam = np.where(active, -(C + alpha * lam + gamma * rate) / ((1.0 + gamma) * wsum + alpha + 1e-300), 0.0)
            lam[...] = np.where(active, lam + dlam, 0.0)
            corr = dlam * u
            xi -= wi * corr
            xj += wj * corr
            if FC is not None:  # the constraint's force on each end, times h^2
                FC[f.sl_i] -= corr
                FC[f.sl_j] += corr

    def _bending_pass(self, x: np.ndarray, h: float, fc=None) -> None:
        st = self.st
        if self.compiled:
            kernels.bending_sweep(x, self.inv_mass, st, self.st_w, self.kb, h, self.lam_bend,
                                  self._dummy if fc is None else fc, fc is not None)
            return
        a, b, c = st[:, 0], st[:, 1], st[:, 2]
        C = x[a] - 2.0 * x[b] + x[c]
        alpha = 1.0 / (self.kb * h * h)
        # Jacobi over overlapping stencils: each point is in up to six; the factor keeps it stable when stiff.
        lam = -(C + alpha * self.lam_bend) / (6.0 * self.st_w + alpha)[:, None]
        self.lam_bend += lam
        inv = self.inv_mass
        dx = np.zeros_like(x)
        for idx, coef in ((a, 1.0), (b, -2.0), (c, 1.0)):
            w = coef * inv[idx]
            for comp in range(3):
                dx[:, comp] += np.bincount(idx, weights=w * lam[:, comp], minlength=len(x))
                if fc is not None:
                    fc[:, comp] += np.bincount(idx, weights=coef * lam[:, comp], minlength=len(x))
        x += dx

    # -- pockets ----------------------------------------------------------------------------
    @staticmethod
    def _gather_pockets(pt, lab, g, w, N) -> np.ndarray:
        """(N, 3): the sum over each point's (point, pocket) pairs of w[pocket] g."""
        out = np.zeros((N, 3))
        for comp in range(3):
            out[:, comp] = np.bincount(pt, weights=w[lab] * g[:, comp], minlength=N)
        return out

    def _pockets_updated(self, state, air, x: np.ndarray) -> tuple:
        """What the passes need of the pockets just relabelled and measured at ``x``: the (point,
        pocket) pairs and their gradients, the volumes and positions the gradients start from, the
        air, which pockets follow Boyle's law, the others' pressure difference, and each pocket's
        sum |g|^2 / m (constant until the next relabelling)."""
        pt, lab, g = air.grad_point, air.grad_label, np.ascontiguousarray(air.grad)
        V_ref = np.asarray(state.pocket_volume_m3, float).copy()
        cs = np.bincount(lab, weights=(g * g).sum(axis=1) * self.inv_mass[pt], minlength=len(V_ref))
        return (pt, lab, g, V_ref, x.copy(), np.asarray(state.pocket_air_pa_m3, float),
                (air.stiffness > 0) & np.asarray(state.pocket_sealed),
                np.asarray(state.pocket_pressure_pa, float) - self.model.atmospheric_pressure_pa, cs)

    def _pocket_pass(self, pockets, x, x0, d, n, finite, h, lam_p) -> None:
        """One Gauss-Seidel pass over the pockets (``pockets``: :meth:`_pockets_updated`), each a
        constraint on its volume V (module doc): a sealed pocket's multiplier lam = h^2 q takes one
        Newton step towards h^2 (K / V - P_o), Boyle's law at its volume now (V = V_ref + g . (x -
        x_ref), the gradient's linearisation since the last update), against the points' inertia
        (``cs`` = sum |g|^2 / m); the rim's valve bounds q. Any other pocket (open, on its floor)
        pushes with its pressure ``q_now``. The points move by g dlam / m, a point drawn towards the
        object at most onto it (a nanometre in, for the contact)."""
        pt, lab, g, V_ref, x_ref, K, boyle, q_now, cs = pockets
        M = len(V_ref)
        P_o, p_entry = self.model.atmospheric_pressure_pa, self.model.entry_pressure_pa
        V = np.maximum(V_ref + np.bincount(lab, weights=(g * (x[pt] - x_ref[pt])).sum(axis=1), minlength=M), 1e-15)
        q = K / V - P_o
        k = np.where(np.abs(q) > p_entry, 0.0, K / V**2)  # held at the valve: no stiffness
        q = np.clip(q, -p_entry, p_entry)
        dl = np.where(boyle, -(lam_p - h * h * q) / (1.0 + h * h * k * cs), h * h * q_now - lam_p)
        lam_p += dl
        dx = self.inv_mass[:, None] * self._gather_pockets(pt, lab, g, dl, len(x))
        if self.contact:  # the sums in the compiled kernel's order (kernels.pocket_pass)
            inward = -(dx[:, 0] * n[:, 0] + dx[:, 1] * n[:, 1] + dx[:, 2] * n[:, 2])
            t = (x - x0) * n
            room = np.maximum(np.where(finite, d + t[:, 0] + t[:, 1] + t[:, 2], np.inf), 0.0) + kernels.ON_OBJECT_M
            over = finite & (inward > room)
            dx[over] *= (room[over] / inward[over])[:, None]
        x += dx

    # -- the step -----------------------------------------------------------------------------
    def _step(self, state, control, dt: float) -> None:
        if self.compiled:
            return self._step_compiled(state, control, dt)
        m = self.model
        n_sub = self.substeps
        x, v = state.x, state.v
        N = m.n_points
        pin = self.pinned
        h, x0, d, n, finite, c, cand, c_d, c_n, c_x0 = self._begin(state, dt)
        air = self.forces.air
        grip = getattr(self.forces, "grip", None)
        clamp, adh_t, drag_keep, gravity = c["clamp"], c["adh_t"], c["drag_keep"], c["gravity"]
        x_prev = np.empty_like(x)
        dk = np.empty(N)
        f = np.empty_like(x)
        self.last_contacts = 0
        self._ratio[0] = 0.0
        reaction = np.zeros((len(pin), 3))
        for k in range(n_sub):
            targets = self.advance_pinches(state, control, h, state.t_s + k * h)
            v_old_pin = v[pin].copy()
            # Gaps, explicit forces (gravity, adhesion: bounded) and the prediction.
            self._predict(x, v, x_prev, x0, d, n, finite, gravity, drag_keep, adh_t, h, dk, f)
            changed = bool(self.contact and k > 0 and update_touching(state.touching, dk, m.touch_gap_m, m.lift_gap_m))
            self._air_age += h
            x[pin] = targets
            # Pockets: labels and air carried over at the substep's start; each sealed pocket's
            # multiplier starts at zero and its constraint joins every pass (_pocket_pass).
            if air is not None:
                if k == 0 or changed:
                    # Relabel and carry the air over (its leak over the time since the last update).
                    air.update(state, x_prev, dk, n, self._air_age)
                    self._air_age = 0.0
                    pockets = self._pockets_updated(state, air, x_prev)
                    pt, lab, g, V_ref = pockets[:4]
                    M = len(V_ref)
                lam_p = np.zeros(M)
            # Constraints (the last substep also collects their forces on the pinched points).
            fc = np.zeros_like(x) if (len(pin) and k == n_sub - 1) else None
            self.lam_flat[:] = 0.0
            if self.bending:
                self.lam_bend[:] = 0.0
            for it in range(self.iterations):
                self._spring_pass(x, x_prev, h, fc)
                if self.bending:
                    self._bending_pass(x, h, fc)
                if grip is not None:  # one compliant constraint per group on its mean, multipliers accumulated
                    gp, gw, own = grip.points, grip.weight, grip.owner
                    held = (grip.k > 0.0)[:, None]  # a released fingertip (k = 0) is no constraint
                    alpha = 1.0 / (np.where(held[:, 0], grip.k, 1.0) * h * h)[:, None]
                    if it == 0:
                        lam_grip = np.zeros((grip.n_groups, 3))
                        den = np.bincount(own, weights=gw * gw * self.inv_mass[gp], minlength=grip.n_groups)
                    C = grip.means(x) - grip.targets(state.pinch_height_m)
                    dl = np.where(held, -(C + alpha * lam_grip) / (den[:, None] + alpha), 0.0)
                    lam_grip += dl
                    x[gp] += (self.inv_mass[gp] * gw)[:, None] * dl[own]  # the groups are disjoint
                if air is not None and M:
                    self._pocket_pass(pockets, x, x0, d, n, finite, h, lam_p)
            f_air = None
            if air is not None and M:  # the pressure force the passes applied: friction's load, the pull's reaction
                f_air = self._gather_pockets(pt, lab, g, lam_p / (h * h), N)
            # Contact, friction, velocities.
            hits = self._contact(x, x_prev, v, cand, c_d, c_n, c_x0, clamp, h, f_air)
            if f_air is not None:  # the work of the pressure force the passes applied over this substep
                self.applied_air_work_j += float((f_air * (x - x_prev)).sum())
            self.last_contacts = max(self.last_contacts, hits)
            if len(pin):
                v[pin] = (targets - x_prev[pin]) / h
                if k == n_sub - 1:
                    other = f[pin] + fc[pin] / (h * h) + (f_air[pin] if f_air is not None else 0.0)
                    reaction = self.mass[pin, None] * (v[pin] - v_old_pin) / h - other
        self.last_iterations = n_sub * self.iterations
        state.friction_ratio_max = float(self._ratio[0])
        self.finish_positions(state)
        if len(pin):
            self.store_pinch_forces(state, reaction)

    def _step_compiled(self, state, control, dt: float) -> None:
        """The step of :meth:`_step` with its substeps in one compiled loop (kernels.substeps), left
        only where the pockets are relabelled and measured (AirPockets.update)."""
        m = self.model
        n_sub = self.substeps
        x, v = state.x, state.v
        pin = self.pinned
        h, x0, d, n, finite, c, cand, c_d, c_n, c_x0 = self._begin(state, dt)
        air = self.forces.air
        grip = self.forces.grip
        x_prev = np.empty_like(x)
        dk = d.copy()  # the gaps at the substep start (x = x0)
        f = np.empty_like(x)
        f_air = np.zeros_like(x)
        fc = np.zeros_like(x)
        reaction = np.zeros((len(pin), 3))
        counters = np.zeros(1, np.int64)
        ratio = np.zeros(1)
        air_work = np.zeros(1)
        heights = np.asarray(state.pinch_height_m, float).copy()
        si, sj, rest, k_s, c_s = self.sweep
        st = self.st if self.bending else np.zeros((0, 3), np.int64)
        st_w = self.st_w if self.bending else np.zeros(0)
        lam_bend = self.lam_bend if self.bending else np.zeros((0, 3))
        kb = self.kb if self.bending else 1.0
        if grip is not None:
            gp, g_owner, g_w, g_k, g_pinch = grip.points, grip.owner, grip.weight, grip.k, grip.pinch
            g_base, g_start, g_dir = grip.base, grip.start, grip.dirs
        else:
            gp, g_owner, g_w, g_k, g_pinch = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0),
                                              np.zeros(0, np.int64))
            g_base, g_start, g_dir = np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
        pockets = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0), x0, np.zeros(0),
                   np.zeros(0, np.bool_), np.zeros(0), np.zeros(0))  # none, until the air is updated
        P_o = m.atmospheric_pressure_pa
        k = 0
        self.last_contacts = 0
        while k < n_sub:
            self._air_age += h  # substep k starts
            if air is not None:
                # Relabel and carry the air over (its leak over the time since the last update).
                air.update(state, x, dk, n, self._air_age)
                self._air_age = 0.0
                pockets = self._pockets_updated(state, air, x)
            k_next = kernels.substeps(
                k, n_sub, h, float(state.t_s),
                x, v, x_prev, x0, d, n, finite, self.mass, self.inv_mass, c["gravity"], c["drag_keep"], c["adh_t"],
                m.capillary_range_m, dk, f, state.touching, m.touch_gap_m, m.lift_gap_m, self.contact, air is not None,
                heights, float(control.pull_height_m), float(control.pull_speed_m_s), m.pull_delay_s,
                self.pinch_start, pin, self.pinned_owner, self.pinned_base, self.pinned_dir,
                si, sj, rest, k_s, c_s, self.ratio, self.lam_flat, self.bending, st, st_w, kb, lam_bend,
                self.iterations, gp, g_owner, g_w, g_k, g_pinch, g_base, g_start, g_dir, *pockets, P_o, m.entry_pressure_pa,
                cand, c_d, c_n, c_x0, c["clamp"], m.friction_static, m.friction_kinetic,
                f_air, fc, reaction, counters, ratio, air_work)
            self._air_age += h * (k_next - k - 1)  # the substeps started inside the loop
            k = k_next
        state.pinch_height_m = heights
        self.last_contacts = int(counters[0])
        state.friction_ratio_max = float(ratio[0])
        self.applied_air_work_j += float(air_work[0])
        self.last_iterations = n_sub * self.iterations
        self.finish_positions(state)
        if len(pin):
            self.store_pinch_forces(state, reaction)

    def _begin(self, state, dt: float):
        """A step's start, shared by both paths: the substep h, the start positions, the object's
        gaps and normals (queried once: within the step each point's gap follows the tangent plane
        at its nearest surface point, d + n . (x - x0), with one exact projection at the end), the
        per-point constants, and the contact candidates with their planes."""
        m = self.model
        N = m.n_points
        h = dt / self.substeps
        x0 = state.x.copy()
        d, n = self.contact_geometry(state)
        if not self.contact:
            d, n = np.full(N, np.inf), np.zeros((N, 3))
        finite = np.isfinite(d)
        if self.contact:
            v = state.v
            reach = m.spacing_m + 2.0 * dt * np.sqrt(np.einsum("ij,ij->i", v, v)) + 2.0 * dt * dt * self.g_norm
            cand = np.flatnonzero(finite & self.free & (d < reach))
        else:
            cand = np.zeros(0, np.int64)
        return (h, x0, d, n, finite, self._constants(h), cand, d[cand], np.ascontiguousarray(n[cand]),
                np.ascontiguousarray(x0[cand]))

    def _constants(self, h: float) -> dict:
        """The per-point constants of a step: gravity, drag's factor per substep, adhesion's peak
        traction times area, friction's film load."""
        m = self.model
        N = m.n_points
        clamp = getattr(self.forces, "film_clamp_n", None)
        return dict(
            gravity=np.asarray(self.forces.gravity_m_s2, float),
            drag_keep=self.mass / (self.mass + h * np.asarray(m.drag_n_s_m)) if m.has("drag") else np.ones(N),
            adh_t=(m.adhesion_pa * np.asarray(m.area_m2) if m.has("adhesion") and self.contact else np.zeros(N)),
            clamp=np.zeros(N) if clamp is None else np.asarray(clamp, float))

    def _predict(self, x, v, x_prev, x0, d, n, finite, gravity, drag_keep, adh_t, h, dk, f) -> None:
        m = self.model
        if self.compiled:
            kernels.predict(x, v, x_prev, x0, d, n, finite, self.mass, gravity, drag_keep, adh_t,
                            m.capillary_range_m, h, dk, f)
            return
        dk[:] = d
        dk[finite] += np.einsum("ij,ij->i", x[finite] - x0[finite], n[finite])
        f[:] = self.mass[:, None] * gravity
        fade = np.where(finite & (adh_t > 0), np.clip(1.0 - np.where(finite, dk, 0.0) / m.capillary_range_m, 0.0, 1.0), 0.0)
        f -= (adh_t * fade)[:, None] * n
        v *= drag_keep[:, None]
        v += (h / self.mass)[:, None] * f
        x_prev[:] = x
        x += h * v

    def _contact(self, x, x_prev, v, cand, c_d, c_n, c_x0, clamp, h, f_air=None) -> int:
        m = self.model
        if self.compiled:
            return int(kernels.contact_friction(x, x_prev, v, cand, c_d, c_n, c_x0, self.mass, clamp,
                                                m.friction_static, m.friction_kinetic, h,
                                                self._dummy if f_air is None else f_air, f_air is not None,
                                                self._ratio))
        hits = 0
        if len(cand):
            gap = c_d + np.einsum("ij,ij->i", x[cand] - c_x0, c_n)
            hit = gap < 0.0
            hits = int(hit.sum())
        if hits:
            pts, nn, depth = cand[hit], c_n[hit], -gap[hit]
            x[pts] += depth[:, None] * nn
            vs = (x - x_prev) / h
            contact = np.zeros(m.n_points, bool)
            contact[pts] = True
            dvn = np.zeros(m.n_points)
            dvn[pts] = depth / h + clamp[pts] * h / self.mass[pts]  # the normal force as a velocity change
            if f_air is not None:  # the pockets' suction on the point, which their pass stopped at the object
                dvn[pts] += np.maximum(-np.einsum("ij,ij->i", f_air[pts], nn), 0.0) * h / self.mass[pts]
            full_n = np.zeros_like(x)
            full_n[pts] = nn
            self._ratio[0] = max(self._ratio[0], apply_friction(vs, full_n, contact, dvn, m.friction_static,
                                                                m.friction_kinetic))
            x[pts] = x_prev[pts] + h * vs[pts]
        v[:] = (x - x_prev) / h
        if hits:
            vn = np.einsum("ij,ij->i", v[pts], nn)
            v[pts] -= np.minimum(vn, 0.0)[:, None] * nn
        return hits
