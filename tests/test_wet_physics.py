"""Wet physics: adhesion, sealed air pockets under Boyle's law, entry pressure, leakage."""

import math

import numpy as np
import pytest

from wetcloth import observables
from wetcloth.forces import _pocket_kernels

from conftest import assert_corner_bounded, cloth_over_table, INTEGRATORS, make_sim, pocket_volume_from_mesh

P_O = 101325.0
G = 9.8


def test_boyle_pv_equals_k_in_every_sealed_pocket_at_every_step():
    """Boyle (thesis eq. 3.8): with no leak, every sealed pocket has P V = K at every step, V computed
    here from the mesh (relative tolerance 1e-9), and the air K = P_o V0 of the 400 cm^3 pocket is
    conserved while the cloth is lifted and the pocket changes shape (relative 1e-9)."""
    sim = make_sim("thesis_one_pinch_400cm3", cloth__resolution=12, pull__speed_m_s=0.2, solver__integrator="implicit")
    K0 = observables.air_amount_pa_m3(sim.model, sim.state)
    assert K0 == pytest.approx(P_O * 400e-6, rel=1e-9)
    tris = np.asarray(sim.model.triangles)
    volumes = []
    for _ in range(150):
        sim.step()
        st = sim.state
        for k in np.flatnonzero(st.pocket_sealed):
            V = pocket_volume_from_mesh(st.x, tris, st.pocket_label, k)
            floor = sim.model.floor_film_m * 1e-3  # any pocket here is far above its volume floor
            assert V > floor
            assert st.pocket_pressure_pa[k] * V == pytest.approx(st.pocket_air_pa_m3[k], rel=1e-9)
        assert st.pocket_sealed.sum() == 1
        assert observables.air_amount_pa_m3(sim.model, st) == pytest.approx(K0, rel=1e-9)
        volumes.append(observables.gap_volume_m3(sim.model, st))
    assert np.ptp(volumes) > 1e-7  # the volume really changed (by more than 0.1 cm^3)


RIM_PATCH = [r * 12 + c for r in (5, 6, 7) for c in (5, 6, 7)]  # a 3 x 3 patch at the centre of a 12 x 12 grid
RIM_POINT = 6 * 12 + 8  # beside the patch's middle row


def _rim_sweep(opening_m, gaps_m):
    """A flat cloth on the table (resolution 12, the default scene's cap, the film's entry pressure) with ``RIM_PATCH``
    lifted 1 cm over a pocket held at the cap; ``RIM_POINT`` is raised through ``gaps_m`` in turn.
    Returns the model and, per gap, the total pressure force along the normal, the point's own
    force and its rim stiffness."""
    from wetcloth.forces.contact import update_touching

    sim = make_sim("one_pinch", cloth__resolution=12, air__rim_opening_m=opening_m)
    m, st, air = sim.model, sim.state, sim.solver.forces.air
    x = st.x.copy()
    x[:, 2] = 0.0
    x[RIM_PATCH, 2] = 0.01
    st.touching[:] = True
    out = []
    for g in gaps_m:
        x[RIM_POINT, 2] = g
        d, n = m.collider.query(x)
        update_touching(st.touching, d, m.touch_gap_m, m.lift_gap_m)
        st.pocket_air_pa_m3 = st.pocket_air_pa_m3 * 0.0  # no air: the cap lets in P_o - 5 kPa's worth
        air.update(st, x, d, n, 0.0)
        assert st.pocket_pressure_pa == pytest.approx([P_O - m.entry_pressure_pa], rel=1e-12)
        k = dict(zip(air.rim_points.tolist(), air.rim_k.tolist())).get(RIM_POINT, 0.0)
        out.append((float(air.force[:, 2].sum()), float(air.force[RIM_POINT, 2]), k))
    return m, np.array(out)


