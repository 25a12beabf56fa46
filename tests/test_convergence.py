"""Answers that converge: the film's work of adhesion, peeling by the energy balance, one pocket per
tent, air that is never lost, and the default scene against its step and its grid.

The default integrator's step and grid tests run in CI; the other integrators' and the 400 cm^3
dome's are marked ``slow``; ``python benchmarks/convergence.py`` prints their table
(docs/convergence.md).
"""

import math

import numpy as np
import pytest

from wetcloth import observables
from wetcloth.forces.adhesion import adhesion_energy_j
from wetcloth.forces.bending import bending_energy_j
from wetcloth.forces.gravity import gravity_energy_j

from conftest import cloth_over_table, INTEGRATORS, make_sim

P_O = 101325.0
G = 9.8
GAMMA = 0.072


def _sealed_air(state) -> float:
    return float(state.pocket_air_pa_m3[state.pocket_sealed].sum()) if len(state.pocket_sealed) else 0.0


def _ledger(state) -> float:
    return state.air_trapped_pa_m3 + state.air_entered_pa_m3 - state.air_vented_pa_m3


# -- the lifted area --------------------------------------------------------------------------------------

@pytest.mark.parametrize("resolution", [11, 20, 37])
def test_lifted_area_is_exact_for_a_linear_gap(resolution):
    """The lifted area interpolates the gap linearly over each triangle: for a gap rising linearly
    across the cloth, the area off the table by more than the lift gap is exactly the cloth's width
    times the length past the contour (relative 1e-9), on any grid and wherever the contour falls."""
    L = 0.3
    slope = 0.01  # the gap rises 1 cm across the cloth
    sim = cloth_over_table(resolution, lambda u, v: slope * (u - 0.37))
    m, st = sim.model, sim.state
    u_contour = 0.37 + m.lift_gap_m / slope
    assert observables.lifted_area_m2(m, st) == pytest.approx(L * L * (1.0 - u_contour), rel=1e-9)
    assert observables.contact_area_m2(m, st) == pytest.approx(L * L * u_contour, rel=1e-9)


def test_lifted_area_of_a_cone_converges_with_the_grid():
    """A conical tent, gap H (1 - r / R): the area off the table by more than the lift gap tau is the
    disk of radius R (1 - tau / H). The error falls every time the grid is refined, to under 1% at
    81 x 81 (measured: 20, 6.2, 2.7 and 0.25% at 11, 21, 41 and 81; counting the cells of the points
    past the lift gap, the measure this replaced, gives -24, -11, -1.9 and +1.0%)."""
    H, R = 0.05, 0.06

    def cone(u, v):
        r = 0.3 * np.hypot(u - 0.5, v - 0.5)
        return np.maximum(H * (1.0 - r / R), -1e-3)

    errors = []
    for n in (11, 21, 41, 81):
        sim = cloth_over_table(n, cone)
        m, st = sim.model, sim.state
        exact = math.pi * (R * (1.0 - m.lift_gap_m / H)) ** 2
        errors.append(abs(observables.lifted_area_m2(m, st) / exact - 1.0))
    assert errors[-1] < 0.01
    assert errors[3] < errors[2] < errors[1] < errors[0]


# -- the work of adhesion ------------------------------------------------------------------------------

