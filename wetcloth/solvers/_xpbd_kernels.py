"""The XPBD constraint sweeps as numba kernels (see xpbd.py).

The profile of the NumPy sweep (eight strided families of about 1,200 springs
each at 50 x 50, some twenty array operations per family) is per-call overhead:
~160 NumPy calls per pass for ~10,000 springs of a few flops each. The same
sweep as one compiled loop visits the springs in the same order. Without numba
installed, xpbd.py falls back to the NumPy sweep (same results up to rounding).
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - the NumPy path is used
    numba = None

AVAILABLE = numba is not None

if AVAILABLE:
    _jit = numba.njit(cache=True, fastmath=False, nogil=True)

    @_jit
    def spring_sweep(x, x_prev, inv_mass, si, sj, rest, k, c, ratio, h, lam, fc, collect):
        """One Gauss-Seidel sweep over the springs in the given order (see SmallStepsXPBD._spring_pass);
        ``lam`` the springs' multipliers accumulated over the substep's passes."""
        for s in range(si.shape[0]):
            i = si[s]
            j = sj[s]
            wi = inv_mass[i]
            wj = inv_mass[j]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            C = length - rest[s]
            ks = k[s] if C > 0.0 else ratio * k[s]
            if ks <= 0.0:
                lam[s] = 0.0
                continue
            inv_l = 1.0 / max(length, 1e-15)
            u0 = d0 * inv_l
            u1 = d1 * inv_l
            u2 = d2 * inv_l
            alpha = 1.0 / (ks * h * h)
            gamma = c[s] / (ks * h)
            rate = ((x[j, 0] - x_prev[j, 0] - x[i, 0] + x_prev[i, 0]) * u0
                    + (x[j, 1] - x_prev[j, 1] - x[i, 1] + x_prev[i, 1]) * u1
                    + (x[j, 2] - x_prev[j, 2] - x[i, 2] + x_prev[i, 2]) * u2)
            dlam = -(C + alpha * lam[s] + gamma * rate) / ((1.0 + gamma) * (wi + wj) + alpha + 1e-300)
            lam[s] += dlam
            c0 = dlam * u0
            c1 = dlam * u1
            c2 = dlam * u2
            x[i, 0] -= wi * c0
            x[i, 1] -= wi * c1
            x[i, 2] -= wi * c2
            x[j, 0] += wj * c0
            x[j, 1] += wj * c1
            x[j, 2] += wj * c2
            if collect:
                fc[i, 0] -= c0
                fc[i, 1] -= c1
                fc[i, 2] -= c2
                fc[j, 0] += c0
                fc[j, 1] += c1
                fc[j, 2] += c2

    @_jit
    def bending_sweep(x, inv_mass, st, st_w, kb, h, lam, fc, collect):
        """The bending stencils projected together (Jacobi), as SmallStepsXPBD._bending_pass."""
        alpha = 1.0 / (kb * h * h)
        dx = np.zeros_like(x)
        for s in range(st.shape[0]):
            a = st[s, 0]
            b = st[s, 1]
            cc = st[s, 2]
            den = 6.0 * st_w[s] + alpha
            for q in range(3):
                dl = -(x[a, q] - 2.0 * x[b, q] + x[cc, q] + alpha * lam[s, q]) / den
                lam[s, q] += dl
                dx[a, q] += inv_mass[a] * dl
                dx[b, q] -= 2.0 * inv_mass[b] * dl
                dx[cc, q] += inv_mass[cc] * dl
                if collect:
                    fc[a, q] += dl
                    fc[b, q] -= 2.0 * dl
                    fc[cc, q] += dl
        for p in range(x.shape[0]):
            for q in range(3):
                x[p, q] += dx[p, q]

    @_jit
    def predict(x, v, x_prev, x0, d, n, finite, mass, gravity, drag_keep, adh_t, adh_range, h, dk, f):
        """Gap along the tangent planes (dk), explicit forces (gravity, adhesion) into f, then the
        prediction: v <- drag_keep v + h f / m, x_prev <- x, x <- x + h v."""
        for p in range(x.shape[0]):
            if finite[p]:
                dk[p] = d[p] + (x[p, 0] - x0[p, 0]) * n[p, 0] + (x[p, 1] - x0[p, 1]) * n[p, 1] + (x[p, 2] - x0[p, 2]) * n[p, 2]
            else:
                dk[p] = d[p]
            fade = 0.0
            if adh_t[p] > 0.0 and finite[p]:
                fade = min(max(1.0 - dk[p] / adh_range, 0.0), 1.0)
            for q in range(3):
                f[p, q] = mass[p] * gravity[q] - adh_t[p] * fade * n[p, q]
                v[p, q] = drag_keep[p] * v[p, q] + h * f[p, q] / mass[p]
                x_prev[p, q] = x[p, q]
                x[p, q] += h * v[p, q]

    @_jit
    def contact_friction(x, x_prev, v, cand, c_d, c_n, c_x0, mass, clamp, mu_s, mu_k, h):
        """Project the candidates out of the object along their tangent planes, Coulomb friction on the
        substep's tangential motion with the projection's normal force, v <- (x - x_prev) / h, and no
        velocity into the object at a contact point. Returns the number of contacts."""
        for p in range(x.shape[0]):
            for q in range(3):
                v[p, q] = (x[p, q] - x_prev[p, q]) / h
        hits = 0
        for e in range(cand.shape[0]):
            p = cand[e]
            n0, n1, n2 = c_n[e, 0], c_n[e, 1], c_n[e, 2]
            gap = c_d[e] + (x[p, 0] - c_x0[e, 0]) * n0 + (x[p, 1] - c_x0[e, 1]) * n1 + (x[p, 2] - c_x0[e, 2]) * n2
            if gap >= 0.0:
                continue
            hits += 1
            depth = -gap
            x[p, 0] += depth * n0
            x[p, 1] += depth * n1
            x[p, 2] += depth * n2
            v0 = (x[p, 0] - x_prev[p, 0]) / h
            v1 = (x[p, 1] - x_prev[p, 1]) / h
            v2 = (x[p, 2] - x_prev[p, 2]) / h
            dvn = depth / h + clamp[p] * h / mass[p]  # the normal force as a velocity change, |F_N| h / m
            vn = v0 * n0 + v1 * n1 + v2 * n2
            t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
            speed = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if speed <= mu_s * dvn:
                scale = 0.0
            else:
                scale = max(0.0, 1.0 - mu_k * dvn / max(speed, 1e-300))
            v0 -= (1.0 - scale) * t0
            v1 -= (1.0 - scale) * t1
            v2 -= (1.0 - scale) * t2
            x[p, 0] = x_prev[p, 0] + h * v0
            x[p, 1] = x_prev[p, 1] + h * v1
            x[p, 2] = x_prev[p, 2] + h * v2
            vn = min(v0 * n0 + v1 * n1 + v2 * n2, 0.0)
            v[p, 0] = v0 - vn * n0
            v[p, 1] = v1 - vn * n1
            v[p, 2] = v2 - vn * n2
        return hits