def test_rim_suction_grows_continuously_with_the_gap():
    """The pocket's suction on its rim (forces/pressure.py, air.rim_opening_m): a rim triangle's share of
    its prism grows with its corners' rise through the opening by a smootherstep, so the force is
    continuous and so is its derivative. Raising a point beside a lifted patch in steps of delta = 10 um
    changes the total pressure force by at most the ramp's slope times delta: on each of the point's six
    triangles dP A_T (2 s'/3 + gbar s'') delta, with s' <= 15/8 / opening and s'' <= (10 / sqrt 3) /
    opening^2 the smootherstep's largest slope and curvature and gbar <= (lift gap + opening) / 3 the
    triangle's mean gap on the ramp; and ten times less in steps ten times smaller. The law without the
    ramp (opening 0) jumps by at least a whole triangle's load as the point lifts, whatever the step. Past the opening the
    force is dP times the projected area of every triangle with a lifted corner (relative 1e-9); where
    the ramp's curvature is positive (the first half of the opening) the point's rim stiffness, which
    implicit Euler takes into its matrix, is the derivative of its own force, -dF/dz (central
    difference, relative 1e-6)."""
    step, opening = 1e-5, 5e-4
    gaps = np.arange(0.0, 2.5e-3, step)
    m, smooth = _rim_sweep(opening, gaps)
    dp, h = -m.entry_pressure_pa, m.size_m / 11
    tri_load = abs(dp) * h * h / 2
    slope = 6 * tri_load * (2 * 15 / 8 / opening / 3 + (m.lift_gap_m + opening) / 3 * 10 / math.sqrt(3) / opening**2)
    assert np.abs(np.diff(smooth[:, 0])).max() <= slope * step
    _, fine = _rim_sweep(opening, np.arange(6e-4, 7e-4, step / 10))  # where the ramp is steepest
    assert np.abs(np.diff(fine[:, 0])).max() <= slope * step / 10
    _, switched = _rim_sweep(0.0, gaps)
    assert np.abs(np.diff(switched[:, 0])).max() >= tri_load * (1 - 1e-9)
    tris = np.asarray(m.triangles)
    loaded = np.isin(tris, RIM_PATCH + [RIM_POINT]).any(axis=1).sum()
    for run in (smooth, switched):
        assert run[-1, 0] == pytest.approx(dp * loaded * h * h / 2, rel=1e-9)
    eps = 1e-7
    for g0 in (m.lift_gap_m + 0.2 * opening, m.lift_gap_m + 0.4 * opening):
        _, mid = _rim_sweep(opening, [g0 - eps, g0, g0 + eps])
        assert mid[1, 2] > 0 and mid[1, 2] == pytest.approx(-(mid[2, 1] - mid[0, 1]) / (2 * eps), rel=1e-6)


@pytest.mark.parametrize("motion", ["normal", "in_plane", "random"])
def test_pressure_force_does_the_work_of_the_air(motion):
    """Work of the air (isothermal ideal gas), its energy E = P_o V - K ln V a potential: moving the cloth
    by delta, the pressure force does the work (P - P_o) dV that the pocket's air does on it, dV the
    change of the pocket's gap volume (central difference; relative 1e-6), so the force cannot feed a
    motion of the cloth. A cone-shaped tent 3 cm high and 10 cm in radius over a pocket at the 5 kPa
    cap, resolution 12; delta moves the points off the table (by more than 0.1 mm, on and past the rim's
    ramp) 0.1 um in random directions: along the object's normal, in its plane, or both."""
    from wetcloth.forces.contact import update_touching

    def cone(u, v):
        return np.maximum(0.03 * (1.0 - 0.3 * np.hypot(u - 0.5, v - 0.5) / 0.1), 0.0)

    sim = cloth_over_table(12, cone, "one_pinch")
    m, st, air = sim.model, sim.state, sim.solver.forces.air
    x = st.x.copy()
    r_uv = np.hypot(*(np.asarray(m.uv) - 0.5).T)
    rim = (x[:, 2] <= 0) & (r_uv < 0.45)  # the flat cloth next to the cone's foot: put some of it on the ramp
    x[:, 2] += np.where(rim, np.random.default_rng(5).uniform(0.0, 1.5e-3, len(x)), 0.0)
    d, n = m.collider.query(x)
    update_touching(st.touching, d, m.touch_gap_m, m.lift_gap_m)
    st.pocket_air_pa_m3 = st.pocket_air_pa_m3 * 0.0  # the cap lets in P_o - p_entry's worth
    air.update(st, x, d, n, 0.0)
    assert len(st.pocket_sealed) == 1 and st.pocket_sealed[0]
    dp = float(st.pocket_pressure_pa[0]) - P_O
    force = air.force.copy()
    moved = d > 1e-4
    delta = np.random.default_rng(6).normal(size=x.shape) * 1e-7 * moved[:, None]
    normal = (delta * n).sum(axis=1)[:, None] * n
    delta = {"normal": normal, "in_plane": delta - normal, "random": delta}[motion]

    def volume(y):
        return float(air.evaluate(st, y, *m.collider.query(y))[1][0])

    air_work = dp * (volume(x + delta) - volume(x - delta)) / 2.0
    assert abs(air_work) > 1e-14  # the motion changes the volume
    assert float((force * delta).sum()) == pytest.approx(air_work, rel=1e-6)


