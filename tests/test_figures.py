"""The pressure convention and the figures a person reads: titles, times, scales, framing, the object.

The laws checked: one quantity (P - P_o on the cloth, suction negative) and one
map, white at zero, everywhere; a live run's scale comes from the scene alone
(never from what was seen); a comparison's scale is shared, symmetric and shows
every variant's pressures; titles use the keys' plain names and units and the
time since the variant's start, rounded for people; a title is never cut off;
the view holds the cloth tightly; the object is drawn inside its real surface,
so the cloth on it is never hidden by it.
"""

from __future__ import annotations

import io
import math
from types import SimpleNamespace

import numpy as np
import pytest

from wetcloth import Simulation
from wetcloth import render
from wetcloth.colour import (LABEL, STOPS, PressureScale, data_scale, legend_line, map_rgb, pressure_on_cloth_pa,
                             scene_scale)


def image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


# ---------------------------------------------------------------- the convention


def test_a_cloth_at_atmospheric_pressure_is_white_and_suction_is_blue_on_every_scale():
    for scale in (PressureScale(5.0, 5.0), PressureScale(101.325, 1.0), PressureScale(0.1, 0.1)):
        np.testing.assert_allclose(scale.rgb(np.zeros(3)), 1.0)  # white, whatever the scale
        blue, red = scale.rgb(np.array([-scale.limit_kpa * 1000.0, scale.limit_kpa * 1000.0]))
        assert blue[2] > blue[0] + 0.3 and red[0] > red[2] + 0.2  # suction blue, overpressure red
        np.testing.assert_allclose(scale.value(scale.position([-0.7, 0.03, 3.0])), np.clip([-0.7, 0.03, 3.0],
                                   -scale.limit_kpa, scale.limit_kpa), rtol=1e-12)  # position and value invert
    np.testing.assert_allclose(map_rgb(np.array([-1.0, 0.0, 1.0])), STOPS[[0, 5, -1]])
    assert "P − P_o" in LABEL and "suction" in LABEL


def test_a_live_runs_scale_comes_from_the_scene_and_a_setting_only():
    wet = Simulation.from_scene("one_pinch", {"cloth.resolution": 6}).model
    s = scene_scale(wet)
    assert s.limit_kpa == pytest.approx(wet.entry_pressure_pa / 1000.0) and s.linear  # the entry pressure
    assert "entry pressure" in legend_line(s) and s.range_text() in legend_line(s)
    sealed = Simulation.from_scene("thesis_one_pinch_400cm3", {"cloth.resolution": 6}).model
    s = scene_scale(sealed)  # no entry pressure: a vacuum can form; logarithmic past LINEAR_KPA_UNCAPPED
    assert s.limit_kpa == pytest.approx(sealed.atmospheric_pressure_pa / 1000.0) and not s.linear
    assert abs(s.position(-0.3)) > 0.2  # a dome's few hundred pascals still show
    dry = Simulation.from_scene("dry_one_pinch", {"cloth.resolution": 6}).model
    assert scene_scale(dry).limit_kpa == 1.0
    assert scene_scale(wet, 2.0) == PressureScale(2.0, 2.0, "set by hand")
    for bad in (0.0, -1.0, math.nan, math.inf, "5", True):
        with pytest.raises(ValueError, match="pressure scale = .* is not allowed"):
            scene_scale(wet, bad)


def test_a_comparisons_scale_is_shared_symmetric_and_shows_every_variant():
    vacuum, dome = [np.array([0.0, -101325.0])], [np.array([-663.0, 109.0]), np.array([-20.0])]
    s = data_scale([vacuum, dome])
    assert s.limit_kpa >= 101.325 and s.limit_kpa < 1.2 * 101.325  # the strongest variant, rounded up a little
    assert s.linear_kpa <= 0.663 and not s.linear  # logarithmic past the weakest variant's peak
    assert s.position(-101.325) < -0.98 and s.position(-0.663) < -0.25 and s.position(0.109) > 0.05
    assert s.position(0.5) == -s.position(-0.5)  # symmetric
    close = data_scale([[np.array([-4000.0])], [np.array([-2500.0])]])
    assert close.linear and close.limit_kpa == pytest.approx(4.0)
    assert data_scale([[np.zeros(4)]]).limit_kpa == 0.1  # nothing sealed: a small scale, everything white
    ticks = s.ticks_kpa()
    assert ticks == [-t for t in reversed(ticks)] and 0.0 in ticks and ticks[-1] == s.limit_kpa


