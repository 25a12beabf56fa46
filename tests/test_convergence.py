"""Answers that converge: the film's work of adhesion, peeling by the energy balance, one pocket per
tent, air that is never lost, and the default scene against its step and its grid.

The slow versions (the default scene at resolutions 20 to 50, steps down to a quarter of the default
at resolution 30) are marked ``slow``; ``python benchmarks/convergence.py`` prints their table.
"""

import math

import numpy as np
import pytest

from wetcloth import observables
from wetcloth.forces.adhesion import adhesion_energy_j
from wetcloth.forces.bending import bending_energy_j
from wetcloth.forces.gravity import gravity_energy_j

from conftest import INTEGRATORS, make_sim

P_O = 101325.0
G = 9.8
GAMMA = 0.072


def _sealed_air(state) -> float:
    return float(state.pocket_air_pa_m3[state.pocket_sealed].sum()) if len(state.pocket_sealed) else 0.0


def _ledger(state) -> float:
    return state.air_trapped_pa_m3 + state.air_entered_pa_m3 - state.air_vented_pa_m3


# -- the work of adhesion ------------------------------------------------------------------------------

@pytest.mark.parametrize("contact_angle_deg", [0.0, 60.0])
def test_separating_a_flat_wet_patch_costs_the_work_of_adhesion(contact_angle_deg):
    """Young-Dupre: lifting a flat soaked patch off the table quasi-statically, all of it at once,
    costs W = w gamma (1 + cos theta) per area (2 w gamma when the water wets the object), within 5%:
    the pull's work less the weight's, integral F dh - m g h, over the patch's area."""
    size, n = 0.04, 5
    sim = make_sim(None, cloth__size_m=size, cloth__resolution=n, cloth__wetness=1.0, cloth__air_drag_kg_m2_s=0.0,
                   wet__contact_angle_deg=contact_angle_deg, pull__points=[[0.5, 0.5]], pull__shape="square",
                   pull__radius_m=size / 2, pull__speed_m_s=0.01, pull__height_m=0.0, solver__integrator="implicit")
    m = sim.model
    assert m.pinned.all()  # the whole patch is under the fingertip: lifted as one piece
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


def _edge_peel(resolution, integrator="implicit", lift_m=0.06, size_m=0.2):
    """Peel a light soaked cloth off the table by lifting its whole edge v = 0 at 2 cm/s; return the
    pull's work less what the cloth stores (gravity, springs, bending, motion), per area released
    from the film (the change of the cohesive law's potential over W)."""
    n = resolution
    edge = [[c / (n - 1), 0.0] for c in range(n)]
    sim = make_sim(None, cloth__size_m=size_m, cloth__resolution=n, cloth__wetness=1.0,
                   cloth__areal_density_kg_m2=0.01, cloth__air_drag_kg_m2_s=0.0, air__entry_pressure_pa=1.0,
                   pull__points=edge, pull__radius_m=0.0, pull__speed_m_s=0.02, pull__height_m=lift_m,
                   solver__integrator=integrator)
    m, st = sim.model, sim.state
    springs = sim.solver.forces.springs

    def stored():
        d, _ = m.collider.query(st.x)
        return (observables.kinetic_energy_j(m, st) + springs.energy_j(st.x) + bending_energy_j(m.bending, st.x)
                + gravity_energy_j(m.mass_kg, m.gravity_m_s2, st.x)), adhesion_energy_j(m.adhesion_pa, m.capillary_range_m,
                                                                                    m.area_m2, d)

    e0, u0 = stored()
    work, h_prev = 0.0, st.pinch_height_m.copy()
    while st.pinch_height_m.min() < lift_m - 1e-12:
        sim.step()
        dirs = np.array([p.direction for p in m.pinches])
        work += float(((st.pinch_force_n * dirs).sum(axis=1) * (st.pinch_height_m - h_prev)).sum())
        h_prev = st.pinch_height_m.copy()
    e1, u1 = stored()
    released_m2 = (u1 - u0) / m.adhesion_work_j_m2
    assert released_m2 > 0.02 * size_m * size_m  # it really peeled (over 2% of the cloth)
    return (work - (e1 - e0)) / released_m2, m.adhesion_work_j_m2


def test_peeling_costs_the_work_of_adhesion_at_two_resolutions():
    """Energy balance of a peel (Kendall 1975, F (1 - cos phi) = W b, is this balance for an
    inextensible strip): the pull's work less the energy the cloth stores, per area peeled, is the
    film's work of adhesion W within 20%, and resolutions 16 and 24 agree within 10%. With the film's
    own 0.5 mm range each grid point would snap off under its peak suction, costing several times W
    and more the coarser the grid."""
    coarse, W = _edge_peel(16)
    fine, _ = _edge_peel(24)
    assert coarse == pytest.approx(W, rel=0.2)
    assert fine == pytest.approx(W, rel=0.2)
    assert fine == pytest.approx(coarse, rel=0.1)


# -- pockets -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_one_pinch_makes_one_sealed_pocket(integrator):
    """One tent, one pocket: the default scene's centre pull keeps a single sealed pocket at every
    frame once its tent has formed (the rim's narrow contact bands do not seal off fresh pockets)."""
    sim = make_sim("one_pinch", cloth__resolution=20, solver__integrator=integrator)
    rows = sim.advance(1.5)
    counts = [r["sealed_pockets"] for r in rows if r["pull_height_m"] >= 0.01]
    assert counts and all(c == 1 for c in counts), counts


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_two_pinches_make_one_or_two_sealed_pockets(integrator):
    """Two tents make one pocket or two, never fragments: the two-pinch scene keeps one or two sealed
    pockets at every frame once its tents have formed."""
    sim = make_sim("two_pinch", cloth__resolution=20, solver__integrator=integrator)
    rows = sim.advance(1.5)
    counts = [r["sealed_pockets"] for r in rows if r["pull_height_m"] >= 0.01]
    assert counts and all(c in (1, 2) for c in counts), counts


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


def test_air_is_conserved_through_merges_splits_closures_and_vents():
    """The total air K of the sealed pockets changes only through the rim and the free edge: at every
    step, sum K = K(0) + trapped + entered - vented (relative 1e-9 of the largest amount), over a run
    in which pockets are born, merge, split or close, air breaks in, and a pocket vents."""
    sim = make_sim("real_two_pinch_400cm3", cloth__resolution=14, pull__speed_m_s=0.2, pull__height_m=0.12,
                   pull__points=[[0.3, 0.5], [0.75, 0.75]], solver__integrator="implicit")
    st = sim.state
    K0 = _sealed_air(st)
    scale = K0
    ups = downs = 0
    prev = int(st.pocket_sealed.sum())
    for k in range(900):
        if k == 600:
            sim.control.pull_height_m = 0.0  # lower the pinches again: pockets close
        sim.step()
        assert sim.finite
        scale = max(scale, _sealed_air(st), abs(_ledger(st)))
        assert _sealed_air(st) == pytest.approx(K0 + _ledger(st), abs=1e-9 * scale)
        count = int(st.pocket_sealed.sum())
        ups += count > prev
        downs += count < prev
        prev = count
    assert ups >= 1 and downs >= 1  # pockets appeared and disappeared
    assert st.air_entered_pa_m3 != 0.0  # air passed the rim
    assert st.air_vented_pa_m3 > 0.0  # and a pocket opened to the free edge
