"""Sealed air pockets: Boyle's law from the gap volume, and the pressure force (thesis 3.4, 3.5, eq. 3.7 to 3.10).

Each step:

1. Points are touching or lifted (with hysteresis, :func:`contact.update_touching`).
2. Connected regions of lifted points over mesh edges are pockets; a pocket
   with a lifted point on the cloth's free edge is open to the atmosphere.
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
5. P = K / max(V, V_floor) (eq. 3.8, 3.9), V_floor a thin film over the
   pocket's area, so a collapsed pocket that still holds air pushes hard but
   finitely.
6. The force on point i is (P - P_o) dV/dx_i (eq. 3.7 written as the gradient
   of the gap volume): along the object's normal at i, with S_i the point's
   share (a third) of its pocket triangles' projected areas. Not along the
   cloth's own normal, which turns with a fold and drives it further.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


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
        self.ei, self.ej = model.edges[:, 0], model.edges[:, 1]
        self.boundary = np.asarray(model.boundary)
        self.P_o = model.atmospheric_pressure_pa
        self._cached_touching = None
        self._comp = None
        # Outputs of the last update, read by the force and the implicit solver.
        self.point_scale = np.zeros(self.N)  # (N,) sum over pocket triangles of (P - P_o) A_T / 3
        self.grad_point = np.zeros(0, np.int64)  # (G,) point of each (point, pocket) gradient pair
        self.grad_label = np.zeros(0, np.int64)  # (G,) its pocket
        self.grad = np.zeros((0, 3))  # (G, 3) dV_pocket / dx_point
        self.grad_points_unique = True
        self.grad_pair = np.zeros(0, np.int64)  # (3 T_pocket,) pair of each pocket-triangle corner
        self.stiffness = np.zeros(0)  # (M,) K / V^2 (>= 0), the rank-one stiffness of each sealed pocket

    # -- topology ---------------------------------------------------------
    def _components(self, lifted: np.ndarray) -> tuple[np.ndarray, int]:
        """Label lifted points by connected region (-1 for touching points)."""
        keep = lifted[self.ei] & lifted[self.ej]
        g = sp.coo_matrix((np.ones(int(keep.sum())), (self.ei[keep], self.ej[keep])), shape=(self.N, self.N))
        _, comp = connected_components(g, directed=False)
        label = np.full(self.N, -1, np.int64)
        ids, inverse = np.unique(comp[lifted], return_inverse=True)
        label[lifted] = inverse
        return label, len(ids)

    def _labels(self, touching: np.ndarray) -> tuple[np.ndarray, int]:
        """Pocket labels and the triangles over pockets, recomputed only when the
        touching/lifted classification changed (most steps it does not)."""
        if self._cached_touching is None or not np.array_equal(self._cached_touching, touching):
            self._cached_touching = touching.copy()
            label, M = self._components(~touching)
            tri_label = label[self.tris].max(axis=1)  # lifted corners of a triangle share one pocket
            inside = np.flatnonzero(tri_label >= 0)
            self.pocket_tris = self.tris[inside]
            self.pocket_tri_label = tri_label[inside]
            self.pocket_tri_flat = self.pocket_tris.ravel()
            # Each pocket's volume gradient lives on (point, pocket) pairs: a rim point
            # between two pockets carries one for each. Keys sort by point.
            keys, self.grad_pair = np.unique(self.pocket_tri_flat * M + np.repeat(self.pocket_tri_label, 3),
                                             return_inverse=True)
            self.grad_point, self.grad_label = np.divmod(keys, max(M, 1))
            self.grad_points_unique = bool(np.all(np.diff(self.grad_point) > 0))
            self._comp = (label, M)
        return self._comp

    # -- per step -----------------------------------------------------------
    def _measure(self, x, d, n, M):
        """Volume and projected area per pocket; prism terms only over the pockets' triangles."""
        area_t, vol_t = prism_terms(x, self.pocket_tris, np.maximum(d, 0.0), n)
        vol = np.bincount(self.pocket_tri_label, weights=vol_t, minlength=M)
        area = np.bincount(self.pocket_tri_label, weights=area_t, minlength=M)
        return vol, area, area_t

    def initialise(self, state) -> None:
        """Seal the air of the starting shape: every sealed pocket holds P_o V."""
        d, n = self.m.collider.query(state.x)
        label, M = self._labels(state.touching)
        vol, area, area_t = self._measure(state.x, d, n, M)
        self._finish(state, n, label, vol, area, self.P_o * vol, 0.0, area_t)

    def update(self, state, x: np.ndarray, d: np.ndarray, n: np.ndarray, dt_s: float) -> None:
        """Relabel pockets, carry their air over from the last step, and set pressures and forces."""
        label, M = self._labels(state.touching)
        vol, area, area_t = self._measure(x, d, n, M)
        old_label, old_K = state.pocket_label, state.pocket_air_pa_m3
        K = np.zeros(M)
        both = (old_label >= 0) & (label >= 0)
        if both.any() and len(old_K):
            pairs = np.unique(old_label[both] * M + label[both])
            o, w = np.divmod(pairs, M)
            share_den = np.bincount(o, weights=vol[w], minlength=len(old_K))
            # An old pocket splits its air in proportion to the new parts' volumes
            # (equal parts if they are all flat); merged pockets add up.
            cnt = np.bincount(o, minlength=len(old_K))
            frac = np.where(share_den[o] > 0, vol[w] / np.where(share_den[o] > 0, share_den[o], 1.0), 1.0 / cnt[o])
            K = np.bincount(w, weights=old_K[o] * frac, minlength=M)
        self._finish(state, n, label, vol, area, K, dt_s, area_t)

    def _finish(self, state, n, label, vol, area, K, dt_s, area_t):
        m = self.m
        open_ = np.zeros(len(vol), bool)
        edge_lifted = self.boundary & (label >= 0)
        open_[label[edge_lifted]] = True
        sealed = ~open_
        v_eff = np.maximum(vol, m.floor_film_m * area)
        v_eff = np.maximum(v_eff, 1e-18)
        K = np.where(sealed, K, self.P_o * vol)
        if dt_s > 0 and m.leak_conductance_m3_s_pa > 0:
            # dK/dt = P_o C (P_o - K / V), taken implicitly: unconditionally stable and monotone.
            g = dt_s * self.P_o * m.leak_conductance_m3_s_pa
            K = np.where(sealed, (K + g * self.P_o) / (1.0 + g / v_eff), K)
        capped = np.zeros(len(vol), bool)
        if np.isfinite(m.entry_pressure_pa):
            # Past the capillary entry pressure air breaks in until P_o - P = p_entry.
            K_entry = (self.P_o - m.entry_pressure_pa) * v_eff
            capped = sealed & (K <= K_entry)
            K = np.where(capped, K_entry, K)
        P = np.where(sealed, K / v_eff, self.P_o)
        state.pocket_label = label
        state.pocket_air_pa_m3 = K
        state.pocket_sealed = sealed
        state.pocket_volume_m3 = vol
        state.pocket_pressure_pa = P
        dp_point = np.zeros(self.N)
        has = label >= 0
        dp_point[has] = P[label[has]] - self.P_o
        state.point_dp_pa = dp_point
        # Force scale per point: sum over its pocket triangles of (P - P_o) A_T / 3.
        tri_label, flat = self.pocket_tri_label, self.pocket_tri_flat
        dp_t = P[tri_label] - self.P_o
        self.point_scale = np.bincount(flat, weights=np.repeat(dp_t * area_t / 3.0, 3), minlength=self.N)
        # Volume gradient dV_k/dx_i of each (point, pocket) pair, along the object's normal:
        # for the implicit solver's rank-one terms and the explicit step's stiffness bound.
        share = np.bincount(self.grad_pair, weights=np.repeat(area_t / 3.0, 3), minlength=len(self.grad_point))
        self.grad = share[:, None] * n[self.grad_point]
        # dP/dV = -K / V^2 while the volume is above its floor; zero on the floor.
        # Zero on the floor, and where the entry pressure holds P fixed while V grows.
        self.stiffness = np.where(sealed & ~capped & (vol > m.floor_film_m * area), K / v_eff**2, 0.0)

    def add_forces(self, n: np.ndarray, f: np.ndarray) -> None:
        """F_i = (P - P_o) S_i n_i (thesis eq. 3.7 as the gradient of the gap volume)."""
        f += self.point_scale[:, None] * n

    def stable_omega2(self, mass_kg: np.ndarray) -> float:
        """Largest squared frequency of the pockets' rank-one stiffness, for the explicit step size."""
        if not len(self.stiffness) or not self.stiffness.any():
            return 0.0
        w = np.bincount(self.grad_label, weights=(self.grad**2).sum(axis=1) / mass_kg[self.grad_point],
                        minlength=len(self.stiffness))
        return float((self.stiffness * w).max())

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
