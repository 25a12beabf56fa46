"""Projective dynamics: backward Euler by a fixed number of prefactored local/global passes.

Liu et al. 2013 ("Fast simulation of mass-spring systems") and Bouaziz et al.
2014 ("Projective dynamics"). Backward Euler's step minimises

    1/(2 h^2) |x - y|_M^2 + E(x),   y = x_n + h v_n,

and every spring's energy is written as w/2 |(x_j - x_i) - p|^2 with p its
projection onto the spring's own constraint. Alternating the two steps

* local: p for every spring at the current positions (one vectorised pass),
* global: (M/h^2 + D/h + sum_s w_s A_s^T A_s + K_bend) x = M/h^2 y + D/h x_n + f + sum_s w_s A_s^T p,

descends the backward Euler energy. The global matrix is one scalar N x N matrix
for x, y and z (isotropic), constant for a step size: it is factored once per
dt (banded Cholesky in grid order, or SuperLU above a few thousand points) and
each pass is one solve for three right-hand sides. ``solver.iterations`` is
the number of passes per step: each costs one solve and brings the step closer
to backward Euler's exact (stiff, dissipative) answer.

What each effect becomes:

* springs: projection onto their rest length L in tension. In compression the
  spring is ``compression_ratio`` times softer; the weight in the matrix stays
  k (so the matrix stays constant) and the projection targets the length
  (1 - ratio) l + ratio L instead: the converged force is then exactly
  ratio * k (l - L), the force of :mod:`wetcloth.forces.springs`.
* spring damping c (dv . u) u: a second quadratic per spring with weight c/h,
  whose projection removes the spring's axial change of length over the step;
  it merges with the spring's into one weight k + c/h and one target.
* bending (linear, K_b constant) and air drag (diagonal, D/h): in the matrix, exact.
* gravity, adhesion (bounded, thesis eq. 3.6) and the pockets' pressure
  force (P - P_o) dV/dx: explicit, at the start of the step.
* the pockets' Boyle stiffness: pressure is stiff when a pocket holding air is
  squeezed, dF/dx = -(K / V^2) g g^T with g = dV/dx. Each sealed pocket's
  rank-one term joins the global matrix through the Woodbury identity: per step
  one extra solve per pocket, no refactorisation.
* pinches and the held edge: prescribed points, eliminated from the system.
* contact: after each global solve, points that the solve carries into the
  object are projected back onto its surface (the surface linearised at the
  start of the step: the tangent plane at each point's nearest surface point);
  one exact collider query at the end projects out what remains. The normal
  force is read from the constraint: the force the global matrix needs to
  hold the projected points, A delta. Coulomb friction (eq. 3.5) then acts on
  the contact points' velocity over the step with that normal force, and the
  contact points lose their normal velocity (inelastic contact).

With ``iterations`` passes the step is not exactly backward Euler: the springs
are a little softer than backward Euler's (the passes have not fully converged)
and the contact set lags a pass. The bench command's accuracy table measures
the resulting error against a converged reference.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..forces.contact import apply_friction, update_touching
from ..forces.gravity import add_gravity
from .base import Solver

# Free points up to which the banded Cholesky factor is used; SuperLU's fill-reducing order wins above.
BANDED_MAX_POINTS = 4000
# Pockets whose Boyle stiffness joins the solve (see ProjectiveDynamics._woodbury).
WOODBURY_MIN = 0.05
WOODBURY_MAX = 8


class _Factor:
    """A factored SPD matrix (scalar, N x N) that solves for (N, k) right-hand sides."""

    def __init__(self, A: sp.spmatrix):
        A = sp.csc_matrix(A)
        self.n = A.shape[0]
        self.lu = None
        self.cb = None
        if self.n == 0:
            return
        coo = A.tocoo()
        low = coo.row >= coo.col
        bw = int((coo.row - coo.col)[low].max())
        if self.n <= BANDED_MAX_POINTS:
            ab = np.zeros((bw + 1, self.n))
            ab[(coo.row - coo.col)[low], coo.col[low]] = coo.data[low]
            self.cb = sla.cholesky_banded(ab, lower=True, check_finite=False)
        else:
            self.lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.n == 0:
            return np.zeros_like(b)
        if self.cb is not None:
            return sla.cho_solve_banded((self.cb, True), b, check_finite=False)
        return self.lu.solve(b)


class _SpringTopology:
    """Gather of the spring vectors x_j - x_i and scatter of per-spring vectors onto the points.

    On the square grid of :mod:`wetcloth.cloth` (structural springs along rows, then
    columns, then the two diagonals, each in row-major order) both are strided slices of
    the (n, n, 3) position array: no index arrays, no sparse product. Any other spring
    list takes the general path (fancy indexing and the incidence matrix).
    """

    def __init__(self, model, B: sp.csr_matrix):
        from .. import cloth

        n = model.n
        self.n, self.B = n, B
        self.i, self.j = model.springs[:, 0], model.springs[:, 1]
        expected = np.vstack([cloth.structural_springs(n), cloth.shear_springs(n)])
        self.grid = model.springs.shape == expected.shape and bool(np.array_equal(model.springs, expected))
        sizes = [n * (n - 1), (n - 1) * n, (n - 1) ** 2, (n - 1) ** 2]
        self.off = np.concatenate([[0], np.cumsum(sizes)])
        self.shapes = [(n, n - 1, 3), (n - 1, n, 3), (n - 1, n - 1, 3), (n - 1, n - 1, 3)]

    def _parts(self, a: np.ndarray):
        return [a[self.off[k]:self.off[k + 1]].reshape(self.shapes[k]) for k in range(4)]

    def diff(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        if not self.grid:
            np.subtract(x[self.j], x[self.i], out=out)
            return out
        X = x.reshape(self.n, self.n, 3)
        p = self._parts(out)
        np.subtract(X[:, 1:], X[:, :-1], out=p[0])
        np.subtract(X[1:, :], X[:-1, :], out=p[1])
        np.subtract(X[1:, 1:], X[:-1, :-1], out=p[2])
        np.subtract(X[1:, :-1], X[:-1, 1:], out=p[3])
        return out

    def scatter_sub(self, wp: np.ndarray, out: np.ndarray) -> None:
        """out -= B wp: minus at each spring's i, plus at its j."""
        if not self.grid:
            out -= self.B @ wp
            return
        R = out.reshape(self.n, self.n, 3)
        p = self._parts(wp)
        R[:, :-1] -= p[0]
        R[:, 1:] += p[0]
        R[:-1, :] -= p[1]
        R[1:, :] += p[1]
        R[:-1, :-1] -= p[2]
        R[1:, 1:] += p[2]
        R[:-1, 1:] -= p[3]
        R[1:, :-1] += p[3]


