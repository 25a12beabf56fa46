"""Observables: pure functions of a model and a state.

Heights are measured along the object's up direction from the surface under
the cloth's start centre (for no object: from the start height). Areas are
the cloth's own (rest) areas.
"""

from __future__ import annotations

import numpy as np

from .forces.bending import bending_energy_j
from .forces.gravity import gravity_energy_j
from .forces.springs import Springs


def heights_m(model, state) -> np.ndarray:
    return (state.x - model.ref_point) @ model.up


def kinetic_energy_j(model, state) -> float:
    return float(0.5 * (model.mass_kg * (state.v * state.v).sum(axis=1)).sum())


def elastic_energy_j(model, state, springs: Springs | None = None) -> float:
    """Spring plus bending energy."""
    s = springs or Springs.from_model(model)
    return s.energy_j(state.x) + (bending_energy_j(model.bending, state.x) if model.has("bending") else 0.0)


def total_energy_j(model, state, springs: Springs | None = None) -> float:
    """Kinetic + elastic + gravitational energy (the air's energy P_o V - K ln V not included)."""
    return kinetic_energy_j(model, state) + elastic_energy_j(model, state, springs) + gravity_energy_j(
        model.mass_kg, model.gravity_m_s2, state.x)


def lifted_area_m2(model, state) -> float:
    """Rest area of the cloth off the object by more than ``contact.lift_gap_m``.

    The gap is interpolated linearly over each triangle and the part of the triangle above the
    threshold is measured exactly, so the area moves smoothly as a rim peels rather than a
    whole cell at a time (a rim point flickering between touching and lifted, or a grid twice
    as fine, changes it by a sliver, not by its cell). Without contact all of it counts.
    """
    total = float(model.area_m2.sum())
    if not model.has("contact"):
        return total
    d, _ = model.collider.query(state.x)
    f = d[model.triangles] - model.lift_gap_m  # (T, 3) each corner's gap above the threshold
    above = f > 0.0
    k = above.sum(axis=1)
    frac = (k == 3).astype(float)
    for c in range(3):
        fa, fb, fc = f[:, c], f[:, (c + 1) % 3], f[:, (c + 2) % 3]
        alone_above, alone_below = (k == 1) & above[:, c], (k == 2) & ~above[:, c]
        # the corner alone on its side cuts off the triangle of sides fa / (fa - fb), fa / (fa - fc)
        corner = fa * fa / np.where(alone_above | alone_below, (fa - fb) * (fa - fc), 1.0)
        frac = np.where(alone_above, corner, np.where(alone_below, 1.0 - corner, frac))
    # the grid's triangles share the cloth's rest area equally (two to a square cell)
    return total * float(frac.sum()) / len(model.triangles)


def contact_area_m2(model, state) -> float:
    """Rest area of the cloth within ``contact.lift_gap_m`` of the object: the rest of :func:`lifted_area_m2`."""
    if not model.has("contact"):
        return 0.0
    return float(model.area_m2.sum()) - lifted_area_m2(model, state)


def pull_height_m(model, state) -> float:
    return float(state.pinch_height_m.mean()) if len(state.pinch_height_m) else 0.0


def pull_force_n(model, state) -> float:
    """Total force the pinches exert on the cloth along their lift direction (N)."""
    if not model.pinches:
        return 0.0
    dirs = np.array([p.direction for p in model.pinches])
    return float((state.pinch_force_n * dirs).sum())


def max_stretch(model, state) -> float:
    """Largest spring strain (0.5 = stretched 50% beyond rest)."""
    d = state.x[model.springs[:, 1]] - state.x[model.springs[:, 0]]
    return float((np.linalg.norm(d, axis=1) / model.rest_length_m - 1.0).max())


def is_finite(state) -> bool:
    return bool(np.isfinite(state.x).all() and np.isfinite(state.v).all())


def sealed(state) -> np.ndarray:
    return state.pocket_sealed if len(state.pocket_sealed) else np.zeros(0, bool)


def gap_volume_m3(model, state) -> float:
    """Gap volume summed over sealed pockets (thesis eq. 3.10)."""
    return float(state.pocket_volume_m3[sealed(state)].sum())


def pocket_pressure_pa(model, state) -> float:
    """The lowest sealed pocket's pressure; atmospheric when none is sealed."""
    s = sealed(state)
    return float(state.pocket_pressure_pa[s].min()) if s.any() else float(model.atmospheric_pressure_pa)


def air_amount_pa_m3(model, state) -> float:
    """Sum of K = P V over the sealed pockets."""
    return float(state.pocket_air_pa_m3[sealed(state)].sum())


def point_pressure_difference_pa(model, state) -> np.ndarray:
    """(N,) P_in - P_o under each point (0 where no sealed pocket is): for colouring."""
    return state.point_dp_pa if len(state.point_dp_pa) else np.zeros(model.n_points)


def pockets(model, state) -> list[dict]:
    """Per pocket: sealed, gap volume, pressure, air amount, number of lifted points."""
    counts = np.bincount(state.pocket_label[state.pocket_label >= 0], minlength=len(state.pocket_volume_m3))
    return [
        {"sealed": bool(state.pocket_sealed[k]), "volume_cm3": float(state.pocket_volume_m3[k] * 1e6),
         "pressure_pa": float(state.pocket_pressure_pa[k]), "air_pa_m3": float(state.pocket_air_pa_m3[k]),
         "points": int(counts[k])}
        for k in range(len(state.pocket_volume_m3))
    ]


def summary(model, state) -> dict:
    """The fields of ``wetcloth run``'s JSON line and time series (SI units, areas in cm^2)."""
    finite = is_finite(state)
    h = heights_m(model, state) if finite else np.array([np.nan])
    lifted = lifted_area_m2(model, state)  # one collider query for both areas
    out = {
        "t_s": round(state.t_s, 9),  # for people: 1.5, not 1.4999999999999996
        "steps": state.steps,
        "n_points": model.n_points,
        "integrator": model.integrator,
        "dt_s": model.dt_s,
        "finite": finite,
        "kinetic_energy_j": kinetic_energy_j(model, state) if finite else None,
        "min_height_m": float(h.min()) if finite else None,
        "max_height_m": float(h.max()) if finite else None,
        "lifted_area_cm2": lifted * 1e4,
        "contact_area_cm2": (float(model.area_m2.sum()) - lifted if model.has("contact") else 0.0) * 1e4,
        "pull_height_m": pull_height_m(model, state),
        "pull_force_n": pull_force_n(model, state) if finite else None,
        "max_stretch_pct": max_stretch(model, state) * 100 if finite else None,
        "max_speed_m_s": float(np.sqrt((state.v * state.v).sum(axis=1)).max()) if finite else None,
        "friction_ratio_max": float(state.friction_ratio_max),
        "pressure_force_work_j": float(state.pressure_force_work_j),
        "air_work_j": float(state.air_work_j),
        "solver_failures": int(state.solver_failures),
    }
    if model.has("air"):
        out.update({
            "gap_volume_cm3": gap_volume_m3(model, state) * 1e6,
            "pocket_pressure_pa": pocket_pressure_pa(model, state),
            "sealed_pockets": int(sealed(state).sum()),
            "air_amount_pa_m3": air_amount_pa_m3(model, state),
        })
    else:
        out.update({"gap_volume_cm3": 0.0, "pocket_pressure_pa": float(model.atmospheric_pressure_pa),
                    "sealed_pockets": 0, "air_amount_pa_m3": 0.0})
    return out