def test_the_air_force_does_no_work_round_a_closed_loop():
    """A conservative force does no net work round a closed path: carrying the cone tent's points round
    a loop of 40 straight pieces (in the plane and out of it, 0.5 mm across) at fixed air K, the pressure
    force's work (trapezoidal on each piece, 16 sub-pieces) sums to zero within 1e-6 of the work of one
    way round; the object-normal reading (air.pressure_force = "object_normal") does not."""
    from wetcloth.forces.contact import update_touching

    def cone(u, v):
        return np.maximum(0.03 * (1.0 - 0.3 * np.hypot(u - 0.5, v - 0.5) / 0.1), 0.0)

    out = {}
    for reading in ("gradient", "object_normal"):
        sim = cloth_over_table(12, cone, "one_pinch")
        m, st = sim.model, sim.state
        sim_r = make_sim("one_pinch", cloth__resolution=12, air__pressure_force=reading, solver__integrator="implicit")
        air = sim_r.solver.forces.air
        x = st.x.copy()
        d, n = m.collider.query(x)
        update_touching(st.touching, d, m.touch_gap_m, m.lift_gap_m)
        st.pocket_air_pa_m3 = st.pocket_air_pa_m3 * 0.0
        air.update(st, x, d, n, 0.0)
        st.pocket_air_pa_m3 = st.pocket_pressure_pa * st.pocket_volume_m3 * 0.999  # just inside Boyle's law
        moved = (d > 5e-3)[:, None]
        rng = np.random.default_rng(3)
        a, b = rng.normal(size=x.shape) * moved, rng.normal(size=x.shape) * moved
        a *= 5e-4 / np.abs(a).max()
        b *= 5e-4 / np.abs(b).max()
        angles = np.linspace(0.0, 2 * np.pi, 41)
        path = [x + np.cos(t) * a + np.sin(t) * b - a for t in angles]
        loop = half = 0.0
        for k in range(40):
            piece = 0.0
            for j in range(16):
                y0 = path[k] + (path[k + 1] - path[k]) * j / 16
                y1 = path[k] + (path[k + 1] - path[k]) * (j + 1) / 16
                f0, f1 = (air.evaluate(st, y, *m.collider.query(y))[0] for y in (y0, y1))
                piece += 0.5 * float(((f0 + f1) * (y1 - y0)).sum())
            loop += piece
            half += abs(piece)
        out[reading] = (loop, half)
    loop, scale = out["gradient"]
    assert abs(loop) <= 1e-6 * scale
    loop, scale = out["object_normal"]
    assert abs(loop) > 1e-4 * scale


def _piston(v0_cm3, integrator, lift_m=0.005, **extra):
    """Sealed piston: the rim held on the table, every interior point lifted as one rigid piece."""
    n = 12
    size = 0.30
    h = size / (n - 1)
    sim = make_sim(None, cloth__resolution=n, cloth__wetness=1.0, cloth__stretch_stiffness_n_m=1e-3,
                   cloth__shear_stiffness_n_m=0.0, cloth__bending_rigidity_nm=0.0, air__initial_volume_cm3=v0_cm3,
                   pull__points=[[0.5, 0.5]], pull__shape="square", pull__radius_m=size / 2 - h / 2, pull__grip="plate",
                   pull__hold_edge=True, pull__speed_m_s=0.05, solver__integrator=integrator,
                   air__entry_pressure_pa=math.inf, air__dome_margin_m=h, air__rim_opening_m=0.0, **extra)
    pinch = sim.model.pinches[0]
    assert len(pinch.indices) == (n - 2) ** 2
    sim.control.pull_height_m = pinch.start_height_m + lift_m
    return sim


