"""The XPBD constraint sweeps as numba kernels (see xpbd.py).

The profile of the NumPy sweep (eight strided families of about 1,200 springs
each at 50 x 50, some twenty array operations per family) is per-call overhead:
~160 NumPy calls per pass for ~10,000 springs of a few flops each. The same
sweep as one compiled loop visits the springs in the same order. ``substeps``
then runs a step's substeps whole (prediction, the passes over the springs,
bending, grip and pockets, contact, the pull's reaction), so that a substep
pays no NumPy call at all; it hands back
to Python only where the pockets must be relabelled (SciPy's connected
components). Without numba installed, xpbd.py runs the same step in NumPy
(same results up to rounding, tested).
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - the NumPy path is used
    numba = None

AVAILABLE = numba is not None

# How far into the object the pockets' pass lets suction draw a point (pocket_pass): just in, so that
# the contact after the passes holds it (friction included) in the compiled and the NumPy path alike.
ON_OBJECT_M = 1e-9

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
    def gather_pockets(out, pt, lab, grad, w):
        """out[p] = the sum over point p's (point, pocket) pairs of w[pocket] g: the pockets' pull on
        each point for a weight per pocket."""
        for p in range(out.shape[0]):
            out[p, 0] = 0.0
            out[p, 1] = 0.0
            out[p, 2] = 0.0
        for e in range(pt.shape[0]):
            p = pt[e]
            wa = w[lab[e]]
            out[p, 0] += wa * grad[e, 0]
            out[p, 1] += wa * grad[e, 1]
            out[p, 2] += wa * grad[e, 2]

    @_jit
    def pocket_pass(x, x0, d, n, finite, contact, inv_mass, pt, lab, grad, V_ref, x_ref, K_air, boyle, q_now, P_o,
                    p_entry, h, cs, lam_p, Vc, dx):
        """One Gauss-Seidel pass over the sealed pockets, each a constraint on its volume (SmallStepsXPBD
        ._pocket_pass): the multiplier lam_p = h^2 q of a pocket holding air K moves towards h^2 (K / V - P_o)
        at its current volume by one Newton step, with Boyle's stiffness K / V^2 against the points' inertia."""
        M = V_ref.shape[0]
        G = pt.shape[0]
        N = x.shape[0]
        for a in range(M):
            Vc[a] = V_ref[a]
        for e in range(G):
            p = pt[e]
            Vc[lab[e]] += (grad[e, 0] * (x[p, 0] - x_ref[p, 0]) + grad[e, 1] * (x[p, 1] - x_ref[p, 1])
                           + grad[e, 2] * (x[p, 2] - x_ref[p, 2]))
        for a in range(M):
            if boyle[a]:
                V = max(Vc[a], 1e-15)
                qv = K_air[a] / V - P_o
                kq = K_air[a] / (V * V)
                if qv < -p_entry:  # the rim's valve holds it (inf: none)
                    qv = -p_entry
                    kq = 0.0
                elif qv > p_entry:
                    qv = p_entry
                    kq = 0.0
                Vc[a] = -(lam_p[a] - h * h * qv) / (1.0 + h * h * kq * cs[a])
            else:
                Vc[a] = h * h * q_now[a] - lam_p[a]
            lam_p[a] += Vc[a]
        gather_pockets(dx, pt, lab, grad, Vc)
        for p in range(N):
            s0, s1, s2 = inv_mass[p] * dx[p, 0], inv_mass[p] * dx[p, 1], inv_mass[p] * dx[p, 2]
            if contact and finite[p]:
                # Suction draws a point at most onto the object, a nanometre in (ON_OBJECT_M), where the
                # contact that follows takes it whatever the rounding.
                inward = -(s0 * n[p, 0] + s1 * n[p, 1] + s2 * n[p, 2])
                room = max(d[p] + (x[p, 0] - x0[p, 0]) * n[p, 0] + (x[p, 1] - x0[p, 1]) * n[p, 1]
                           + (x[p, 2] - x0[p, 2]) * n[p, 2], 0.0) + ON_OBJECT_M
                if inward > room:
                    r = room / inward
                    s0 *= r
                    s1 *= r
                    s2 *= r
            x[p, 0] += s0
            x[p, 1] += s1
            x[p, 2] += s2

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
    def contact_friction(x, x_prev, v, cand, c_d, c_n, c_x0, mass, clamp, mu_s, mu_k, h, f_air, has_air, ratio):
        """Project the candidates out of the object along their tangent planes, Coulomb friction on the
        substep's tangential motion with the normal force (eq. 3.4): the projection's, the film's clamp
        and the pockets' suction on the point (``f_air``'s part into the object, which the pockets' pass
        stopped at the object), v <- (x - x_prev) / h, and no velocity into the object at a contact
        point. Returns the number of contacts; ``ratio[0]`` keeps the largest F_t / (mu_s F_n) of a point
        that stuck."""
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
            if has_air:
                press = -(f_air[p, 0] * n0 + f_air[p, 1] * n1 + f_air[p, 2] * n2)
                if press > 0.0:
                    dvn += press * h / mass[p]
            vn = v0 * n0 + v1 * n1 + v2 * n2
            t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
            speed = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if speed <= mu_s * dvn:
                scale = 0.0
                if speed > ratio[0] * mu_s * dvn:
                    ratio[0] = speed / (mu_s * dvn)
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

    @_jit
    def substeps(k_start, n_sub, h, t0_s,
                 x, v, x_prev, x0, d, n, finite, mass, inv_mass, gravity, drag_keep, adh_t, adh_range, dk, f,
                 touching, touch_gap, lift_gap, contact, has_air,
                 pinch_height, pull_height, pull_speed, pull_delay, pinch_start, pin, pin_owner, pin_base, pin_dir,
                 si, sj, rest, k_spring, c_spring, ratio, lam, bending, st, st_w, kb, lam_bend, iterations,
                 gp, g_owner, g_w, g_k, g_pinch, g_base, g_start, g_dir,
                 pt, lab, grad, V_ref, x_ref, K_air, boyle, q_now, cs, P_o, p_entry,
                 cand, c_d, c_n, c_x0, clamp, mu_s, mu_k,
                 f_air, fc, reaction, counters, friction_ratio, air_work):
        """Substeps k_start, k_start + 1, ... of SmallStepsXPBD._step (the NumPy path there is the
        reference; the same operations in the same order), until the pockets need an update: at the
        start of a substep k > k_start where a point touched or lifted (the flags are updated).
        Returns that k, or n_sub. ``counters[0]`` keeps
        the largest number of contacts in a substep."""
        N = x.shape[0]
        M = V_ref.shape[0]
        P = pinch_height.shape[0]
        G = pt.shape[0]
        targets = np.empty((pin.shape[0], 3))
        v_old = np.empty((pin.shape[0], 3))
        lam_grip = np.zeros((g_base.shape[0], 3))
        g_sum = np.zeros((g_base.shape[0], 3))
        g_den = np.zeros(g_base.shape[0])
        for e in range(gp.shape[0]):
            g_den[g_owner[e]] += g_w[e] * g_w[e] * inv_mass[gp[e]]
        lam_p = np.zeros(M)
        Vc = np.zeros(M)
        for k in range(k_start, n_sub):
            if k > k_start:
                # The substep's start: touching flags from the gaps along the tangent planes.
                changed = False
                if contact:
                    for p in range(N):
                        if finite[p]:
                            gap = d[p] + (x[p, 0] - x0[p, 0]) * n[p, 0] + (x[p, 1] - x0[p, 1]) * n[p, 1] + (x[p, 2] - x0[p, 2]) * n[p, 2]
                        else:
                            gap = d[p]
                        dk[p] = gap
                        new = gap < lift_gap if touching[p] else gap < touch_gap
                        if new != touching[p]:
                            touching[p] = new
                            changed = True
                if has_air and changed:
                    return k
            # The pinches move towards their target at the bounded speed.
            t = t0_s + k * h
            if P > 0 and t + h > pull_delay:
                move = pull_speed * h
                for a in range(P):
                    gap = pull_height - pinch_height[a]
                    pinch_height[a] += min(max(gap, -move), move)
            for e in range(pin.shape[0]):
                o = pin_owner[e]
                lift = (pinch_height[o] if o >= 0 else 0.0) - pinch_start[o if o >= 0 else P]
                for c in range(3):
                    targets[e, c] = pin_base[e, c] + lift * pin_dir[e, c]
                    v_old[e, c] = v[pin[e], c]
            predict(x, v, x_prev, x0, d, n, finite, mass, gravity, drag_keep, adh_t, adh_range, h, dk, f)
            for e in range(pin.shape[0]):
                for c in range(3):
                    x[pin[e], c] = targets[e, c]
            last = k == n_sub - 1
            # The pockets: each sealed pocket's multiplier starts the substep at zero (as the springs'
            # do) and its constraint joins every pass (pocket_pass).
            for a in range(M):
                lam_p[a] = 0.0
            # Constraints; the last substep also collects their forces on the pinned points.
            if last and pin.shape[0] > 0:
                for p in range(N):
                    fc[p, 0] = 0.0
                    fc[p, 1] = 0.0
                    fc[p, 2] = 0.0
            collect = last and pin.shape[0] > 0
            for s in range(lam.shape[0]):
                lam[s] = 0.0
            if bending:
                for s in range(lam_bend.shape[0]):
                    lam_bend[s, 0] = 0.0
                    lam_bend[s, 1] = 0.0
                    lam_bend[s, 2] = 0.0
            for it in range(iterations):
                spring_sweep(x, x_prev, inv_mass, si, sj, rest, k_spring, c_spring, ratio, h, lam, fc, collect)
                if bending:
                    bending_sweep(x, inv_mass, st, st_w, kb, h, lam_bend, fc, collect)
                if gp.shape[0] > 0:  # the grip: one compliant constraint per group on its weighted mean
                    g_sum[:, :] = 0.0
                    for e in range(gp.shape[0]):
                        for c in range(3):
                            g_sum[g_owner[e], c] += g_w[e] * x[gp[e], c]
                    for o in range(g_base.shape[0]):
                        if g_k[o] <= 0.0:  # a released fingertip is no constraint
                            for c in range(3):
                                g_sum[o, c] = 0.0
                            continue
                        lift = pinch_height[g_pinch[o]] - g_start[o]
                        alpha = 1.0 / (g_k[o] * h * h)
                        for c in range(3):
                            if it == 0:
                                lam_grip[o, c] = 0.0
                            dl = -(g_sum[o, c] - (g_base[o, c] + lift * g_dir[o, c]) + alpha * lam_grip[o, c]) / (g_den[o] + alpha)
                            lam_grip[o, c] += dl
                            g_sum[o, c] = dl  # now the multiplier's change
                    for e in range(gp.shape[0]):
                        p = gp[e]
                        for c in range(3):
                            x[p, c] += (inv_mass[p] * g_w[e]) * g_sum[g_owner[e], c]
                if M > 0:
                    pocket_pass(x, x0, d, n, finite, contact, inv_mass, pt, lab, grad, V_ref, x_ref, K_air, boyle,
                                q_now, P_o, p_entry, h, cs, lam_p, Vc, f_air)
            if M > 0:  # the pressure force the passes applied: friction's load, and the pull's reaction
                for a in range(M):
                    Vc[a] = lam_p[a] / (h * h)
                gather_pockets(f_air, pt, lab, grad, Vc)
            hits = contact_friction(x, x_prev, v, cand, c_d, c_n, c_x0, mass, clamp, mu_s, mu_k, h, f_air, M > 0,
                                    friction_ratio)
            if M > 0:  # the work of the pressure force the passes applied over this substep's motion
                for p in range(N):
                    air_work[0] += (f_air[p, 0] * (x[p, 0] - x_prev[p, 0]) + f_air[p, 1] * (x[p, 1] - x_prev[p, 1])
                                    + f_air[p, 2] * (x[p, 2] - x_prev[p, 2]))
            if hits > counters[0]:
                counters[0] = hits
            for e in range(pin.shape[0]):
                p = pin[e]
                for c in range(3):
                    v[p, c] = (targets[e, c] - x_prev[p, c]) / h
                    if last:
                        other = f[p, c] + fc[p, c] / (h * h) + (f_air[p, c] if M > 0 else 0.0)
                        reaction[e, c] = mass[p] * (v[p, c] - v_old[e, c]) / h - other
        return n_sub
