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
   that have a vertex in it: the triangle's area A_T projected onto the object's
   surface times the mean gap of its corners, times the rim's ramp w_T: a
   triangle's share grows smoothly from 0 to 1 as its corners rise from
   ``contact.lift_gap_m`` over ``air.rim_opening_m`` (:func:`ramp_share`; the wet rim's water fills
   the thinnest gaps, not the pocket's air). A triangle joins a pocket when its
   first corner lifts and leaves it when its last touches down, both at w_T = 0,
   so the volume is continuous as the rim moves. A folded-over triangle
   (negative projected area) contributes nothing.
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
7. The air is an energy. A sealed pocket holding K = P V stores
   E = P_o V - K ln V (isothermal; below the volume floor P stays K / V_floor),
   and the force on every point is its gradient, F_i = -dE/dx_i = (P - P_o) dV/dx_i
   (thesis eq. 3.7 read exactly): dV/dx_i sums, over the point's pocket triangles,
   w_T (gbar_T dA_T/dx_i + A_T n_i / 3) + A_T gbar_T dw_T/dx_i. At an interior
   point over a plane the first terms add up to a third of its triangles' area
   vectors: pressure on a membrane acts along the membrane's own normal, in-plane
   part included. Within one labelling the force does exactly the work the air
   does, sum (P - P_o) dV. The projected area's normal and the object's normals
   are held fixed in the derivative: exact over a plane, off by the gap over the
   radius of curvature on a curved object. ``air.pressure_force = "object_normal"``
   keeps the older reading, (P - P_o) A_T / 3 along the object's normal with the
   ramp only in the force: it has a curl, so it does work the air does not do.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from . import _pocket_kernels as kernels


def prism_terms(x: np.ndarray, tris: np.ndarray, d: np.ndarray, n: np.ndarray, lift_gap_m: float = 0.0,
                opening_m: float = 0.0, ramp: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle: projected area onto the object's surface (>= 0) and prism volume (eq. 3.10), the
    volume times the rim's ramp (module doc, point 3) if ``ramp``. ``d`` are the corners' gaps (>= 0)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    u, w = x[b] - x[a], x[c] - x[a]
    nt = n[a] + n[b] + n[c]
    norm = np.maximum(np.sqrt(nt[:, 0] * nt[:, 0] + nt[:, 1] * nt[:, 1] + nt[:, 2] * nt[:, 2]), 1e-15)
    proj = 0.5 * ((u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1]) * (nt[:, 0] / norm) + (u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2])
                  * (nt[:, 1] / norm) + (u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]) * (nt[:, 2] / norm))
    area = np.maximum(proj, 0.0)
    vol = area * ((d[a] + d[b] + d[c]) / 3.0)
    if ramp:
        vol = vol * (1.0 - ((1.0 - ramp_share(d[a], lift_gap_m, opening_m)[0])
                            * (1.0 - ramp_share(d[b], lift_gap_m, opening_m)[0])
                            * (1.0 - ramp_share(d[c], lift_gap_m, opening_m)[0])))
    return area, vol


def ramp_share(g: np.ndarray, lift_gap_m: float, opening_m: float):
    """The rim's ramp at a corner of gap g: s(r) = 10 r^3 - 15 r^4 + 6 r^5 (smootherstep: its slope and
    curvature vanish at both ends) of its rise r = (g - lift_gap) / opening through [0, 1], with ds/dg
    and d2s/dg2. A triangle's share of its prism is w = 1 - prod_c (1 - s(r_c)). No opening: s = 1."""
    g = np.asarray(g, float)
    if opening_m <= 0.0:
        return np.ones_like(g), np.zeros_like(g), np.zeros_like(g)
    r = (g - lift_gap_m) / opening_m
    inside = (r > 0.0) & (r < 1.0)
    rc = np.clip(r, 0.0, 1.0)
    s = rc * rc * rc * (10.0 + rc * (6.0 * rc - 15.0))
    ds = np.where(inside, 30.0 * rc * rc * (1.0 - rc) * (1.0 - rc) / opening_m, 0.0)
    dds = np.where(inside, 60.0 * rc * (1.0 - rc) * (1.0 - 2.0 * rc) / (opening_m * opening_m), 0.0)
    return s, ds, dds


