"""The small-steps XPBD integrator (the default): its pieces against the laws they stand for.

The physical-law tests of test_core_physics.py and test_wet_physics.py run it
too (tests/conftest.py, INTEGRATORS). These check what is particular to it: the
pull is the cloth's weight (XPBD's impulses conserve momentum), the pockets'
pocket passes solve Boyle's law implicitly, the substeps converge at first order,
the compiled sweep is the NumPy sweep, it is stable at every corner of the
parameter box at its largest accepted step, and its knobs are validated.
"""


import numpy as np
import pytest

from wetcloth import SceneError, observables
from wetcloth.scene import DEFAULT_ITERATIONS
from wetcloth.solvers import _xpbd_kernels
from wetcloth.solvers.xpbd import SmallStepsXPBD

from conftest import assert_corner_bounded, make_sim

G = 9.8


def _hanging(resolution=10, **kw):
    return make_sim(None, object__kind="none", pull__points=[[0.0, 1.0], [1.0, 1.0]], pull__height_m=0.0,
                    cloth__resolution=resolution, solver__integrator="xpbd", **kw)


def test_pull_of_a_hanging_cloth_at_rest_is_its_weight():
    """Momentum: a cloth hanging at rest from two pinched corners (drag and damping let it settle
    in 3 s) is held by its weight, sum m_i g, within 1% (XPBD's constraint impulses conserve
    momentum, so the pinches' reaction read from them is the force that holds the cloth)."""
    sim = _hanging(cloth__damping_s=1e-3, cloth__air_drag_kg_m2_s=3.0)
    sim.advance(3.0, record=False)
    assert sim.summary()["kinetic_energy_j"] < 1e-6
    weight = float(np.asarray(sim.model.mass_kg).sum()) * G
    assert observables.pull_force_n(sim.model, sim.state) == pytest.approx(weight, rel=0.01)


def test_pocket_passes_solve_boyle_implicitly():
    """Boyle (eq. 3.8) implicit in the substep: from a predicted state x*, the pocket constraint's passes
    alone converge to the pressure difference q with (q + P_o) (V* + c q) = K (relative 1e-9), V* the
    volume at x* and c q the volume that q's own displacement h^2 q g / m adds (c = h^2 sum |g|^2 / m);
    the points end displaced by exactly that (the volume V* + c q, relative 1e-9)."""
    sim = make_sim(None, cloth__resolution=10, cloth__wetness=1.0, air__initial_volume_cm3=400.0,
                   pull__points=[[0.5, 0.5]], pull__hold_edge=True, solver__integrator="xpbd")
    sim.advance(0.1, record=False)
    s, st, air = sim.solver, sim.state, sim.solver.forces.air
    h = sim.model.dt_s / s.substeps
    x = st.x.copy()
    d, n = sim.model.collider.query(x)
    air.update(st, x, d, n, 0.0)
    k = int(np.flatnonzero(st.pocket_sealed)[0])
    assert air.stiffness[k] > 0
    pockets = s._pockets_updated(st, air, x)
    pt, lab, g, V_ref, _, _, _, _, cs = pockets
    M = len(V_ref)
    rng = np.random.default_rng(3)
    x_pred = x + 1e-4 * rng.standard_normal(x.shape) * s.free[:, None]
    xs, lam = x_pred.copy(), np.zeros(M)
    no_contact = np.zeros(len(x), bool)  # the object's cap on suction's pull stays out of this check
    for _ in range(30):
        s._pocket_pass(pockets, xs, x, d, n, no_contact, h, lam)
    q = lam[k] / (h * h)
    P_o = sim.model.atmospheric_pressure_pa
    sel = lab == k
    V_star = V_ref[k] + float((g[sel] * (x_pred[pt[sel]] - x[pt[sel]])).sum())
    c = h * h * cs[k]
    assert (q + P_o) * (V_star + c * q) == pytest.approx(st.pocket_air_pa_m3[k], rel=1e-9)
    V_end = V_ref[k] + float((g[sel] * (xs[pt[sel]] - x[pt[sel]])).sum())
    assert V_end == pytest.approx(V_star + c * q, rel=1e-9)


def _hanging_plate(substeps, iterations):
    # Hung by a plate at each corner (one stiff spring on the corner point): a fingertip's one
    # constraint on the mean of the corner's points converges slower than first order here at
    # one pass a substep (error ratios 1.24 and 1.66; README, the pinch).
    sim = _hanging(resolution=8, solver__substeps=substeps, solver__iterations=iterations, pull__grip="plate")
    sim.advance(0.2, record=False)
    return sim.state.x.copy()


