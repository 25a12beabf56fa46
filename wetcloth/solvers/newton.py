"""Backward Euler as a minimisation: one implicit step per frame, solved by Newton's method.

A step of h from (x_n, v_n) finds the positions x that minimise the incremental potential

    Phi(x) = 1/(2 h^2) |x - x_n - h v_n|_M^2 + E(x) + D(x)

(Martin et al. 2011, "Example-based elastic materials"; Gast et al. 2015, "Optimization
integrator for large time steps"), with v = (x - x_n) / h, subject to contact. E holds
every conservative effect the scene has: springs (thesis's mass-spring cloth) and
bending, gravity (eq. 3.3), the film's cohesive adhesion (eq. 3.6), the fingertip's
grip and the air of every sealed pocket, P_o V - K ln V (eq. 3.7 to 3.10 as an energy,
forces/pressure.py). D holds the dissipation potentials: the springs' damping
c / (2 h) (l - l_n)^2, the air drag b / (2 h) |x - x_n|^2 and kinetic friction.
Every force is then the gradient of Phi, so the step is the backward Euler step of
the same model the other integrators step, whatever its size.

Newton's method with projected (positive semi-definite) Hessians and a backtracking
line search on Phi, so an iteration cannot increase the potential: a compressed spring
keeps only its axial stiffness, the adhesion's concave law and the volume's curvature
stay out of the matrix (except the rim ramp's part, which is positive), and each
sealed pocket adds its rank-one Boyle term (K / V^2) g g^T through the Woodbury
identity, never assembled. An iteration whose line search cannot decrease Phi is
counted in ``state.solver_failures``.

Contact and Coulomb friction (eq. 3.4, 3.5), as projected Newton on bound constraints
(Bertsekas 1982) with the stuck points held:

* every moving point is bounded by the object (its tangent plane at the nearest surface
  point); one on it that the other forces press on it moves in that plane only, in each
  iteration's system, and the line search projects what would go in;
* a contact point that stuck in the last step is held where it is, tangentially, but
  free to lift off (then it is free); its friction is the constraint's tangential
  reaction, its normal force the normal reaction, both read from dPhi/dx: the part of
  all other forces (gravity, adhesion, springs, the pockets' suction) that presses it on,
  to which the film's clamp adds for friction (forces/adhesion.py). Where the tangential
  reaction passes mu_s times that, the point slides, so a stuck point's friction never
  exceeds mu_s F_n (tested);
* a point that slid feels kinetic friction mu_k F_n against its slip, F_n lagged from the
  last step (as incremental potential contact does: Li et al. 2020), smoothed below a
  slip speed of ``FRICTION_SLIP_M_S`` so that its potential is smooth; it sticks again in
  the next step if it slid slower than ``STICK_SPEED_M_S``. A held point that an iterate lifts
  off the object is free at once, and may end the converged step back on the object, slid
  free of friction (the peel front does this: measured, with the exact alternatives tried,
  in docs/model.md, "Known limits"). The smoothing is stiff (mu_k F_n
  over a few micrometres of slip), so a point that slid starts the step at no slip: started
  at its inertial prediction, a point that is to stop overshoots zero slip, where the cone
  turns, and the line search halves the step again and again. A step whose slip crosses the
  smoothing's edge, either way, has not converged (the step was sized by the other side's
  stiffness), nor has one that leaves a point inside the smoothing pushed past mu_k F_n;
* only the points off the object and the contact points within ``BAND_RINGS`` rings of
  them (the rim's band) are in the system; the contact points further in are held, and
  the step checks at its end that they press on the object within their cone, widening
  the band where one does not.

Within a step the pockets' labels and air are fixed (their air is carried over, leaks
and passes the rim's valve when they are relabelled at the step's start), their
triangles widened by a ring of points so that a rim that lifts within the step adds
its volume to the pocket as it rises; at a pocket's valve the pressure is held (air
flows) and its energy continues linearly; gaps and normals follow each point's tangent
plane at its nearest surface point (exact over a plane), with one exact projection onto
the object at the end.

The linear system over the moving coordinates is numbered in the reverse Cuthill-McKee order of
the moving points and solved by conjugate gradients, preconditioned with a factor of a nearby
matrix of narrower band: the fingertips' grip (every point under a fingertip coupled to every
other) goes with the pockets' rank-one terms through Woodbury, and bending's second neighbours
are lumped onto the diagonal (a positive semi-definite addition, so every iterate descends).
That matrix is factored as a band, by LAPACK's blocked Cholesky, where the band is narrow
(BAND_MAX_FLOP), and by SuperLU (a symmetric fill-reducing order) beyond; the factor
preconditions the next solves too while the coordinates stay the same.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dpbtrf, dpbtrs
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..scene import SceneError
from . import _newton_kernels as kernels
from .base import Solver

# A point's state in a step: free (it moves, bounded by the object, with kinetic friction if it slid on it),
# held tangentially where it stuck (it may still lift off), held (a contact point away from the rim's band),
# or pinned; and, for one iteration's system, free on the object and pressed on it (in its tangent plane).
FREE, TANGENT, NORMAL, STUCK, PINNED = 0, 1, 2, 3, 4
_NDOF = np.array([3, 2, 1, 0, 0], np.int64)  # moving coordinates by state: FREE, TANGENT, NORMAL, STUCK, PINNED
FRICTION_SLIP_M_S = 2e-4  # kinetic friction is smoothed below this slip speed (a fifth of the sticking speed)
STICK_SPEED_M_S = 1e-3  # a contact point that slid slower than this over a step sticks in the next
ARMIJO = 1e-4
PCG_RTOL = 1e-4  # an earlier factor preconditions conjugate gradients to this relative residual...
# ...within this many iterations, or the system is factored afresh: with the band of the lumped matrix a
# factorisation costs a few solves (0.5 ms at 900 points), so a stale factor is worth only a short try
# (one_pinch from 0.2 s at 900 / 2500 points: 20.6 / 90.7 ms a frame with none, 19.2 / 89.3 with 2, 19.8 / 93.1
# with 4, 20.6 / 92.2 with 8)
PCG_MAX_ITERATIONS = 2
PCG_FRESH_ITERATIONS = 30  # a fresh factor (of the lumped matrix) preconditions at most this many
BAND_RINGS = 1  # contact points within this many rings of a moving one move too (the rim's band)
UPDATE_MOVE_M = 1e-4  # once an iteration moves no point further than this, held points past their cone slide
MAX_HALVINGS = 30
# A reduced system is factored as a band (LAPACK) where n b^2, its band Cholesky's work, is at most this, and
# by SuperLU beyond: a large moving region's band grows with its width, SuperLU's fill more slowly. Measured
# on one_pinch's systems (n unknowns, bandwidth b after reverse Cuthill-McKee), band against SuperLU:
# n 488, b 100: 0.7 against 1.4 ms; n 1654, b 207: 3.4 against 8.5; n 5652, b 360 (n b^2 = 7.3e8): 24
# against 48; n 5520, b 543 (1.6e9): 69 against 41; n 5766, b 694 (2.8e9): 99 against 66.
BAND_MAX_FLOP = 1e9
COST_PARTS = ("pockets", "gradient", "assembly", "factorisation", "solves", "line search", "other")


def _friction_f1(y: np.ndarray, eps: float) -> np.ndarray:
    """The derivative of IPC's smoothed |u|, f0 (Li et al. 2020; the potential's, kernels.potential): the
    friction force's share of mu F_n, 2 y / eps - y^2 / eps^2 below eps, 1 above."""
    return np.where(y < eps, 2.0 * y / eps - y * y / (eps * eps), 1.0)


