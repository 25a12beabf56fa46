"""The projective-dynamics integrator: its pieces against the laws they stand for.

The physical-law tests of test_core_physics.py and test_wet_physics.py run
with it when it is added to INTEGRATORS in tests/conftest.py (it is not, to keep
the suite's time: it is the measured runner-up, see the README). These check what
is particular to it: the local step's projections converge to the spring law
(with the compression ratio and the damping), the iterations converge to
backward Euler, and the pockets' Boyle stiffness enters exactly through Woodbury
without refactoring.
"""

import numpy as np
import pytest

from wetcloth.forces import Forces

from conftest import make_sim



def _hanging(**kw):
    return make_sim(None, object__kind="none", pull__points=[[0.0, 1.0], [1.0, 1.0]], pull__height_m=0.0,
                    cloth__resolution=8, solver__integrator="projective", **kw)


@pytest.mark.parametrize("stretch", [1.2, 0.7])
def test_converged_projection_gives_the_spring_law_with_compression_ratio_and_damping(stretch):
    """Each spring's quadratic w/2 |d - p|^2 pulls with w (d - p) at its projection p. That must be
    the spring's own law, k (l - L) u in tension and ratio k (l - L) u in compression, plus the
    damping c (dv . u) u with dv the change of d over the substep divided by h (relative 1e-12)."""
    sim = _hanging()
    s = sim.solver
    h = 1e-3
    s._prepare(h)
    rng = np.random.default_rng(1)
    x = np.asarray(sim.model.x_start) * stretch + 1e-4 * rng.standard_normal((sim.model.n_points, 3))
    x_old = x + 1e-4 * rng.standard_normal(x.shape)
    d = x[s.sj] - x[s.si]
    d_old = x_old[s.sj] - x_old[s.si]
    wp = s._projections(d.copy(), d_old, s.rest, s.damp_frac, s.w)
    pd_force = s.w[:, None] * d - wp  # force on point i along d
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    stretch_m = length - s.rest
    ratio = sim.model.scene["cloth"]["compression_ratio"]
    k = np.asarray(sim.model.stiffness_n_m)
    c = np.asarray(sim.model.damping_n_s_m)
    law = (k * np.where(stretch_m > 0, stretch_m, ratio * stretch_m) + c * (((d - d_old) / h) * u).sum(axis=1))[:, None] * u
    assert np.abs(pd_force - law).max() <= 1e-12 * np.abs(law).max()
    assert (stretch_m > 0).all() if stretch > 1 else (stretch_m < 0).any()


def test_iterations_converge_to_backward_euler():
    """With enough local/global passes one step is backward Euler: M (v - v_n) / h = F(x, v) at the
    step's end, F the full force of wetcloth.forces at the new positions and velocities. A hanging
    cloth swinging from two corners, one step of 1/600 s: after 3000 passes the residual on the free
    points is below 1e-5 of the largest force and below 1% of the residual after 10 passes."""

    def residual(passes):
        sim = _hanging(solver__dt_s=1.0 / 600.0, solver__substeps=1, solver__iterations=4)
        sim.advance(0.1, record=False)  # swinging
        sim.solver.iterations = passes
        x_n, v_n = sim.state.x.copy(), sim.state.v.copy()
        sim.step()
        m, st = sim.model, sim.state
        d = np.full(m.n_points, np.inf)
        n = np.zeros((m.n_points, 3))
        f = Forces(m).evaluate(st, st.x, st.v, d, n, 0.0).copy()
        free = ~np.asarray(m.pinned)
        assert np.abs(st.x - x_n).max() > 1e-4  # it really moved
        res = np.asarray(m.mass_kg)[:, None] * (st.v - v_n) / m.dt_s - f
        return np.abs(res[free]).max(), np.abs(f[free]).max()

    r10, _ = residual(10)
    r3000, f_max = residual(3000)
    assert r3000 < 1e-5 * f_max
    assert r3000 < 0.01 * r10


def test_boyle_stiffness_through_woodbury_equals_the_direct_solve():
    """Sherman-Morrison-Woodbury: the pockets' rank-one Boyle terms applied against the prefactored
    matrix give the solution of (A + sum_k s_k g_k g_k^T) x = b computed directly (relative 1e-9),
    and the step never refactors: the factor made for the step size is the one used throughout."""
    sim = make_sim(None, cloth__resolution=10, cloth__wetness=1.0, air__initial_volume_cm3=400.0,
                   pull__points=[[0.5, 0.5]], pull__hold_edge=True, solver__integrator="projective")
    sim.advance(0.1, record=False)
    s = sim.solver
    factor = s.factor
    air = s.forces.air
    assert (air.stiffness > 0).any()
    wood = s._woodbury(air, sim.state.x.copy(), 1.0)  # a long step: every stiff pocket joins
    assert wood is not None
    A = s.A_FF.toarray()
    nF = A.shape[0]
    # The rank-one terms on the free points, assembled densely here from the pockets' gradients.
    S = np.zeros((3 * nF, 3 * nF))
    pos = np.cumsum(~np.asarray(sim.model.pinned)) - 1
    for k in np.flatnonzero(air.stiffness > 0):
        sel = (air.grad_label == k) & ~np.asarray(sim.model.pinned)[air.grad_point]
        g = np.zeros((nF, 3))
        g[pos[air.grad_point[sel]]] = air.grad[sel]
        S += air.stiffness[k] * np.outer(g.ravel(), g.ravel())
    big = np.kron(A, np.eye(3)) + S
    b = np.random.default_rng(2).standard_normal((nF, 3))
    x = s.factor.solve(b)
    s._woodbury_correct(wood, x)
    direct = np.linalg.solve(big, b.ravel()).reshape(nF, 3)
    assert np.abs(x - direct).max() <= 1e-9 * np.abs(direct).max()
    sim.advance(0.1, record=False)
    assert s.factor is factor
