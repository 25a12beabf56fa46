"""The Newton integrator's per-element loops as numba kernels (see newton.py).

The potential (all but the air) and its gradient, the springs' projected Hessian
blocks, the system's 3 x 3 blocks on the point pattern and the reduced system's
rows are loops over ten thousand elements of a few flops each: as NumPy they
would be tens of calls per iteration, compiled they are one each.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _spring_state(x, i, j, rest_s, k_s, ratio):
    """Spring (i, j) at ``x``: its vector d = x_j - x_i, its length, its stretch and its stiffness (k in
    tension, ratio k in compression)."""
    d0 = x[j, 0] - x[i, 0]
    d1 = x[j, 1] - x[i, 1]
    d2 = x[j, 2] - x[i, 2]
    l = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    stretch = l - rest_s
    ks = k_s if stretch > 0.0 else ratio * k_s
    return d0, d1, d2, l, stretch, ks


@_jit
def _gap(d0, x, xn, n0, i):
    """Point i's gap over the object's tangent plane at its nearest surface point at the step's start
    (``d0`` its gap then, ``n0`` the plane's normal)."""
    return d0[i] + (x[i, 0] - xn[i, 0]) * n0[i, 0] + (x[i, 1] - xn[i, 1]) * n0[i, 1] + (x[i, 2] - xn[i, 2]) * n0[i, 2]


@_jit
def _slip(x, xn, i, n, e):
    """Point i's move since the step's start along the plane of normal n[e]: its components and length."""
    u0 = x[i, 0] - xn[i, 0]
    u1 = x[i, 1] - xn[i, 1]
    u2 = x[i, 2] - xn[i, 2]
    un = u0 * n[e, 0] + u1 * n[e, 1] + u2 * n[e, 2]
    u0 -= un * n[e, 0]
    u1 -= un * n[e, 1]
    u2 -= un * n[e, 2]
    return u0, u1, u2, np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)


@_jit
def spring_lengths(x, si, sj):
    """Each spring's length at ``x`` (the step's start: its damping's reference)."""
    out = np.empty(si.shape[0])
    for s in range(si.shape[0]):
        d0 = x[sj[s], 0] - x[si[s], 0]
        d1 = x[sj[s], 1] - x[si[s], 1]
        d2 = x[sj[s], 2] - x[si[s], 2]
        out[s] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return out


@_jit
def springs(x, l_n, si, sj, rest, k, c, ratio, h, grad):
    """Energy of the springs and their damping's dissipation potential at ``x``; adds the gradient to
    ``grad``.

    E_s = k_s / 2 (l - L)^2 with k_s = k in tension, ratio k in compression; D_s = c / (2 h) (l - l_n)^2
    (l_n the length at the step's start), whose gradient is the damping force c dl/dt along the spring
    (backward Euler)."""
    E = 0.0
    for s in range(si.shape[0]):
        i = si[s]
        j = sj[s]
        d0, d1, d2, l, stretch, ks = _spring_state(x, i, j, rest[s], k[s], ratio)
        ln = l_n[s]
        cs = c[s] / h
        E += 0.5 * ks * stretch * stretch + 0.5 * cs * (l - ln) * (l - ln)
        f = ks * stretch + cs * (l - ln)
        inv = 1.0 / max(l, 1e-15)
        u0 = d0 * inv
        u1 = d1 * inv
        u2 = d2 * inv
        grad[j, 0] += f * u0
        grad[j, 1] += f * u1
        grad[j, 2] += f * u2
        grad[i, 0] -= f * u0
        grad[i, 1] -= f * u1
        grad[i, 2] -= f * u2
    return E