def test_substeps_of_one_pass_converge_at_first_order():
    """Substeps of one pass: a cloth hanging from two corners, positions at t = 0.2 s against 320
    substeps per 1/60 s; doubling the substeps from 10 to 20 to 40 divides the error by 1.5 to 2.6
    each time (first order in the substep, as symplectic Euler)."""
    ref = _hanging_plate(320, 1)
    errors = [np.abs(_hanging_plate(s, 1) - ref).max() for s in (10, 20, 40)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.5 < r < 2.6 for r in ratios), (errors, ratios)


def test_substeps_of_the_default_passes_converge_at_least_at_first_order():
    """The default's four passes a substep: the same hanging cloth against 1,280 substeps; doubling
    the substeps from 20 to 40 to 80 divides the error by at least 1.8 each time (at least first
    order: the passes also shrink their own residual, which falls faster than h; measured 3.5 and
    3.8)."""
    passes = DEFAULT_ITERATIONS["xpbd"]
    ref = _hanging_plate(1280, passes)
    errors = [np.abs(_hanging_plate(s, passes) - ref).max() for s in (20, 40, 80)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(r > 1.8 for r in ratios), (errors, ratios)


@pytest.mark.skipif(not _xpbd_kernels.AVAILABLE, reason="numba is not installed: only the NumPy sweep exists")
def test_compiled_sweep_is_the_numpy_sweep():
    """The numba kernels visit the constraints in the NumPy sweep's order: 0.1 s of a wet pull with a
    trapped pocket (1,440 substeps, the pockets relabelled mid-step as points touch and lift) ends at
    the same positions either way (1e-9 m: rounding only; the ringing tent amplifies a 1e-15 m
    difference to about 1e-8 m by 0.3 s)."""
    out = []
    for compiled in (True, False):
        sim = make_sim("thesis_one_pinch_400cm3", cloth__resolution=12, solver__integrator="xpbd")
        sim.solver.compiled = compiled
        sim.advance(0.1, record=False)
        out.append(sim.state.x.copy())
    assert np.abs(out[0] - out[1]).max() < 1e-9


CORNERS = [(w, a, h) for w in (0.0, 1.0) for a in (0.0, 2000.0) for h in (0.0, 0.30)]


@pytest.mark.parametrize("wetness,air_cm3,height_m", CORNERS)
def test_parameter_box_corners_at_the_largest_accepted_step(wetness, air_cm3, height_m):
    """Stability at the extremes at the largest step the schema accepts: solver.dt_s = 0.1 s in one
    substep of one pass (resolution 12, a pull at 1 m/s). Every corner of wetness {0, 1} x trapped
    air {0, 2000 cm^3} x pull height {0, 0.30 m} stays finite, outside the table by less than 1 mm,
    below 1 m, with a finite pull force and pocket pressure, and the pinch reaches its height."""
    sim = make_sim("thesis_one_pinch_0cm3", cloth__resolution=12, cloth__wetness=wetness,
                   air__initial_volume_cm3=air_cm3, pull__height_m=height_m, pull__speed_m_s=1.0,
                   solver__integrator="xpbd", solver__dt_s=0.1, solver__substeps=1, solver__iterations=1)
    sim.advance(1.0, record=False)
    assert_corner_bounded(sim.summary(), height_m)


@pytest.mark.parametrize("key,value", [("solver.substeps", -1), ("solver.substeps", 2.5), ("solver.iterations", 1001),
                                       ("solver.integrator", "pbd")])
def test_bad_knobs_name_key_value_and_range(key, value):
    """A bad solver value is one SceneError naming the key, the value and what is allowed."""
    with pytest.raises(SceneError) as err:
        make_sim(None, **{key.replace(".", "__"): value})
    msg = str(err.value)
    assert key in msg and repr(value) in msg
    assert ("[0, " in msg) or ("one of" in msg and "'xpbd'" in msg)


def test_xpbds_default_is_one_frame_in_120_substeps_of_four_passes():
    """xpbd's defaults: a step of one frame (1/60 s) in 120 substeps of four passes."""
    sim = make_sim(None, cloth__resolution=6, solver__integrator="xpbd")
    assert isinstance(sim.solver, SmallStepsXPBD)
    assert sim.model.dt_s == pytest.approx(1.0 / 60.0)
    assert (sim.solver.substeps, sim.solver.iterations) == (120, 4)
    sim.step()
    assert sim.solver.last_iterations == 480
    assert observables.is_finite(sim.state)
