"""The dry mass-spring core: laws checked against first principles, with stated tolerances."""

import math

import numpy as np
import pytest

from wetcloth import observables
from wetcloth.forces.springs import Springs

from conftest import INTEGRATORS, make_sim

G = 9.8


# newton takes a frame in one backward Euler step, first order: after t its free fall and its slide are
# (1 + h / t) too far (3.3% at 0.5 s, 5.6% at 0.3 s in steps of 1/60 s), so the laws below check it at a
# step where that error is under their tolerance (a tenth of a frame).
LAW_STEP = {"newton": {"solver__dt_s": 1.0 / 600.0}}


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_free_fall_matches_g_t2_over_2(integrator):
    """Free fall, no object, no drag: the drop after 0.5 s is g t^2 / 2 within 1%."""
    sim = make_sim(None, object__kind="none", pull__points=[], cloth__resolution=6, cloth__air_drag_kg_m2_s=0.0,
                   solver__integrator=integrator, **LAW_STEP.get(integrator, {}))
    sim.advance(0.5, record=False)
    drop = -observables.heights_m(sim.model, sim.state).mean()
    expected = 0.5 * G * sim.state.t_s**2
    assert drop == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_cloth_at_rest_on_table_stays_at_rest(integrator):
    """A flat cloth on the table, no pull: after 1 s its kinetic energy is below 1e-12 J
    (a millionth of its weight times a micrometre) and no point is more than 1 um inside."""
    sim = make_sim(None, pull__points=[], cloth__resolution=12, solver__integrator=integrator)
    sim.advance(1.0, record=False)
    s = sim.summary()
    assert s["kinetic_energy_j"] < 1e-12
    assert s["min_height_m"] > -1e-6
    assert s["contact_area_cm2"] == pytest.approx(900.0, rel=1e-9)


def _slope_displacement(sim) -> float:
    ev = sim.model.collider.ev
    return float(((sim.state.x - sim.model.x_start) @ ev).mean())


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_tilted_plane_below_friction_angle_holds(integrator):
    """Coulomb: on a 15 degree slope (tan 15 = 0.27 < mu_s = 0.4) the cloth moves less than 0.1 mm in 0.5 s."""
    sim = make_sim(None, object__tilt_deg=15.0, pull__points=[], cloth__resolution=8, cloth__air_drag_kg_m2_s=0.0,
                   solver__integrator=integrator)
    sim.advance(0.5, record=False)
    assert abs(_slope_displacement(sim)) < 1e-4


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_tilted_plane_above_friction_angle_slides_at_coulomb_rate(integrator):
    """Coulomb: on a 30 degree slope (tan 30 = 0.58 > mu_s = 0.4) the cloth slides down with
    a = g (sin 30 - mu_k cos 30); the distance after 0.3 s is a t^2 / 2 within 3%."""
    sim = make_sim(None, object__tilt_deg=30.0, pull__points=[], cloth__resolution=8, cloth__air_drag_kg_m2_s=0.0,
                   solver__integrator=integrator, **LAW_STEP.get(integrator, {}))
    sim.advance(0.3, record=False)
    mu_k = sim.model.friction_kinetic
    a = G * (math.sin(math.radians(30)) - mu_k * math.cos(math.radians(30)))
    assert -_slope_displacement(sim) == pytest.approx(0.5 * a * sim.state.t_s**2, rel=0.03)


def _corner_sag(resolution: int) -> float:
    sim = make_sim(None, object__kind="none", pull__points=[[0.0, 1.0], [1.0, 1.0]], pull__height_m=0.0,
                   cloth__resolution=resolution, cloth__air_drag_kg_m2_s=3.0, cloth__damping_s=1e-3,
                   solver__integrator="implicit", solver__dt_s=0.004)
    sim.advance(2.0, record=False)  # settled: kinetic energy about 2e-7 J at 2 s, 4e-9 J at 3 s (20 x 20)
    assert sim.summary()["kinetic_energy_j"] < 1e-6, "the hanging cloth has not settled"
    return -float(observables.heights_m(sim.model, sim.state).min())


def test_hanging_cloth_sag_is_resolution_independent():
    """Material in physical units: a cloth hanging from two pinched corners sags to the same
    lowest point at 20 x 20 and 40 x 40 points, within 3% (the corners are point loads, whose
    local stretch does depend on the grid; the sag is dominated by the whole sheet)."""
    coarse, fine = _corner_sag(20), _corner_sag(40)
    assert fine == pytest.approx(coarse, rel=0.03)
    assert coarse > 0.25  # it really hangs: the free edge falls below the 0.30 m length of the sheet minus slack


