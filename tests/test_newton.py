"""The newton integrator: backward Euler as the minimisation of the incremental potential.

Its physical-law tests are the shared ones (conftest.INTEGRATORS holds it: free fall, rest, the
incline, Boyle's piston, the wall, the parameter box, the energy audit and Coulomb's law); these
check what is its own: that each force is the gradient of the potential it minimises, that an
iteration never raises it and a failure is counted, and its extremes at its largest step.
"""

import numpy as np
import pytest

from conftest import assert_corner_bounded, make_sim


def _mid_step_solver(scene="one_pinch", resolution=12, seconds=0.6, sliding=False, **overrides):
    """A newton run stopped inside a step's setup at ``seconds`` (the pull under way, a sealed tent with
    its rim on the ramp, points stuck, free and sliding): the solver with the step's data in place. With
    ``sliding``, the first step from there (within 0.2 s) in which points slide with kinetic friction."""
    sim = make_sim(scene, cloth__resolution=resolution, solver__integrator="newton", **overrides)
    sim.advance(seconds, record=False)
    solver = sim.solver
    direction = solver._direction
    for _ in range(12):
        captured = {}

        def capture(grad, air_h, status, x):
            captured.setdefault("x", x.copy())
            captured.setdefault("status", status.copy())
            return direction(grad, air_h, status, x)

        solver._direction = capture
        sim.step()
        solver._direction = direction
        if not sliding or len(solver._friction["pts"]):
            break
    return sim, solver, captured["x"], captured["status"]


def test_the_potentials_gradient_is_its_derivative():
    """Every force newton steps with is the gradient of the potential it minimises: along random
    directions (moving the points off the object any way, and those that slide along it) the
    central difference of Phi (steps of 10 nm: a spring's energy is only C1 where it passes its rest
    length) matches grad Phi . delta within 1e-6 relative, in the default scene's pull (springs, damping, bending, gravity, adhesion, grip, the pocket's air and, along the
    object, kinetic friction in it)."""
    sim, solver, x, status = _mid_step_solver(seconds=0.7, sliding=True)
    E, grad, _ = solver._potential(x)
    friction = solver._friction["pts"]
    assert solver._air is not None and len(friction) > 0  # the air and friction are in it
    g = solver._d0 + ((x - solver._xn) * solver._n0).sum(axis=1)
    off = ((status == 0) & (g > 1e-4))[:, None]  # off the object, clear of the gap's kink: any direction
    sliding = np.zeros(len(x), bool)
    sliding[friction] = True
    n = solver._n0
    rng = np.random.default_rng(2)
    for motion in ("off the object", "sliding on it"):
        for _ in range(3):
            delta = rng.normal(size=x.shape) * 1e-8
            if motion == "off the object":
                delta = delta * off
            else:  # the sliding points along the object (their friction), clear of the contact's kink
                delta = (delta - (delta * n).sum(axis=1)[:, None] * n) * sliding[:, None]
            up, down = solver._potential(x + delta, want_grad=False), solver._potential(x - delta, want_grad=False)
            assert (up - down) / 2.0 == pytest.approx(float((grad * delta).sum()), rel=1e-6), motion


def test_an_iteration_never_raises_the_potential_and_a_failure_is_counted(monkeypatch):
    """The line search accepts a step only if it lowers Phi (Armijo): every accepted iteration of the
    default scene's pull does. Given directions that climb instead (the Newton direction reversed), no
    step is accepted, the positions stay where the potential is lowest, and each such iteration is
    counted in the state's ``solver_failures``, reported in the run's summary."""
    sim = make_sim("one_pinch", cloth__resolution=12, solver__integrator="newton")
    sim.solver.trace = []
    sim.advance(0.5, record=False)
    assert len(sim.solver.trace) > 30
    assert all(after <= before for _, _, _, before, after, _ in sim.solver.trace)  # equal: a step at round-off
    assert sim.summary()["solver_failures"] == 0
    solver = sim.solver
    direction = solver._direction
    monkeypatch.setattr(solver, "_direction", lambda *a: -direction(*a))
    before = sim.state.solver_failures
    sim.step()
    assert sim.finite
    assert sim.state.solver_failures > before
    assert sim.summary()["solver_failures"] == sim.state.solver_failures


@pytest.mark.parametrize("wetness, air_cm3, height_m", [(0.0, 0.0, 0.30), (1.0, 0.0, 0.30), (1.0, 2000.0, 0.30),
                                                        (1.0, 2000.0, 0.0), (0.0, 2000.0, 0.30)])
def test_parameter_box_corners_at_newtons_largest_step(wetness, air_cm3, height_m):
    """The corners of the parameter box (wetness 0 and 1, trapped air 0 and 2000 cm^3, a pull to 0 and
    30 cm at 1 m/s) at the largest step the scene schema accepts, 0.1 s (six frames a step): finite,
    outside the table, the pinch at its height, a finite pull and pocket pressure."""
    sim = make_sim("thesis_one_pinch_0cm3", cloth__resolution=10, cloth__wetness=wetness,
                   air__initial_volume_cm3=air_cm3, pull__height_m=height_m, pull__speed_m_s=1.0,
                   solver__integrator="newton", solver__dt_s=0.1)
    sim.advance(0.6, record=False)
    assert_corner_bounded(sim.summary(), height_m)


def test_newton_refuses_the_non_conservative_air_force():
    """newton minimises a potential: the object-normal reading of the air's force, which is the gradient
    of none, is refused with a message naming both keys."""
    from wetcloth.scene import SceneError

    with pytest.raises(SceneError, match="air.pressure_force.*solver.integrator = 'newton'"):
        make_sim("one_pinch", cloth__resolution=6, solver__integrator="newton", air__pressure_force="object_normal")