class _BandedCholesky:
    """The Cholesky factor of a symmetric positive definite matrix in band storage, its rows and columns as
    they are (newton numbers its systems in a band-narrowing order, _point_order); ``solve`` takes a vector
    or a matrix of right-hand sides, as SuperLU's."""

    def __init__(self, band):
        self.band = band

    @classmethod
    def of(cls, rowptr, cols, vals):
        """The factor of a symmetric CSR matrix, or None where its band would cost more than BAND_MAX_FLOP
        (or it is not positive definite)."""
        rank = np.arange(len(rowptr) - 1)
        bw = kernels.bandwidth(rowptr, cols, rank)
        if (len(rowptr) - 1) * float(bw + 1) ** 2 > BAND_MAX_FLOP:
            return None
        c, info = dpbtrf(kernels.lower_band(rowptr, cols, vals, rank, bw), lower=1, overwrite_ab=1)
        return cls(c) if info == 0 else None

    def solve(self, b):
        return dpbtrs(self.band, b, lower=1)[0]


class NewtonEuler(Solver):
    name = "newton"
    # What ``wetcloth bench accuracy`` sweeps besides the step: the tolerance each step is solved to.
    accuracy_knobs = {"solver.newton_tolerance_m": (1e-3, 1e-4, 1e-5, 1e-6)}

    def __init__(self, model):
        super().__init__(model)
        m = model
        if m.has("air") and m.pressure_force != "gradient":
            raise SceneError(
                f"air.pressure_force = {m.pressure_force!r} is not allowed with solver.integrator = 'newton': it "
                "minimises a potential, and only 'gradient' is the gradient of the air's energy")
        self.N = m.n_points
        self.mass = np.asarray(m.mass_kg, float)
        self.drag = np.asarray(m.drag_n_s_m, float)
        sp_ = self.forces.springs
        self.si, self.sj = np.ascontiguousarray(sp_.i), np.ascontiguousarray(sp_.j)
        self.rest, self.k = np.asarray(m.rest_length_m, float), np.asarray(m.stiffness_n_m, float)
        self.c = np.asarray(m.damping_n_s_m, float) if self.forces.damping else np.zeros_like(self.k)
        self.ratio = float(m.scene["cloth"]["compression_ratio"])
        self.blocks = np.zeros((len(self.si), 3, 3))
        self.bending = m.bending.tocsr() if m.has("bending") else None
        if self.bending is not None:
            coo = self.bending.tocoo()
            self.bend = (coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(float))
        else:
            self.bend = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        grip = self.forces.grip
        if grip is not None:
            order = np.argsort(grip.owner, kind="stable")
            self.grip_pts = np.ascontiguousarray(grip.points[order])
            self.grip_w = np.ascontiguousarray(grip.weight[order])
            self.grip_start = np.searchsorted(grip.owner[order], np.arange(grip.n_groups + 1)).astype(np.int64)
        else:
            self.grip_pts, self.grip_w = np.zeros(0, np.int64), np.zeros(0)
            self.grip_start = np.zeros(1, np.int64)
        self._build_pattern()
        csr = self.bending if self.bending is not None else sp.csr_matrix((self.N, self.N))
        self._bend_csr = (csr.indptr.astype(np.int64), csr.indices.astype(np.int64), csr.data.astype(float))
        self._no_grad = np.zeros((0, 3))
        self._no_groups = np.zeros(0)
        self._gap_buffer = np.empty(self.N)
        self.adh_t = (m.adhesion_pa * np.asarray(m.area_m2) if m.has("adhesion") else np.zeros(self.N))
        self.clamp = np.asarray(self.forces.film_clamp_n, float)
        sol = m.scene["solver"]
        self.tol_m = float(sol["newton_tolerance_m"])
        self.max_iterations = int(sol["newton_max_iterations"])
        # Carried between steps: which contact points stuck, and their normal forces (friction's lag).
        self.stuck = np.ones(self.N, bool)
        self.load = np.zeros(self.N)  # the normal load (N) of each contact point's friction, from the last step
        self._adjacency = self.forces.air.adjacency if self.forces.air is not None else self._grid_adjacency(model)
        self.last_iterations = 0
        self.last_set_updates = 0
        self.last_dofs = 0
        # Where a step's wall time goes (s, summed over the run): wetcloth bench speed reports the split.
        self.cost_s = dict.fromkeys(COST_PARTS, 0.0)
        self._order, self._order_of = None, None  # the points' order for the system (_point_order)
        self._factor = None  # the last factor of the reduced system, reused to precondition the next solves
        self.factorisations = 0
        self.pcg_iterations = 0
        self.trace = None  # a list to append (iteration, step length, move, Phi before, Phi after, dofs) to

    def _build_pattern(self) -> None:
        """The point-level pattern of the system (3 x 3 blocks): the diagonal, the springs, the bending
        matrix and each grip group; and each term's block slots in it (built once)."""
        N = self.N
        br, bc, bv = self.bend
        # A group of one point (a plate's) is a diagonal term; a group of several (a fingertip's) is
        # k_q (w_q w_q^T) per axis, rank one, solved by Woodbury (_direction) beside the pockets' terms:
        # in the matrix it would couple every point under the fingertip, and widen the band to their number.
        gr, gc, gv, gq = [], [], [], []
        size = np.diff(self.grip_start)
        self._grip_lowrank = np.flatnonzero(size > 1)
        for q in np.flatnonzero(size == 1):
            pts = self.grip_pts[self.grip_start[q]:self.grip_start[q + 1]]
            w = self.grip_w[self.grip_start[q]:self.grip_start[q + 1]]
            a, b = np.meshgrid(np.arange(len(pts)), np.arange(len(pts)), indexing="ij")
            gr.append(pts[a.ravel()]), gc.append(pts[b.ravel()]), gv.append(w[a.ravel()] * w[b.ravel()])
            gq.append(np.full(a.size, q, np.int64))
        grip_r = np.concatenate(gr) if gr else np.zeros(0, np.int64)
        grip_c = np.concatenate(gc) if gc else np.zeros(0, np.int64)
        self._grip_ww = np.concatenate(gv) if gv else np.zeros(0)  # w_i w_j of each entry, times k_q when used
        self._grip_group = np.concatenate(gq) if gq else np.zeros(0, np.int64)
        # The factored pattern: the diagonal, the springs, the plates' grip and bending's entries on them;
        # bending's other entries (its second neighbours along the grid lines) are moved onto their row's
        # diagonal as |b|. Per pair that adds |b| (e_r -+ e_c)(e_r -+ e_c)^T, so the factored matrix is the
        # system's plus a positive semi-definite part, and its band is a half to a third as wide; it
        # preconditions conjugate gradients on the system (_factorise_and_solve), whose product adds back
        # the difference, ``_bend_excess`` (B less the lumped B).
        rows = np.concatenate([np.arange(N), self.si, self.sj, grip_r])
        cols = np.concatenate([np.arange(N), self.sj, self.si, grip_c])
        P = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(N, N))
        P.sum_duplicates()
        P.sort_indices()
        self._indptr, self._indices = P.indptr.astype(np.int64), P.indices.astype(np.int64)

        def slot(r, c):
            """The slot of each (r, c) in the pattern, -1 where it has none."""
            r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
            out = np.full(len(r), -1, np.int64)
            for k in range(len(r)):  # (once, at start-up)
                lo, hi = self._indptr[r[k]], self._indptr[r[k] + 1]
                at = lo + np.searchsorted(self._indices[lo:hi], c[k])
                if at < hi and self._indices[at] == c[k]:
                    out[k] = at
            return out

        self._diag_slot = slot(np.arange(N), np.arange(N))
        self._spring_slots = np.stack([slot(self.si, self.si), slot(self.sj, self.sj), slot(self.si, self.sj),
                                       slot(self.sj, self.si)], axis=1)
        self._grip_slot = slot(grip_r, grip_c)
        self._grip_row = grip_r
        b_slot = slot(br, bc)
        kept = b_slot >= 0
        self._bend_kept = (b_slot[kept], br[kept], bv[kept])
        self._bend_lump = np.bincount(br[~kept], np.abs(bv[~kept]), minlength=N)
        far = sp.csr_matrix((bv[~kept], (br[~kept], bc[~kept])), shape=(N, N)) - sp.diags(self._bend_lump)
        far = far.tocsr()
        far.sort_indices()
        self._bend_excess = (far.indptr.astype(np.int64), far.indices.astype(np.int64), far.data.astype(float))

    # -- the potential ------------------------------------------------------------------------
    def _grip_values(self) -> np.ndarray:
        """The grip's Hessian entries k_q w_i w_j at the groups' stiffness now (a released fingertip's is 0)."""
        grip = self.forces.grip
        return self._grip_ww * grip.k[self._grip_group] if grip is not None else self._grip_ww

    def _air_terms(self, x, want_grad, gap=None):
        """The air's energy at x, its gradient (N, 3) and what the Hessian needs of it: per pocket
        Boyle's stiffness, the gradient pairs (for Woodbury) and the rim's stiffness per point.

        The energy is the air's at fixed K with the rim's valve (AirPockets.energy_j: Boyle's law between
        the pressures the valve holds, P - P_o at -+p_entry past them). Where a pocket sits at a valve's
        pressure its stiffness is Boyle's one way and none the other: the valve's state
        (``self._valve``, closed or open to air in or out, updated where a step converges) picks it."""
        a = self._air
        if a is None:
            return 0.0, None, None
        air = self.forces.air
        d = gap if gap is not None else a["d0"] + ((x - a["x0"]) * a["n0"]).sum(axis=1)
        vol, _, area_t = air.measure_on(a["tris"], a["tri_label"], a["M"], x, d, a["n0"])
        self._vol = vol
        valve, K, floor, sealed = self._valve, a["K"], a["floor"], a["sealed"]
        E = air.energy_j(K, vol, floor, sealed)
        if not want_grad:
            return E, None, None
        q, stiff = air.pressure_difference_pa(K, vol, floor, sealed)
        # At the valve's kink (the pressure at -+p_entry to within 1e-6 P_o) Boyle's stiffness holds one way
        # only: the valve's state says which way the step goes.
        v_eff = np.maximum(np.maximum(vol, floor), 1e-18)
        q_raw = K / v_eff - self._P_o
        kink = sealed & (vol > floor) & (np.abs(np.abs(q_raw) - self._p_e) <= 1e-6 * self._P_o)
        stiff = np.where(kink, np.where(valve == 0, K / v_eff**2, 0.0), stiff)
        force, grad, rim_k = air.loads_on(a["tris"], a["tri_label"], a["pair"], len(a["pair_point"]), x, d, a["n0"],
                                          q, area_t)
        self._q = q
        return E, -force, (stiff, grad, rim_k)

    def _potential(self, x, want_grad=True):
        t0 = time.perf_counter()
        try:
            return self._potential_terms(x, want_grad)
        finally:
            self.cost_s["gradient" if want_grad else "line search"] += time.perf_counter() - t0

    def _potential_terms(self, x, want_grad):
        """Phi(x) and, if asked, its gradient (N, 3) and what the Hessian needs (:meth:`_potential`): all but
        the air in one compiled pass (kernels.potential), which also leaves the gaps for the air's volume."""
        fr = self._friction
        grip = self.forces.grip
        grad = np.empty_like(x) if want_grad else self._no_grad
        gap = self._gap_buffer
        E = kernels.potential(x, self._x_hat, self._xn, self.mass, self.drag, self._gravity, self._h, self.si, self.sj,
                              self._l_n, self.rest, self.k, self.c, self.ratio, *self._bend_csr, self.grip_pts, self.grip_w,
                              self.grip_start, grip.k if grip is not None else self._no_groups, self._grip_target,
                              self._d0, self._n0, self.adh_t, self.model.capillary_range_m, fr["pts"], fr["n"],
                              fr["mu_lam"], fr["eps"], want_grad, grad, gap)
        air_E, air_g, air_h = self._air_terms(x, want_grad, gap)
        E += air_E
        if want_grad:
            if air_g is not None:
                grad += air_g
            return E, grad, air_h
        return E

    # -- the linear system ----------------------------------------------------------------------
    def _grip_columns(self, U, s_k, dof, ndof, frame):
        """``U`` and ``s_k`` with each holding fingertip's term added: k_q (w_q e_a)(w_q e_a)^T for each axis a,
        in reduced coordinates (where any of its points moves)."""
        grip = self.forces.grip
        if grip is None:
            return U, s_k
        use = [q for q in self._grip_lowrank
               if grip.k[q] > 0.0 and ndof[self.grip_pts[self.grip_start[q]:self.grip_start[q + 1]]].any()]
        if not use:
            return U, s_k
        G = np.zeros((U.shape[0], 3 * len(use)))
        for c, q in enumerate(use):
            lo, hi = self.grip_start[q], self.grip_start[q + 1]
            kernels.point_columns(self.grip_pts[lo:hi], self.grip_w[lo:hi], dof, ndof, frame, G, 3 * c)
        return np.hstack([U, G]), np.concatenate([s_k, np.repeat(grip.k[use], 3)])

    def _layout(self, status):
        """Per point its number of moving coordinates (3 free, 2 in the tangent plane, 1 along the normal,
        0 held), their first index in the reduced system (numbered in the step's :meth:`_point_order`, so
        that the system's band is narrow as it stands), the frame (rows: the coordinates' directions in
        space), and the number of coordinates."""
        ndof, dof = np.empty(self.N, np.int64), np.empty(self.N, np.int64)
        frame = np.empty((self.N, 3, 3))
        n_red = kernels.layout(status, self._order, _NDOF, self._tangent_frames, self._n0, ndof, dof, frame)
        return ndof, dof, frame, n_red

    def _point_order(self, moving):
        """Every point once, into ``self._order``: the moving ones in the reverse Cuthill-McKee order of the
        factored pattern (springs, grip and bending's nearest entries), the rest after. Kept within a step while the moving points stay
        among those it was made for; a point joining them (the rim's band widened) orders them afresh."""
        if self._order_of is not None and not (moving & ~self._order_of).any():
            return
        idx = np.flatnonzero(moving)
        sub = idx
        if len(idx):
            ptr, ind = kernels.sub_pattern(self._indptr, self._indices, idx, self.N)
            sub = reverse_cuthill_mckee(sp.csr_matrix((np.ones(len(ind)), ind, ptr), shape=(len(idx), len(idx))),
                                        symmetric_mode=True)
        self._order = np.concatenate([idx[sub], np.flatnonzero(~moving)]).astype(np.int64)
        self._order_of = moving.copy()

    def _direction(self, grad, air_h, status, x):
        """The Newton direction (N, 3): the projected Hessian's system over the moving coordinates."""
        t_assembly = time.perf_counter()
        self._inexact = False  # set where the solve stopped at its iteration cap (_factorise_and_solve)
        ndof, dof, frame, n_red = self._layout(status)
        self.last_dofs = n_red
        if n_red == 0:
            return np.zeros_like(x)
        stiff = grads = None
        rim_k = self._no_groups
        if air_h is not None:
            stiff, grads, rim_k = air_h
        fr = self._friction
        diag = np.empty((self.N, 3, 3))
        kernels.diagonal_blocks(ndof, self.mass, self.drag, self._h, self._bend_lump, rim_k, self._n0, fr["pts"],
                                fr["n"], fr["mu_lam"], fr["eps"], x, self._xn, diag)
        kernels.spring_blocks(x, self._l_n, self.si, self.sj, self.rest, self.k, self.c, self.ratio, self._h, ndof,
                              self.blocks)
        H = kernels.block_values(self._indptr, self._indices, ndof, self._diag_slot, diag, self.si, self.sj,
                                 self._spring_slots, self.blocks, *self._bend_kept, self._grip_slot, self._grip_row,
                                 self._grip_values())
        # The system less the pockets' and fingertips' rank-one terms, with bending's far entries lumped
        # (_build_pattern): A_f. The system is A_f + R^T (B - B_f) R + U S U^T (_operator).
        A_f = kernels.reduced_csr(self._indptr, self._indices, H, dof, ndof, frame, n_red)  # CSR (rowptr, cols, vals)
        rhs = np.empty(n_red)
        kernels.reduce(-grad, dof, ndof, frame, rhs)
        # Each sealed pocket's Boyle term, rank one in reduced coordinates: s_k u_k u_k^T.
        U, s_k = np.zeros((n_red, 0)), np.zeros(0)
        if stiff is not None and stiff.any():
            a = self._air
            ks = np.flatnonzero(stiff > 0)
            U = np.zeros((n_red, len(ks)))
            column = np.full(len(stiff), -1)
            column[ks] = np.arange(len(ks))
            c_pair = column[a["pair_label"]]
            use = c_pair >= 0
            at = c_pair[use] * self.N + a["pair_point"][use]  # each pair's (pocket's column, point)
            g_all = np.stack([np.bincount(at, grads[use, c], minlength=len(ks) * self.N) for c in range(3)], axis=1)
            col_k = np.empty(n_red)
            for c_ in range(len(ks)):
                kernels.reduce(g_all[c_ * self.N:(c_ + 1) * self.N], dof, ndof, frame, col_k)
                U[:, c_] = col_k
            s_k = stiff[ks]
        U, s_k = self._grip_columns(U, s_k, dof, ndof, frame)
        self.cost_s["assembly"] += time.perf_counter() - t_assembly
        z = None
        if self._factor is not None:
            z = self._pcg(A_f, U, s_k, rhs, self._factor, ndof, dof, frame)
        if z is None:
            z = self._factorise_and_solve(A_f, U, s_k, rhs, ndof, dof, frame)
        out = np.empty_like(x)
        kernels.expand(z, dof, ndof, frame, out)
        return out

    @staticmethod
    def _lu(A):
        """A factor of a reduced matrix (symmetric positive definite, CSR (rowptr, cols, vals) numbered in
        the points' reverse Cuthill-McKee order): a banded Cholesky where the band is narrow enough (LAPACK's
        blocked dpbtrf, about twice as fast as SuperLU on these systems), else SuperLU's LU with a symmetric
        fill-reducing order."""
        rowptr, cols, vals = A
        n = len(rowptr) - 1
        return _BandedCholesky.of(rowptr, cols, vals) or spla.splu(
            sp.csc_matrix((vals, cols, rowptr), shape=(n, n)), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
            options={"SymmetricMode": True})  # symmetric: its CSR is its CSC

    def __getstate__(self):
        # A SuperLU factor does not pickle: keep the matrix it factored and factor it again on loading,
        # so a simulation sent to a worker or saved goes on exactly as it would have here.
        state = self.__dict__.copy()
        if self._factor is not None:
            state["_factor"] = {k: v for k, v in self._factor.items() if k != "lu"}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        if self._factor is not None:
            self._factor["lu"] = self._lu(self._factor["A"])

    def _factorise_and_solve(self, A_f, U, s_k, rhs, ndof, dof, frame):
        """Factor ``A_f`` (the reduced matrix, bending's far entries lumped: _build_pattern) and solve the
        system A by conjugate gradients preconditioned with P = A_f + U S U^T (Woodbury for the rank-one
        terms); keep the factor for the next solves. P is A plus a positive semi-definite part (P >= A), so
        the quadratic model q(z) = z^T A z / 2 - rhs^T z is negative at the first iterate P^-1 rhs
        (q <= -rhs^T P^-1 rhs / 2), CG lowers it from there, and q(z) < 0 means rhs^T z > z^T A z / 2 > 0:
        every iterate is a descent direction. One that has not reached PCG_RTOL in PCG_FRESH_ITERATIONS is
        taken as it is, and the step it gives does not count as converged (``self._inexact``): P >= A makes
        it short. (A stale factor has no such bound: its solves are used only where they converge.)"""
        f = self._factor_of(A_f, U, s_k, ndof, dof, frame)
        self._factor = f
        t0 = time.perf_counter()
        z, solved = self._cg(self._preconditioner(f), self._operator(A_f, U, s_k, dof, ndof, frame), rhs,
                        PCG_FRESH_ITERATIONS)
        self.cost_s["solves"] += time.perf_counter() - t0
        self._inexact = not solved
        return z

    def _factor_of(self, A, U, s_k, ndof, dof, frame):
        """A factor of ``A`` with what Woodbury needs for the rank-one terms U S U^T: Z = A^-1 U and C^-1,
        C = S^-1 + U^T Z, so that (A + U S U^T)^-1 b = A^-1 b - Z C^-1 U^T A^-1 b."""
        self.factorisations += 1
        t0 = time.perf_counter()
        lu = self._lu(A)
        t1 = time.perf_counter()
        self.cost_s["factorisation"] += t1 - t0
        Z = Cinv = None
        if len(s_k):
            Z = lu.solve(U)
            Cinv = np.linalg.inv(np.diag(1.0 / s_k) + U.T @ Z)
        self.cost_s["solves"] += time.perf_counter() - t1
        return {"n": len(A[0]) - 1, "ndof": ndof.copy(), "dof": dof.copy(), "frame": frame.copy(), "lu": lu, "A": A,
                "U": U, "Z": Z, "Cinv": Cinv}

    @staticmethod
    def _preconditioner(f):
        """The inverse of a factored matrix with its rank-one terms (:meth:`_factor_of`), as a function."""
        lu, Z, Cinv, U0 = f["lu"], f["Z"], f["Cinv"], f["U"]

        def precond(r):
            y = lu.solve(r)
            if Z is not None:
                y = y - Z @ (Cinv @ (U0.T @ y))
            return y
        return precond

    def _operator(self, A_f, U, s_k, dof, ndof, frame):
        """The product with the system, A_f + R^T (B - B_f) R + U S U^T (R: the reduced coordinates' frames,
        B - B_f: bending less its lumped form, on each coordinate), as a function."""
        V = np.empty((self.N, 3))
        U = np.asfortranarray(U)
        return lambda v: kernels.system_product(*A_f, *self._bend_excess, dof, ndof, frame, U, s_k, v, V)

    def _pcg(self, A_f, U, s_k, rhs, f, ndof, dof, frame):
        """Conjugate gradients on the system (:meth:`_operator`), preconditioned with an earlier factor of
        the same coordinates (with its own rank-one terms); None if the coordinates differ or it does not
        reach PCG_RTOL in PCG_MAX_ITERATIONS (the caller factors afresh)."""
        if f["n"] != len(A_f[0]) - 1 or not (np.array_equal(f["ndof"], ndof) and np.array_equal(f["dof"], dof)
                                             and np.array_equal(f["frame"], frame)):
            return None
        t0 = time.perf_counter()
        z, converged = self._cg(self._preconditioner(f), self._operator(A_f, U, s_k, dof, ndof, frame), rhs,
                                PCG_MAX_ITERATIONS)
        self.cost_s["solves"] += time.perf_counter() - t0
        return z if converged else None

    def _cg(self, precond, op, rhs, max_iterations):
        """Preconditioned conjugate gradients from precond(rhs): the last iterate and whether its residual
        is within PCG_RTOL of rhs."""
        z = precond(rhs)
        r = rhs - op(z)
        norm_b = float(np.linalg.norm(rhs))
        if norm_b == 0.0:
            return z, True
        pdir = ry = None
        for it in range(max_iterations + 1):
            if float(np.linalg.norm(r)) <= PCG_RTOL * norm_b:
                self.pcg_iterations += it
                return z, True
            if it == max_iterations:
                break
            y = precond(r)
            ry, ry_old = float(r @ y), ry
            pdir = y if pdir is None else y + (ry / ry_old) * pdir
            q = op(pdir)
            alpha = ry / float(pdir @ q)
            z = z + alpha * pdir
            r = r - alpha * q
        self.pcg_iterations += max_iterations
        return z, False

    # -- the step ---------------------------------------------------------------------------------
    def _project_free(self, x, status):
        """Free points that the step carried into the object go onto its (linearised) surface."""
        if self.contact:
            kernels.project_free(x, status, self._finite, self._d0, self._xn, self._n0)

    def _bound_active(self, status, x, grad):
        """The status for this iteration's direction: points on the object that the other forces press into
        it do not move along its normal (projected Newton: Bertsekas 1982): a free one moves in its tangent
        plane, one held tangentially does not move."""
        if not self.contact:
            return status
        return kernels.bound_active(status, x, grad, self._finite, self._d0, self._xn, self._n0)

    def _gap(self, x):
        """Each point's gap over the object's surface, linearised at the step's start (its tangent plane)."""
        return kernels.gaps(self._d0, x, self._xn, self._n0)

    def _on_object(self, x):
        """Which points lie on the object's (linearised) surface."""
        return self._finite & (self._gap(x) <= 1e-12)

    def _setup_friction(self, load_n, mu):
        """Kinetic friction on the moving points with a normal load (lagged from the last step, shed by a
        point that lifts off, :meth:`_shed`): mu_k F_n f0(|u_t|), u_t the point's slip over the step."""
        pts = np.flatnonzero(load_n > 0.0)
        self._friction = {"pts": pts, "n": self._n0[pts], "eps": FRICTION_SLIP_M_S * self._h,
                          "mu_lam": mu[pts] * load_n[pts]}

    def _moving(self, on, held_next):
        """Which points move in this step's system: every point off the object, and the contact points
        within ``BAND_RINGS`` rings of one (or of a point that slid): the rim's band, where contact and
        friction may change within a step. The contact points further in stay where they are; the step
        checks their reactions at its end."""
        move = ~on | ~held_next
        A = self._adjacency
        for _ in range(BAND_RINGS):
            move = move | (A @ move.astype(np.float64) > 0)
        return move & self.free

    def _step(self, state, control, dt: float) -> None:
        t_step = time.perf_counter()
        before = sum(self.cost_s.values())
        self._newton_step(state, control, dt)
        self.cost_s["other"] += (time.perf_counter() - t_step) - (sum(self.cost_s.values()) - before)

    def _newton_step(self, state, control, dt: float) -> None:
        m = self.model
        h = dt
        self._h = h
        N = self.N
        targets = self.advance_pinches(state, control, h, state.t_s)
        self._heights = np.asarray(state.pinch_height_m, float)
        xn = state.x.copy()
        vn = state.v.copy()
        self._xn = xn
        self._l_n = kernels.spring_lengths(xn, self.si, self.sj)  # the springs' damping measures from these
        self._gravity = np.asarray(self.forces.gravity_m_s2, float)  # with the control's body acceleration (Solver.step)
        grip = self.forces.grip
        self._grip_target = grip.targets(self._heights) if grip is not None else np.zeros((0, 3))
        d, n = self.contact_geometry(state)
        if not self.contact:
            d, n = np.full(N, np.inf), np.tile([0.0, 0.0, 1.0], (N, 1))
        self._finite = np.isfinite(d)
        self._d0 = np.where(self._finite, d, 1e30)
        self._n0 = np.ascontiguousarray(n, dtype=float)
        # The air of the pockets as they stand (relabelled, leaked over the step and past the valve).
        self._air = None
        air = self.forces.air
        self._P_o, self._p_e = m.atmospheric_pressure_pa, m.entry_pressure_pa
        t_pockets = time.perf_counter()
        if air is not None:
            air.update(state, xn, d, n, h)
            M = len(state.pocket_air_pa_m3)
            if M:
                tris, tri_label, pair, pair_point, pair_label, _ = air.widened(1)
                _, area, _ = air.measure_on(tris, tri_label, M, xn, self._d0, self._n0)
                self._air = {"tris": tris, "tri_label": tri_label, "pair": pair, "pair_point": pair_point,
                             "pair_label": pair_label, "M": M, "K": np.asarray(state.pocket_air_pa_m3, float).copy(),
                             "sealed": np.asarray(state.pocket_sealed, bool).copy(),
                             "floor": m.floor_film_m * area, "x0": xn, "d0": self._d0, "n0": self._n0}
                # The valves open where the pockets stand at the rim's entry pressure (the update just
                # let air in or out to it).
                v_eff = np.maximum(np.maximum(state.pocket_volume_m3, self._air["floor"]), 1e-18)
                q0 = self._air["K"] / v_eff - self._P_o
                at = np.isfinite(self._p_e) & (np.abs(np.abs(q0) - self._p_e) <= 1e-9 * self._P_o)
                self._valve = np.where(self._air["sealed"] & at, np.sign(q0), 0).astype(np.int64)
        self.cost_s["pockets"] += time.perf_counter() - t_pockets
        # Contact: the points on the object hold their place; in the rim's band those that stuck hold it
        # tangentially but may lift, and those that slid slide on with kinetic friction under their last
        # normal load.
        on = self.free & self._finite & (self._d0 < m.touch_gap_m) if self.contact else np.zeros(N, bool)
        moving = self._moving(on, self.stuck) if self.contact else self.free.copy()
        status = np.where(moving, np.where(on & self.stuck, NORMAL, FREE), STUCK).astype(np.int8)
        status[self.pinned] = PINNED
        self._tangent_frames = self._make_frames(self._n0)
        self._order_of = None  # the points' order for the system, made afresh for this step's moving points
        anchor = xn - np.where(on, self._d0, 0.0)[:, None] * self._n0  # on the surface
        load = np.where(on & ~self.stuck, self.load, 0.0)
        mu = np.full(N, m.friction_kinetic)
        # The start: the inertial prediction, held points where they are held, the points that slid on
        # the object where they stand (no slip: a point that is to stop is not carried past zero slip,
        # where friction's cone turns), free points outside the object.
        self._x_hat = xn + h * vn
        self._x_hat[self.pinned] = targets
        x = self._x_hat.copy()
        held = (status == STUCK) | (status == NORMAL) | (load > 0)
        x[held] = np.where(on[held, None], anchor[held], xn[held])
        self._project_free(x, status)
        self._setup_friction(load, mu)
        mu_s = m.friction_static
        iterations = rounds = failures = 0
        converged = small_step = False  # small_step: converged by the step's size (not stalled)
        while iterations < self.max_iterations:
            E, grad, air_h = self._potential(x)
            if converged and small_step and self._friction_unresolved(grad, x):
                converged = False  # a small step inside friction's stiff smoothing, not a solution
            if converged:
                # Newton has converged for these sets: a point held tangentially that lifted off, or whose
                # tangential reaction passed its cone, is set free (to slide with its normal force as its
                # load); a held point outside the band that would lift or slip joins it, with its
                # neighbours. Until none changes.
                rounds += 1
                changed = self._update_sets(status, grad, x, load, mu_s)
                changed |= self._shed(status, x, load)
                if not changed:
                    break
                self._setup_friction(load, mu)
                E, grad, air_h = self._potential(x)
                converged = False
            self._point_order(status <= NORMAL)  # the points that may move in this step (FREE or NORMAL)
            p = self._direction(grad, air_h, self._bound_active(status, x, grad), x)
            iterations += 1
            slope = float((grad * p).sum())
            if not slope < 0.0:
                # No descent left: converged to round-off, or (a direction that climbs) a failure.
                failures += int(slope > 1e-14 * max(1.0, abs(E)))
                converged, small_step = True, False
                continue
            alpha, accepted = 1.0, False
            for _ in range(MAX_HALVINGS):
                trial = x + alpha * p
                self._project_free(trial, status)
                # Armijo along the projected path (Bertsekas 1982): the decrease the gradient predicts
                # for the move the projection leaves.
                phi = self._potential(trial, want_grad=False)
                if phi <= E + ARMIJO * float((grad * (trial - x)).sum()):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                failures += 1
                converged, small_step = True, False
                continue
            move = float(np.abs(trial - x).max())
            if self.trace is not None:
                self.trace.append((iterations, alpha, move, E, phi, self.last_dofs))
            # Converged when the full Newton step is below the tolerance (a line search that cut the step
            # short has not converged, however small its move, nor has a direction whose solve stopped at
            # its cap), unless a sliding point crossed the edge of
            # friction's smoothing: the step was sized by the other side's stiffness.
            newton_step = float(np.abs(p).max())
            converged = small_step = (newton_step < self.tol_m and not self._inexact
                                      and not self._crossed_smoothing(x, trial))
            x = trial
            lifted = (status == NORMAL) & ~self._on_object(x)
            if lifted.any():  # a point held tangentially that lifted off is free at once
                status[lifted] = FREE
                converged = False
            elif newton_step < UPDATE_MOVE_M and not converged:
                # Nearly converged: a held point past its cone slides now rather than after convergence.
                E, grad, air_h = self._potential(x)
                if self._update_sets(status, grad, x, load, mu_s):
                    self._setup_friction(load, mu)
        else:
            failures += 1  # the iteration cap: the step did not converge
        self.last_iterations = iterations
        self.last_set_updates = rounds
        state.solver_failures += failures
        # The step's outcome: velocities, the reactions, which contact points stick next step.
        E, grad, _ = self._potential(x)
        if self._air is not None:  # backward Euler applies the force at the step's end over its motion
            _, air_grad, _ = self._air_terms(x, True)
            self.applied_air_work_j += float((-air_grad * (x - xn)).sum())
        v = (x - xn) / h
        lam_now = (grad * self._n0).sum(axis=1)
        on_now = self._on_object(x) & (status != PINNED)
        vt = v - (v * self._n0).sum(axis=1)[:, None] * self._n0
        speed_t = np.sqrt((vt * vt).sum(axis=1))
        fixed = ((status == STUCK) | (status == NORMAL)) & on_now
        # Friction's normal force (eq. 3.4) at the step's end: the reaction plus the clamp. A held point's
        # friction is its tangential reaction; a sliding one's used its lagged load, so measuring it against
        # the normal force it has now checks that lag against Coulomb's bound too.
        fn_now = np.where(fixed, np.maximum(lam_now, 0.0) + self.clamp, 0.0)
        ft_now = np.zeros(N)
        if fixed.any():
            ft = grad[fixed] - lam_now[fixed, None] * self._n0[fixed]
            ft_now[fixed] = np.sqrt((ft * ft).sum(axis=1))
        fr = self._friction
        if len(fr["pts"]):
            ft_now[fr["pts"]] = fr["mu_lam"] * _friction_f1(self._slip(x)[1], fr["eps"])
            fn_now[fr["pts"]] = np.maximum(lam_now[fr["pts"]], 0.0) + self.clamp[fr["pts"]]
        stuck_now = on_now & (speed_t < STICK_SPEED_M_S)
        if stuck_now.any():
            ratio = ft_now[stuck_now] / np.maximum(mu_s * fn_now[stuck_now], 1e-300)
            state.friction_ratio_max = float(ratio.max())
        self.stuck = stuck_now | ~on_now
        self.load = np.where(on_now, np.maximum(lam_now, 0.0) + self.clamp, 0.0)
        state.x[:] = x
        state.v[:] = v
        state.v[on_now] -= np.minimum((v[on_now] * self._n0[on_now]).sum(axis=1), 0.0)[:, None] * self._n0[on_now]
        state.x[self.pinned] = targets
        self.finish_positions(state)
        if len(self.pinned):
            self.store_pinch_forces(state, grad[self.pinned])

    def _friction_unresolved(self, grad, x) -> bool:
        """Whether a sliding point still sits inside friction's smoothing (slip under eps) while the other
        forces along the object pass its full kinetic friction mu_k F_n: there the smoothed friction is so
        stiff that Newton's step is tiny however far the point is from its solution, so a small step does
        not mean convergence (it would hold a point that must slide)."""
        fr = self._friction
        if not len(fr["pts"]):
            return False
        pts, n = fr["pts"], fr["n"]
        ut, y = self._slip(x)
        inside = y < fr["eps"]
        if not inside.any():
            return False
        g = grad[pts] - (grad[pts] * n).sum(axis=1)[:, None] * n
        other = self._friction_grad(ut, y) - g  # the other forces' tangential part: grad = friction's gradient - their force
        # (a slack of 1e-3: a line search on the potential cannot resolve the balance much finer)
        return bool((inside & (np.sqrt((other * other).sum(axis=1)) > fr["mu_lam"] * (1 + 1e-3))).any())

    def _slip(self, x):
        """The friction points' slip over the step along the object (k, 3), and its length (k,)."""
        fr = self._friction
        u = x[fr["pts"]] - self._xn[fr["pts"]]
        ut = u - (u * fr["n"]).sum(axis=1)[:, None] * fr["n"]
        return ut, np.sqrt((ut * ut).sum(axis=1))

    def _friction_grad(self, ut, y):
        """Kinetic friction's gradient at the friction points, mu_k F_n f1(|u_t|) u_t / |u_t| (zero at no slip)."""
        fr = self._friction
        return (fr["mu_lam"] * _friction_f1(y, fr["eps"]) / np.maximum(y, 1e-300) * (y > 0))[:, None] * ut

    def _crossed_smoothing(self, x, trial) -> bool:
        """Whether a friction point's slip crossed the smoothing width eps between ``x`` and ``trial``: its
        friction changes there between the smoothing's and mu_k F_n, and the step was sized by the other
        side's stiffness, so the point and its neighbours are not yet in balance."""
        fr = self._friction
        return bool(len(fr["pts"])) and kernels.crossed_smoothing(x, trial, self._xn, fr["pts"], fr["n"], fr["eps"])

    def _shed(self, status, x, load) -> bool:
        """Where Newton has converged, a moving point that left the object sheds its friction load (one way:
        the rounds end). A point that reaches the object within a step takes its load in the next, as its
        lag. Returns whether any load changed."""
        off = (status == FREE) & ~self._on_object(x) & (load > 0.0)
        load[off] = 0.0
        return bool(off.any())

    def _update_sets(self, status, grad, x, load, mu_s) -> bool:
        """The rounds' updates (see :meth:`_step`); returns whether any point changed."""
        lam_now = (grad * self._n0).sum(axis=1)
        ft = grad - lam_now[:, None] * self._n0
        over = np.sqrt((ft * ft).sum(axis=1)) > mu_s * (np.maximum(lam_now, 0.0) + self.clamp) * (1 + 1e-9)
        normal = status == NORMAL
        on = self._on_object(x)
        lifted = normal & ~on
        slip = normal & on & over
        changed = False
        if lifted.any() or slip.any():
            status[lifted | slip] = FREE
            load[slip] = np.maximum(lam_now[slip], 0.0) + self.clamp[slip]
            changed = True
        fixed = status == STUCK
        bad = fixed & ((lam_now < 0.0) | over)
        if bad.any():
            grow = bad | (self._adjacency @ bad.astype(np.float64) > 0)
            status[grow & fixed] = NORMAL
            changed = True
        return changed

    @staticmethod
    def _grid_adjacency(model) -> sp.csr_matrix:
        e = np.asarray(model.edges)
        N = model.n_points
        return sp.csr_matrix((np.ones(2 * len(e)), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
                             shape=(N, N))

    @staticmethod
    def _make_frames(n: np.ndarray) -> np.ndarray:
        """(N, 3, 3) rows t1, t2, n: an orthonormal frame with the normal last."""
        a = np.where((np.abs(n[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        t1 = np.cross(n, a)
        t1 /= np.maximum(np.linalg.norm(t1, axis=1), 1e-300)[:, None]
        t2 = np.cross(n, t1)
        return np.stack([t1, t2, n], axis=1)