@_jit
def spring_blocks(x, l_n, si, sj, rest, k, c, ratio, h, ndof, blocks):
    """Each spring's projected Hessian block at ``x``, for the springs with a moving end (``ndof`` > 0):
    the block of d2(E_s + D_s) at x_j x_j (:func:`springs`) is (k_s + c / h) u u^T + max(f / l, 0)
    (I - u u^T) with f = k_s (l - L) + c (l - l_n) / h: the transverse part only where the spring pulls (a
    compressed spring buckles, which would make the system indefinite)."""
    for s in range(si.shape[0]):
        i = si[s]
        j = sj[s]
        if ndof[i] == 0 and ndof[j] == 0:
            continue
        d0, d1, d2, l, stretch, ks = _spring_state(x, i, j, rest[s], k[s], ratio)
        cs = c[s] / h
        f = ks * stretch + cs * (l - l_n[s])
        inv = 1.0 / max(l, 1e-15)
        u = (d0 * inv, d1 * inv, d2 * inv)
        a = ks + cs
        b = max(f * inv, 0.0)
        for p in range(3):
            for q in range(3):
                blocks[s, p, q] = (a - b) * u[p] * u[q] + (b if p == q else 0.0)


@_jit
def springs_energy(x, l_n, si, sj, rest, k, c, ratio, h):
    """:func:`springs`' energy alone (for the line search)."""
    E = 0.0
    for s in range(si.shape[0]):
        i = si[s]
        j = sj[s]
        d0, d1, d2, l, stretch, ks = _spring_state(x, i, j, rest[s], k[s], ratio)
        ln = l_n[s]
        E += 0.5 * ks * stretch * stretch + 0.5 * (c[s] / h) * (l - ln) * (l - ln)
    return E


@_jit
def reduce(vec, dof, ndof, frame, out):
    """out[dof[i] + p] = frame[i, p] . vec[i] for the moving points: a per-point vector in reduced
    coordinates."""
    for i in range(dof.shape[0]):
        for p in range(ndof[i]):
            out[dof[i] + p] = frame[i, p, 0] * vec[i, 0] + frame[i, p, 1] * vec[i, 1] + frame[i, p, 2] * vec[i, 2]


@_jit
def expand(red, dof, ndof, frame, out):
    """The inverse of :func:`reduce`: out[i] = sum_p red[dof[i] + p] frame[i, p] (zero for held points)."""
    for i in range(dof.shape[0]):
        out[i, 0] = 0.0
        out[i, 1] = 0.0
        out[i, 2] = 0.0
        for p in range(ndof[i]):
            r = red[dof[i] + p]
            out[i, 0] += r * frame[i, p, 0]
            out[i, 1] += r * frame[i, p, 1]
            out[i, 2] += r * frame[i, p, 2]


@_jit
def block_values(indptr, indices, ndof, diag_slot, diag, si, sj, spring_slots, blocks, bend_slot, bend_row, bend_val,
                 grip_slot, grip_row, grip_val):
    """The system's 3 x 3 blocks on the point pattern, in the rows and columns of the moving points (those
    with ``ndof`` > 0; the rest are left unset, and :func:`reduced_csr` does not read them): per point its
    diagonal block, each spring's block at (i, i), (j, j) and minus it at (i, j), (j, i) (``spring_slots``
    (S, 4)), the bending matrix's scalar entries and the grip's k_q w_i w_j times the identity."""
    H = np.empty((indices.shape[0], 3, 3))
    for i in range(ndof.shape[0]):
        if ndof[i] == 0:
            continue
        for e in range(indptr[i], indptr[i + 1]):
            for p in range(3):
                for q in range(3):
                    H[e, p, q] = 0.0
        for p in range(3):
            for q in range(3):
                H[diag_slot[i], p, q] += diag[i, p, q]
    for s in range(si.shape[0]):
        mi = ndof[si[s]] > 0
        mj = ndof[sj[s]] > 0
        if not (mi or mj):
            continue
        for p in range(3):
            for q in range(3):
                b = blocks[s, p, q]
                if mi:
                    H[spring_slots[s, 0], p, q] += b
                    H[spring_slots[s, 2], p, q] -= b
                if mj:
                    H[spring_slots[s, 1], p, q] += b
                    H[spring_slots[s, 3], p, q] -= b
    for e in range(bend_slot.shape[0]):
        if ndof[bend_row[e]] > 0:
            for p in range(3):
                H[bend_slot[e], p, p] += bend_val[e]
    for e in range(grip_slot.shape[0]):
        if ndof[grip_row[e]] > 0:
            for p in range(3):
                H[grip_slot[e], p, p] += grip_val[e]
    return H


