"""Contact and Coulomb friction (thesis eq. 3.4, 3.5), resolved as a velocity constraint.

No penalty springs. A free point whose velocity would carry it below the
surface within the step gets the normal impulse that makes it land exactly
on the surface (v_n >= -d / dt). That impulse per step is the normal force
of eq. 3.4 generalised, |F_N| dt / m: the part of all other forces (gravity,
pressure, adhesion, springs) that presses the point into the object, zero
when they pull it away. Friction then acts on the tangential velocity: if
the tangential velocity change needed to stop the point is within
mu_s |F_N| dt / m the point sticks (eq. 3.5, s = mu |F_N|); otherwise it
slides and kinetic friction removes mu_k |F_N| dt / m of its tangential
speed.
"""

from __future__ import annotations

import numpy as np


def resolve_contact(v: np.ndarray, d: np.ndarray, n: np.ndarray, free: np.ndarray, dt_s: float,
                    mu_static: float, mu_kinetic: float, clamp_dvn: np.ndarray | None = None) -> float:
    """Apply the contact constraint and friction to ``v`` in place.

    The normal velocity change dvn >= 0 of a point is its normal force as
    |F_N| = m dvn / dt. ``clamp_dvn`` (the film's suction at contact beyond the
    adhesion traction, as a velocity change: ``Forces.film_clamp_n`` dt / m) adds
    to the normal force that friction sees, not to the motion. Returns the largest F_t / (mu_s F_n)
    of a point that stuck (0 with none).
    """
    vn = (v * n).sum(axis=1)
    v_land = -np.maximum(d, 0.0) / dt_s
    hit = free & (vn < v_land)
    dvn = np.where(hit, v_land - vn, 0.0)
    if hit.any():
        v[hit] += dvn[hit, None] * n[hit]
        return apply_friction(v, n, hit, dvn if clamp_dvn is None else dvn + clamp_dvn, mu_static, mu_kinetic)
    return 0.0


def apply_friction(v: np.ndarray, n: np.ndarray, contact: np.ndarray, dvn: np.ndarray, mu_static: float,
                   mu_kinetic: float) -> float:
    """Coulomb friction (eq. 3.5) on the tangential velocity of the contact points, in place.

    ``dvn`` is the normal force as a velocity change, |F_N| dt / m. A point whose
    tangential speed is within mu_s dvn stops (sticks); otherwise kinetic
    friction removes mu_k dvn of it. Returns the largest F_t / (mu_s F_n), speed / (mu_s dvn), of a
    point that stuck.
    """
    vc, nc, dc = v[contact], n[contact], dvn[contact]
    vt = vc - (vc * nc).sum(axis=1)[:, None] * nc
    speed = np.sqrt((vt * vt).sum(axis=1))
    stick = speed <= mu_static * dc
    scale = np.where(stick, 0.0, np.maximum(0.0, 1.0 - mu_kinetic * dc / np.maximum(speed, 1e-300)))
    v[contact] = vc - (1.0 - scale)[:, None] * vt
    held = stick & (dc > 0)
    return float((speed[held] / (mu_static * dc[held])).max()) if held.any() and mu_static > 0 else 0.0


def project_out(d: np.ndarray, n: np.ndarray, x: np.ndarray, v: np.ndarray, free: np.ndarray) -> bool:
    """Move free points that ended inside the object (``d``, ``n`` queried at ``x``) back onto its
    surface and remove their inward velocity. Returns whether any point moved."""
    inside = free & (d < 0.0)
    if inside.any():
        x[inside] -= d[inside, None] * n[inside]
        vn = (v[inside] * n[inside]).sum(axis=1)
        v[inside] -= np.minimum(vn, 0.0)[:, None] * n[inside]
        return True
    return False


def update_touching(touching: np.ndarray, d: np.ndarray, touch_gap_m: float, lift_gap_m: float) -> bool:
    """Hysteresis: a point touches below touch_gap and stays touching until above lift_gap.

    Updates ``touching`` in place and returns whether anything changed.
    """
    new = np.where(touching, d < lift_gap_m, d < touch_gap_m)
    changed = bool((new != touching).any())
    touching[:] = new
    return changed
