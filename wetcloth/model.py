"""The model: everything a scene fixes once (topology, rest shape, masses, material, colliders, effects).

A :class:`Model` holds no run-time state, so it can be built, compared and
reused for many runs. :func:`build_model` turns a validated scene dictionary
(:func:`wetcloth.scene.load_scene`) into one; :meth:`Model.initial_state` gives
the state at t = 0.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import cloth
from .colliders import Collider, make_collider
from .forces.adhesion import cohesive_range_m, work_of_adhesion_j_m2
from .scene import DEFAULT_DT_S, DEFAULT_ITERATIONS, DEFAULT_SUBSTEPS, SceneError, SceneWarning
from .state import State


@dataclass(frozen=True, eq=False)
class Pinch:
    """One pull point, a fingertip of radius ``pull.radius_m``: what it holds moves along ``direction``.

    ``pull.grip`` says how it holds the cloth (forces/grip.py):

    * ``"fingertip"`` (the default), a soft fingertip: a stiff zero-length spring
      (``pull.grip_stiffness_n_m``) draws the mean position of the cloth under
      the disk (its square for ``shape = "square"``), sum_i w_i x_i, to where
      the fingertip carries it. The weight w_i of point i is the integral of its
      piecewise-linear shape function over the disk, over the disk's area (they
      sum to 1): the pull is a uniform traction over the same material on every
      grid, and a point the disk only grazes takes a small share of it instead
      of being carried whole. The cloth under the disk is held in the mean, not
      rigidly: it may tilt and sag under it, as under a soft pad.
    * ``"plate"``, a rigid plate bonded to the cloth (a piston, a suction cup):
      the points whose whole cell lies under it are kinematic, and each point
      whose cell it covers in part has its own stiff spring, of the grip
      stiffness times its covered area's share. A share of a few per cent
      already makes that spring far stiffer than the cloth, so the held patch is
      every cell the plate touches, and it follows the grid.

    A pinch of radius 0 holds the nearest points rigidly (kinematic), either way.
    """

    uv: tuple[float, float]
    indices: np.ndarray  # (k,) every point the pinch acts on, rigidly or by its grip
    direction: np.ndarray  # (3,) unit lift direction (the object's normal)
    start_height_m: float  # height of the pinch centre above the surface at t = 0
    grip_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (g,) the points its grip holds
    grip_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (g,) their weights in their group
    grip_groups: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (g,) their group, 0..q-1
    grip_group_k_n_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (q,) each group's spring stiffness
    footprint_m2: float = 0.0  # the cloth area under the fingertip (pi r^2 inside the cloth; 0 for a plate)


@dataclass(frozen=True, eq=False)
class Model:
    scene: dict
    # topology
    n: int
    size_m: float
    spacing_m: float
    uv: np.ndarray  # (N, 2)
    triangles: np.ndarray  # (T, 3)
    edges: np.ndarray  # (E, 2) mesh edges (pocket connectivity)
    boundary: np.ndarray  # (N,) bool, the free edge
    x_start: np.ndarray  # (N, 3) positions at t = 0
    # springs: structural then shear
    springs: np.ndarray  # (S, 2)
    rest_length_m: np.ndarray  # (S,)
    stiffness_n_m: np.ndarray  # (S,)
    damping_n_s_m: np.ndarray  # (S,)
    bending: sp.csr_matrix  # (N, N) scalar stiffness of the linear bending springs
    # per point
    area_m2: np.ndarray  # (N,) rest area per point
    mass_kg: np.ndarray  # (N,)
    drag_n_s_m: np.ndarray  # (N,) air drag coefficient per point
    gravity_m_s2: np.ndarray  # (3,)
    # contact
    collider: Collider
    up: np.ndarray  # (3,) the object's up direction (heights are measured along it)
    ref_point: np.ndarray  # (3,) the surface point under the cloth's start centre
    friction_static: float
    friction_kinetic: float
    touch_gap_m: float
    lift_gap_m: float
    # pull
    pinches: tuple[Pinch, ...]
    pinned: np.ndarray  # (N,) bool: kinematic points (pinches, held edge)
    pull_delay_s: float
    # wet physics
    wetness: float
    adhesion_pa: float  # peak traction t_0 = 2 W / delta of the cohesive law (thesis eq. 3.6)
    capillary_range_m: float  # the cohesive range delta (the film's range, regularised against the spacing)
    seals: bool
    atmospheric_pressure_pa: float
    initial_air_m3: float
    leak_conductance_m3_s_pa: float
    entry_pressure_pa: float
    floor_film_m: float
    rim_opening_m: float
    # solver
    integrator: str
    dt_s: float
    cg_tolerance: float
    cg_max_iterations: int
    max_substeps: int
    substeps: int
    iterations: int
    effects: tuple[str, ...] = field(default=())
    adhesion_work_j_m2: float = 0.0  # W = w gamma (1 + cos theta), the work of adhesion
    film_clamp_pa: float = 0.0  # film suction at contact beyond t_0: friction's normal force only
    film_pressure_pa: float = 0.0  # the film's Laplace suction 2 W / h_c: the clamp's and the rim's seal
    pressure_force: str = "gradient"  # the air's force: the exact volume gradient, or "object_normal"
    seal_rings: int = 1  # contact bands of at most 2 seal_rings points do not seal (air.seal_width_m)
    # The pinches' grip (all pinches together, forces/grip.py): entries (point, group, weight)
    # and, per group, its spring's stiffness and its pinch.
    grip_points: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (G,)
    grip_group: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (G,)
    grip_weight: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (G,) weights, summing to 1 per group
    grip_group_k_n_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (Q,)
    grip_group_pinch: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (Q,)

    @property
    def n_points(self) -> int:
        return self.n * self.n

    def has(self, effect: str) -> bool:
        return effect in self.effects

    def initial_state(self) -> State:
        return State.initial(self)


def _place(collider: Collider, size_m: float, uv: np.ndarray, gap_m: float) -> tuple[np.ndarray, np.ndarray]:
    origin, eu, ev = collider.frame(size_m)
    up = np.cross(eu, ev)
    local = (uv - 0.5) * size_m
    x = origin + local[:, :1] * eu + local[:, 1:] * ev + gap_m * up
    return x, origin


def _dome(x: np.ndarray, tris: np.ndarray, uv: np.ndarray, collider: Collider, volume_m3: float, margin: float,
          lift_gap_m: float, opening_m: float):
    """Raise the cloth inside a margin (``margin`` of its side, in cloth coordinates) as a low dome whose
    gap volume (thesis eq. 3.10, with the rim's ramp as the air model measures it) is ``volume_m3``; the
    margin lies flat on the object and seals it."""
    from .forces.pressure import prism_terms

    def volume(y):
        d, n = collider.query(y)
        return float(prism_terms(y, tris, np.maximum(d, 0.0), n, lift_gap_m, opening_m, opening_m > 0)[1].sum())

    s = np.clip((uv - margin) / (1.0 - 2.0 * margin), 0.0, 1.0)
    shape = np.sin(np.pi * s[:, 0]) * np.sin(np.pi * s[:, 1])
    up = collider.up
    # The volume grows with the dome's height (from zero while the dome is thinner than the rim's
    # film): bracket the height, then regula falsi (Illinois) makes it exact.
    side_m = float(np.sqrt(cloth.point_areas(x, tris).sum()))
    lo, v_lo = 0.0, volume(x) - volume_m3
    hi = volume_m3 / (shape.mean() * side_m**2)  # the mean height times the area
    v_hi = volume(x + hi * shape[:, None] * up) - volume_m3
    for _ in range(60):
        if v_hi >= 0.0:
            break
        lo, v_lo, hi = hi, v_hi, 2.0 * hi
        v_hi = volume(x + hi * shape[:, None] * up) - volume_m3
    side = 0
    for _ in range(200):
        mid = hi - v_hi * (hi - lo) / (v_hi - v_lo)
        v_mid = volume(x + mid * shape[:, None] * up) - volume_m3
        if abs(v_mid) <= 1e-12 * volume_m3:
            hi = mid
            break
        if v_mid > 0.0:
            hi, v_hi = mid, v_mid
            if side == 1:
                v_lo *= 0.5
            side = 1
        else:
            lo, v_lo = mid, v_mid
            if side == -1:
                v_hi *= 0.5
            side = -1
    return x + hi * shape[:, None] * up


def _coverage_m2(points_m: np.ndarray, h: float, size: float, centre_m: np.ndarray, radius_m: float, shape: str,
                 samples: int = 12) -> np.ndarray:
    """(N,) area of each point's cell (the square of side h around it, clipped to the cloth)
    that lies under a fingertip of ``radius_m`` (a disk, or a square of half-side ``radius_m``).

    Measured on ``samples`` x ``samples`` points per cell, only for cells near the fingertip."""
    out = np.zeros(len(points_m))
    reach = np.abs(points_m - centre_m).max(axis=1) <= radius_m + h
    if not reach.any():
        return out
    s = (np.arange(samples) + 0.5) / samples - 0.5
    su, sv = np.meshgrid(s * h, s * h, indexing="xy")
    q = points_m[reach][:, None, :] + np.stack([su.ravel(), sv.ravel()], axis=1)[None]  # (k, S^2, 2)
    on_cloth = ((q >= 0.0) & (q <= size)).all(axis=2)
    off = q - centre_m
    under = (np.abs(off).max(axis=2) <= radius_m) if shape == "square" else ((off * off).sum(axis=2) <= radius_m**2)
    out[reach] = (on_cloth & under).sum(axis=1) * (h * h / samples**2)
    return out


def _fingertip_integrals(n: int, h: float, centre_m: np.ndarray, radius_m: float, shape: str,
                         per_cell: int = 24) -> np.ndarray:
    """(N,) the integral of each point's piecewise-linear shape function phi_i over the fingertip
    (a disk, or a square of half-side ``radius_m``) clipped to the cloth; they sum to its area.

    Cells wholly under the fingertip are integrated exactly (a third of each triangle's area to each
    of its corners); the cells its rim crosses, by the midpoint rule on ``per_cell`` x ``per_cell``
    sub-squares (more where the radius is under a spacing), each counted with the share of it inside
    the rim, with the triangles' own diagonals (:func:`wetcloth.cloth.splits_a_to_e`)."""
    cx, cy = float(centre_m[0]), float(centre_m[1])

    def under(X, Y):
        dx, dy = X - cx, Y - cy
        return (np.maximum(np.abs(dx), np.abs(dy)) <= radius_m) if shape == "square" else (dx * dx + dy * dy <= radius_m**2)

    lo = np.clip(np.floor((np.array([cx, cy]) - radius_m) / h).astype(int), 0, n - 2)
    hi = np.clip(np.floor((np.array([cx, cy]) + radius_m) / h).astype(int), 0, n - 2)
    r, c = np.meshgrid(np.arange(lo[1], hi[1] + 1), np.arange(lo[0], hi[0] + 1), indexing="ij")
    r, c = r.ravel(), c.ravel()
    whole = under((c[:, None] + np.array([0, 1, 0, 1])) * h, (r[:, None] + np.array([0, 0, 1, 1])) * h).all(axis=1)
    # Both shapes are convex: a cell is touched when its point nearest the centre is under the fingertip.
    touched = under(np.clip(cx, c * h, (c + 1) * h), np.clip(cy, r * h, (r + 1) * h)) & ~whole
    out = np.zeros(n * n)
    a = (r * n + c)[whole]
    even = cloth.splits_a_to_e(r, c)[whole]  # triangles abe, aed; otherwise abd, bed
    third = h * h / 6.0
    for sel, shares in ((even, (2, 1, 1, 2)), (~even, (1, 2, 2, 1))):  # triangles at a, b, d, e
        for corner, share in zip((a[sel], a[sel] + 1, a[sel] + n, a[sel] + n + 1), shares):
            np.add.at(out, corner, share * third)
    if touched.any():
        per_cell = max(per_cell, int(np.ceil(per_cell * h / radius_m)))  # sub-squares under radius / per_cell
        s = (np.arange(per_cell) + 0.5) / per_cell
        fx, fy = np.meshgrid(s, s, indexing="xy")
        tc, tr = c[touched][:, None], r[touched][:, None]
        fx, fy = fx.ravel()[None, :] + 0 * tc, fy.ravel()[None, :] + 0 * tc  # (k, S)
        ds = h / per_cell
        # Each sub-square counts with the share of it inside, from its centre's signed distance to the
        # rim (exact for a straight rim): the footprint's area and centroid to second order.
        dx, dy = np.abs((tc + fx) * h - cx), np.abs((tr + fy) * h - cy)
        if shape == "square":
            inside = np.clip((radius_m - dx) / ds + 0.5, 0, 1) * np.clip((radius_m - dy) / ds + 0.5, 0, 1)
        else:
            inside = np.clip((radius_m - np.hypot(dx, dy)) / ds + 0.5, 0, 1)
        ta, ev, zero = tr * n + tc, cloth.splits_a_to_e(tr, tc), np.zeros_like(fx)
        W = np.zeros(fx.shape + (4,))
        for sel, w in (
                (ev & (fx >= fy), (1 - fx, fx - fy, zero, fy)),  # triangle a, b, e
                (ev & (fx < fy), (1 - fy, zero, fy - fx, fx)),  # a, e, d
                (~ev & (fx + fy <= 1), (1 - fx - fy, fx, fy, zero)),  # a, b, d
                (~ev & (fx + fy > 1), (zero, 1 - fy, 1 - fx, fx + fy - 1))):  # b, e, d
            W[sel] = np.stack(w, axis=-1)[sel]
        W *= (inside * ds * ds)[..., None]
        idx = np.broadcast_to(np.stack([ta, ta + 1, ta + n, ta + n + 1], axis=-1), W.shape)  # a, b, d, e
        out += np.bincount(idx.ravel(), weights=W.ravel(), minlength=n * n)
    return out


def _entry_pressure_pa(given, film_pa: float, seals: bool, film_m: float, wetness: float, work: float) -> float:
    """The rim's entry pressure: the film's Laplace suction, or a measured value that the film can hold.

    One film sets both the clamp that holds the rim (friction's normal force) and the suction its
    menisci seal, so a finite entry pressure above the film's suction is refused; an infinite one,
    the thesis's idealised seal, runs with a warning."""
    if not seals:
        return math.inf
    if given == "film":
        return film_pa
    if given > film_pa * (1.0 + 1e-9):
        if math.isinf(given):
            warnings.warn(SceneWarning(
                f"air.entry_pressure_pa = inf seals any suction, but the film (wet.capillary_range_m = {film_m:g} m at "
                f"cloth.wetness = {wetness:g}) clamps the rim with only {film_pa:.0f} Pa: the thesis's idealised seal, "
                "whose rim may slide under a strong vacuum ('film' takes the film's own seal)"), stacklevel=3)
        else:
            raise SceneError(
                f"air.entry_pressure_pa = {given:g} seals more suction than the film can hold: wet.capillary_range_m = "
                f"{film_m:g} m at cloth.wetness = {wetness:g} clamps the rim with {film_pa:.0f} Pa (2 W / h_c); give at "
                f"most {film_pa:.0f}, 'film', or a thinner film (wet.capillary_range_m <= {2.0 * work / given:.3g})")
    return float(given)


def build_model(scene: dict, x_start: np.ndarray | None = None) -> Model:
    """Build the immutable model of a validated scene dictionary (``x_start``: the cloth's positions at
    t = 0 instead of the scene's, e.g. a settled dome: wetcloth.start)."""
    cl, wet, obj, air, con, pull, sol = (scene[k] for k in ("cloth", "wet", "object", "air", "contact", "pull", "solver"))
    n = cl["resolution"]
    size = cl["size_m"]
    h = size / (n - 1)
    w = cl["wetness"]

    collider = make_collider(obj, scene.get("_dir", "."))
    uv = cloth.grid_uv(n)
    x, origin = _place(collider, size, uv, cl["start_gap_m"])
    tris = cloth.triangles(n)
    area = cloth.point_areas(x, tris)

    seals = w >= wet["sealing_threshold"] and w > 0 and obj["kind"] != "none"
    if air["initial_volume_cm3"] > 0:
        if obj["kind"] == "none":
            raise SceneError(f"air.initial_volume_cm3 = {air['initial_volume_cm3']!r} needs an object to trap air against "
                             "(object.kind = 'none')")
        margin = max(air["dome_margin_m"], 2.0 * h) / size  # at least two grid spacings
        if x_start is None:
            # The cloth starts as a low dome over that much air inside a flat margin that seals it. A cloth
            # too dry to seal (below wet.sealing_threshold) lets it escape: the dome just falls.
            x = _dome(x, tris, uv, collider, air["initial_volume_cm3"] * 1e-6, margin, con["lift_gap_m"],
                      air["rim_opening_m"] if air["pressure_force"] == "gradient" else 0.0)
    if x_start is not None:
        x = np.array(x_start, float)

    struct = cloth.structural_springs(n)
    shear = cloth.shear_springs(n)
    springs = np.vstack([struct, shear])
    rest = np.concatenate([np.full(len(struct), h), np.full(len(shear), h * np.sqrt(2.0))])
    # A structural spring of constant k along a grid line gives a membrane of
    # stretch stiffness k (N/m) whatever the spacing: W/h springs in parallel,
    # each stretched by h * strain. The same holds for the diagonals.
    k = np.concatenate([np.full(len(struct), cl["stretch_stiffness_n_m"]), np.full(len(shear), cl["shear_stiffness_n_m"])])
    bending_nm = cl["bending_rigidity_nm"] * (1.0 - w * (1.0 - wet["bending_wet_factor"]))
    mass = cl["areal_density_kg_m2"] * (1.0 + w * wet["uptake"]) * area  # thesis eq. 3.3

    pinches = []
    pinned = np.zeros(n * n, bool)
    up = collider.up
    # Heights are measured along `up` from the surface under the cloth's start centre.
    ref_point = origin + (cl["start_gap_m"] * up if obj["kind"] == "none" else 0.0)
    held = np.zeros(n * n, bool)
    # Each point's cell, the square of side h around it clipped to the cloth: a plate holds a
    # whole cell under it rigidly.
    lo, hi = np.clip(uv * size - h / 2, 0.0, size), np.clip(uv * size + h / 2, 0.0, size)
    cell = np.prod(hi - lo, axis=1)
    k_grip = pull["grip_stiffness_n_m"]
    for u, v in pull["points"]:
        centre_uv = np.array([u, v]) * size
        rigid = grip = np.zeros(0, np.int64)
        weight, groups, group_k, area_m2 = np.zeros(0), np.zeros(0, np.int64), np.zeros(0), 0.0
        if pull["radius_m"] > 0 and pull["grip"] == "fingertip":
            # One traction over the footprint: its mean, weighted by the shape functions' integrals.
            integral = _fingertip_integrals(n, h, centre_uv, pull["radius_m"], pull["shape"])
            grip = np.flatnonzero(integral > 1e-12 * integral.max())
            area_m2 = float(integral[grip].sum())
            weight = integral[grip] / area_m2
            groups, group_k = np.zeros(len(grip), np.int64), np.array([k_grip])
        elif pull["radius_m"] > 0:
            covered = _coverage_m2(uv * size, h, size, centre_uv, pull["radius_m"], pull["shape"])
            rigid = np.flatnonzero(covered >= cell * (1 - 1e-9))
            grip = np.flatnonzero((covered > 0) & (covered < cell * (1 - 1e-9)))
            weight, groups = np.ones(len(grip)), np.arange(len(grip))
            group_k = k_grip * covered[grip] / max(float(covered.sum()), 1e-300)
        if len(rigid) + len(grip) == 0:
            # A pinch of radius 0 (or a plate between grid points): the nearest points, held
            # rigidly, all of them when several tie (a centre pinch grabs the four around it).
            dist = np.linalg.norm(uv * size - centre_uv, axis=1)
            rigid = np.flatnonzero(dist <= dist.min() * (1 + 1e-9) + 1e-12)
        idx = np.union1d(rigid, grip)
        if held[idx].any():
            raise SceneError(f"pull.points: the pinch at [{u}, {v}] overlaps another pinch; move it or reduce pull.radius_m")
        held[idx] = True
        pinned[rigid] = True
        centre = _place(collider, size, np.array([[u, v]]), cl["start_gap_m"])[0][0]
        on_cloth = weight @ x[grip] if pull["grip"] == "fingertip" and len(grip) else x[idx].mean(axis=0)
        centre = centre + (on_cloth - centre) @ up * up  # on the cloth (the dome lifts it)
        start_h = float((centre - ref_point) @ up) if obj["kind"] == "none" else float(collider.query(centre[None])[0][0])
        pinches.append(Pinch((u, v), idx, up.copy(), start_h, grip, weight, groups, group_k, area_m2))
    boundary = cloth.boundary_mask(n)
    if pull["hold_edge"]:
        if (held & boundary).any():
            raise SceneError("pull.hold_edge = true: a pinch grabs the free edge too; move it inwards")
        pinned |= boundary

    mu_s = cl["friction_static"] + w * (wet["friction_static"] - cl["friction_static"])
    mu_k = cl["friction_kinetic"] + w * (wet["friction_kinetic"] - cl["friction_kinetic"])
    # The film's work of adhesion (Young-Dupre), spread over a cohesive range regularised
    # against the spacing (see forces/adhesion.py); friction sees the film's full suction.
    work = work_of_adhesion_j_m2(w, wet["surface_tension_n_m"], wet["contact_angle_deg"])
    delta = cohesive_range_m(wet["capillary_range_m"], wet["adhesion_range_cells"], h)
    adhesion_pa = 2.0 * work / delta
    film_pa = 2.0 * work / wet["capillary_range_m"]
    clamp_pa = max(film_pa - adhesion_pa, 0.0)
    entry_pa = _entry_pressure_pa(air["entry_pressure_pa"], film_pa, seals, wet["capillary_range_m"], w, work)
    # Contact bands up to air.seal_width_m wide, and never under two points, do not seal.
    seal_rings = max(1, int(np.ceil(air["seal_width_m"] / (2.0 * h) - 1e-9)))

    has_object = obj["kind"] != "none"
    effects = ["gravity", "springs"]
    grip_points = np.concatenate([p.grip_indices for p in pinches]).astype(np.int64) if pinches else np.zeros(0, np.int64)
    group_offset = np.cumsum([0] + [len(p.grip_group_k_n_m) for p in pinches])[:-1]
    if len(grip_points):
        effects.append("grip")
    if bending_nm > 0 and n >= 3:
        effects.append("bending")
    if cl["damping_s"] > 0:
        effects.append("damping")
    if cl["air_drag_kg_m2_s"] > 0:
        effects.append("drag")
    if has_object:
        effects += ["contact", "friction"]
        if adhesion_pa > 0:
            effects.append("adhesion")
        if seals:
            effects.append("air")
    integrator = sol["integrator"]
    dt = sol["dt_s"] or DEFAULT_DT_S[integrator]

    def frozen(a):
        a = np.ascontiguousarray(a)
        a.flags.writeable = False
        return a

    return Model(
        scene=scene,
        n=n,
        size_m=size,
        spacing_m=h,
        uv=frozen(uv),
        triangles=frozen(tris),
        edges=frozen(cloth.mesh_edges(tris)),
        boundary=frozen(boundary),
        x_start=frozen(x),
        springs=frozen(springs),
        rest_length_m=frozen(rest),
        stiffness_n_m=frozen(k),
        damping_n_s_m=frozen(cl["damping_s"] * k),
        bending=cloth.bending_matrix(n, h, bending_nm),
        area_m2=frozen(area),
        mass_kg=frozen(mass),
        drag_n_s_m=frozen(cl["air_drag_kg_m2_s"] * area),
        gravity_m_s2=frozen(np.array([0.0, 0.0, -sol["gravity_m_s2"]])),
        collider=collider,
        up=frozen(up.copy()),
        ref_point=frozen(np.asarray(ref_point, float)),
        friction_static=mu_s,
        friction_kinetic=mu_k,
        touch_gap_m=con["touch_gap_m"],
        lift_gap_m=con["lift_gap_m"],
        pinches=tuple(pinches),
        pinned=frozen(pinned),
        pull_delay_s=pull["delay_s"],
        wetness=w,
        adhesion_pa=float(adhesion_pa),
        capillary_range_m=delta,
        seals=seals,
        atmospheric_pressure_pa=air["atmospheric_pressure_pa"],
        initial_air_m3=air["initial_volume_cm3"] * 1e-6,
        leak_conductance_m3_s_pa=air["leak_conductance"],
        entry_pressure_pa=entry_pa,
        floor_film_m=air["floor_film_m"],
        rim_opening_m=air["rim_opening_m"],
        integrator=integrator,
        dt_s=dt,
        cg_tolerance=sol["cg_tolerance"],
        cg_max_iterations=sol["cg_max_iterations"],
        max_substeps=sol["max_substeps"],
        substeps=sol["substeps"] or DEFAULT_SUBSTEPS.get(integrator, 1),
        iterations=sol["iterations"] or DEFAULT_ITERATIONS.get(integrator, 1),
        effects=tuple(effects),
        adhesion_work_j_m2=float(work),
        film_clamp_pa=float(clamp_pa),
        film_pressure_pa=float(film_pa),
        pressure_force=air["pressure_force"],
        seal_rings=seal_rings,
        grip_points=frozen(grip_points),
        grip_group=frozen(np.concatenate([p.grip_groups + offset for p, offset in zip(pinches, group_offset)])
                          .astype(np.int64) if pinches else np.zeros(0, np.int64)),
        grip_weight=frozen(np.concatenate([p.grip_weights for p in pinches]) if pinches else np.zeros(0)),
        grip_group_k_n_m=frozen(np.concatenate([p.grip_group_k_n_m for p in pinches]) if pinches else np.zeros(0)),
        grip_group_pinch=frozen(np.concatenate([np.full(len(p.grip_group_k_n_m), k) for k, p in enumerate(pinches)])
                                .astype(np.int64) if pinches else np.zeros(0, np.int64)),
    )
