"""Shared helpers for the physics tests."""

import math

import numpy as np
import pytest

from wetcloth import Simulation

INTEGRATORS = ["symplectic", "implicit", "xpbd"]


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


def pocket_volume_from_mesh(x: np.ndarray, tris: np.ndarray, label: np.ndarray, k: int) -> float:
    """Gap volume of pocket k over the plane z = 0 computed here from the mesh alone:
    every triangle with a vertex in the pocket contributes its xy-projected area
    times the mean height of its corners (thesis eq. 3.10, exact for a
    piecewise-linear surface over a plane)."""
    t = tris[(label[tris] == k).any(axis=1)]
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    return float((np.maximum(area, 0.0) * (a[:, 2] + b[:, 2] + c[:, 2]) / 3.0).sum())


def assert_corner_bounded(summary: dict, height_m: float) -> None:
    """A parameter-box corner stayed sane: finite, outside the table by less than 1 mm, below 1 m,
    the pinch at its height (1e-9 m), and a finite pull force and pocket pressure."""
    assert summary["finite"]
    assert summary["min_height_m"] > -1e-3
    assert summary["max_height_m"] < 1.0
    assert summary["pull_height_m"] == pytest.approx(height_m, abs=1e-9)
    assert math.isfinite(summary["pull_force_n"]) and math.isfinite(summary["pocket_pressure_pa"])