def test_symplectic_euler_without_damping_keeps_energy_bounded():
    """Symplectic Euler conserves a shadow energy: an undamped cloth swinging from two pinched
    corners (no drag, no damping; the pinches do no work) keeps its total energy within 3% of
    the largest kinetic energy of the swing over 30000 substeps."""
    sim = make_sim(None, object__kind="none", pull__points=[[0.0, 1.0], [1.0, 1.0]], pull__height_m=0.0,
                   cloth__resolution=8, cloth__air_drag_kg_m2_s=0.0, cloth__damping_s=0.0,
                   solver__integrator="symplectic")
    m = sim.model
    springs = Springs.from_model(m)
    e0 = observables.total_energy_j(m, sim.state, springs)
    energies, kinetic = [], []
    substeps = 0
    while substeps < 30000:
        sim.step()
        substeps += sim.solver.last_substeps
        energies.append(observables.total_energy_j(m, sim.state, springs))
        kinetic.append(observables.kinetic_energy_j(m, sim.state))
    scale = max(kinetic)
    err = np.abs(np.array(energies) - e0) / scale
    assert scale > 1e-3  # it really swings: about the weight times a few cm
    assert err.max() < 0.03


def test_implicit_euler_converges_at_first_order():
    """Implicit Euler's global error is O(dt): a cloth hanging from two corners, positions at
    t = 0.2 s against a dt = 1/16 ms reference; halving dt halves the error (ratio 1.6 to 2.4).
    Tension-only springs, whose Hessian the solver uses exactly: the (explicit) buckling part
    of compressed springs is not smooth enough to show the asymptotic rate at these steps."""

    def run(dt):
        sim = make_sim(None, object__kind="none", pull__points=[[0.0, 1.0], [1.0, 1.0]], pull__height_m=0.0,
                       cloth__resolution=8, cloth__compression_ratio=0.0, solver__integrator="implicit", solver__dt_s=dt,
                       solver__cg_tolerance=1e-10)
        sim.advance(0.2, record=False)
        return sim.state.x.copy()

    ref = run(0.002 / 32)
    errors = [np.abs(run(dt) - ref).max() for dt in (0.002, 0.001, 0.0005)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.6 < r < 2.4 for r in ratios), (errors, ratios)


@pytest.mark.parametrize("scene", ["sphere_drape", "box_drape"])
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_drape_ends_outside_the_object(scene, integrator):
    """Contact as a constraint: after a 1 s drape no point is inside the object by more than 0.1 mm."""
    sim = make_sim(scene, cloth__resolution=14, solver__integrator=integrator)
    sim.advance(1.0, record=False)
    d, _ = sim.model.collider.query(sim.state.x)
    assert sim.finite
    assert d.min() > -1e-4
    assert sim.summary()["min_height_m"] < -0.02  # it really draped over the side


SCENES = sorted(p.stem for p in __import__("wetcloth.scene", fromlist=["SCENES_DIR"]).SCENES_DIR.glob("*.toml"))


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("scene", SCENES)
def test_every_shipped_scene_is_stable_with_default_settings(scene, integrator):
    """Each integrator's default step is stable on every shipped scene: 0.1 s at the scene's own
    resolution stays finite, outside the object by 1 mm, and below 1 m. Symplectic Euler runs 0.05 s:
    at least 500 of its stable substeps (900 on the wet wall, more elsewhere), and an explicit instability
    grows at every one."""
    sim = make_sim(scene, solver__integrator=integrator)
    if integrator == "symplectic":
        substeps = 0
        while sim.state.t_s < 0.05 - 1e-12:
            sim.step()
            substeps += sim.solver.last_substeps
        assert substeps >= 500
    else:
        sim.advance(0.1, record=False)
    s = sim.summary()
    assert s["finite"]
    if sim.model.has("contact"):
        assert float(sim.model.collider.query(sim.state.x)[0].min()) > -1e-3
    assert s["max_height_m"] < 1.0


@pytest.mark.parametrize("integrator", ["newton", "xpbd", "implicit"])
def test_a_pinch_lowered_onto_the_table_lets_the_heap_go(integrator):
    """A fingertip lowered to the object's surface has put the cloth down: the soaked cloth pulled 10 cm
    up, held, then lowered onto the table, lies there in a heap, and the pull force at pinch height 0
    is within the cloth's weight (the fingertip neither holds it against the table nor pushes it into
    it); no point is inside the table by more than a millimetre."""
    sim = make_sim("real_one_pinch_400cm3", cloth__resolution=12, pull__height_m=0.10, pull__speed_m_s=0.2,
                   solver__integrator=integrator)
    sim.advance(1.0, record=False)
    assert observables.pull_force_n(sim.model, sim.state) > 0.0  # it was carrying the cloth
    sim.control.pull_height_m = np.zeros_like(np.asarray(sim.control.pull_height_m, float))
    sim.advance(1.0, record=False)
    assert sim.finite and sim.state.pinch_height_m.max() == 0.0
    weight_n = float(sim.model.mass_kg.sum()) * G
    assert abs(observables.pull_force_n(sim.model, sim.state)) <= weight_n
    assert observables.heights_m(sim.model, sim.state).min() > -1e-3