@pytest.mark.parametrize("contact_angle_deg", [0.0, 60.0])
def test_separating_a_flat_wet_patch_costs_the_work_of_adhesion(contact_angle_deg):
    """Young-Dupre: lifting a flat soaked patch off the table quasi-statically, all of it at once,
    costs W = w gamma (1 + cos theta) per area (2 w gamma when the water wets the object), within 5%:
    the pull's work less the weight's, integral F dh - m g h, over the patch's area."""
    size, n = 0.04, 5
    sim = make_sim(None, cloth__size_m=size, cloth__resolution=n, cloth__wetness=1.0, cloth__air_drag_kg_m2_s=0.0,
                   wet__contact_angle_deg=contact_angle_deg, pull__points=[[0.5, 0.5]], pull__shape="square",
                   pull__radius_m=size / 2, pull__grip="plate", pull__speed_m_s=0.01, pull__height_m=0.0,
                   solver__integrator="implicit")
    m = sim.model
    assert m.pinned.all()  # the whole patch is under the plate: lifted as one piece
    lift = 1.5 * m.capillary_range_m  # past the cohesive range: fully separated
    sim.control.pull_height_m = lift
    work, h_prev = 0.0, sim.state.pinch_height_m.mean()
    while sim.state.pinch_height_m.mean() < lift - 1e-12:
        sim.step()
        h = sim.state.pinch_height_m.mean()
        work += observables.pull_force_n(m, sim.state) * (h - h_prev)
        h_prev = h
    weight = float(np.sum(m.mass_kg)) * G
    area = float(np.sum(m.area_m2))
    W = 1.0 * GAMMA * (1.0 + math.cos(math.radians(contact_angle_deg)))
    assert m.adhesion_work_j_m2 == pytest.approx(W, rel=1e-12)
    assert (work - weight * lift) / area == pytest.approx(W, rel=0.05)


def _edge_peel(resolution, integrator="symplectic", lift_m=0.02, size_m=0.1, speed_m_s=0.04):
    """Peel a light soaked cloth off the table by lifting its whole edge v = 0 at 4 cm/s, friction off;
    return the pull's work less what the cloth stores (gravity, springs, bending, motion) per area
    released from the film (the change of the cohesive law's potential over W), and W.

    Without friction the adhered part slides in under the edge, so the cloth peels at 90 degrees and
    nothing but the film's work is spent: Kendall's F (1 - cos phi) = W b at phi = 90 degrees."""
    n = resolution
    edge = [[c / (n - 1), 0.0] for c in range(n)]
    sim = make_sim(None, cloth__size_m=size_m, cloth__resolution=n, cloth__wetness=1.0,
                   cloth__areal_density_kg_m2=0.05, cloth__air_drag_kg_m2_s=0.0, air__entry_pressure_pa=1.0,
                   cloth__friction_static=0.0, cloth__friction_kinetic=0.0, wet__friction_static=0.0,
                   wet__friction_kinetic=0.0, pull__points=edge, pull__radius_m=0.0, pull__speed_m_s=speed_m_s,
                   pull__height_m=lift_m, solver__integrator=integrator)
    m, st = sim.model, sim.state
    springs = sim.solver.forces.springs

    def stored():
        d, _ = m.collider.query(st.x)
        return (observables.kinetic_energy_j(m, st) + springs.energy_j(st.x) + bending_energy_j(m.bending, st.x)
                + gravity_energy_j(m.mass_kg, m.gravity_m_s2, st.x)), adhesion_energy_j(m.adhesion_pa, m.capillary_range_m,
                                                                                    m.area_m2, d)

    e0, u0 = stored()
    work, h_prev = 0.0, st.pinch_height_m.copy()
    dirs = np.array([p.direction for p in m.pinches])
    while st.pinch_height_m.min() < lift_m - 1e-12:
        sim.step()
        work += float(((st.pinch_force_n * dirs).sum(axis=1) * (st.pinch_height_m - h_prev)).sum())
        h_prev = st.pinch_height_m.copy()
    e1, u1 = stored()
    released_m2 = (u1 - u0) / m.adhesion_work_j_m2
    assert released_m2 > 0.1 * size_m * size_m  # it really peeled (over a tenth of the cloth)
    return (work - (e1 - e0)) / released_m2, m.adhesion_work_j_m2


@pytest.mark.parametrize("resolutions", [(8, 11), pytest.param((12, 18), marks=pytest.mark.slow)])
def test_peeling_costs_the_work_of_adhesion_at_two_resolutions(resolutions):
    """Energy balance of a peel (Kendall 1975: F (1 - cos phi) = W b for an inextensible strip is this
    balance): the pull's work less the energy the cloth stores, per area peeled, is the film's work of
    adhesion W within 20% at two resolutions, which agree within 10%. With the film's own 0.5 mm range
    each grid point would snap off under its peak suction instead, costing several times W and more
    the coarser the grid. (Symplectic Euler: see the README for the large-step integrators' peel.)"""
    coarse, W = _edge_peel(resolutions[0])
    fine, _ = _edge_peel(resolutions[1])
    assert coarse == pytest.approx(W, rel=0.2)
    assert fine == pytest.approx(W, rel=0.2)
    assert fine == pytest.approx(coarse, rel=0.1)


