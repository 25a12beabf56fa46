"""The air pockets' per-update work as numba kernels (see pressure.AirPockets).

The profile of xpbd's default scene at 30 x 30 spent over half of the step in
the pockets' update: the compiled substep loop hands back to Python each time a
point touches down or lifts (four to nine times a step), and each time SciPy
built and validated a sparse graph of the grown lifted set to find its
connected components (0.7 to 1 ms for 900 points). The same labelling as one
union-find over the mesh edges takes 14 us. The triangles over the pockets with
their (point, pocket) pairs, the prism terms and the loads per point are one
loop each. Without numba the NumPy/SciPy path runs; both give the same labels,
numbered alike, and the same runs to the bit (tested).
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - the SciPy path is used
    numba = None

AVAILABLE = numba is not None

# The mean gap counts a corner's own gap from zero up; at a corner on the object (its gap zero, to
# within this) the volume's gradient is the one-sided one upwards, the way the corner can move: so the
# suction's load on a rim point held on the object is in the force, and in its normal force.
ON_SURFACE_M = 1e-9

if AVAILABLE:
    _jit = numba.njit(cache=True, nogil=True)

    @_jit
    def _root(parent, i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]  # path halving
            i = parent[i]
        return i

    @_jit
    def _distinct_per_bucket(bucket, value, n_buckets):
        """For (bucket, value) pairs: each bucket's distinct values in ascending order, at
        ``slots[start[b]:start[b] + held[b]]``. Without a general sort (numba compiles np.unique
        and np.argsort slowly): a bucket holds one or two values as a rule, kept sorted on insertion."""
        start = np.zeros(n_buckets + 1, np.int64)
        for r in range(bucket.shape[0]):
            start[bucket[r] + 1] += 1
        for b in range(n_buckets):
            start[b + 1] += start[b]
        held = np.zeros(n_buckets, np.int64)
        slots = np.empty(max(bucket.shape[0], 1), np.int64)
        for r in range(bucket.shape[0]):
            b = bucket[r]
            v = value[r]
            k = 0
            while k < held[b] and slots[start[b] + k] != v:
                k += 1
            if k == held[b]:  # new: shift the larger ones up
                while k > 0 and slots[start[b] + k - 1] > v:
                    slots[start[b] + k] = slots[start[b] + k - 1]
                    k -= 1
                slots[start[b] + k] = v
                held[b] += 1
        return start, held, slots

    @_jit
    def pocket_labels(lifted, indptr, indices, rings, ei, ej):
        """Label lifted points by pocket (-1 for the others) and count the pockets.

        The lifted set grown by ``rings`` rings of mesh neighbours, its components over the
        mesh edges whose ends are both grown, and each lifted point labelled by its component.
        Components are numbered in the order of their lowest point, as SciPy's
        ``connected_components`` numbers them (every grown component holds a lifted point).
        """
        N = lifted.shape[0]
        grown = lifted.copy()
        for _ in range(rings):
            nxt = grown.copy()
            for i in range(N):
                if grown[i]:
                    for p in range(indptr[i], indptr[i + 1]):
                        nxt[indices[p]] = True
            grown = nxt
        parent = np.arange(N)
        for e in range(ei.shape[0]):
            a = ei[e]
            b = ej[e]
            if grown[a] and grown[b]:
                ra = _root(parent, a)
                rb = _root(parent, b)
                if ra != rb:
                    if ra < rb:
                        parent[rb] = ra
                    else:
                        parent[ra] = rb
        rank = np.full(N, -1, np.int64)
        label = np.full(N, -1, np.int64)
        M = 0
        for i in range(N):
            if grown[i]:
                r = _root(parent, i)
                if rank[r] < 0:
                    rank[r] = M
                    M += 1
                if lifted[i]:
                    label[i] = rank[r]
        return label, M

    @_jit
    def _step(g, lift_gap_m, opening_m):
        """The rim ramp's smootherstep s(r) = 10 r^3 - 15 r^4 + 6 r^5 of a corner's rise r through the
        opening (pressure.ramp_share)."""
        r = min(max((g - lift_gap_m) / opening_m, 0.0), 1.0)
        return r * r * r * (10.0 + r * (6.0 * r - 15.0))

    @_jit
    def _step_derivatives(g, lift_gap_m, opening_m):
        """s, ds/dg and d2s/dg2 of :func:`_step` (zero outside the opening; none without one)."""
        if opening_m <= 0.0:  # no ramp: every pocket triangle whole
            return 1.0, 0.0, 0.0
        r = (g - lift_gap_m) / opening_m
        if r <= 0.0:
            return 0.0, 0.0, 0.0
        if r >= 1.0:
            return 1.0, 0.0, 0.0
        return (r * r * r * (10.0 + r * (6.0 * r - 15.0)), 30.0 * r * r * (1.0 - r) * (1.0 - r) / opening_m,
                60.0 * r * (1.0 - r) * (1.0 - 2.0 * r) / (opening_m * opening_m))

    @_jit
    def prism_terms(x, tris, d, n, lift_gap_m, opening_m, ramp):
        """Per triangle: projected area onto the object's surface (>= 0) and prism volume, as
        :func:`pressure.prism_terms` computes them in NumPy (the same operations, per triangle)."""
        T = tris.shape[0]
        area = np.empty(T)
        vol = np.empty(T)
        for t in range(T):
            a = tris[t, 0]
            b = tris[t, 1]
            c = tris[t, 2]
            u0 = x[b, 0] - x[a, 0]
            u1 = x[b, 1] - x[a, 1]
            u2 = x[b, 2] - x[a, 2]
            w0 = x[c, 0] - x[a, 0]
            w1 = x[c, 1] - x[a, 1]
            w2 = x[c, 2] - x[a, 2]
            n0 = n[a, 0] + n[b, 0] + n[c, 0]
            n1 = n[a, 1] + n[b, 1] + n[c, 1]
            n2 = n[a, 2] + n[b, 2] + n[c, 2]
            norm = max(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-15)
            proj = 0.5 * ((u1 * w2 - u2 * w1) * (n0 / norm) + (u2 * w0 - u0 * w2) * (n1 / norm)
                          + (u0 * w1 - u1 * w0) * (n2 / norm))
            area[t] = max(proj, 0.0)
            da, db, dc = max(d[a], 0.0), max(d[b], 0.0), max(d[c], 0.0)
            vol[t] = area[t] * ((da + db + dc) / 3.0)
            if ramp:
                vol[t] *= 1.0 - ((1.0 - _step(da, lift_gap_m, opening_m)) * (1.0 - _step(db, lift_gap_m, opening_m))
                                 * (1.0 - _step(dc, lift_gap_m, opening_m)))
        return area, vol

    @_jit
    def loads(x, tris, tri_label, grad_pair, n_pairs, d, n, dp, area_t, lift_gap_m, opening_m, exact, N):
        """The pressure force per point, the volume gradient per (point, pocket) pair and the rim's
        normal stiffness per point, as :meth:`pressure.AirPockets._loads` computes them in NumPy
        (the same operations and sums in the same order)."""
        T = tris.shape[0]
        force = np.zeros((N, 3))
        grad = np.zeros((n_pairs, 3))
        rim_k = np.zeros(N)
        g = np.empty((3, 3))
        sc = np.empty(3)
        dsc = np.empty(3)
        ddsc = np.empty(3)
        for t in range(T):
            dp_t = dp[tri_label[t]]
            A = area_t[t]
            if exact:
                # V_T = w A gbar: w = 1 - prod_c (1 - s(r_c)) the rim's ramp, A the area projected on the
                # object, gbar the mean gap.
                a, b, c3 = tris[t, 0], tris[t, 1], tris[t, 2]
                w = 1.0
                for c in range(3):
                    sc[c], dsc[c], ddsc[c] = _step_derivatives(d[tris[t, c]], lift_gap_m, opening_m)
                    w *= 1.0 - sc[c]
                w = 1.0 - w
                n0 = n[a, 0] + n[b, 0] + n[c3, 0]
                n1 = n[a, 1] + n[b, 1] + n[c3, 1]
                n2 = n[a, 2] + n[b, 2] + n[c3, 2]
                norm = max(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-15)
                n0, n1, n2 = n0 / norm, n1 / norm, n2 / norm
                gbar = (max(d[a], 0.0) + max(d[b], 0.0) + max(d[c3], 0.0)) / 3.0
                for c in range(3):
                    i = tris[t, c]
                    if A > 0.0:
                        j, k = tris[t, (c + 1) % 3], tris[t, (c + 2) % 3]
                        e0, e1, e2 = x[k, 0] - x[j, 0], x[k, 1] - x[j, 1], x[k, 2] - x[j, 2]
                        ind = 1.0 if d[i] > -ON_SURFACE_M else 0.0
                        # dw/dd_c = s'(r_c) prod of the others' (1 - s)
                        others = (1.0 - sc[(c + 1) % 3]) * (1.0 - sc[(c + 2) % 3])
                        dw = dsc[c] * others
                        # dA/dx_i = n_T x (x_k - x_j) / 2, dgbar/dx_i = n_i / 3
                        g[c, 0] = w * (gbar * (0.5 * (n1 * e2 - n2 * e1)) + A * ind * n[i, 0] / 3.0) + A * gbar * dw * n[i, 0]
                        g[c, 1] = w * (gbar * (0.5 * (n2 * e0 - n0 * e2)) + A * ind * n[i, 1] / 3.0) + A * gbar * dw * n[i, 1]
                        g[c, 2] = w * (gbar * (0.5 * (n0 * e1 - n1 * e0)) + A * ind * n[i, 2] / 3.0) + A * gbar * dw * n[i, 2]
                        if dp_t < 0.0 and dw > 0.0:
                            # -(P - P_o) times this corner's normal block of d2V: 2 w' A / 3 and A gbar w''
                            # where that is positive (the rest of the volume's curvature stays explicit)
                            rim_k[i] += -dp_t * (2.0 * dw * A * ind / 3.0 + max(A * gbar * ddsc[c] * others, 0.0))
                    else:  # folded over: no volume, no force
                        g[c, 0] = 0.0
                        g[c, 1] = 0.0
                        g[c, 2] = 0.0
            else:
                # The object-normal reading: A_T / 3 along n_i, the rim's load ramped under suction by its
                # highest corner's rise.
                top = 0
                for c in range(1, 3):
                    if d[tris[t, c]] > d[tris[t, top]]:
                        top = c
                rise = (d[tris[t, top]] - lift_gap_m) / opening_m if opening_m > 0.0 else 1.0
                on_ramp = opening_m > 0.0 and rise > 0.0 and rise < 1.0
                load = A
                if opening_m > 0.0 and dp_t < 0.0:
                    if on_ramp:
                        rim_k[tris[t, top]] += -dp_t * A / (3.0 * opening_m)
                    load = A * min(max(rise, 0.0), 1.0)
                for c in range(3):
                    i = tris[t, c]
                    g[c, 0] = load / 3.0 * n[i, 0]
                    g[c, 1] = load / 3.0 * n[i, 1]
                    g[c, 2] = load / 3.0 * n[i, 2]
            for c in range(3):
                i = tris[t, c]
                p = grad_pair[3 * t + c]
                for q in range(3):
                    grad[p, q] += g[c, q]
                    force[i, q] += dp_t * g[c, q]
        return force, grad, rim_k

    @_jit
    def pocket_triangles(label, tris, M):
        """The triangles over pockets (those with a labelled corner, labelled by their highest
        corner's pocket) and the (point, pocket) pairs of their corners, sorted by point then
        pocket, with each corner's pair: what :meth:`pressure.AirPockets._labels` gets from
        ``np.unique(point * M + pocket, return_inverse=True)``; and whether no point has two pairs."""
        T = tris.shape[0]
        tri_label = np.empty(T, np.int64)
        count = 0
        for t in range(T):
            lab = max(label[tris[t, 0]], max(label[tris[t, 1]], label[tris[t, 2]]))
            tri_label[t] = lab
            if lab >= 0:
                count += 1
        pocket_tris = np.empty((count, 3), np.int64)
        pocket_label = np.empty(count, np.int64)
        i = 0
        for t in range(T):
            if tri_label[t] >= 0:
                for c in range(3):
                    pocket_tris[i, c] = tris[t, c]
                pocket_label[i] = tri_label[t]
                i += 1
        # The pairs sorted by point then pocket: each point's pockets, usually one.
        N = label.shape[0]
        corner_label = np.empty(3 * count, np.int64)
        for i in range(count):
            for c in range(3):
                corner_label[3 * i + c] = pocket_label[i]
        start, held, slots = _distinct_per_bucket(pocket_tris.reshape(-1), corner_label, N)
        first = np.zeros(N + 1, np.int64)  # pair index of each point's first pocket
        for p in range(N):
            first[p + 1] = first[p] + held[p]
        n_pairs = first[N]
        point = np.empty(n_pairs, np.int64)
        pocket = np.empty(n_pairs, np.int64)
        unique_points = True
        for p in range(N):
            if held[p] > 1:
                unique_points = False
            for k in range(held[p]):
                point[first[p] + k] = p
                pocket[first[p] + k] = slots[start[p] + k]
        pair = np.empty(3 * count, np.int64)
        for i in range(count):
            for c in range(3):
                p = pocket_tris[i, c]
                k = 0
                while slots[start[p] + k] != pocket_label[i]:
                    k += 1
                pair[3 * i + c] = first[p] + k
        return pocket_tris, pocket_label, pair, point, pocket, unique_points

    @_jit
    def keep_closing(lifted, old_label, old_K, old_sealed):
        """``lifted`` plus the points of each sealed pocket that holds air but none of whose points
        is lifted any more, as :meth:`pressure.AirPockets._keep_closing` computes it."""
        alive = np.zeros(old_K.shape[0], np.bool_)
        for i in range(lifted.shape[0]):
            if old_label[i] >= 0 and lifted[i]:
                alive[old_label[i]] = True
        out = lifted.copy()
        for i in range(lifted.shape[0]):
            o = old_label[i]
            if o >= 0 and old_sealed[o] and old_K[o] > 0.0 and not alive[o]:
                out[i] = True
        return out

    @_jit
    def carry(old_label, label, M, old_K, old_sealed, vol):
        """The air each new pocket inherits from old sealed and from old open pockets, as
        :meth:`pressure.AirPockets._carry` shares it (an old pocket's air in proportion to the
        new parts' volumes, equal parts if all are flat; the same sums in the same order)."""
        # The (old, new) pairs sorted by old then new pocket: each old pocket's new pockets,
        # usually one.
        Mo = old_K.shape[0]
        both = (old_label >= 0) & (label >= 0)
        start, held, slots = _distinct_per_bucket(old_label[both], label[both], Mo)
        share_den = np.zeros(Mo)
        for o in range(Mo):
            for k in range(held[o]):
                share_den[o] += vol[slots[start[o] + k]]
        K_sealed = np.zeros(M)
        K_open = np.zeros(M)
        for o in range(Mo):
            for k in range(held[o]):
                w = slots[start[o] + k]
                frac = vol[w] / share_den[o] if share_den[o] > 0 else 1.0 / held[o]
                if old_sealed[o]:
                    K_sealed[w] += old_K[o] * frac
                else:
                    K_open[w] += old_K[o] * frac
        return K_sealed, K_open

    @_jit
    def settle(label, boundary, vol, area, K_sealed, K_open, dt_s, floor_film_m, leak_m3_s_pa, entry_pa, P_o):
        """Open or sealed, leak and entry, pressures and stiffness per pocket, the pressure
        difference per point, and the air each pocket carried before leak and entry, as
        :meth:`pressure.AirPockets._settle` computes them."""
        M = vol.shape[0]
        N = label.shape[0]
        sealed = np.ones(M, np.bool_)
        for i in range(N):
            if boundary[i] and label[i] >= 0:
                sealed[label[i]] = False
        K = np.empty(M)
        K_carried = np.empty(M)
        P = np.empty(M)
        stiffness = np.zeros(M)
        g = dt_s * P_o * leak_m3_s_pa
        for a in range(M):
            v_eff = max(max(vol[a], floor_film_m * area[a]), 1e-18)
            if sealed[a]:
                k = K_sealed[a] + K_open[a]
                K_carried[a] = k
                if dt_s > 0 and leak_m3_s_pa > 0:
                    k = (k + g * P_o) / (1.0 + g / v_eff)
                if np.isfinite(entry_pa):
                    k = min(max(k, max((P_o - entry_pa) * v_eff, 0.0)), (P_o + entry_pa) * v_eff)
                K[a] = k
                P[a] = k / v_eff
                if vol[a] > floor_film_m * area[a]:
                    stiffness[a] = k / v_eff**2
            else:
                K[a] = P_o * vol[a]
                K_carried[a] = K[a]
                P[a] = P_o
        dp_point = np.zeros(N)
        for i in range(N):
            if label[i] >= 0:
                dp_point[i] = P[label[i]] - P_o
        return sealed, K, P, stiffness, dp_point, K_carried
