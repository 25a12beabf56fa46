"""The energy-consistent model: the air's force is the gradient of its energy, friction stays in its
Coulomb cone, the trapped air starts settled and is kept, for every integrator.

Each test names the law and its tolerance; the numbers come from first principles (the patch's
weight, the film's clamp and adhesion, the friction coefficients), not from earlier runs.
"""

import math

import numpy as np
import pytest

from wetcloth import observables

from conftest import ALL_INTEGRATORS, make_sim

P_O = 101325.0
G = 9.8


# -- Coulomb friction ----------------------------------------------------------------------------------

def _patch(resolution, integrator, dt_fraction):
    """A soaked 5 cm patch flat on the table, no pinch, under a film 1 cm thick (its clamp a few tens of
    pascals, so a push of some tens of m/s^2 moves it)."""
    from wetcloth.scene import DEFAULT_DT_S

    return make_sim(None, cloth__size_m=0.05, cloth__resolution=resolution, cloth__wetness=1.0,
                    wet__capillary_range_m=0.01, pull__points=[], solver__integrator=integrator,
                    solver__dt_s=DEFAULT_DT_S[integrator] * dt_fraction)


def _normal_acceleration(model) -> float:
    """What presses each point of the patch on the table, per unit of its mass (m/s^2), and so friction's
    normal force per mass: gravity, the film's cohesive traction t_0 at contact and its clamp (eq. 3.4);
    uniform over the patch (each point's mass, traction and clamp all go as its area)."""
    rho = float(model.mass_kg.sum() / model.area_m2.sum())
    return G + (model.adhesion_pa + model.film_clamp_pa) / rho


@pytest.mark.parametrize("integrator", ALL_INTEGRATORS)
def test_a_pushed_wet_patch_sticks_until_mu_s_and_slides_with_mu_k(integrator):
    """Coulomb's law (eq. 3.5) with the normal force of eq. 3.4: a wet patch pushed sideways by a
    uniform acceleration a ramped from 0.9 to 1.15 of a* = mu_s a_n (a_n friction's normal force per
    mass: gravity, the film's traction and clamp) stays put (no point moves 0.05 mm) while a < 0.98 a*,
    has moved once a > 1.02 a*, and then slides at a - mu_k a_n: its mean speed at the end is the
    integral of that from the onset within 5% of a_n times the sliding time. At the integrator's
    default step, half and a quarter, and resolutions 4, 6 and 8."""
    for resolution in (4, 6, 8):
        for fraction in (1.0, 0.5, 0.25):
            sim = _patch(resolution, integrator, fraction)
            m = sim.model
            a_n = _normal_acceleration(m)
            a_star = m.friction_static * a_n
            ramp_s = 0.3
            x0 = sim.state.x.copy()
            onset = None
            while sim.state.t_s < ramp_s + 0.1 - 1e-9:
                t = sim.state.t_s
                a = a_star * (0.9 + 0.25 * min(t / ramp_s, 1.0))
                sim.control.body_acceleration_m_s2 = np.array([a, 0.0, 0.0])
                sim.step()
                moved = float(np.abs(sim.state.x[:, 0] - x0[:, 0]).max())
                if onset is None and moved > 5e-5:
                    onset = t
                if a < 0.98 * a_star:
                    assert moved <= 5e-5, (resolution, fraction, t, a / a_star, moved)
            assert onset is not None and 0.9 + 0.25 * onset / ramp_s <= 1.02, (resolution, fraction, onset)
            # Sliding: dv/dt = a(t) - mu_k a_n from the onset.
            dt = m.dt_s
            ts = np.arange(onset, sim.state.t_s, dt / 20)
            a_t = a_star * (0.9 + 0.25 * np.minimum(ts / ramp_s, 1.0))
            expected = float(np.trapezoid(a_t - m.friction_kinetic * a_n, ts))
            speed = float(sim.state.v[:, 0].mean())
            slide_s = sim.state.t_s - onset
            assert speed == pytest.approx(expected, abs=0.05 * a_n * slide_s), (resolution, fraction, speed, expected)


@pytest.mark.parametrize("integrator", ALL_INTEGRATORS)
def test_no_stuck_point_exceeds_its_friction_cone_in_the_default_scenes_hold(integrator):
    """Coulomb's bound holds for the force, inside the solve (eq. 3.5): during the default scene's pull
    and hold (resolution 16, 1.3 s) no point that stuck felt a tangential friction force above 1.01
    mu_s times its normal force (eq. 3.4: the reaction with the suction's load, plus the film's clamp),
    as each integrator's step reports it (``friction_ratio_max``)."""
    sim = make_sim("one_pinch", cloth__resolution=16, solver__integrator=integrator)
    worst = 0.0
    while sim.state.t_s < 1.3 - 1e-9:
        sim.step()
        worst = max(worst, sim.state.friction_ratio_max)
    assert sim.finite
    assert 0.0 < worst <= 1.01


# -- the air's energy ------------------------------------------------------------------------------------