@_jit
def reduced_csr(indptr, indices, H, dof, ndof, frame, n_red):
    """The reduced system as CSR (symmetric, so also its CSC): each moving point's rows, with the blocks
    F_i H_ij F_j^T of its moving neighbours j in column order, the frames' first ndof rows (a free point,
    three coordinates, has the identity as its frame: its blocks are copied)."""
    N = dof.shape[0]
    rowptr = np.zeros(n_red + 1, np.int32)
    for i in range(N):
        if ndof[i] == 0:
            continue
        w = 0
        for e in range(indptr[i], indptr[i + 1]):
            w += ndof[indices[e]]
        for p in range(ndof[i]):
            rowptr[dof[i] + p + 1] = w
    for r in range(n_red):
        rowptr[r + 1] += rowptr[r]
    cols = np.empty(rowptr[n_red], np.int32)
    vals = np.empty(rowptr[n_red])
    T = np.empty((3, 3))
    fill = np.zeros(3, np.int64)
    for i in range(N):
        ki = ndof[i]
        if ki == 0:
            continue
        fill[:] = 0
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            kj = ndof[j]
            if kj == 0:
                continue
            if ki == 3 and kj == 3:  # two free points: the block itself
                for p in range(3):
                    base = rowptr[dof[i] + p] + fill[p]
                    for q in range(3):
                        cols[base + q] = dof[j] + q
                        vals[base + q] = H[e, p, q]
                    fill[p] += 3
                continue
            # T = F_i H_ij (rows of F_i), then the columns F_j^T
            for p in range(ki):
                for b in range(3):
                    v = 0.0
                    for a in range(3):
                        v += frame[i, p, a] * H[e, a, b]
                    T[p, b] = v
            for p in range(ki):
                r = dof[i] + p
                base = rowptr[r] + fill[p]
                for q in range(kj):
                    v = 0.0
                    for b in range(3):
                        v += T[p, b] * frame[j, q, b]
                    cols[base + q] = dof[j] + q
                    vals[base + q] = v
                fill[p] += kj
    return rowptr, cols, vals