# -- pockets -------------------------------------------------------------------------------------------

# The pocket rule lives in forces/pressure.py, shared by every integrator: checked with the default
# and the reference integrator (symplectic Euler takes a minute a run here and shows the same).
POCKET_INTEGRATORS = [i for i in INTEGRATORS if i != "symplectic"]


@pytest.mark.parametrize("integrator", POCKET_INTEGRATORS)
def test_one_pinch_makes_one_sealed_pocket(integrator):
    """One tent, one pocket: the default scene's centre pull keeps a single sealed pocket at every
    frame once its tent has formed (the rim's narrow contact bands do not seal off fresh pockets)."""
    sim = make_sim("one_pinch", cloth__resolution=16, solver__integrator=integrator)
    rows = sim.advance(1.5)
    counts = [r["sealed_pockets"] for r in rows if r["pull_height_m"] >= 0.01]
    assert counts and all(c == 1 for c in counts), counts


@pytest.mark.parametrize("integrator", POCKET_INTEGRATORS)
def test_two_pinches_make_one_or_two_sealed_pockets(integrator):
    """Two tents make one pocket or two, never fragments: the two-pinch scene (pinches 9 cm apart)
    has at most two sealed pockets at every frame, and one or two once its tents have formed until
    they vent (when the merged tent reaches the free edge, it opens: no sealed pocket is left)."""
    sim = make_sim("two_pinch", cloth__resolution=16, solver__integrator=integrator)
    rows = sim.advance(1.5)
    counts = [r["sealed_pockets"] for r in rows if r["pull_height_m"] >= 0.01]
    assert counts and max(counts) <= 2, counts
    sealed = [c for c in counts if c > 0]
    assert sealed and sealed == counts[:len(sealed)], counts  # sealed until it vents, never re-fragmenting


def test_a_closing_pocket_keeps_its_air():
    """Air is not lost when a pocket closes: a sealed 400 cm^3 dome whose every point touches the table
    again still holds its K = P_o V0, as one pocket at its volume floor (a 20 um film over its area),
    at P = K / V_floor (Boyle), which pushes the cloth back up."""
    sim = make_sim("thesis_one_pinch_400cm3", cloth__resolution=10, solver__integrator="implicit")
    m, st = sim.model, sim.state
    K0 = _sealed_air(st)
    assert K0 == pytest.approx(P_O * 400e-6, rel=1e-6)
    flat = st.x.copy()
    flat[:, 2] = 0.0
    d, n = m.collider.query(flat)
    st.touching[:] = True  # every point touches down
    sim.solver.forces.air.update(st, flat, d, n, 0.0)
    assert int(st.pocket_sealed.sum()) == 1
    assert _sealed_air(st) == pytest.approx(K0, rel=1e-12)
    floor = m.floor_film_m * float(np.sum(m.area_m2[st.pocket_label >= 0]))
    assert observables.pocket_pressure_pa(m, st) > P_O * 400e-6 / (2 * floor)  # near K / V_floor: far above P_o