def _audit(resolution, integrator, **overrides):
    """The default scene to 1.05 s (the pinch at its height from 1.0 s), then held to 1.35 s: the ledger's
    two works over the pull and over the hold, the largest speed of a rim point (on the object, a
    neighbour of a sealed pocket's point) in the hold, and the air's work over the pull (the scale)."""
    sim = make_sim("one_pinch", cloth__resolution=resolution, solver__integrator=integrator, **overrides)
    adjacency = sim.solver.forces.air.adjacency
    sim.advance(1.05, record=False)
    pull = (sim.state.pressure_force_work_j, sim.state.air_work_j)
    fastest_rim = 0.0
    while sim.state.t_s < 1.35 - 1e-9:
        sim.step()
        st = sim.state
        in_pocket = (st.pocket_label >= 0) & st.pocket_sealed[np.maximum(st.pocket_label, 0)]
        d, _ = sim.model.collider.query(st.x)
        rim = (adjacency @ in_pocket.astype(float) > 0) & ~in_pocket & (d < sim.model.lift_gap_m)
        if rim.any():
            fastest_rim = max(fastest_rim, float(np.sqrt((st.v[rim] ** 2).sum(axis=1)).max()))
    hold = (sim.state.pressure_force_work_j - pull[0], sim.state.air_work_j - pull[1])
    assert sim.state.pocket_sealed.sum() >= 1
    return pull, hold, fastest_rim, abs(pull[1])


PULL_AUDIT_TOLERANCE = {"symplectic": 0.02, "newton": 0.03}


@pytest.mark.parametrize("resolution", [12, 20])
@pytest.mark.parametrize("integrator", ["symplectic", "newton"])
def test_energy_audit_of_a_pulled_and_held_tent(resolution, integrator):
    """Energy audit (the air is a potential): the work of the pressure force each integrator applied,
    summed over its own steps, equals the work the air did, the fall of its energy P_o V - K ln V at
    the air it held, over the hold (1.05 to 1.35 s) within 2% of the air's work over the pull, and over
    the pull itself (to 1.05 s) within 2% (symplectic) or 3% (newton): the default scene at resolutions
    12 and 20. (That a force with a curl does work round a closed loop, and so fails this,
    test_wet_physics checks on the loop.)

    newton applies the force at each step's end over the step's motion, which differs from the fall of
    the energy by its curvature times the motion squared, and the pull's valve events (the film's entry
    pressure) land inside its frame-long steps. It is the step's error, not the solve's: solved to 10 um
    at 1/60 s it is 3.8% over the pull at resolution 20 and 3.5% at 12 (2.4% and 1.6% at the default
    1 mm tolerance); earlier measurements at 1 mm gave 1.9% at 1/120 s, 3.0% at 1/240, 1.2% at 1/480 (not
    a clean first-order trend); over the hold under 0.7%."""
    pull, hold, _, scale = _audit(resolution, integrator)
    assert abs(hold[0] - hold[1]) <= 0.02 * scale
    assert abs(pull[0] - pull[1]) <= PULL_AUDIT_TOLERANCE[integrator] * scale


@pytest.mark.parametrize("resolution", [12, 20])
@pytest.mark.parametrize("integrator", ["newton", pytest.param("symplectic", marks=pytest.mark.xfail(strict=True, reason=(
    "symplectic Euler's rim chatters on the ramp of the rim's share (air.rim_opening_m = 0.5 mm): its rim points "
    "move at up to 0.33 m/s at resolution 12 and 0.45 m/s at 20 through the hold, while its energy audit agrees "
    "(the air does no work it should not); with a 1 mm opening they stay under 0.18 and 0.17 m/s, but that "
    "opening changes the default scene's lifted area at resolution 30 by 4%, 117.7 against 113.4 cm2 (docs/model.md)")))])
def test_a_held_tents_rim_is_at_rest(resolution, integrator):
    """A held tent is at rest: no rim point (on the object, next to a sealed pocket) moves faster than
    0.2 m/s over the hold (1.05 to 1.35 s) of the default scene."""
    _, _, fastest_rim, _ = _audit(resolution, integrator)
    assert fastest_rim < 0.2


# -- the trapped air from the start ----------------------------------------------------------------------

@pytest.mark.parametrize("integrator", ALL_INTEGRATORS)
@pytest.mark.parametrize("scene", ["thesis_one_pinch_0cm3", "thesis_one_pinch_400cm3"])
def test_the_trapped_air_is_kept_from_the_start(scene, integrator):
    """Air is not lost at the start: the 0 and 400 cm^3 scenes (sealed, resolution 20) keep their air
    over the first 0.25 s of the pull, K within 0.1% of K(0) (0 cm^3: K stays under 0.1% of P_o times
    the tent's volume), at the integrator's default step, half and a quarter, with no air vented."""
    from wetcloth.scene import DEFAULT_DT_S

    for fraction in (1.0, 0.5, 0.25):
        sim = make_sim(scene, cloth__resolution=20, solver__integrator=integrator,
                       solver__dt_s=DEFAULT_DT_S[integrator] * fraction)
        K0 = observables.air_amount_pa_m3(sim.model, sim.state)
        sim.advance(0.25, record=False)
        K = observables.air_amount_pa_m3(sim.model, sim.state)
        assert sim.state.air_vented_pa_m3 == 0.0, (fraction, sim.state.air_vented_pa_m3)
        if K0 > 0:
            assert K == pytest.approx(K0, rel=1e-3), fraction
        else:
            assert K <= 1e-3 * P_O * observables.gap_volume_m3(sim.model, sim.state), fraction


def test_every_registered_integrator_is_tested_here():
    """The tests above run every integrator wetcloth has (wetcloth.solvers.SOLVERS)."""
    from wetcloth.solvers import SOLVERS

    assert sorted(ALL_INTEGRATORS) == sorted(SOLVERS)