def test_the_pressure_on_the_cloth_is_the_pockets_where_its_air_loads_and_zero_where_it_does_not():
    """Inside a sealed pocket the pocket's P - P_o; a point joined to the pocket across a narrow contact band but
    barely off the table (the air loads none of its triangles) reads 0, as its force is 0: not a patch of suction."""
    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 21})
    m, st = sim.model, sim.state
    n = m.n
    assert np.all(pressure_on_cloth_pa(m, st) == 0.0)  # flat, nothing sealed
    r, c = np.divmod(np.arange(n * n), n)
    bump = (np.abs(r - 10) <= 3) & (np.abs(c - 10) <= 3)  # a 7 x 7 patch lifted 5 mm
    stray = (r == 10) & (c == 16)  # two rows out from the patch's rim, 0.1 mm up: under lift_gap_m
    st.x[bump, 2] = 5e-3
    st.x[stray, 2] = 1e-4
    st.pocket_label = np.where(bump | stray, 0, -1)
    st.pocket_sealed = np.array([True])
    st.pocket_pressure_pa = np.array([m.atmospheric_pressure_pa - 3000.0])
    p = pressure_on_cloth_pa(m, st)
    inner = (np.abs(r - 10) <= 2) & (np.abs(c - 10) <= 2)
    np.testing.assert_allclose(p[inner], -3000.0, rtol=1e-12)
    assert p[stray][0] == 0.0
    assert np.all(p[~(bump | stray)] <= 0.0) and np.all(p[~(bump | stray)] > -3000.0)  # the rim fades
    assert np.all(p[(np.abs(r - 10) > 4) | (np.abs(c - 10) > 4)][:10] == 0.0)
    st.pocket_sealed = np.array([False])  # an open pocket is at atmospheric pressure
    assert np.all(pressure_on_cloth_pa(m, st) == 0.0)


# ---------------------------------------------------------------- words and times


def test_titles_use_the_keys_plain_names_and_units():
    assert render.value_label("air.initial_volume_cm3", 400.0) == "Trapped air: 400 cm³"
    assert render.value_label("pull.height_m", 0.1) == "Pull height: 10 cm"
    assert render.value_label("cloth.wetness", 0.5) == "Wetness: 0.5"
    assert render.value_label("air.entry_pressure_pa", 5000.0) == "Entry pressure: 5 kPa"
    assert render.value_label("solver.integrator", "xpbd") == "Integrator: xpbd"
    assert render.value_label("wet.surface_tension_n_m", 0.072) == "Surface tension: 0.072 N/m"  # read off the name
    from wetcloth.record import make_jobs, plan_variants

    jobs = make_jobs(plan_variants("one_pinch", ["cloth.resolution=6"], ["air.initial_volume_cm3=0,400"]), 0.1,
                     None, render.Camera())
    assert [j.label for j in jobs] == ["Trapped air: 0 cm³", "Trapped air: 400 cm³"]


def test_times_are_since_the_variants_start_and_rounded_for_people():
    from wetcloth.record import panel_caption
    from wetcloth.record.output import for_people

    assert render.time_text(1.4999999999999996) == "1.50 s" and render.time_text(-1e-12) == "0.00 s"
    s = {"at_s": 0.5, "t_s": 21.67, "t_rel_s": 0.5000000001, "pull_height_m": 0.05}
    assert panel_caption(s) == "t = 0.50 s, pull 5.0 cm"  # not the absolute 21.67 s
    assert for_people({"t_s": 1.4999999999999996, "steps": 90})["t_s"] == 1.5
    assert for_people({"t_s": None}) == {"t_s": None}


def test_a_recording_from_a_running_simulation_counts_time_from_its_own_start(tmp_path):
    from wetcloth.record import run_job
    from wetcloth.record.jobs import Job

    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 6})
    sim.advance(0.2, record=False)
    job = Job(0, "00_base", "live", {}, None, 0.05, (0.0, 0.05), render.Camera(), frame_px=(320, 240))
    r = run_job(job, sim=sim)
    assert [round(s["t_rel_s"], 6) for s in r.snapshots] == [0.0, pytest.approx(0.05, abs=sim.model.dt_s)]
    assert r.snapshots[0]["t_s"] == pytest.approx(0.2, abs=1e-9) and r.start_t_s == pytest.approx(0.2, abs=1e-9)
    assert sorted(r.frames) == ["frame_t0.000s.png", "frame_t0.050s.png"]