def _piston_area_m2(model) -> float:
    """Area the piston sweeps: each triangle's area projected on the table times the share of its
    corners that are lifted (the prism volume is linear in the corner heights)."""
    x, t = np.asarray(model.x_start), np.asarray(model.triangles)
    area = 0.5 * np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])[:, 2]
    lifted = ~np.asarray(model.boundary)
    return float((area * lifted[t].sum(axis=1) / 3.0).sum())


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("v0_cm3", [0.0, 100.0, 400.0])
def test_sealed_piston_pull_force(v0_cm3, integrator):
    """The force to lift a sealed patch: a rim held on the table and an interior lifted rigidly by
    h = 5 mm trap V0 + A h; the pull equals A (P_o - P_o V0 / (V0 + A h)) plus the weight, within
    0.5% (the springs are made negligibly soft: 1e-3 N/m)."""
    lift = 0.005
    sim = _piston(v0_cm3, integrator, lift)
    sim.advance(lift / 0.05 + 0.05, record=False)
    A = _piston_area_m2(sim.model)
    V0 = v0_cm3 * 1e-6
    P = P_O * V0 / (V0 + A * lift)
    weight = float(np.asarray(sim.model.mass_kg)[sim.model.pinches[0].indices].sum()) * G
    assert observables.gap_volume_m3(sim.model, sim.state) == pytest.approx(V0 + A * lift, rel=1e-6)
    assert observables.pocket_pressure_pa(sim.model, sim.state) == pytest.approx(P, rel=1e-6, abs=1e-6)
    assert observables.pull_force_n(sim.model, sim.state) == pytest.approx(A * (P_O - P) + weight, rel=0.005)


def test_leak_relaxes_pressure_monotonically_toward_atmosphere():
    """Leakage dK/dt = P_o C (P_o - P): in a rigid sealed piston (fixed V) the pressure rises
    monotonically toward P_o as P_o - (P_o - P_1) exp(-P_o C t / V), within 2%."""
    C = 2e-10
    sim = _piston(100.0, "implicit", 0.005, air__leak_conductance=C)
    sim.advance(0.11, record=False)  # lifted and held
    V = observables.gap_volume_m3(sim.model, sim.state)
    p1, t1 = observables.pocket_pressure_pa(sim.model, sim.state), sim.state.t_s
    pressures = []
    for _ in range(100):
        sim.advance(0.005, record=False)
        pressures.append(observables.pocket_pressure_pa(sim.model, sim.state))
    assert np.all(np.diff(pressures) > 0)
    t = sim.state.t_s - t1
    expected = P_O - (P_O - p1) * math.exp(-P_O * C * t / V)
    assert P_O - pressures[-1] == pytest.approx(P_O - expected, rel=0.02)
    assert pressures[-1] < P_O


def _centre_pull(**kw):
    sim = make_sim("thesis_one_pinch_0cm3", cloth__resolution=20, pull__speed_m_s=0.1, **kw)
    sim.advance(0.5 + 0.15, record=False)
    assert sim.finite
    return sim.summary()


def test_thesis_claims_at_five_cm_centre_pull():
    """Thesis ch. 4, sealed model, 5 cm centre pull: the lifted area is largest dry, smaller wet with
    400 cm^3, smallest wet with 0 cm^3; the pocket pressure is lowest and the pull force largest
    with 0 cm^3 (the 400 cm^3 pocket is still sealed)."""
    dry = _centre_pull(cloth__wetness=0.0)
    air = _centre_pull(air__initial_volume_cm3=400.0)
    vac = _centre_pull()
    assert air["sealed_pockets"] >= 1 and vac["sealed_pockets"] >= 1
    assert dry["lifted_area_cm2"] > air["lifted_area_cm2"] > vac["lifted_area_cm2"]
    assert vac["pocket_pressure_pa"] < air["pocket_pressure_pa"]
    assert vac["pocket_pressure_pa"] < 0.1 * P_O  # a near vacuum
    assert vac["pull_force_n"] > air["pull_force_n"] > dry["pull_force_n"]