def prism_volume(x: np.ndarray, tris: np.ndarray, collider) -> float:
    """Total gap volume under the whole cloth (for building the initial dome)."""
    d, n = collider.query(x)
    return float(prism_terms(x, tris, np.maximum(d, 0.0), n)[1].sum())


def _air_energy_j(K: float, V: float, floor_m3: float, P_o: float, p_entry: float) -> float:
    """E(V) = -integral from the floor to V of q(v) dv, q = clip(K / v - P_o, -p_entry, p_entry) above the
    floor and q(floor) below it (AirPockets.energy_j)."""
    Vf = max(floor_m3, 1e-18)
    v1 = K / (P_o + p_entry)  # below it the valve holds q = +p_entry
    v2 = K / (P_o - p_entry) if p_entry < P_o else math.inf  # above it, q = -p_entry

    def integral(a: float, b: float) -> float:  # of q over [a, b], Vf <= a <= b
        out = 0.0
        lo, hi = a, min(b, v1)
        if hi > lo:
            out += p_entry * (hi - lo)
        lo, hi = max(a, v1), min(b, v2)
        if hi > lo:
            out += (K * math.log(hi / lo) if K > 0 else 0.0) - P_o * (hi - lo)
        lo, hi = max(a, v2), b
        if hi > lo:
            out -= p_entry * (hi - lo)
        return out

    if V >= Vf:
        return -integral(Vf, V)
    q_floor = min(max(K / Vf - P_o, -p_entry), p_entry)
    return -q_floor * (V - Vf)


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
        self._last_floor = None
        self.seal_rings = int(model.seal_rings)
        self.compiled = kernels.AVAILABLE  # the update's kernels in numba (False: their NumPy / SciPy twins)
        # The force as the exact gradient of the gap volume (the default), or the older reading along
        # the object's normal (module doc, point 7); the rim's ramp enters the volume in the first.
        self.exact = model.pressure_force == "gradient"
        self.opening_m = float(model.rim_opening_m)
        N = self.N
        self.adjacency = sp.csr_matrix((np.ones(2 * len(self.ei)), (np.concatenate([self.ei, self.ej]),
                                                                  np.concatenate([self.ej, self.ei]))), shape=(N, N))
        # Outputs of the last update, read by the force and the implicit solver.
        self.force = np.zeros((self.N, 3))  # (N, 3) the pressure force (P - P_o) dV/dx on each point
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
            (self.pocket_tris, self.pocket_tri_label, self.grad_pair, self.grad_point, self.grad_label,
             self.grad_points_unique) = self._triangles(label, M)
            self._comp = (label, M)
        return self._comp

    def _triangles(self, label: np.ndarray, M: int) -> tuple:
        """The triangles over pockets (those with a labelled corner, labelled by their highest corner's
        pocket) and the (point, pocket) pairs of their corners, on which each pocket's volume gradient
        lives (a rim point between two pockets carries one for each; keys sort by point): the
        triangles, their labels, each corner's pair, the pairs' points and pockets, and whether no
        point has two pairs."""
        if self.compiled and M > 0:
            return kernels.pocket_triangles(label, self.tris, M)
        tri_label = label[self.tris].max(axis=1)  # lifted corners of a triangle share one pocket
        inside = np.flatnonzero(tri_label >= 0)
        tris, tri_label = self.tris[inside], tri_label[inside]
        keys, pair = np.unique(tris.ravel() * M + np.repeat(tri_label, 3), return_inverse=True)
        point, pocket = np.divmod(keys, max(M, 1))
        return tris, tri_label, pair, point, pocket, bool(np.all(np.diff(point) > 0))

    def widened(self, rings: int = 1) -> tuple:
        """:meth:`_triangles` of the current pockets grown by ``rings`` rings of points (each new point
        takes its highest labelled neighbour's pocket): the triangles a pocket may reach within a step.
        The added triangles have no corner lifted, so their ramp holds them at no volume until one rises
        past ``contact.lift_gap_m``."""
        label, M = self._comp if self._comp is not None else (np.full(self.N, -1, np.int64), 0)
        grown = label.copy()
        A = self.adjacency
        for _ in range(rings):
            # Each unlabelled point takes the highest label among its neighbours (none: -1).
            nb = np.maximum.reduceat(np.append(grown[A.indices], -1), A.indptr[:-1]) if A.nnz else grown
            nb = np.where(np.diff(A.indptr) > 0, nb, -1)
            grown = np.where(grown >= 0, grown, nb)
        return self._triangles(grown, M)

    # -- per step -----------------------------------------------------------
    def measure_on(self, tris, tri_label, M, x, d, n):
        """Volume and projected area per pocket over the given pocket triangles, and each triangle's
        projected area (the volume with the rim's ramp in the exact reading)."""
        ramp = self.exact and self.opening_m > 0.0
        if self.compiled:  # contiguous float arrays: one compiled signature for every caller
            x, d, n = (np.ascontiguousarray(a, dtype=float) for a in (x, d, n))
            area_t, vol_t = kernels.prism_terms(x, tris, d, n, self.m.lift_gap_m, self.opening_m, ramp)
        else:
            area_t, vol_t = prism_terms(x, tris, np.maximum(d, 0.0), n, self.m.lift_gap_m, self.opening_m, ramp)
        # (float even when empty: bincount gives int64 then)
        vol = np.bincount(tri_label, weights=vol_t, minlength=M).astype(float, copy=False)
        area = np.bincount(tri_label, weights=area_t, minlength=M).astype(float, copy=False)
        return vol, area, area_t

    def loads_on(self, tris, tri_label, pair, n_pairs, x, d, n, dp, area_t):
        """The pressure force per point for the pockets' pressure differences ``dp``, the volume
        gradient per pair and the rim's normal stiffness per point, over the given triangles."""
        loads = kernels.loads if self.compiled else self._loads
        x, d, n = (np.ascontiguousarray(a, dtype=float) for a in (x, d, n))
        return loads(x, tris, tri_label, pair, n_pairs, d, n, np.asarray(dp, float), area_t, self.m.lift_gap_m,
                     self.opening_m, self.exact, self.N)

    def _measure(self, x, d, n, M):
        return self.measure_on(self.pocket_tris, self.pocket_tri_label, M, x, d, n)

    def pressure_difference_pa(self, K, vol, floor_m3, sealed) -> tuple[np.ndarray, np.ndarray]:
        """Per pocket, at fixed air K: P - P_o by Boyle's law above the volume floor, held by the rim's
        valve within +-p_entry (0 for an open pocket), and Boyle's stiffness K / V^2 where the law holds
        (0 on the floor, at the valve and for open pockets)."""
        v_eff = np.maximum(np.maximum(vol, floor_m3), 1e-18)
        q_raw = K / v_eff - self.P_o
        p_e = self.m.entry_pressure_pa
        q = np.where(sealed, np.clip(q_raw, -p_e, p_e), 0.0)
        stiff = np.where(sealed & (vol > floor_m3) & (np.abs(q_raw) < p_e), K / v_eff**2, 0.0)
        return q, stiff

    def energy_j(self, K, vol, floor_m3, sealed) -> float:
        """The air's energy at fixed air K, E = -integral (P - P_o) dV, so that its derivative is
        P_o - P of :meth:`pressure_difference_pa`: P_o V - K ln V where Boyle's law holds, continued
        linearly on the floor and past the valve (where air would flow through the rim at a held
        pressure). Open pockets hold none. Zero for each pocket at its floor."""
        return float(sum(_air_energy_j(float(k), float(v), float(f), self.P_o, self.m.entry_pressure_pa)
                         for k, v, f, s in zip(K, vol, floor_m3, sealed) if s))

    def evaluate(self, state, x, d, n, floor_m3=None):
        """The pressure force (N, 3), the volumes, the pressure differences and the floors (m^3) of the
        current pockets at positions ``x`` with their air K held as it is in ``state`` (no relabelling,
        no air moved): what the energy ledger compares over a step. ``floor_m3``: the floors to hold
        (default: floor_film_m times the pockets' areas at ``x``)."""
        M = len(state.pocket_air_pa_m3)
        vol, area, area_t = self.measure_on(self.pocket_tris, self.pocket_tri_label, M, x, d, n)
        floor = self.m.floor_film_m * area if floor_m3 is None else floor_m3
        q, _ = self.pressure_difference_pa(state.pocket_air_pa_m3, vol, floor, np.asarray(state.pocket_sealed, bool))
        force, _, _ = self.loads_on(self.pocket_tris, self.pocket_tri_label, self.grad_pair, len(self.grad_point),
                                    x, d, n, q, area_t)
        return force, vol, q, floor

    def initialise(self, state) -> None:
        """Seal the air of the starting shape: every sealed pocket holds P_o V."""
        d, n = self.m.collider.query(state.x)
        label, M = self._labels(~state.touching)
        vol, area, area_t = self._measure(state.x, d, n, M)
        state.air_trapped_pa_m3 = state.air_entered_pa_m3 = state.air_vented_pa_m3 = 0.0
        self._finish(state, state.x, n, d, label, vol, area, self.P_o * vol, np.zeros(M), 0.0, area_t)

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
        """Relabel pockets, carry their air over from the last step, and set pressures and forces.

        First the energy ledger: the work the air did since the last update, the fall of its energy
        E(V) at the air K it held, its pockets as they were (``state.air_work_j``)."""
        M_old = len(state.pocket_air_pa_m3)
        if M_old and self._comp is not None and self._comp[1] == M_old and self._last_floor is not None:
            vol_now, _, _ = self._measure(x, d, n, M_old)
            sealed = np.asarray(state.pocket_sealed, bool)
            K = state.pocket_air_pa_m3
            state.air_work_j += (self.energy_j(K, state.pocket_volume_m3, self._last_floor, sealed)
                                 - self.energy_j(K, vol_now, self._last_floor, sealed))
        label, M = self._labels(self._lifted(state))
        vol, area, area_t = self._measure(x, d, n, M)
        old_label, old_K = state.pocket_label, state.pocket_air_pa_m3
        if len(old_K) and len(old_label) == self.N:
            carry = kernels.carry if self.compiled else self._carry
            K_sealed, K_open = carry(old_label, label, M, old_K, np.asarray(state.pocket_sealed, bool), vol)
        else:
            K_sealed, K_open = np.zeros(M), np.zeros(M)
        self._finish(state, x, n, d, label, vol, area, K_sealed, K_open, dt_s, area_t)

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

    def _finish(self, state, x, n, d, label, vol, area, K_sealed, K_open, dt_s, area_t):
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
        self._last_floor = m.floor_film_m * area  # the floors the ledger's next segment holds
        # The force (P - P_o) dV/dx per point, the volume gradient dV_k/dx_i of each (point, pocket)
        # pair (for the implicit solvers' rank-one terms and the explicit step's stiffness bound), and
        # the rim ramp's normal stiffness per point (_loads).
        loads = kernels.loads if self.compiled else self._loads
        x, d, n = (np.ascontiguousarray(a, dtype=float) for a in (x, d, n))
        self.force, self.grad, k = loads(x, self.pocket_tris, self.pocket_tri_label, self.grad_pair,
                                         len(self.grad_point), d, n, P - self.P_o, area_t, m.lift_gap_m,
                                         self.opening_m, self.exact, self.N)
        self.rim_points = np.flatnonzero(k > 0.0)
        self.rim_k, self.rim_n = k[self.rim_points], n[self.rim_points]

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
    def _loads(x, tris, tri_label, grad_pair, n_pairs, d, n, dp, area_t, lift_gap_m, opening_m, exact, N):
        """The pressure force per point, the volume gradient per (point, pocket) pair and the rim's
        normal stiffness per point.

        ``exact``: the gradient of V_T = w_T A_T gbar_T (module doc, points 3 and 7), w_T from the
        corners' rises through the opening (:func:`ramp_share`: the force and its derivative are
        continuous where the ramp starts and ends). Under suction the ramp gives a corner on it a
        normal stiffness, -(P - P_o) times its normal block of d2V, 2 dw A_T / 3 + A_T gbar_T d2w
        (the second where positive), which the implicit solvers take into their matrix (the rest of
        the volume's curvature stays explicit).

        Otherwise the object-normal reading: (P - P_o) A_T / 3 along each corner's normal, a rim
        triangle's load ramped under suction only, and the top corner's stiffness the derivative
        of its own load, -(P - P_o) A_T / (3 opening)."""
        T = len(tris)
        dp_t = dp[tri_label]
        g = np.zeros((T, 3, 3))  # per triangle and corner
        k = np.zeros(N)
        if exact:
            sc, dsc, ddsc = ramp_share(d[tris], lift_gap_m, opening_m)  # (T, 3) each
            w = 1.0 - (1.0 - sc[:, 0]) * (1.0 - sc[:, 1]) * (1.0 - sc[:, 2])
            nt = n[tris[:, 0]] + n[tris[:, 1]] + n[tris[:, 2]]
            norm = np.maximum(np.sqrt(nt[:, 0] * nt[:, 0] + nt[:, 1] * nt[:, 1] + nt[:, 2] * nt[:, 2]), 1e-15)
            nt = nt / norm[:, None]
            dpos = np.maximum(d, 0.0)
            gbar = (dpos[tris[:, 0]] + dpos[tris[:, 1]] + dpos[tris[:, 2]]) / 3.0
            folded = ~(area_t > 0.0)
            kc = np.zeros((T, 3))  # each corner's rim stiffness, summed in the compiled kernel's order below
            for c in range(3):
                i, j, l = tris[:, c], tris[:, (c + 1) % 3], tris[:, (c + 2) % 3]
                e = x[l] - x[j]
                ind = np.where(d[i] > -kernels.ON_SURFACE_M, 1.0, 0.0)
                others = (1.0 - sc[:, (c + 1) % 3]) * (1.0 - sc[:, (c + 2) % 3])
                dw = dsc[:, c] * others
                dA = (0.5 * (nt[:, 1] * e[:, 2] - nt[:, 2] * e[:, 1]), 0.5 * (nt[:, 2] * e[:, 0] - nt[:, 0] * e[:, 2]),
                      0.5 * (nt[:, 0] * e[:, 1] - nt[:, 1] * e[:, 0]))
                for q in range(3):
                    gq = w * (gbar * dA[q] + area_t * ind * n[i, q] / 3.0) + area_t * gbar * dw * n[i, q]
                    g[:, c, q] = np.where(folded, 0.0, gq)
                stiff = ~folded & (dp_t < 0.0) & (dw > 0.0)
                kc[:, c] = np.where(stiff, -dp_t * (2.0 * dw * area_t * ind / 3.0
                                                    + np.maximum(area_t * gbar * ddsc[:, c] * others, 0.0)), 0.0)
            on = kc.ravel() != 0.0
            if on.any():
                k = np.bincount(tris.ravel()[on], weights=kc.ravel()[on], minlength=N)
        else:
            gaps = d[tris]
            top = gaps.argmax(axis=1) if T else np.zeros(0, np.int64)
            top_pt = tris[np.arange(T), top]
            rise = (d[top_pt] - lift_gap_m) / opening_m if opening_m > 0 else np.ones(T)
            on_ramp = (opening_m > 0) & (rise > 0.0) & (rise < 1.0)
            load = area_t
            if opening_m > 0:
                suction = dp_t < 0.0
                stiff = suction & on_ramp
                if stiff.any():
                    k = np.bincount(top_pt[stiff], weights=-dp_t[stiff] * area_t[stiff] / (3.0 * opening_m),
                                    minlength=N)
                load = np.where(suction, area_t * np.clip(rise, 0.0, 1.0), area_t)
            for c in range(3):
                for q in range(3):
                    g[:, c, q] = load / 3.0 * n[tris[:, c], q]
        flat = g.reshape(-1, 3)
        pts = tris.ravel()
        dp3 = np.repeat(dp_t, 3)
        grad = np.zeros((n_pairs, 3))
        force = np.zeros((N, 3))
        for q in range(3):
            grad[:, q] = np.bincount(grad_pair, weights=flat[:, q], minlength=n_pairs)
            force[:, q] = np.bincount(pts, weights=dp3 * flat[:, q], minlength=N)
        return force, grad, k

    def rim_blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """The rim's stiffness as 3 x 3 blocks k_i n_i n_i^T on the diagonal (:meth:`_loads`):
        the points and (R, 3, 3) blocks, for the implicit solver's matrix."""
        return self.rim_points, self.rim_k[:, None, None] * self.rim_n[:, :, None] * self.rim_n[:, None, :]

    def add_forces(self, f: np.ndarray) -> None:
        """F_i = (P - P_o) dV/dx_i (thesis eq. 3.7; module doc, point 7)."""
        f += self.force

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
