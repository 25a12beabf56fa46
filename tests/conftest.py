"""Shared helpers for the physics tests."""

import os

# One BLAS thread per test process: the suite runs a worker per core, and OpenBLAS's threads, spinning
# beside the other worker's, made newton's band Cholesky six times slower (3.2 -> 18.8 ms a factorisation
# at 1654 unknowns with two processes on the two cores). Set before numpy loads OpenBLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math

import numpy as np
import pytest

from wetcloth import Simulation

INTEGRATORS = ["symplectic", "implicit", "xpbd", "newton"]
ALL_INTEGRATORS = INTEGRATORS  # (the registry's, wetcloth.solvers.SOLVERS: test_energy checks they agree)


def make_sim(scene=None, **overrides) -> Simulation:
    """A simulation of ``scene`` with ``section__key=value`` overrides (``cloth__resolution=10``)."""
    return Simulation.from_scene(scene, {k.replace("__", "."): v for k, v in overrides.items()})


def cloth_over_table(resolution, gap_of_uv, scene=None) -> Simulation:
    """``scene`` (a 30 cm cloth flat on the table) at ``resolution`` with its gap set to
    ``gap_of_uv(u, v)`` (u, v in [0, 1], u along a row of the grid)."""
    sim = make_sim(scene, cloth__resolution=resolution)
    m, st = sim.model, sim.state
    d, n = m.collider.query(st.x)
    s = np.linspace(0.0, 1.0, resolution)
    v, u = np.meshgrid(s, s, indexing="ij")
    st.x = st.x + (gap_of_uv(u.ravel(), v.ravel()) - d)[:, None] * n
    return sim


@pytest.fixture(params=INTEGRATORS)
def integrator(request):
    return request.param


def pocket_volume_from_mesh(x: np.ndarray, tris: np.ndarray, label: np.ndarray, k: int, lift_gap_m: float = 5e-4,
                            opening_m: float = 5e-4) -> float:
    """Gap volume of pocket k over the plane z = 0 computed here from the mesh alone:
    every triangle with a vertex in the pocket contributes its xy-projected area
    times the mean height of its corners (thesis eq. 3.10, exact for a
    piecewise-linear surface over a plane), times the rim's share of it: each corner's
    rise r through the opening above the lift gap counts by s(r) = 10 r^3 - 15 r^4 + 6 r^5,
    the triangle by 1 - prod (1 - s) (forces/pressure.py, the wet rim's water fills the
    thinnest gaps)."""
    t = tris[(label[tris] == k).any(axis=1)]
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    r = np.clip((np.maximum(x[t][:, :, 2], 0.0) - lift_gap_m) / opening_m, 0.0, 1.0) if opening_m > 0 else np.ones(t.shape)
    share = 1.0 - np.prod(1.0 - r**3 * (10.0 - 15.0 * r + 6.0 * r * r), axis=1)
    return float((np.maximum(area, 0.0) * share * np.maximum(x[t][:, :, 2], 0.0).sum(axis=1) / 3.0).sum())


def assert_corner_bounded(summary: dict, height_m: float) -> None:
    """A parameter-box corner stayed sane: finite, outside the table by less than 1 mm, below 1 m,
    the pinch at its height (1e-9 m), and a finite pull force and pocket pressure."""
    assert summary["finite"]
    assert summary["min_height_m"] > -1e-3
    assert summary["max_height_m"] < 1.0
    assert summary["pull_height_m"] == pytest.approx(height_m, abs=1e-9)
    assert math.isfinite(summary["pull_force_n"]) and math.isfinite(summary["pocket_pressure_pa"])