def test_entry_pressure_caps_suction_and_lowers_the_pull():
    """Capillary entry pressure: with the film's p_entry = 2 W / h_c (5.76 kPa for a soaked cloth and
    a 50 um film), P_o - P stays at or below it (relative 1e-9) at every step, and the pull force is
    below half the sealed model's (the thesis's inf, whose full vacuum the rim holds at 5 cm)."""
    sealed = _centre_pull()
    sim = make_sim("real_one_pinch_0cm3", cloth__resolution=20, pull__speed_m_s=0.1)
    wet = sim.model.scene["wet"]
    p_entry = 2.0 * 1.0 * wet["surface_tension_n_m"] * 2.0 / wet["capillary_range_m"]  # 2 W / h_c, theta = 0
    assert sim.model.entry_pressure_pa == pytest.approx(p_entry, rel=1e-12)
    suction = []
    for _ in range(round(0.65 / sim.model.dt_s)):
        sim.step()
        suction.append(P_O - observables.pocket_pressure_pa(sim.model, sim.state))
        assert suction[-1] <= p_entry * (1 + 1e-9)
    capped = sim.summary()
    assert capped["sealed_pockets"] >= 1
    assert max(suction) == pytest.approx(p_entry, rel=1e-6)  # the cap was reached: air broke in
    assert capped["pull_force_n"] < 0.5 * sealed["pull_force_n"]


def test_corner_pull_opens_the_pocket():
    """A pocket that reaches a lifted point on the free edge is open: pulling a corner of a soaked
    cloth up 3 cm leaves no sealed pocket under it and atmospheric pressure."""
    sim = make_sim("thesis_one_pinch_0cm3", cloth__resolution=16, pull__points=[[0.0, 0.0]], pull__height_m=0.03,
                   pull__speed_m_s=0.1)
    sim.advance(0.5, record=False)
    s = sim.summary()
    assert s["lifted_area_cm2"] > 5.0
    assert s["sealed_pockets"] == 0
    assert s["pocket_pressure_pa"] == P_O


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_wet_cloth_clings_to_a_vertical_wall_and_dry_slides(integrator):
    """Adhesion (thesis eq. 3.6) adds to the normal force: on a vertical wall a soaked cloth moves
    less than 1 mm in 1 s; a dry one (no normal force, no friction) falls at g, over 4 m in 1 s... the
    distance is g t^2 / 2 within 2%."""
    wet = make_sim("wall_wet", cloth__resolution=10, solver__integrator=integrator)
    dry = make_sim("wall_dry", cloth__resolution=10, cloth__air_drag_kg_m2_s=0.0, solver__integrator=integrator)
    for sim in (wet, dry):
        sim.advance(1.0, record=False)
    move = lambda s: float(np.abs(s.state.x - s.model.x_start).max())
    assert move(wet) < 1e-3
    assert move(dry) == pytest.approx(0.5 * G * dry.state.t_s**2, rel=0.02)


def test_dry_scene_models_no_adhesion_and_no_air():
    """Only the physics a scene needs: a dry scene's active effects exclude adhesion and air, a wet
    one includes both."""
    dry = make_sim("dry_one_pinch", cloth__resolution=6).model
    wet = make_sim("thesis_one_pinch_0cm3", cloth__resolution=6).model
    assert "adhesion" not in dry.effects and "air" not in dry.effects
    assert {"adhesion", "air"} <= set(wet.effects)
    assert make_sim("dry_one_pinch", cloth__resolution=6).solver.forces.air is None