class ProjectiveDynamics(Solver):
    name = "projective"

    def __init__(self, model):
        super().__init__(model)
        m = model
        s = self.forces.springs
        self.si, self.sj = s.i, s.j
        self.rest = np.asarray(m.rest_length_m)
        self.k = np.asarray(m.stiffness_n_m)
        self.c = np.asarray(m.damping_n_s_m) if self.forces.damping else np.zeros_like(self.k)
        self.ratio = float(m.scene["cloth"]["compression_ratio"])
        self.B = s.B  # (N, S): +1 at i, -1 at j
        self.mass = np.asarray(m.mass_kg)
        self.drag = np.asarray(m.drag_n_s_m) if m.has("drag") else np.zeros(m.n_points)
        self.free_idx = np.flatnonzero(self.free)
        self.free_pos = np.cumsum(self.free) - 1  # row of each free point in the free system
        self.iterations = max(1, int(m.iterations))
        self.substeps = max(1, int(m.substeps))
        # Springs with a pinned end: the only ones the pinch reaction needs after the passes.
        pinned = np.asarray(m.pinned)
        self.pin_springs = np.flatnonzero(pinned[self.si] | pinned[self.sj])
        self.B_pin = self.B[self.pinned][:, self.pin_springs].tocsr()
        self.topo = _SpringTopology(m, self.B)
        self.dx = np.zeros((len(self.si), 3))
        self.d_old = np.zeros((len(self.si), 3))
        self.g_norm = float(np.linalg.norm(m.gravity_m_s2))
        self._dt = None
        self.last_iterations = 0
        self.last_contacts = 0

    # -- the constant matrix --------------------------------------------------------
    def _prepare(self, h: float) -> None:
        if self._dt == h:
            return
        m = self.model
        self.w = self.k + self.c / h
        self.damp_frac = np.where(self.w > 0, (self.c / h) / np.where(self.w > 0, self.w, 1.0), 0.0)
        diag = self.mass / (h * h) + self.drag / h
        A = sp.diags(diag) + (self.B @ sp.diags(self.w) @ self.B.T)
        if m.has("bending"):
            A = A + m.bending
        f, p = self.free_idx, self.pinned
        grip = getattr(self.forces, "grip", None)
        if grip is not None:  # a plate's spring on each point it covers in part: on the diagonal
            A = A + grip.matrix(m.n_points, shared=False)
        # Friction's normal force is what the cloth's own matrix needs to hold a projected point;
        # a fingertip's coupling of the points under it is not the object's to carry.
        self.A_contact = sp.csr_matrix(A)[f][:, f].tocsr()
        if grip is not None:  # a fingertip's spring on its mean: linear, exact in the matrix
            A = A + grip.matrix(m.n_points, shared=True)
        A = sp.csr_matrix(A)
        self.A = A
        self.A_FF = A[f][:, f].tocsc()
        self.A_FP = A[f][:, p].tocsr()
        self.A_PF = A[p][:, f].tocsr()
        self.A_PP = A[p][:, p].tocsr()
        self.factor = _Factor(self.A_FF)
        # Per-point coefficients of the substep: b0 = cx x + cv v + f, prediction x + h v + h^2/m f.
        self.cx = (self.mass / (h * h) + self.drag / h)[:, None]
        self.cv = (self.mass / h)[:, None]
        self.h2_m = (h * h / self.mass)[:, None]
        self._dt = h

    # -- local step ----------------------------------------------------------------------
    def _projections(self, dx: np.ndarray, d_old: np.ndarray, rest, frac, w) -> np.ndarray:
        """w * p for the springs with vectors ``dx`` (vectors ``d_old`` at the substep's start):
        the weighted targets of the local step."""
        length = np.sqrt(np.einsum("ij,ij->i", dx, dx))
        inv = 1.0 / np.maximum(length, 1e-15)
        # Target length: L in tension; (1 - ratio) l + ratio L in compression (ratio * k (l - L) converged).
        target = np.where(length > rest, rest, (1.0 - self.ratio) * length + self.ratio * rest)
        # Spring part: target * u; damping part: dx minus its axial change over the substep.
        axial = (length - np.einsum("ij,ij->i", d_old, dx) * inv) * inv
        scale = w * ((1.0 - frac) * target * inv + frac * (1.0 - axial))
        return scale[:, None] * dx

    # -- the step -----------------------------------------------------------------------
    def _step(self, state, control, dt: float) -> None:
        m = self.model
        n_sub = self.substeps
        h = dt / n_sub
        self._prepare(h)
        x, v = state.x, state.v
        x0 = x.copy()
        fi, pi = self.free_idx, self.pinned
        # Once per step: the object's exact geometry (one collider query). Within the step each
        # point's gap follows the tangent plane at its nearest surface point: d + n . (x - x0).
        d, n = self.contact_geometry(state)
        air = self.forces.air
        f_g = np.zeros_like(x)
        add_gravity(self.mass, m.gravity_m_s2, f_g)
        adhesion = m.has("adhesion") and self.contact
        grip = getattr(self.forces, "grip", None)
        clamp = getattr(self.forces, "film_clamp_n", None)
        finite = np.isfinite(d) if self.contact else None
        if self.contact:
            # Free points near enough to reach the object within the step (the rest: the exact
            # projection at its end).
            reach = m.spacing_m + 2.0 * dt * np.sqrt(np.einsum("ij,ij->i", v, v)) + 2.0 * dt * dt * self.g_norm
            near = finite & (d < reach)
            if grip is not None:
                # The points under a fingertip go where its grip takes them: projecting one out of the
                # object after the global solve, against the grip's coupling of them all, pumps energy
                # at one pass a substep (the step's end still projects them).
                near[grip.points[grip.shared]] = False
            cand = fi[near[fi]]
            c_d, c_n = d[cand], n[cand]
            c_loc = self.free_pos[cand]
            c_x0 = x0[cand]
        if adhesion:
            a_t = m.adhesion_pa * np.asarray(m.area_m2)
        self.last_contacts = 0
        for k in range(n_sub):
            targets = self.advance_pinches(state, control, h, state.t_s + k * h)
            if self.contact and k > 0:
                dk = d.copy()
                dk[finite] += np.einsum("ij,ij->i", x[finite] - x0[finite], n[finite])
                update_touching(state.touching, dk, m.touch_gap_m, m.lift_gap_m)
            else:
                dk = d
            # Explicit forces at the substep's start: gravity, adhesion (bounded), the pockets' pressure.
            f = f_g.copy()
            if adhesion:
                f -= (a_t * np.clip(1.0 - np.where(finite, dk, np.inf) / m.capillary_range_m, 0.0, 1.0))[:, None] * n
            wood = None
            if air is not None:
                # The pockets follow the substeps: labels, air carried over (leak), pressure, Boyle stiffness.
                air.update(state, x, dk, n, h)
                air.add_forces(n, f)
                wood = self._woodbury(air, x, h)
            b0 = self.cx * x + self.cv * v + f
            if grip is not None:
                b0 += grip.target_load(state.pinch_height_m)
            b_corr = -(self.A_FP @ targets) if len(pi) else 0.0
            if wood is not None:
                b_corr = b_corr + self._woodbury_rhs(wood, targets)
            d_old = self.topo.diff(x, self.d_old)
            x_sub = x.copy()
            # Start from the explicit prediction, pinned points at their targets, out of the object.
            xw = x + h * v + self.h2_m * f
            xw[pi] = targets
            if self.contact and len(cand):
                gap = c_d + np.einsum("ij,ij->i", xw[cand] - c_x0, c_n)
                xw[cand] -= np.minimum(gap, 0.0)[:, None] * c_n
            delta = None
            for it in range(self.iterations):
                wp = self._projections(self.topo.diff(xw, self.dx), d_old, self.rest, self.damp_frac, self.w)
                rhs = b0.copy()
                self.topo.scatter_sub(wp, rhs)
                xf = self.factor.solve((rhs[fi] if len(pi) else rhs) + b_corr)
                if wood is not None:
                    self._woodbury_correct(wood, xf)
                xw[fi] = xf
                if self.contact and len(cand):
                    gap = c_d + np.einsum("ij,ij->i", xf[c_loc] - c_x0, c_n)
                    delta = -np.minimum(gap, 0.0)[:, None] * c_n
                    xw[cand] += delta
            v_new = (xw - x) / h
            if delta is not None:
                pen = np.flatnonzero(delta.any(axis=1))
                self.last_contacts = max(self.last_contacts, len(pen))
                if len(pen):
                    self._friction(xw, x, v_new, h, cand[pen], c_loc[pen], c_n[pen], delta[pen], n, clamp)
            if len(pi):
                v_new[pi] = (targets - x[pi]) / h
                if k == n_sub - 1:  # the pull: the pinches' force at the end of the step
                    reaction = self._pinch_reaction(xw, x_sub, b0, d_old, targets)
            x[:] = xw
            v[:] = v_new
        self.last_iterations = n_sub * self.iterations
        self.finish_positions(state)
        if len(pi):
            self.store_pinch_forces(state, reaction)

    def _friction(self, xw, x, v_new, h, pts, loc, npts, delta, n, clamp) -> None:
        """Coulomb friction (eq. 3.5) on the projected points, with the normal force the projection took."""
        m = self.model
        # Normal force: what the global matrix needs to hold the projected points, A delta.
        dF = np.zeros((len(self.free_idx), 3))
        dF[loc] = delta
        force = (self.A_contact @ dF)[loc]
        fn = np.maximum(np.einsum("ij,ij->i", force, npts), 0.0)
        if clamp is not None:  # the film's suction at contact beyond its traction (forces/adhesion.py)
            fn = fn + clamp[pts]
        contact = np.zeros(m.n_points, bool)
        contact[pts] = True
        dvn = np.zeros(m.n_points)
        dvn[pts] = fn * h / self.mass[pts]
        apply_friction(v_new, n, contact, dvn, m.friction_static, m.friction_kinetic)
        xw[pts] = x[pts] + h * v_new[pts]
        # Inelastic: a contact point keeps no velocity into the object.
        vn = np.einsum("ij,ij->i", v_new[pts], npts)
        v_new[pts] -= np.minimum(vn, 0.0)[:, None] * npts

    def _woodbury(self, air, x0: np.ndarray, dt: float):
        """Per substep: the sealed pockets' rank-one Boyle terms s_k g_k g_k^T against the factored matrix.

        Only the pockets stiff enough to matter join (dt^2 s_k sum_i |g_i|^2 / m_i above
        ``WOODBURY_MIN``: the square of the pocket's frequency times the step; at most
        ``WOODBURY_MAX`` of them, the stiffest): each costs one solve per step. A softer
        pocket's stiffness is small against the cloth's inertia over the step and stays explicit.
        """
        st = air.stiffness
        if not len(st) or not st.any() or not len(self.free_idx):
            return None
        pt, lab, g = air.grad_point, air.grad_label, air.grad
        free_pair = self.free[pt]
        sigma = dt * dt * st * np.bincount(lab[free_pair], weights=(g[free_pair] ** 2).sum(axis=1) / self.mass[pt[free_pair]],
                                            minlength=len(st))
        active = np.flatnonzero(sigma > WOODBURY_MIN)
        if not len(active):
            return None
        active = active[np.argsort(-sigma[active])][:WOODBURY_MAX]
        K = len(active)
        where = np.full(len(st), -1)
        where[active] = np.arange(K)
        on = where[lab] >= 0
        sel = on & free_pair
        slot, gp = where[lab[sel]], g[sel]
        loc = self.free_pos[pt[sel]]  # row in the free system
        s = st[active]
        nF = len(self.free_idx)
        # f(x) ~ f(x0) - S (x - x0): S x0 joins the right-hand side and S x the matrix; the pinned
        # points' part of g . x is known (their targets), see _woodbury_rhs.
        gx0 = np.bincount(where[lab[on]], weights=(g[on] * x0[pt[on]]).sum(axis=1), minlength=K)
        pin_pair = on & ~free_pair
        U = np.zeros((nF, K, 3))
        U[loc, slot] = gp
        Z = self.factor.solve(U.reshape(nF, 3 * K)).reshape(nF, K, 3)
        # C = S^-1 + U^T A^-1 U, from the pairs alone.
        C = np.diag(1.0 / s)
        for col in range(K):
            C[:, col] += np.bincount(slot, weights=(gp * Z[loc, col]).sum(axis=1), minlength=K)
        return {"loc": loc, "slot": slot, "g": gp, "K": K, "Z": Z, "U": U, "Cinv": np.linalg.inv(0.5 * (C + C.T)),
                "s": s, "gx0": gx0, "pin_slot": where[lab[pin_pair]], "pin_g": g[pin_pair],
                "pin_row": np.searchsorted(self.pinned, pt[pin_pair])}

    @staticmethod
    def _woodbury_rhs(wood, targets: np.ndarray) -> np.ndarray:
        gxp = np.bincount(wood["pin_slot"], weights=(wood["pin_g"] * targets[wood["pin_row"]]).sum(axis=1),
                          minlength=wood["K"])
        return np.einsum("k,ikj->ij", wood["s"] * (wood["gx0"] - gxp), wood["U"])

    @staticmethod
    def _woodbury_correct(wood, xf: np.ndarray) -> None:
        """xf = A^-1 b  ->  (A + U S U^T)^-1 b, in place."""
        ux = np.bincount(wood["slot"], weights=(wood["g"] * xf[wood["loc"]]).sum(axis=1), minlength=wood["K"])
        xf -= np.einsum("ikj,k->ij", wood["Z"], wood["Cinv"] @ ux)

    def _pinch_reaction(self, x, x0, b0, d_old, targets) -> np.ndarray:
        """The pinches' constraint force: the pinned rows' residual A x - b at the substep's end."""
        fi, pi = self.free_idx, self.pinned
        sel = self.pin_springs
        b_P = b0[pi]
        if len(sel):
            dx = x[self.sj[sel]] - x[self.si[sel]]
            b_P = b_P - self.B_pin @ self._projections(dx, d_old[sel], self.rest[sel], self.damp_frac[sel], self.w[sel])
        r = self.A_PF @ x[fi] + self.A_PP @ targets - b_P
        if self.forces.air is not None:  # the pressure force linearised over the step: f(x0) - S (x - x0)
            boyle = np.zeros_like(x)
            self.forces.air.rank_one_matvec(x - x0, boyle, 1.0)
            r += boyle[pi]
        return r