def test_air_is_conserved_through_merges_splits_and_vents():
    """The total air K of the sealed pockets changes only through the rim and the free edge: at every
    step, sum K = K(0) + trapped + entered - vented (relative 1e-9 of the largest amount), over a run
    in which two vacuum pockets are born, air breaks in past the 5 kPa entry pressure, they merge,
    the merged pocket is split in two by pressing a band four points wide flat across it (as a
    ruler would; it shares its air by volume), and the pockets merge again and vent at the free edge."""
    sim = make_sim("real_two_pinch_0cm3", cloth__resolution=14, pull__speed_m_s=0.2, pull__height_m=0.12,
                   pull__points=[[0.25, 0.5], [0.75, 0.5]], solver__integrator="implicit")
    st = sim.state
    u = np.asarray(sim.model.uv)[:, 0]
    band = np.abs(u - 0.5) < 0.12
    K0 = _sealed_air(st)
    scale = max(K0, 1e-12)
    counts = [int(st.pocket_sealed.sum())]
    pressed = False

    def check():
        nonlocal scale
        scale = max(scale, _sealed_air(st), abs(_ledger(st)))
        assert _sealed_air(st) == pytest.approx(K0 + _ledger(st), abs=1e-9 * scale)
        if int(st.pocket_sealed.sum()) != counts[-1]:
            counts.append(int(st.pocket_sealed.sum()))

    for _ in range(300):
        sim.step()
        assert sim.finite
        check()
        if not pressed and counts == [0, 2, 1]:  # merged: press the band flat, and look at once
            K_merged = _sealed_air(st)
            st.x[band, 2] = 0.0
            st.v[band] = 0.0
            d, n = sim.solver.contact_geometry(st)
            sim.solver.forces.air.update(st, st.x, d, n, 0.0)
            check()
            assert counts[-1] == 2  # the press split the pocket, which shares its air by volume
            K, V = st.pocket_air_pa_m3[st.pocket_sealed], st.pocket_volume_m3[st.pocket_sealed]
            assert K == pytest.approx(K_merged * V / V.sum(), rel=1e-12)
            pressed = True
    assert pressed and counts[3] == 2 and 1 in counts[4:] and counts[-1] == 0  # split, merged again, vented
    assert st.air_entered_pa_m3 > 0.0  # air broke in at the rim
    assert st.air_vented_pa_m3 > 0.0  # and the pocket opened to the free edge


# -- the step and the grid -----------------------------------------------------------------------------

def _scene_at_step(scene, resolution, integrator, dt_fraction):
    """``scene`` at ``resolution`` with ``integrator`` at ``dt_fraction`` of its default step."""
    from wetcloth.model import DEFAULT_DT_S

    return make_sim(scene, cloth__resolution=resolution, solver__integrator=integrator,
                    solver__dt_s=DEFAULT_DT_S[integrator] * dt_fraction)


def _summaries(resolution, integrator, dt_fraction=1.0, scene="one_pinch", instants=(1.5,)):
    """The scene's summary at each of ``instants`` (seconds, ascending) of one run."""
    sim = _scene_at_step(scene, resolution, integrator, dt_fraction)
    out = []
    for t in instants:
        sim.advance(t - sim.state.t_s, record=False)
        assert sim.finite
        out.append(sim.summary())
    return out


def _default_scene_at(resolution, integrator, dt_fraction=1.0, scene="one_pinch", seconds=1.5):
    return _summaries(resolution, integrator, dt_fraction, scene, (seconds,))[0]


def _agree(runs, rel):
    for key in ("lifted_area_cm2", "gap_volume_cm3", "pull_force_n"):
        values = [r[key] for r in runs]
        assert max(values) <= (1 + rel) * min(values), (key, values)
    assert len({r["sealed_pockets"] > 0 for r in runs}) == 1, [r["sealed_pockets"] for r in runs]  # same outcome


END_OF_PULL_AND_HOLD = (1.0, 1.5)


def _check_grid_convergence(runs, keys=("lifted_area_cm2", "gap_volume_cm3", "pull_force_n")):
    """Refining the grid converges: the change of each of ``keys`` (lifted area, gap volume and pull
    force) from the second finest to the finest grid is under 5%, and smaller than from the coarsest to
    the next (or under 1%, converged already); every grid keeps the same outcome (sealed or vented)."""
    assert len({r["sealed_pockets"] > 0 for r in runs}) == 1, [r["sealed_pockets"] for r in runs]
    for key in keys:
        v = [r[key] for r in runs]
        coarse, fine = abs(v[1] - v[0]) / abs(v[1]), abs(v[-1] - v[-2]) / abs(v[-1])
        assert fine < 0.05 and (fine < coarse or fine < 0.01), (key, v)