CORNERS = [(w, a, h) for w in (0.0, 1.0) for a in (0.0, 2000.0) for h in (0.0, 0.30)]


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("wetness,air_cm3,height_m", CORNERS)
def test_parameter_box_corners_stay_finite_and_bounded(wetness, air_cm3, height_m, integrator):
    """Stability at the extremes (resolution 10): every corner of wetness {0, 1} x trapped air
    {0, 2000 cm^3} x pull height {0, 0.30 m} stays finite, inside the table by less than 1 mm,
    below 1 m, and the pinch reaches its height."""
    _box_corner(10, wetness, air_cm3, height_m, integrator, speed_m_s=1.0, seconds=0.6)


# In the quick suite every integrator runs the tallest pulls wet and dry; the most air squeezed flat runs
# with the default integrator only: settling a 2000 cm^3 dome at 50 x 50 before t = 0 takes about two
# minutes whatever integrator follows, so the other integrators' runs of it are in the slow box below.
FINE_CORNERS = [(1.0, 0.0, 0.30), (0.0, 0.0, 0.30)]
FINE_CORNERS_DEFAULT_ONLY = [(1.0, 2000.0, 0.0)]
# Symplectic Euler's step follows the stiffness by construction (the explicit bound), and 50 x 50 costs
# it tens of thousands of substeps: in the quick suite it runs the wet extreme, full vacuum pulled tall.
SYMPLECTIC_FINE = {(1.0, 0.0, 0.30)}


@pytest.mark.parametrize("wetness,air_cm3,height_m,integrator",
                         [(*c, i) for c in FINE_CORNERS for i in INTEGRATORS if i != "symplectic" or c in SYMPLECTIC_FINE]
                         + [(*c, "newton") for c in FINE_CORNERS_DEFAULT_ONLY])
def test_parameter_box_at_the_finest_grid(wetness, air_cm3, height_m, integrator):
    """Stability at the finest grid (50 x 50, the thesis's 2500 points): the harshest corners (the
    tallest pull wet and dry, the most trapped air squeezed flat) stay finite and bounded while
    the pinch rises at 3 m/s to its height. The whole box (8 corners, every integrator)
    at 50 x 50 runs with `pytest -m slow`."""
    _box_corner(50, wetness, air_cm3, height_m, integrator, speed_m_s=3.0, seconds=0.15)


@pytest.mark.slow
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("wetness,air_cm3,height_m", CORNERS)
def test_parameter_box_corners_at_the_finest_grid_full(wetness, air_cm3, height_m, integrator):
    """Every corner of the parameter box at 50 x 50 stays finite and bounded."""
    _box_corner(50, wetness, air_cm3, height_m, integrator, speed_m_s=1.0, seconds=0.5)


def _box_corner(resolution, wetness, air_cm3, height_m, integrator, speed_m_s, seconds):
    sim = make_sim("thesis_one_pinch_0cm3", cloth__resolution=resolution, cloth__wetness=wetness,
                   air__initial_volume_cm3=air_cm3, pull__height_m=height_m, pull__speed_m_s=speed_m_s,
                   solver__integrator=integrator)
    sim.advance(seconds, record=False)
    assert_corner_bounded(sim.summary(), height_m)


@pytest.mark.parametrize("v0_cm3", [20.0, 400.0])
def test_initial_dome_holds_exactly_the_trapped_air(v0_cm3):
    """air.initial_volume_cm3 = V0 traps K = P_o V0 (relative 1e-9) in one sealed pocket under a dome
    inside a flat sealing margin, settled before t = 0 (wetcloth.start): its volume is V0 to within
    0.1% (the air pressed by the cloth's weight, P - P_o under 0.2 kPa), and the settled cloth is at
    rest: a step moves no point further than the newton integrator's tolerance. (20 cm^3 is a dome
    about 1.4 mm high over the 30 cm cloth, just above the rim's film and its ramp: air spread thinner
    than the film's 0.5 mm is the film's water in this model.)"""
    rel_volume = 1e-3
    sim = make_sim("thesis_one_pinch_400cm3", cloth__resolution=10, air__initial_volume_cm3=v0_cm3, pull__delay_s=1.0,
                   solver__integrator="newton")
    assert sim.state.pocket_sealed.sum() == 1
    assert observables.air_amount_pa_m3(sim.model, sim.state) == pytest.approx(P_O * v0_cm3 * 1e-6, rel=1e-9)
    assert observables.gap_volume_m3(sim.model, sim.state) == pytest.approx(v0_cm3 * 1e-6, rel=rel_volume)
    assert abs(observables.pocket_pressure_pa(sim.model, sim.state) - P_O) < 200.0
    x0 = sim.state.x.copy()
    sim.step()
    assert float(np.abs(sim.state.x - x0).max()) <= sim.model.scene["solver"]["newton_tolerance_m"]