@_jit
def potential(x, x_hat, xn, mass, drag, gravity, h, si, sj, l_n, rest, k, c, ratio,
              b_indptr, b_indices, b_data, g_pts, g_w, g_start, g_k, g_target,
              d0, n0, adh_t, delta, f_pts, f_n, f_mu_lam, f_eps, want_grad, grad, gap):
    """Phi(x) less the air's energy: inertia and drag, gravity, the springs and their damping
    (:func:`springs`), bending (its CSR matrix on each coordinate), the grip (each group's spring
    k_q / 2 |target - sum_i w_i x_i|^2), the film's adhesion on the gap over the tangent planes (written into
    ``gap``) and kinetic friction mu_k F_n f0(|u_t|) at the friction points. Writes the gradient into
    ``grad`` (every entry) if ``want_grad``."""
    N = x.shape[0]
    inv_h2 = 1.0 / (h * h)
    E_in = 0.0
    E_dr = 0.0
    E_g = 0.0
    for i in range(N):
        for a in range(3):
            dh = x[i, a] - x_hat[i, a]
            st = x[i, a] - xn[i, a]
            E_in += mass[i] * dh * dh
            E_dr += drag[i] * st * st
            E_g += mass[i] * x[i, a] * gravity[a]
            if want_grad:
                grad[i, a] = mass[i] * dh * inv_h2 + drag[i] * st / h - mass[i] * gravity[a]
    E = 0.5 * E_in * inv_h2 + 0.5 * E_dr / h - E_g
    if want_grad:
        E += springs(x, l_n, si, sj, rest, k, c, ratio, h, grad)
    else:
        E += springs_energy(x, l_n, si, sj, rest, k, c, ratio, h)
    # bending: 1/2 x^T K x per coordinate
    E_b = 0.0
    for i in range(b_indptr.shape[0] - 1):
        k0 = 0.0
        k1 = 0.0
        k2 = 0.0
        for e in range(b_indptr[i], b_indptr[i + 1]):
            b = b_data[e]
            j = b_indices[e]
            k0 += b * x[j, 0]
            k1 += b * x[j, 1]
            k2 += b * x[j, 2]
        E_b += x[i, 0] * k0 + x[i, 1] * k1 + x[i, 2] * k2
        if want_grad:
            grad[i, 0] += k0
            grad[i, 1] += k1
            grad[i, 2] += k2
    E += 0.5 * E_b
    # the grip
    for q in range(g_start.shape[0] - 1):
        r0 = g_target[q, 0]
        r1 = g_target[q, 1]
        r2 = g_target[q, 2]
        for e in range(g_start[q], g_start[q + 1]):
            p = g_pts[e]
            r0 -= g_w[e] * x[p, 0]
            r1 -= g_w[e] * x[p, 1]
            r2 -= g_w[e] * x[p, 2]
        E += 0.5 * g_k[q] * (r0 * r0 + r1 * r1 + r2 * r2)
        if want_grad:
            for e in range(g_start[q], g_start[q + 1]):
                p = g_pts[e]
                wk = g_w[e] * g_k[q]
                grad[p, 0] -= wk * r0
                grad[p, 1] -= wk * r1
                grad[p, 2] -= wk * r2
    # the film's adhesion: -t A (delta - g)^2 / (2 delta) within its range, continued linearly below contact
    for i in range(N):
        g = _gap(d0, x, xn, n0, i)
        gap[i] = g
        t = adh_t[i]
        if t == 0.0 or g >= delta:
            continue
        if g >= 0.0:
            E -= t * (delta - g) * (delta - g) / (2.0 * delta)
            slope = t * (delta - g) / delta
        else:
            E += -t * delta / 2.0 + t * g
            slope = t
        if want_grad:
            for a in range(3):
                grad[i, a] += slope * n0[i, a]
    # kinetic friction, smoothed below eps (IPC's f0)
    for e in range(f_pts.shape[0]):
        p = f_pts[e]
        u0, u1, u2, y = _slip(x, xn, p, f_n, e)
        eps = f_eps
        if y < eps:
            E += f_mu_lam[e] * (y * y / eps - y * y * y / (3.0 * eps * eps) + eps / 3.0)
            f1 = 2.0 * y / eps - y * y / (eps * eps)
        else:
            E += f_mu_lam[e] * y
            f1 = 1.0
        if want_grad and y > 0.0:
            s = f_mu_lam[e] * f1 / y
            grad[p, 0] += s * u0
            grad[p, 1] += s * u1
            grad[p, 2] += s * u2
    return E


@_jit
def bandwidth(indptr, indices, rank):
    """The bandwidth of a CSR matrix's pattern with its rows and columns renumbered by ``rank`` (old -> new)."""
    bw = 0
    for r in range(indptr.shape[0] - 1):
        for e in range(indptr[r], indptr[r + 1]):
            d = abs(rank[r] - rank[indices[e]])
            if d > bw:
                bw = d
    return bw


@_jit
def lower_band(indptr, indices, data, rank, bw):
    """A symmetric CSR matrix, its rows and columns renumbered by ``rank`` (old index -> new), in LAPACK's
    lower band storage: ab[i - j, j] = A'[i, j] for i >= j, ab of (bw + 1, n), bw its :func:`bandwidth`."""
    n = indptr.shape[0] - 1
    ab = np.zeros((bw + 1, n))
    for r in range(n):
        i = rank[r]
        for e in range(indptr[r], indptr[r + 1]):
            j = rank[indices[e]]
            if i >= j:
                ab[i - j, j] += data[e]
    return ab


