"""Sealed air pockets: Boyle's law from the gap volume, and the pressure force (thesis 3.4, 3.5, eq. 3.7 to 3.10).

Each step:

1. Points are touching or lifted (with hysteresis, :func:`contact.update_touching`).
2. Connected regions of lifted points over mesh edges are pockets; a pocket
   with a lifted point on the cloth's free edge is open to the atmosphere.
   Lifted regions separated only by a contact band narrower than the film can
   seal (``air.seal_width_m``, and never less than two grid points) are one
   pocket: air passes in the plane of the wet fabric, along its weave, across
   a narrow band of contact, and a band one or two points wide is no seal the
   grid can resolve (each of its points has lifted neighbours on both sides).
   This keeps the tent's rim, which peels ring by ring and touches down again
   in wrinkles, from breaking into fresh one-cell vacuum pockets.
3. The gap volume of a pocket is the prism sum of eq. 3.10 over the triangles
   that have a vertex in it: the triangle's area projected onto the object's
   surface times the mean gap of its corners (exact over a plane for the
   piecewise-linear cloth). A folded-over triangle (negative projected area)
   contributes nothing.
4. The amount of air K = P V of a pocket follows it from step to step:
   pockets that merge add their K, a pocket that splits shares its K in
   proportion to the parts' volumes, an open pocket holds P_o V, and a pocket
   that appears inside a sealed contact patch starts with K = 0 (the 0 cm^3
   experiment). Optional leakage and a capillary entry pressure change K.
   Air is never lost: a sealed pocket holding air whose points all touch
   down again keeps them lifted (it stays a small pocket at its volume floor,
   its pressure pushing the cloth back up); only venting to the free edge,
   leakage and entry or exit through the rim change the total. The state
   keeps a ledger of those flows (``air_*_pa_m3``) so that
   sum(K) = K(0) + trapped + entered - vented can be checked.
5. Past the capillary entry pressure (``air.entry_pressure_pa``) air breaks
   in until P_o - P = p_entry, and is pushed out past the same meniscus when
   P - P_o exceeds it (the rim is a capillary valve both ways).
6. P = K / max(V, V_floor) (eq. 3.8, 3.9), V_floor a thin film over the
   pocket's area, so a collapsed pocket that still holds air pushes hard but
   finitely.
7. The force on point i is (P - P_o) S_i n_i (eq. 3.7; dV/dx_i, the gradient
   of the gap volume, in the pocket's interior): along the object's normal at
   i, with S_i the point's share (a third) of its pocket triangles' loaded
   areas. Not along the cloth's own normal, which turns with a fold and drives
   it further. Under suction a rim triangle's load grows with its gap
   (:meth:`AirPockets._loads`, ``air.rim_opening_m``): the wet rim's water
   fills the thinnest gaps, and a load that switched on with a corner's
   touching flag made the rim chatter between touching and lifted.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from . import _pocket_kernels as kernels


def prism_terms(x: np.ndarray, tris: np.ndarray, d: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle: projected area onto the object's surface (>= 0) and prism volume (eq. 3.10)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    cross = np.cross(x[b] - x[a], x[c] - x[a])
    nt = n[a] + n[b] + n[c]
    nt /= np.maximum(np.linalg.norm(nt, axis=1), 1e-15)[:, None]
    area = np.maximum(0.5 * (cross * nt).sum(axis=1), 0.0)
    gap = (d[a] + d[b] + d[c]) / 3.0
    return area, area * gap


def prism_volume(x: np.ndarray, tris: np.ndarray, collider) -> float:
    """Total gap volume under the whole cloth (for building the initial dome)."""
    d, n = collider.query(x)
    return float(prism_terms(x, tris, np.maximum(d, 0.0), n)[1].sum())


class AirPockets:
    """The air model of one cloth: precomputed topology and the per-step update."""

    def __init__(self, model):
        self.m = model
        self.N = model.n_points
        self.tris = np.asarray(model.triangles)
        self.ei, self.ej = np.ascontiguousarray(model.edges[:, 0]), np.ascontiguousarray(model.edges[:, 1])
        self.boundary = np.asarray(model.boundary)
        self.P_o = model.atmospheric_pressure_pa
        self._cached_lifted = None
        self._comp = None
        self.seal_rings = int(model.seal_rings)
        self.compiled = kernels.AVAILABLE  # the update's kernels in numba (False: their NumPy / SciPy twins)
        N = self.N
        self.adjacency = sp.csr_matrix((np.ones(2 * len(self.ei)), (np.concatenate([self.ei, self.ej]),
                                                                  np.concatenate([self.ej, self.ei]))), shape=(N, N))
        # Outputs of the last update, read by the force and the implicit solver.
        self.point_scale = np.zeros(self.N)  # (N,) sum over pocket triangles of (P - P_o) A_T / 3
        self.grad_point = np.zeros(0, np.int64)  # (G,) point of each (point, pocket) gradient pair
        self.grad_label = np.zeros(0, np.int64)  # (G,) its pocket
        self.grad = np.zeros((0, 3))  # (G, 3) dV_pocket / dx_point
        self.grad_points_unique = True
        self.grad_pair = np.zeros(0, np.int64)  # (3 T_pocket,) pair of each pocket-triangle corner
        self.stiffness = np.zeros(0)  # (M,) K / V^2 (>= 0), the rank-one stiffness of each sealed pocket
        self.rim_points = np.zeros(0, np.int64)  # points whose own rise opens a rim triangle (_loads)
        self.rim_k = np.zeros(0)  # their normal stiffness (N/m)
        self.rim_n = np.zeros((0, 3))  # the object's normal there

    # -- topology ---------------------------------------------------------
    def _components(self, lifted: np.ndarray) -> tuple[np.ndarray, int]:
        """Label lifted points by pocket (-1 for touching points).

        Regions are connected through mesh edges and through contact bands of at
        most 2 ``seal_rings`` points: the lifted set is dilated by ``seal_rings``
        rings of neighbours, and lifted points in one component of the dilated set
        share a pocket. Compiled (:mod:`._pocket_kernels`) where numba is installed.
        """
        if self.compiled:
            return kernels.pocket_labels(lifted, self.adjacency.indptr, self.adjacency.indices, self.seal_rings,
                                         self.ei, self.ej)
        grown = lifted
        for _ in range(self.seal_rings):
            grown = grown | (self.adjacency @ grown.astype(np.float64) > 0)
        keep = grown[self.ei] & grown[self.ej]
        g = sp.coo_matrix((np.ones(int(keep.sum())), (self.ei[keep], self.ej[keep])), shape=(self.N, self.N))
        _, comp = connected_components(g, directed=False)
        label = np.full(self.N, -1, np.int64)
        ids, inverse = np.unique(comp[lifted], return_inverse=True)
        label[lifted] = inverse
        return label, len(ids)

    def _labels(self, lifted: np.ndarray) -> tuple[np.ndarray, int]:
        """Pocket labels and the triangles over pockets, recomputed only when the
        lifted set changed (most steps it does not)."""
        if self._cached_lifted is None or not np.array_equal(self._cached_lifted, lifted):
            self._cached_lifted = lifted.copy()
            label, M = self._components(lifted)
            # Each pocket's volume gradient lives on (point, pocket) pairs: a rim point
            # between two pockets carries one for each. Keys sort by point.
            if self.compiled and M > 0:
                (self.pocket_tris, self.pocket_tri_label, self.grad_pair, self.grad_point, self.grad_label,
                 self.grad_points_unique) = kernels.pocket_triangles(label, self.tris, M)
            else:
                tri_label = label[self.tris].max(axis=1)  # lifted corners of a triangle share one pocket
                inside = np.flatnonzero(tri_label >= 0)
                self.pocket_tris = self.tris[inside]
                self.pocket_tri_label = tri_label[inside]
                keys, self.grad_pair = np.unique(self.pocket_tris.ravel() * M + np.repeat(self.pocket_tri_label, 3),
                                                 return_inverse=True)
                self.grad_point, self.grad_label = np.divmod(keys, max(M, 1))
                self.grad_points_unique = bool(np.all(np.diff(self.grad_point) > 0))
            self._comp = (label, M)
        return self._comp

    # -- per step -----------------------------------------------------------
    def _measure(self, x, d, n, M):
        """Volume and projected area per pocket; prism terms only over the pockets' triangles."""
        if self.compiled:  # contiguous float arrays: one compiled signature for every caller
            x, d, n = (np.ascontiguousarray(a, dtype=float) for a in (x, d, n))
            area_t, vol_t = kernels.prism_terms(x, self.pocket_tris, d, n)
        else:
            area_t, vol_t = prism_terms(x, self.pocket_tris, np.maximum(d, 0.0), n)
        # (float even when empty: bincount gives int64 then)
        vol = np.bincount(self.pocket_tri_label, weights=vol_t, minlength=M).astype(float, copy=False)
        area = np.bincount(self.pocket_tri_label, weights=area_t, minlength=M).astype(float, copy=False)
        return vol, area, area_t

    def initialise(self, state) -> None:
        """Seal the air of the starting shape: every sealed pocket holds P_o V."""
        d, n = self.m.collider.query(state.x)
        label, M = self._labels(~state.touching)
        vol, area, area_t = self._measure(state.x, d, n, M)
        state.air_trapped_pa_m3 = state.air_entered_pa_m3 = state.air_vented_pa_m3 = 0.0
        self._finish(state, n, d, label, vol, area, self.P_o * vol, np.zeros(M), 0.0, area_t)

    def _lifted(self, state) -> np.ndarray:
        """Points over a pocket: the lifted ones, plus those of a sealed pocket that
        holds air but would close entirely (its air keeps it open at its floor)."""
        lifted = ~state.touching
        old_label, old_K, old_sealed = state.pocket_label, state.pocket_air_pa_m3, state.pocket_sealed
        if len(old_K) and len(old_label) == self.N:
            keep_closing = kernels.keep_closing if self.compiled else self._keep_closing
            lifted = keep_closing(lifted, old_label, old_K, np.asarray(old_sealed, bool))
        return lifted

    @staticmethod
    def _keep_closing(lifted, old_label, old_K, old_sealed):
        """``lifted`` plus the points of each sealed pocket that holds air but none of whose
        points is lifted any more."""
        holds = old_sealed & (old_K > 0)
        if holds.any():
            had = old_label >= 0
            alive = np.bincount(old_label[had & lifted], minlength=len(old_K)) > 0
            closing = holds & ~alive
            if closing.any():
                lifted = lifted | (had & closing[np.maximum(old_label, 0)])
        return lifted

    def update(self, state, x: np.ndarray, d: np.ndarray, n: np.ndarray, dt_s: float) -> None:
        """Relabel pockets, carry their air over from the last step, and set pressures and forces."""
        label, M = self._labels(self._lifted(state))
        vol, area, area_t = self._measure(x, d, n, M)
        old_label, old_K = state.pocket_label, state.pocket_air_pa_m3
        if len(old_K) and len(old_label) == self.N:
            carry = kernels.carry if self.compiled else self._carry
            K_sealed, K_open = carry(old_label, label, M, old_K, np.asarray(state.pocket_sealed, bool), vol)
        else:
            K_sealed, K_open = np.zeros(M), np.zeros(M)
        self._finish(state, n, d, label, vol, area, K_sealed, K_open, dt_s, area_t)

    @staticmethod
    def _carry(old_label, label, M, old_K, old_sealed, vol):
        """The air each new pocket inherits from old sealed and from old open pockets: an old
        pocket splits its air in proportion to the new parts' volumes (equal parts if they are
        all flat); merged pockets add up."""
        K_sealed, K_open = np.zeros(M), np.zeros(M)
        both = (old_label >= 0) & (label >= 0)
        if both.any():
            pairs = np.unique(old_label[both] * M + label[both])
            o, w = np.divmod(pairs, M)
            share_den = np.bincount(o, weights=vol[w], minlength=len(old_K))
            cnt = np.bincount(o, minlength=len(old_K))
            frac = np.where(share_den[o] > 0, vol[w] / np.where(share_den[o] > 0, share_den[o], 1.0), 1.0 / cnt[o])
            was_sealed = old_sealed[o]
            K_sealed = np.bincount(w, weights=np.where(was_sealed, old_K[o] * frac, 0.0), minlength=M)
            K_open = np.bincount(w, weights=np.where(was_sealed, 0.0, old_K[o] * frac), minlength=M)
        return K_sealed, K_open

    def _finish(self, state, n, d, label, vol, area, K_sealed, K_open, dt_s, area_t):
        """Open or sealed, the ledger of air flows, leak and entry, then pressure and force data.

        ``K_sealed`` and ``K_open`` are the air each new pocket inherits from old sealed
        and old open pockets: open air that ends up sealed was trapped, sealed air that
        ends up open vented.
        """
        m = self.m
        settle = kernels.settle if self.compiled else self._settle
        sealed, K, P, self.stiffness, state.point_dp_pa, K_carried = settle(
            label, self.boundary, vol, area, K_sealed, K_open, float(dt_s), m.floor_film_m,
            m.leak_conductance_m3_s_pa, m.entry_pressure_pa, self.P_o)
        # The ledger: open air that ends up sealed was trapped, sealed air that ends up open vented;
        # leak and entry change the sealed pockets' air from what they carried.
        state.air_trapped_pa_m3 += float(K_open[sealed].sum())
        state.air_vented_pa_m3 += float(K_sealed[~sealed].sum())
        state.air_entered_pa_m3 += float((K - K_carried)[sealed].sum())
        state.pocket_label, state.pocket_air_pa_m3, state.pocket_sealed = label, K, sealed
        state.pocket_volume_m3, state.pocket_pressure_pa = vol, P
        # Force scale per point: sum over its pocket triangles of (P - P_o) A_T / 3, A_T the loaded
        # area; the volume gradient dV_k/dx_i of each (point, pocket) pair, along the object's normal,
        # over the loaded areas (for the implicit solver's rank-one terms and the explicit step's
        # stiffness bound); the rim's normal stiffness per point (_loads).
        loads = kernels.loads if self.compiled else self._loads
        self.point_scale, share, k = loads(self.pocket_tris, self.pocket_tri_label, self.grad_pair,
                                           len(self.grad_point), np.ascontiguousarray(d, dtype=float),
                                           P - self.P_o, area_t, m.lift_gap_m, m.rim_opening_m, self.N)
        self.rim_points = np.flatnonzero(k > 0.0)
        self.rim_k, self.rim_n = k[self.rim_points], n[self.rim_points]
        self.grad = share[:, None] * n[self.grad_point]

    @staticmethod
    def _settle(label, boundary, vol, area, K_sealed, K_open, dt_s, floor_film_m, leak_m3_s_pa, entry_pa, P_o):
        """Per pocket: sealed, its air K, pressure and Boyle stiffness; per point its pressure
        difference; and per pocket the air it carried before leak and entry (for the ledger)."""
        open_ = np.zeros(len(vol), bool)
        open_[label[boundary & (label >= 0)]] = True
        sealed = ~open_
        v_eff = np.maximum(np.maximum(vol, floor_film_m * area), 1e-18)
        K = np.where(sealed, K_sealed + K_open, P_o * vol)
        K_carried = K
        if dt_s > 0 and leak_m3_s_pa > 0:
            # dK/dt = P_o C (P_o - K / V), taken implicitly: unconditionally stable and monotone.
            g = dt_s * P_o * leak_m3_s_pa
            K = np.where(sealed, (K + g * P_o) / (1.0 + g / v_eff), K)
        if np.isfinite(entry_pa):
            # Past the capillary entry pressure air breaks in until P_o - P = p_entry, and
            # is pushed out past the same meniscus when P - P_o exceeds it.
            K = np.where(sealed, np.clip(K, np.maximum((P_o - entry_pa) * v_eff, 0.0), (P_o + entry_pa) * v_eff), K)
        P = np.where(sealed, K / v_eff, P_o)
        dp_point = np.zeros(len(label))
        has = label >= 0
        dp_point[has] = P[label[has]] - P_o
        # dP/dV = -K / V^2 while the volume is above its floor; zero on the floor. Kept while
        # the entry pressure holds P: the valve lets air through one way only, so a capped
        # pocket is as stiff as a sealed one against the other way (without it, a light
        # cloth over a capped pocket is thrown from one cap to the other step by step).
        stiffness = np.where(sealed & (vol > floor_film_m * area), K / v_eff**2, 0.0)
        return sealed, K, P, stiffness, dp_point, K_carried

    @staticmethod
    def _loads(tris, tri_label, grad_pair, n_pairs, d, dp, area_t, lift_gap_m, opening_m, N):
        """The area of each pocket triangle that the pocket's air loads, and the rim's stiffness:
        returns the force scale per point, the gradient's share per (point, pocket) pair and the
        rim's normal stiffness per point.

        Under suction a triangle is loaded in proportion as its highest corner rises
        from ``contact.lift_gap_m`` to ``lift_gap_m + air.rim_opening_m``: where the gap
        is thinner the wet rim's water fills it, not the pocket's air. A triangle joins
        a pocket when its first corner lifts (at lift_gap_m, loaded 0) and leaves it when
        its last corner touches down (below lift_gap_m, loaded 0), so the suction on a
        rim point grows and fades with its gap instead of switching on and off with its
        flag (the switch made the rim chatter between touching and lifted). A pocket
        above the atmosphere loads its whole triangles: its air pushes the rim open.

        The highest corner of a triangle on the ramp feels its own pull grow as it rises,
        a normal stiffness -dp A_T / (3 opening) that the implicit solver takes implicitly
        (the other corners' share of that derivative stays explicit; they are the lower
        ones, as a rule held by contact).
        """
        dp_t = dp[tri_label]
        load_t = area_t
        k = np.zeros(N)
        if opening_m > 0 and len(area_t):
            gaps = d[tris]
            top = gaps.argmax(axis=1)
            rise = (gaps[np.arange(len(top)), top] - lift_gap_m) / opening_m
            suction = dp_t < 0.0
            ramp = suction & (rise > 0.0) & (rise < 1.0)
            if ramp.any():
                k = np.bincount(tris[ramp, top[ramp]], weights=-dp_t[ramp] * area_t[ramp] / (3.0 * opening_m),
                                minlength=N)
            load_t = area_t * np.where(suction, np.clip(rise, 0.0, 1.0), 1.0)
        point_scale = np.bincount(tris.ravel(), weights=np.repeat(dp_t * load_t / 3.0, 3), minlength=N)
        share = np.bincount(grad_pair, weights=np.repeat(load_t / 3.0, 3), minlength=n_pairs)
        return point_scale, share, k

    def rim_blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """The rim's stiffness as 3 x 3 blocks k_i n_i n_i^T on the diagonal (:meth:`_loads`):
        the points and (R, 3, 3) blocks, for the implicit solver's matrix."""
        return self.rim_points, self.rim_k[:, None, None] * self.rim_n[:, :, None] * self.rim_n[:, None, :]

    def add_forces(self, n: np.ndarray, f: np.ndarray) -> None:
        """F_i = (P - P_o) S_i n_i (thesis eq. 3.7 as the gradient of the gap volume)."""
        f += self.point_scale[:, None] * n

    def stable_omega2(self, mass_kg: np.ndarray) -> float:
        """Largest squared frequency of the pockets' rank-one stiffness and of the rim's, for the explicit
        step size."""
        rim = float((self.rim_k / mass_kg[self.rim_points]).max()) if len(self.rim_k) else 0.0
        if not len(self.stiffness) or not self.stiffness.any():
            return rim
        w = np.bincount(self.grad_label, weights=(self.grad**2).sum(axis=1) / mass_kg[self.grad_point],
                        minlength=len(self.stiffness))
        return max(float((self.stiffness * w).max()), rim)

    def rank_one_matvec(self, p: np.ndarray, out: np.ndarray, scale: float) -> None:
        """out += scale * sum_k (K_k / V_k^2) g_k (g_k . p), the pockets' stiffness in the implicit system."""
        if not len(self.stiffness) or not self.stiffness.any():
            return
        pt, lab = self.grad_point, self.grad_label
        gp = np.bincount(lab, weights=(self.grad * p[pt]).sum(axis=1), minlength=len(self.stiffness))
        contrib = (scale * self.stiffness[lab] * gp[lab])[:, None] * self.grad
        if self.grad_points_unique:
            out[pt] += contrib
        else:  # a rim point between two pockets: sum its pairs
            for c in range(3):
                out[:, c] += np.bincount(pt, weights=contrib[:, c], minlength=len(out))