def test_rank_one_term_is_the_boyle_stiffness_of_each_pocket():
    """The implicit solver's pocket term is Boyle's stiffness dF/dx = -(K / V^2) g g^T, g = dV/dx:
    on the sealed piston (where g is exact) lifting the piston by dz changes the pressure force
    on it by (K / V^2) A^2 dz, within 1e-4."""
    sim = _piston(400.0, "implicit", 0.005)
    sim.advance(0.15, record=False)
    air = sim.solver.forces.air
    k = int(np.flatnonzero(sim.state.pocket_sealed)[0])
    dz = np.zeros((sim.model.n_points, 3))
    dz[sim.model.pinches[0].indices, 2] = 1.0  # lift the piston by a unit
    out = np.zeros_like(dz)
    air.rank_one_matvec(dz, out, 1.0)
    A = _piston_area_m2(sim.model)
    K, V = sim.state.pocket_air_pa_m3[k], sim.state.pocket_volume_m3[k]
    # The force on the piston changes by -(K / V^2) A dV = -(K / V^2) A^2 per unit lift.
    assert out[sim.model.pinches[0].indices, 2].sum() == pytest.approx(K / V**2 * A * A, rel=1e-4)


@pytest.mark.skipif(not _pocket_kernels.AVAILABLE, reason="numba is not installed: only the SciPy labelling exists")
def test_compiled_pockets_are_the_scipy_pockets(monkeypatch):
    """The pockets' compiled path (numba: the labelling, the pockets' triangles, prism terms, the
    air carried over, the closing pockets kept open, leak and entry, and the loads per point) gives
    what its NumPy / SciPy twins give, to the bit:

    - on random inputs: lifted sets (random and disk-shaped, 0, 1 and 2 seal rings, so that a
      point can sit in two pockets), old labels that split and merge, sealed and open, with and
      without leak, entry pressure and rim opening;
    - over whole runs from the start: a fast two-pinch pull in which two pockets are born, merge
      and vent (xpbd and implicit), and a leaking one-pinch pull (implicit): the same positions and
      the same ledger (air trapped, entered, vented)."""
    P = _pocket_kernels
    sim = make_sim("one_pinch", cloth__resolution=20)
    air, uv = sim.solver.forces.air, np.asarray(sim.model.uv)
    rng = np.random.default_rng(6)
    branches = {"kept open": 0, "split": 0, "two pockets at a point": 0}
    for trial in range(60):
        if trial % 2:
            lifted = rng.random(air.N) < rng.uniform(0.05, 0.9)
        else:
            centre, radius = rng.random(2), rng.uniform(0.05, 0.4)
            lifted = (np.hypot(*(uv - centre).T) < radius) & (rng.random(air.N) < 0.95)
        air.seal_rings = trial % 3
        out = []
        for compiled in (True, False):
            air.compiled, air._cached_lifted = compiled, None
            label, M = air._labels(lifted)
            out.append((label, M, air.pocket_tris, air.pocket_tri_label, air.grad_pair, air.grad_point,
                        air.grad_label, air.grad_points_unique))
        assert all(np.array_equal(a, b) for a, b in zip(*out)), trial
        if M == 0:
            continue
        # The air's bookkeeping on these pockets, against random old pockets.
        Mo = int(rng.integers(1, 6))
        old_label = np.where(rng.random(air.N) < 0.7, rng.integers(0, Mo, air.N), -1)
        old_label[(old_label == Mo - 1) & lifted] = -1  # the last old pocket has closed (kept open if sealed)
        old_K, old_sealed = rng.random(Mo) * 10.0, rng.random(Mo) < 0.6
        vol = np.where(rng.random(M) < 0.2, 0.0, rng.random(M) * 1e-3)
        area = rng.random(M) * 1e-2
        kept = P.keep_closing(lifted, old_label, old_K, old_sealed)
        assert np.array_equal(kept, air._keep_closing(lifted, old_label, old_K, old_sealed))
        branches["kept open"] += int((kept != lifted).any())
        both = (old_label >= 0) & (label >= 0)
        branches["split"] += int(any(len(np.unique(label[both & (old_label == o)])) > 1 for o in range(Mo)))
        branches["two pockets at a point"] += int(not air.grad_points_unique)
        carried = P.carry(old_label, label, M, old_K, old_sealed, vol)
        assert all(np.array_equal(a, b) for a, b in zip(carried, air._carry(old_label, label, M, old_K, old_sealed,
                                                                                vol)))
        for dt_s, leak, entry in ((0.0, 0.0, np.inf), (1e-3, 1e-9, 5000.0), (1e-3, 0.0, 1.0)):
            args = (label, air.boundary, vol, area, *carried, dt_s, 1e-5, leak, entry, air.P_o)
            assert all(np.array_equal(a, b) for a, b in zip(P.settle(*args), air._settle(*args))), (trial, dt_s)
        d = rng.random(air.N) * 2e-3
        dp = rng.normal(0.0, 3000.0, M)
        area_t = rng.random(len(air.pocket_tris)) * 1e-4
        xr = rng.normal(size=(air.N, 3)) * 0.1
        nr = rng.normal(size=(air.N, 3))
        nr /= np.linalg.norm(nr, axis=1)[:, None]
        area_t[rng.random(len(area_t)) < 0.1] = 0.0  # folded triangles
        for opening in (5e-4, 0.0):
            for exact in (True, False):
                args = (xr, air.pocket_tris, air.pocket_tri_label, air.grad_pair, len(air.grad_point), d, nr, dp, area_t,
                        5e-4, opening, exact, air.N)
                assert all(np.array_equal(a, b) for a, b in zip(P.loads(*args), air._loads(*args))), trial
            args = (xr, air.pocket_tris, d, nr, 5e-4, opening, opening > 0)
            from wetcloth.forces.pressure import prism_terms
            assert all(np.array_equal(a, b) for a, b in zip(P.prism_terms(*args), prism_terms(
                xr, air.pocket_tris, np.maximum(d, 0.0), nr, 5e-4, opening, opening > 0))), trial
    assert min(branches.values()) > 0, branches  # the random inputs reached every branch

    def run(compiled, integrator, scene, seconds, **overrides):
        monkeypatch.setattr(P, "AVAILABLE", compiled)  # read when the pockets are built, before initialise
        sim = make_sim(scene, solver__integrator=integrator, **overrides)
        assert sim.solver.forces.air.compiled == compiled
        counts = set()
        while sim.state.t_s < seconds - 1e-9:
            sim.step()
            counts.add(int(sim.state.pocket_sealed.sum()))
        st = sim.state
        return counts, st.x.copy(), (st.air_trapped_pa_m3, st.air_entered_pa_m3, st.air_vented_pa_m3)

    fast_two_pinch = dict(cloth__resolution=14, pull__speed_m_s=0.2, pull__height_m=0.12,
                          pull__points=[[0.25, 0.5], [0.75, 0.5]])
    for integrator, scene, seconds, overrides in (
            ("xpbd", "real_two_pinch_0cm3", 0.25, dict(fast_two_pinch, pull__speed_m_s=0.05)),
            ("implicit", "real_two_pinch_0cm3", 0.25, fast_two_pinch),
            ("implicit", "one_pinch", 0.3, dict(cloth__resolution=12, air__leak_conductance=1e-9))):
        (counts, x, ledger), (_, x_ref, ledger_ref) = (run(c, integrator, scene, seconds, **overrides)
                                                       for c in (True, False))
        if scene == "real_two_pinch_0cm3":
            assert counts == {0, 1, 2} and ledger[2] > 0.0, counts  # born, merged, vented
        assert np.array_equal(x, x_ref) and ledger == ledger_ref, (integrator, scene)