@_jit
def diagonal_blocks(ndof, mass, drag, h, lump, rim_k, n0, f_pts, f_n, f_mu_lam, f_eps, x, xn, diag):
    """The moving points' diagonal blocks of the projected Hessian that no element shares: inertia and
    drag (m / h^2 + b / h) I, bending's lumped entries ``lump`` I (newton.py's _build_pattern), the rim
    ramp's positive part k n n^T (``rim_k`` empty without air) and
    kinetic friction's, mu_k F_n (f1(y) / y (I - n n^T) + (f1'(y) - f1(y) / y) t t^T) for slip y along
    t (f1(y) / y -> 2 / eps at no slip, the smoothing's curvature; :func:`potential`'s f0)."""
    for i in range(ndof.shape[0]):
        if ndof[i] == 0:
            continue
        s = mass[i] / (h * h) + drag[i] / h + lump[i]
        for p in range(3):
            for q in range(3):
                diag[i, p, q] = s if p == q else 0.0
        if rim_k.shape[0] and rim_k[i] > 0.0:
            for p in range(3):
                for q in range(3):
                    diag[i, p, q] += rim_k[i] * n0[i, p] * n0[i, q]
    for e in range(f_pts.shape[0]):
        i = f_pts[e]
        if ndof[i] == 0:
            continue
        u0, u1, u2, y = _slip(x, xn, i, f_n, e)
        u = np.array((u0, u1, u2))
        if y < f_eps:
            f1 = 2.0 * y / f_eps - y * y / (f_eps * f_eps)
            df1 = 2.0 / f_eps - 2.0 * y / (f_eps * f_eps)
        else:
            f1 = 1.0
            df1 = 0.0
        iso = f1 / y if y > 0.0 else 2.0 / f_eps
        along = df1 - iso if y > 0.0 else 0.0
        if y > 0.0:
            for a in range(3):
                u[a] /= y  # the slip's direction
        ml = f_mu_lam[e]
        for p in range(3):
            for q in range(3):
                P = (1.0 if p == q else 0.0) - f_n[e, p] * f_n[e, q]
                diag[i, p, q] += ml * (iso * P + along * u[p] * u[q])


@_jit
def layout(status, order, ndof_of, tangent_frames, n0, ndof, dof, frame):
    """Each point's number of moving coordinates (``ndof_of`` by state), their first index in the reduced
    system, numbered along ``order`` (every point once, in a band-narrowing order, so that the system
    needs no permutation), and their frame (zero for a point that does not move): the identity for a free point, the tangent frame (t1, t2, n) for one
    moving in the object's tangent plane, the normal first for one moving along it only."""
    TANGENT, NORMAL = 1, 2
    k = 0
    for o in range(order.shape[0]):
        i = order[o]
        nd = ndof_of[status[i]]
        ndof[i] = nd
        dof[i] = k
        k += nd
        st = status[i]
        for p in range(3):
            for q in range(3):
                if nd == 0:
                    frame[i, p, q] = 0.0
                elif st == TANGENT:
                    frame[i, p, q] = tangent_frames[i, p, q]
                elif st == NORMAL:
                    frame[i, p, q] = n0[i, q] if p == 0 else 0.0
                else:
                    frame[i, p, q] = 1.0 if p == q else 0.0
    return k