def test_curves_carry_a_title_and_say_why_a_line_starts_off_zero():
    from wetcloth.record.output import curves_caption, curves_title

    def result(label, values, h0, air):
        return SimpleNamespace(label=label, values=values, rows=[{"pull_height_m": h0}], initial_air_cm3=air)

    results = [result("Trapped air: 0 cm³", {"air.initial_volume_cm3": 0.0}, 0.0, 0.0),
               result("Trapped air: 400 cm³", {"air.initial_volume_cm3": 400.0}, 0.012, 400.0)]
    assert curves_title(results, "pull_height_m").startswith("Trapped air compared: gap volume")
    caption = curves_caption(results, "pull_height_m")
    assert "Trapped air: 400 cm³ starts at 1.2 cm: the dome of trapped air" in caption
    assert "Trapped air: 0 cm³ starts" not in caption
    png = render.curves_figure([{"label": "a", "rows": [{"t_s": 0.1, "gap_volume_cm3": 1.0, "pocket_pressure_pa":
                                                          101325.0, "pull_force_n": 0.0}] * 2,
                                 "atmospheric_pressure_pa": 101325.0}], x_key="t_s", title="A title",
                               caption="A caption\nsecond line")
    img = image(png)
    assert (img[:3] > 250).all() and (img[-3:] > 250).all()  # nothing drawn across the top or bottom edge
    assert (img[: 40].min(axis=2) < 100).any()  # the title is there


# ---------------------------------------------------------------- framing and the object


def test_a_frame_is_tight_on_the_cloth_and_its_title_is_not_cut_off():
    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 12})
    x, tris = sim.mesh()
    x[:, 2] += 0.05 * np.exp(-(x[:, 0] ** 2 + x[:, 1] ** 2) / 0.003)  # a tent
    objects = dict(zip(("vertices", "faces"), render.object_surface(sim.model, around=render.bounds_of([x]))),
                   kind="plane")
    png = render.render_frame(x, tris, np.zeros(len(x)), title="Trapped air: 400 cm³\nt = 0.50 s, pull 5.0 cm",
                              objects=objects)
    img = image(png)
    assert (img[:4] > 250).all(), "something is drawn across the top edge: a title cut off"
    assert (img[4:render.TITLE_PX].min(axis=2) < 100).any(), "no title"
    # The cloth (white to grey, neutral) spans most of the picture left of the colour bar.
    pic = img[render.TITLE_PX + 8:, :640]
    neutral = (np.abs(pic[..., 0] - pic[..., 2]) < 12) & (pic[..., 0] < 245)
    cols = np.flatnonzero(neutral.any(axis=0))
    assert cols.max() - cols.min() > 0.85 * 640
    frame = render.view_frame([x], render.Camera())
    right, up, _ = render.Camera().axes()
    assert (x @ right).min() >= frame[0] and (x @ right).max() <= frame[1]  # every point in view
    assert (x @ up).min() >= frame[2] and (x @ up).max() <= frame[3]


def test_comparison_panels_share_one_view_and_titles_sit_inside_their_cells():
    sim = Simulation.from_scene("one_pinch", {"cloth.resolution": 8})
    x, tris = sim.mesh()
    panels = [[{"x": x + [0.0, 0.0, 0.01 * k], "triangles": tris, "dp_pa": np.full(len(x), -1000.0 * k),
                "title": f"Trapped air: {k} cm³\nt = 0.{k}0 s"} for k in range(3)] for _ in range(2)]
    norm = render.figure_norm([[p["dp_pa"] for p in row] for row in panels])
    img = image(render.comparison_figure(panels, camera=render.Camera(), norm=norm))
    assert img.shape[:2] == (2 * render.PANEL_PX[1], 3 * render.PANEL_PX[0] + render.BAR_PX)
    for i in range(2):
        cell_top = img[i * render.PANEL_PX[1]: i * render.PANEL_PX[1] + render.TITLE_PX, : 3 * render.PANEL_PX[0]]
        assert (cell_top[:2] > 250).all() and (cell_top.min(axis=2) < 100).any()


@pytest.mark.parametrize("scene", ["one_pinch", "sphere_drape", "box_drape", "mesh_drape"])
def test_the_object_is_drawn_inside_its_real_surface(scene):
    m = Simulation.from_scene(scene, {"cloth.resolution": 12}).model
    v, f = render.object_surface(m, max_edge_m=0.03)
    d, _ = m.collider.query(v)
    gap = render.draw_clearance_m(m)
    assert gap >= 1e-3 and len(f) > 0
    assert d.max() < -0.5 * gap, "a drawn vertex outside the object: it would show through the cloth on it"
    if scene == "sphere_drape":  # a cloth cell's diagonal sags h^2 / (4 R) into a sphere: the clearance covers it
        assert gap > m.spacing_m ** 2 / (4 * m.collider.radius)
    assert render.object_surface(Simulation.from_scene("one_pinch", {"cloth.resolution": 6, "object.kind": "none"}
                                                       ).model) is None