def test_newton_converges_with_the_step_at_resolution_30():
    """newton, the default integrator, takes a frame in one step: at resolution 30 the default scene's
    lifted area, gap volume and pull force at its default step (1/60 s), half and a quarter of it agree
    within 5% in the pull (0.7 s, the rim still peeling) and within 2% at its end (1.0 s), and every run
    keeps one sealed pocket under the tent. (Measured: 72.0 / 69.7 / 70.5 cm2 and 28.9 / 29.6 / 29.6 N at
    0.7 s; 113.4 / 113.5 / 113.5 cm2, 74.3 / 74.9 / 74.9 cm3 and 42.1 / 42.5 / 42.6 N at 1.0 s.) About 50 s."""
    runs = [_summaries(30, "newton", f, instants=(0.7, 1.0)) for f in (1.0, 0.5, 0.25)]
    for k, rel in enumerate((0.05, 0.02)):
        _agree([r[k] for r in runs], rel)
        assert all(r[k]["sealed_pockets"] == 1 for r in runs)


def _dome_on_grids():
    return [_summaries(n, "newton", scene="thesis_one_pinch_400cm3", instants=(1.0,))[0] for n in (20, 30, 40, 50)]


def test_newton_grid_convergence_of_the_trapped_air_20_to_50():
    """The thesis's 400 cm^3 dome pulled 5 cm at resolutions 20, 30, 40 and 50 with newton, at 1.0 s: its
    lifted area and gap volume converge (:func:`_check_grid_convergence`), and one sealed pocket at every
    grid. Its pull force does not yet: see the test below. About 60 s."""
    runs = _dome_on_grids()
    _check_grid_convergence(runs, keys=("lifted_area_cm2", "gap_volume_cm3"))
    assert all(r["sealed_pockets"] == 1 for r in runs), [r["sealed_pockets"] for r in runs]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "the dome's pull force at 1.0 s is not grid-converged at 50 x 50: resolutions 20 / 30 / 40 / 50 give 9.95 / 9.50 / "
    "9.68 / 10.46 N at the default 1 mm tolerance (9.72 / 9.70 / 9.77 / 10.54 solved to 0.1 mm), the last refinement "
    "moving it by 7%. The solver before the friction rework passed at 1 mm only by its solve error: its resolution 50 "
    "gave 9.84 N at 1 mm, 10.55 at 0.1 mm and 10.28 at 0.01 mm"))
def test_newton_grid_convergence_of_the_trapped_airs_pull():
    """The dome's pull force at 1.0 s on the grids of the test above converges (:func:`_check_grid_convergence`)."""
    _check_grid_convergence(_dome_on_grids(), keys=("pull_force_n",))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "the default scene's peel front is not grid-converged at 50 x 50: with newton at 1.0 s, resolutions 20 / 30 / "
    "40 / 50 give lifted areas of 108.8 / 113.4 / 101.5 / 106.2 cm2, gaps of 88.3 / 74.3 / 71.5 / 75.4 cm3 and "
    "pulls of 52.1 / 42.1 / 44.3 / 42.2 N (one sealed pocket each): the last refinement still moves them by 4.6%, "
    "5.5% and 4.7%, no less than the one before (docs/convergence.md)"))
def test_newton_grid_convergence_of_the_default_scene_20_to_50():
    """The default scene at resolutions 20, 30, 40 and 50 with newton at the end of the pull (1.0 s): see
    :func:`_check_grid_convergence`."""
    runs = [_summaries(n, "newton", instants=(1.0,))[0] for n in (20, 30, 40, 50)]
    _check_grid_convergence(runs)


@pytest.mark.slow
@pytest.mark.parametrize("integrator", [
    pytest.param("implicit", marks=pytest.mark.xfail(strict=True, reason=(
        "implicit Euler at 1, 0.5 and 0.25 ms: lifted areas of 111.4 / 105.8 / 105.7 cm2 at 1.0 s (5.3% apart; gaps "
        "73.9 / 74.1 / 73.4 cm3, pulls 42.96 / 44.24 / 43.62 N): its default 1 ms step is not yet converged"))),
    pytest.param("xpbd", marks=pytest.mark.xfail(strict=True, reason=(
        "xpbd at 1/60, 1/120 and 1/240 s of 120 substeps of 4 passes: at 1.5 s lifted areas of 121.1 / 112.3 / "
        "111.5 cm2, gaps of 95.3 / 87.2 / 86.8 cm3 and pulls of 33.52 / 36.38 / 37.41 N (8.6, 9.8 and 11% apart): "
        "its hold drifts with the step"))),
    "symplectic"])