@_jit
def gaps(d0, x, xn, n0):
    """Each point's gap over the object's tangent plane at its nearest surface point at the step's start."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = _gap(d0, x, xn, n0, i)
    return out


@_jit
def project_free(x, status, finite, d0, xn, n0):
    """The points free to leave the object (state 0, free, or 2, moving along its normal) that ``x`` carries
    into it go onto its tangent plane."""
    for i in range(x.shape[0]):
        if not finite[i] or (status[i] != 0 and status[i] != 2):
            continue
        g = _gap(d0, x, xn, n0, i)
        if g < 0.0:
            for a in range(3):
                x[i, a] -= g * n0[i, a]


@_jit
def bound_active(status, x, grad, finite, d0, xn, n0):
    """The state for one iteration's direction (newton.py's FREE 0, TANGENT 1, NORMAL 2, STUCK 3): a point on
    the object that ``grad`` presses into it moves in its tangent plane if it was free, not at all if it
    moved along the normal only."""
    out = status.copy()
    for i in range(x.shape[0]):
        if not finite[i] or (status[i] != 0 and status[i] != 2):
            continue
        g = _gap(d0, x, xn, n0, i)
        if g <= 1e-12 and grad[i, 0] * n0[i, 0] + grad[i, 1] * n0[i, 1] + grad[i, 2] * n0[i, 2] > 0.0:
            out[i] = 1 if status[i] == 0 else 3
    return out


@_jit
def crossed_smoothing(x, trial, xn, pts, n, eps):
    """Whether a friction point's slip (its move since the step's start along the object) is on one side
    of ``eps`` at ``x`` and on the other at ``trial``."""
    for e in range(pts.shape[0]):
        if (_slip(x, xn, pts[e], n, e)[3] < eps) != (_slip(trial, xn, pts[e], n, e)[3] < eps):
            return True
    return False


@_jit
def point_columns(pts, w, dof, ndof, frame, U, first):
    """Columns ``first`` to ``first`` + 2 of ``U``: sum_i w_i e_a at the points ``pts`` for each axis a, in
    reduced coordinates (a fingertip's mean, :func:`reduce` of it, on the points that move)."""
    for e in range(pts.shape[0]):
        i = pts[e]
        for p in range(ndof[i]):
            for a in range(3):
                U[dof[i] + p, first + a] = w[e] * frame[i, p, a]


@_jit
def system_product(rowptr, cols, vals, ex_indptr, ex_indices, ex_data, dof, ndof, frame, U, s_k, v, V):
    """The reduced system times ``v``: the CSR matrix (rowptr, cols, vals), plus the scalar matrix ``ex`` on
    each coordinate in reduced coordinates (R^T (ex I_3) R v, R the frames), plus U diag(s_k) U^T v. ``V``
    is an (N, 3) buffer."""
    n = rowptr.shape[0] - 1
    out = np.empty(n)
    for r in range(n):
        s = 0.0
        for e in range(rowptr[r], rowptr[r + 1]):
            s += vals[e] * v[cols[e]]
        out[r] = s
    if ex_indices.shape[0]:
        expand(v, dof, ndof, frame, V)
        for i in range(dof.shape[0]):
            if ndof[i] == 0:
                continue
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
            for e in range(ex_indptr[i], ex_indptr[i + 1]):
                c = ex_indices[e]
                w0 += ex_data[e] * V[c, 0]
                w1 += ex_data[e] * V[c, 1]
                w2 += ex_data[e] * V[c, 2]
            for p in range(ndof[i]):
                out[dof[i] + p] += frame[i, p, 0] * w0 + frame[i, p, 1] * w1 + frame[i, p, 2] * w2
    for k in range(s_k.shape[0]):
        d = 0.0
        for r in range(n):
            d += U[r, k] * v[r]
        d *= s_k[k]
        for r in range(n):
            out[r] += d * U[r, k]
    return out


@_jit
def sub_pattern(indptr, indices, idx, N):
    """The CSR pattern of rows and columns ``idx`` of a pattern (N rows), renumbered 0 .. len(idx) - 1."""
    new = np.full(N, -1, np.int64)
    for k in range(idx.shape[0]):
        new[idx[k]] = k
    ptr = np.zeros(idx.shape[0] + 1, np.int32)
    for k in range(idx.shape[0]):
        w = 0
        for e in range(indptr[idx[k]], indptr[idx[k] + 1]):
            if new[indices[e]] >= 0:
                w += 1
        ptr[k + 1] = ptr[k] + w
    ind = np.empty(ptr[idx.shape[0]], np.int32)
    for k in range(idx.shape[0]):
        at = ptr[k]
        for e in range(indptr[idx[k]], indptr[idx[k] + 1]):
            c = new[indices[e]]
            if c >= 0:
                ind[at] = c
                at += 1
    return ptr, ind