def test_default_scene_converges_with_the_step_at_resolution_30(integrator):
    """The other integrators on the default scene at resolution 30, at their default step, half and a
    quarter (symplectic: its report interval, the stable substep within it): lifted area, gap volume
    and pull force agree within 5% at the end of the pull and after the hold, one sealed pocket each."""
    runs = [_summaries(30, integrator, f, instants=END_OF_PULL_AND_HOLD) for f in (1.0, 0.5, 0.25)]
    for k in range(2):
        _agree([r[k] for r in runs], 0.05)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "implicit Euler's last refinement (40 to 50) moves the pull force more than the one before: the default scene "
    "at 1.0 s 43.48 -> 42.16 N (-3.0%, against +1.2% from 30 to 40), the 400 cm3 dome 10.06 -> 10.39 N (+3.3%, "
    "against +1.4%); under 5% everywhere (docs/convergence.md)"))
@pytest.mark.parametrize("scene", ["one_pinch", "thesis_one_pinch_400cm3"])
def test_implicit_grid_convergence_20_to_50(scene):
    """implicit Euler at resolutions 20, 30, 40, 50, at the end of the pull (1.0 s) and after the hold (1.5 s):
    see :func:`_check_grid_convergence`."""
    runs = [_summaries(n, "implicit", scene=scene, instants=END_OF_PULL_AND_HOLD) for n in (20, 30, 40, 50)]
    for k in range(len(END_OF_PULL_AND_HOLD)):
        _check_grid_convergence([r[k] for r in runs])


# -- the fingertip ----------------------------------------------------------------------------------------

def _fingertip(resolution, u=0.5, v=0.5, radius_m=0.01):
    from wetcloth.forces.grip import Grip

    m = make_sim("one_pinch", cloth__resolution=resolution, pull__points=[[u, v]], pull__radius_m=radius_m).model
    return m, Grip(m)


@pytest.mark.parametrize("resolution", [12, 20, 30, 40, 50, 100])
def test_fingertip_holds_pi_r2_of_cloth_on_every_grid(resolution):
    """The fingertip acts on the cloth under its disk, whatever the grid: its footprint is pi r^2
    within 1% (quadrature), and the weights of its mean sum to 1 and put the mean at the disk's
    centre (linear reproduction of the shape functions; within 0.2% of the radius, the quadrature
    of the cells the rim crosses), for centres on, between and off the grid points."""
    for u in (0.5, 0.5 + 0.31 / (resolution - 1), 0.5 + 0.5 / (resolution - 1)):
        m, grip = _fingertip(resolution, u=u)
        assert m.pinches[0].footprint_m2 == pytest.approx(math.pi * 0.01**2, rel=0.01)
        assert np.bincount(grip.owner, weights=grip.weight) == pytest.approx([1.0], abs=1e-12)
        mean = grip.means(np.asarray(m.x_start))[0]
        assert mean[:2] == pytest.approx([(u - 0.5) * m.size_m, 0.0], abs=0.002 * 0.01)  # the cloth is centred on 0


def test_fingertip_grip_changes_continuously_as_it_moves_and_grows():
    """Moving the fingertip by a hundredth of its radius, or growing it by as much, changes each
    point's share of the pull by at most 2 delta / r (the share is the shape function's integral
    over the disk over its area, and phi <= 1 on the disk's perimeter 2 pi r) plus 1% for the
    quadrature, stepping across a whole cell at resolution 30."""
    n, r = 30, 0.01
    h = 0.3 / (n - 1)
    steps = np.arange(0.0, h, r / 100)

    def shares(u, radius):
        m, grip = _fingertip(n, u=u, radius_m=radius)
        w = np.zeros(m.n_points)
        w[grip.points] = grip.weight
        return w

    along = [shares(0.5 + s / 0.3, r) for s in steps]
    assert max(np.abs(b - a).max() for a, b in zip(along, along[1:])) <= 2 * 0.01 + 0.01
    grown = [shares(0.5, r * (1 + f)) for f in np.arange(0.0, 1.0, 0.01)]
    assert max(np.abs(b - a).max() for a, b in zip(grown, grown[1:])) <= 2 * 0.01 + 0.01
