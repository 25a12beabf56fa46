"""The web app's plumbing without a browser: control channel, simulation thread, server, GLB writer.

The laws checked: GUI events reach the solver only between two steps (a
step never sees its control change under it); events from several threads
are all applied, each thread's in its order; out-of-range values are clamped
into the slider's range and unusable ones refused without stopping the
simulation; a non-finite state pauses the run and never reaches a frame; the
server listens on loopback unless asked; the GLB the browser gets holds the
mesh and its colours exactly.
"""

from __future__ import annotations

import io
import math
import threading
import time

import numpy as np
import pytest

from wetcloth.cli import main, parser
from wetcloth_app.control import ControlChannel, ControlError
from wetcloth_app.glb import mesh_glb, srgb_to_linear
from wetcloth_app.runner import SimulationRunner

SMALL = {"cloth.resolution": 8}


def wait_for(predicate, timeout_s=30.0, poll_s=0.01):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()


@pytest.fixture
def runner():
    r = SimulationRunner("one_pinch", SMALL, realtime=False)
    yield r
    r.stop()


def test_event_from_another_thread_reaches_the_solver_between_steps(runner):
    seen = []
    solver = runner.sim.solver
    inner = solver.step

    def step(state_in, state_out, control, dt):
        before = control.pull_height_m
        time.sleep(0.002)  # a write from another thread would land inside the step
        inner(state_in, state_out, control, dt)
        seen.append((before, control.pull_height_m))

    solver.step = step
    runner.start()
    assert wait_for(lambda: len(seen) > 5)
    t = threading.Thread(target=lambda: runner.channel.set("pull_height_cm", 12.0))
    t.start()
    t.join()
    assert wait_for(lambda: any(b == 0.12 for b, _ in seen))
    n = len(seen)
    assert wait_for(lambda: len(seen) > n + 5)
    snapshot = list(seen)
    assert all(b == a for b, a in snapshot), "the control changed during a step"
    first = next(i for i, (b, _) in enumerate(snapshot) if b == 0.12)
    assert all(b == 0.05 for b, _ in snapshot[:first])  # one_pinch pulls to 5 cm before the event
    assert all(b == 0.12 for b, _ in snapshot[first:])


def test_concurrent_events_from_two_threads_lose_nothing(runner):
    runner.start()
    got = []  # appended by the simulation thread only
    n = 400

    def post(tid):
        for i in range(n):
            runner.channel.command("call", lambda r, key=(tid, i): got.append(key))
            runner.channel.set("pull_height_cm" if tid == 0 else "colouring",
                               (i % 30) + 0.5 if tid == 0 else ("gap height", "none")[i % 2])

    threads = [threading.Thread(target=post, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wait_for(lambda: len(got) == 2 * n)
    assert sorted(got) == sorted((k, i) for k in (0, 1) for i in range(n))
    for k in (0, 1):
        assert [i for tid, i in got if tid == k] == list(range(n)), "a thread's events were reordered"
    assert wait_for(lambda: runner.applied["pull_height_cm"] == ((n - 1) % 30) + 0.5)
    assert runner.applied["colouring"] == ("gap height", "none")[(n - 1) % 2]
    assert wait_for(lambda: runner.sim.control.pull_height_m == (((n - 1) % 30) + 0.5) / 100.0)


def test_out_of_range_values_are_clamped_or_refused(runner):
    ch = runner.channel
    runner.start()
    assert ch.set("pull_height_cm", 1e9) == 30.0  # the slider's top
    assert ch.set("pull_height_cm", -4.0) == 0.0
    assert ch.set("wetness", 3.0) == 1.0
    assert ch.set("air_volume_cm3", 1e7) == 2000.0
    assert ch.settings["resolution"].check("resolution", 10**6) == 100  # (not applied: a 100 x 100 restart)
    for name, bad in (("pull_height_cm", math.nan), ("pull_height_cm", math.inf), ("wetness", "wet"),
                      ("wetness", None), ("integrator", "rk4"), ("scene", "../../etc/passwd"),
                      ("playing", "yes"), ("object", 3)):
        before = ch.get(name)
        with pytest.raises(ControlError, match="is not allowed"):
            ch.set(name, bad)
        assert ch.get(name) == before
    assert wait_for(lambda: runner.applied["pull_height_cm"] == 0.0 and runner.applied["wetness"] == 1.0)
    t0 = runner.sim.state.t_s
    assert wait_for(lambda: runner.sim.state.t_s > t0 + 0.005), "the simulation stopped"
    assert runner.alive
    assert np.isfinite(runner.latest().vertices).all()


def test_refused_combination_is_undone_and_reported(runner):
    runner.start()
    runner.channel.command("place_pinch", (0.5, 0.5))  # one pinch mode: replaces the pinch (fine)
    runner.channel.set("pinch_mode", "two points")
    assert wait_for(lambda: len(runner.sim.model.pinches) == 2)
    # Both pinches on one spot overlap: the library refuses; the app keeps the last good model.
    runner.channel.command("move_pinch", (1, tuple(runner.points[0])))
    assert wait_for(lambda: "Not applied" in runner.latest().message)
    assert len(runner.sim.model.pinches) == 2 and runner.points[0] != runner.points[1]
    assert runner.alive


def test_non_finite_state_pauses_and_never_reaches_a_frame(runner):
    solver = runner.sim.solver
    inner = solver.step
    calls = []

    def step(state_in, state_out, control, dt):
        inner(state_in, state_out, control, dt)
        calls.append(1)
        if len(calls) == 20:
            state_out.x[3, 2] = np.nan

    solver.step = step
    runner.start()
    assert wait_for(lambda: "non-finite" in runner.latest().message)
    f = runner.latest()
    assert not runner.applied["playing"] and not runner.channel.get("playing")
    assert np.isfinite(f.vertices).all() and np.isfinite(f.pressure_pa).all()
    assert runner.alive
    runner.channel.command("reset")
    runner.channel.set("playing", True)
    assert wait_for(lambda: runner.sim.finite and runner.sim.state.t_s > 0.01 and runner.latest().message == "")


def test_step_button_advances_one_frame_while_paused():
    r = SimulationRunner("one_pinch", SMALL, realtime=False, playing=False)
    try:
        r.start()
        time.sleep(0.1)
        assert r.sim.state.t_s == 0.0
        r.channel.command("step")
        assert wait_for(lambda: r.sim.state.t_s > 0)
        time.sleep(0.1)
        assert r.sim.state.t_s == pytest.approx(1 / 60, abs=r.sim.model.dt_s)
    finally:
        r.stop()


def test_glb_round_trips_through_trimesh_with_its_vertices_and_colours():
    import trimesh

    from wetcloth import cloth

    n = 7
    u, v = np.meshgrid(np.linspace(0, 0.3, n), np.linspace(0, 0.3, n))
    verts = np.c_[u.ravel(), v.ravel(), 0.01 * np.sin(u.ravel() * 20)]
    faces = cloth.triangles(n)
    rng = np.random.default_rng(1)
    rgb = rng.random((n * n, 3))
    glb = mesh_glb(verts, faces, rgb)
    scene = trimesh.load(io.BytesIO(glb), file_type="glb", process=False)
    (mesh,) = scene.geometry.values()
    assert len(mesh.vertices) == n * n and len(mesh.faces) == len(faces)
    np.testing.assert_allclose(mesh.vertices, verts, atol=1e-6)  # float32
    np.testing.assert_array_equal(mesh.faces, faces)
    colours = np.asarray(mesh.visual.vertex_attributes["color"])
    expected = np.round(srgb_to_linear(rgb) * 255)
    np.testing.assert_allclose(colours[:, :3], expected, atol=1)  # rounding of 8-bit storage
    assert (colours[:, 3] == 255).all()
    # sRGB to linear, the IEC 61966-2-1 curve: mid grey 0.5 is 21.4% light.
    assert srgb_to_linear(0.5) == pytest.approx(0.2140, abs=1e-4)
    bad = verts.copy()
    bad[4, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        mesh_glb(bad, faces, rgb)


def test_channel_queues_nothing_for_an_unchanged_value():
    from wetcloth_app.runner import settings

    ch = ControlChannel(settings(("one_pinch",), ("implicit",)), {
        "scene": "one_pinch", "object": "plane", "wetness": 0.5, "air_volume_cm3": 0.0, "pull_height_cm": 5.0,
        "pinch_mode": "one point", "integrator": "implicit", "resolution": 12, "colouring": "none",
        "pressure_scale": "from the scene", "follow_camera": True, "playing": True, "click_places_pinch": True})
    ch.set("wetness", 0.5)
    assert ch.drain() == []
    ch.set("wetness", 0.7)
    (e,) = ch.drain()
    assert (e.kind, e.name, e.value) == ("set", "wetness", 0.7)


def _listening_addresses(port: int) -> set[str]:
    """Local addresses with a socket listening on ``port`` (Linux /proc/net/tcp and tcp6)."""
    out = set()
    for path, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = open(path).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, p = fields[1].split(":")
            if fields[3] == "0A" and int(p, 16) == port:  # 0A: LISTEN
                out.add(addr)
    return out


@pytest.mark.skipif(not __import__("os").path.exists("/proc/net/tcp"), reason="needs Linux /proc/net/tcp")
def test_server_listens_only_on_loopback_by_default():
    from wetcloth_app.server import App

    assert parser().parse_args(["app"]).host == "127.0.0.1"
    app = App("one_pinch", SMALL, port=0, playing=False)
    try:
        addresses = _listening_addresses(app.port)
        assert addresses == {"0100007F"}, addresses  # 127.0.0.1, little-endian hex; nothing on 0.0.0.0
        assert app.url == f"http://127.0.0.1:{app.port}"
    finally:
        app.stop()


def test_gui_writes_back_a_clamped_value_in_every_handle():
    from wetcloth_app.server import App

    app = App("one_pinch", SMALL, port=0, playing=False)
    try:
        slider, _ = app._handles["pull_height_cm"]
        slider.value = 75.0  # what a modified client could send; the callback runs synchronously
        assert slider.value == 30.0 and app.channel.get("pull_height_cm") == 30.0
        dropdown, _ = app._handles["resolution"]
        dropdown.value = "lots"
        assert dropdown.value == str(app.channel.get("resolution"))
        assert wait_for(lambda: app.runner.sim.control.pull_height_m == 0.30)
    finally:
        app.stop()


@pytest.mark.parametrize("argv, words", [
    (["app", "no_such_scene"], "not found"),
    (["app", "--set", "cloth.wetness=7"], "cloth.wetness"),
    (["app", "--set", "nonsense"], "SECTION.KEY=VALUE"),
    (["app", "--port", "70000"], "--port"),
    (["app", "--port", "eighty"], "--port"),
])
def test_bad_scene_or_flag_is_one_line_and_exit_2(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_library_never_imports_viser():
    import subprocess
    import sys

    code = ("import sys, wetcloth, wetcloth.cli, wetcloth.solvers; from wetcloth import Simulation; "
            "Simulation.from_scene('one_pinch', {'cloth.resolution': 4}).step(); print('viser' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_sharing_on_the_network_warns():
    from wetcloth_app.server import host_warning

    assert host_warning("127.0.0.1") is None
    assert "reachable from the network" in host_warning("0.0.0.0")


def test_python_m_starts_prints_the_url_and_ctrl_c_stops_cleanly():
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # A parallel test worker may ignore SIGINT, and a child inherits that: give it Ctrl-C back.
    p = subprocess.Popen([sys.executable, "-m", "wetcloth_app", "one_pinch", "--set", "cloth.resolution=6",
                          "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = p.stdout.readline()  # blocks until the server is up
        assert "serving at http://127.0.0.1:" in line, line + p.stderr.read()
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "Traceback" not in err and "stopping" in err


def test_a_click_ray_finds_the_cloth_coordinates_it_hits():
    from wetcloth import cloth
    from wetcloth_app.picking import ray_hit_uv

    n = 11
    uv = np.stack(np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="xy"), -1).reshape(-1, 2)
    verts = np.c_[uv * 0.3 - 0.15, np.full(n * n, 0.02)]  # a 30 cm cloth, flat, 2 cm up
    faces = cloth.triangles(n)
    # Slanted rays through (x, y, 0.02) hit u = (x + 0.15) / 0.3, v = (y + 0.15) / 0.3, between
    # grid points (interpolated) and exactly on one (a vertex shared by six triangles).
    for x, y in ((0.0412, -0.0733), (0.03, -0.06)):
        target = np.array([x, y, 0.02])
        origin = target + np.array([0.2, 0.1, 0.5])
        u, v = ray_hit_uv(verts, faces, uv, origin, target - origin)
        assert (u, v) == pytest.approx(((x + 0.15) / 0.3, (y + 0.15) / 0.3), abs=1e-9)
    assert ray_hit_uv(verts, faces, uv, origin, origin - target) is None  # pointing away
    assert ray_hit_uv(verts, faces, uv, (1.0, 1.0, 0.5), (0.0, 0.0, -1.0)) is None  # beside the cloth
    assert ray_hit_uv(verts, faces, uv, origin, (np.nan, 0, 1)) is None


def test_every_choice_of_every_dropdown_applies_and_is_drawn(capsys):
    """Objects, pinch modes, integrators, scenes and colourings: each rebuilds (or recolours) cleanly."""
    from wetcloth import load_scene
    from wetcloth_app.server import App

    app = App("one_pinch", {"cloth.resolution": 6}, port=0, record_button=False)
    ch, r = app.channel, app.runner
    try:
        def applied(pred):
            before = serial[0]
            ok = wait_for(lambda: pred() and before < app._model_serial == r.latest().model_serial == r._model_serial,
                          30.0)
            serial[0] = r._model_serial
            return ok

        serial = [r._model_serial]
        for kind in ch.settings["object"].choices:
            if kind == ch.get("object"):
                continue  # no change, no rebuild
            ch.set("object", kind)
            assert applied(lambda: r.sim.model.collider.kind == kind), kind
            assert (app.object_node is None) == (kind == "none")
        ch.set("pinch_mode", "two points")
        assert applied(lambda: len(r.sim.model.pinches) == 2)
        for mode, count in zip(ch.settings["pinch_mode"].choices, (0, 1, 2)):
            ch.set("pinch_mode", mode)
            assert applied(lambda: len(r.sim.model.pinches) == count), mode
            assert len(app._pinch_nodes) == 2 * count  # a marker and a drag handle each
        for name in ch.settings["integrator"].choices:
            if name == ch.get("integrator"):
                continue
            ch.set("integrator", name)
            assert applied(lambda: r.sim.model.integrator == name), name
        for mode, word in zip(ch.settings["colouring"].choices, ("Pressure", "Gap", "touching", "No colouring")):
            ch.set("colouring", mode)
            assert app._cloth_glb(r.latest())[:4] == b"glTF"  # what the streamer sends a tab
            assert word in app._legend_text
        for scene in ch.settings["scene"].choices:
            if scene == ch.get("scene"):
                continue
            ch.set("scene", scene)
            want = load_scene(scene)
            assert applied(lambda: r.applied["scene"] == scene
                           and r.sim.model.collider.kind == want["object"]["kind"]
                           and r.sim.model.wetness == want["cloth"]["wetness"]), scene
            assert ch.get("wetness") == want["cloth"]["wetness"]  # every tab shows the new scene's values
        assert r.alive and app._streamer.is_alive()
    finally:
        app.stop()
    assert "Traceback" not in capsys.readouterr().err


def test_record_button_records_a_copy_while_the_simulation_goes_on(tmp_path, monkeypatch):
    pytest.importorskip("wetcloth.record")
    from wetcloth_app.server import App

    monkeypatch.chdir(tmp_path)
    app = App("one_pinch", {"cloth.resolution": 6}, port=0, wait_for_browser=False)
    try:
        rec = app.record_controls
        assert rec is not None, "wetcloth.record exists, so the app has a Record button"
        rec["duration"].value = 0.1
        assert wait_for(lambda: app.runner.sim.state.t_s > 0.01)
        for callback in rec["button"]._impl.update_cb:  # what a click runs
            callback(None)
        assert wait_for(lambda: "Recorded" in rec["status"].content or "failed" in rec["status"].content, 120.0)
        assert "Recorded" in rec["status"].content, rec["status"].content
        (folder,) = (tmp_path / "recordings").iterdir()
        written = {p.name for p in folder.rglob("*") if p.is_file()}
        assert {"summary.csv", "timeseries.csv"} <= written, written
        assert not rec["button"].disabled and app.runner.alive
    finally:
        app.stop()


def test_dragging_a_pinch_handle_sets_the_height_live_and_moves_the_pinch_across():
    import asyncio
    from types import SimpleNamespace

    from wetcloth_app.server import App

    app = App("one_pinch", {"cloth.resolution": 11}, port=0, record_button=False)
    try:
        assert wait_for(lambda: len(app._pinch_nodes) == 2)
        handle = app._pinch_nodes[1]
        callbacks = handle._impl_aux.update_cb

        def drag(phase, position):
            handle.position = position
            for cb in callbacks:
                asyncio.run(cb(SimpleNamespace(phase=phase, target=handle)))

        p0 = np.array(handle.position)
        h0 = app.channel.get("pull_height_cm")
        drag("start", tuple(p0))
        drag("update", tuple(p0 + [0.0, 0.0, 0.07]))  # 7 cm up: the pull height follows, live
        assert app.channel.get("pull_height_cm") == pytest.approx(h0 + 7.0)
        assert wait_for(lambda: app.runner.sim.control.pull_height_m == pytest.approx((h0 + 7.0) / 100))
        serial = app.runner._model_serial
        drag("end", tuple(p0 + [0.06, -0.03, 0.07]))  # 6 cm along x and -3 cm along y on the table
        assert wait_for(lambda: app.runner._model_serial > serial)
        (u, v), = app.runner.points
        assert (u, v) == pytest.approx((0.5 + 0.06 / 0.3, 0.5 - 0.03 / 0.3))  # a 30 cm cloth
        assert app.runner.sim.model.pinches[0].uv == pytest.approx((u, v))
    finally:
        app.stop()


def test_a_click_on_the_cloth_places_the_pinch_there():
    from types import SimpleNamespace

    from wetcloth_app.server import App

    app = App("one_pinch", {"cloth.resolution": 11, "pull.height_m": 0.0}, port=0, record_button=False, playing=False)
    try:
        f = app.runner.latest()
        # Straight down onto the cloth point at cloth coordinates (0.3, 0.7), between grid points.
        x, y, z = f.vertices[:, 0].min() + 0.3 * 0.3, f.vertices[:, 1].min() + 0.7 * 0.3, f.vertices[:, 2].max()
        event = SimpleNamespace(ray_origin=(x, y, z + 0.5), ray_direction=(0.0, 0.0, -1.0))
        serial = app.runner._model_serial
        for entry in app.cloth._impl.click_cb:
            entry.callback(event)
        assert wait_for(lambda: app.runner._model_serial > serial)
        assert app.runner.points == [pytest.approx([0.3, 0.7])]
        assert app.runner.sim.model.pinches[0].uv == pytest.approx((0.3, 0.7))
        app.channel.set("click_places_pinch", False)  # the checkbox off: clicks only look
        serial = app.runner._model_serial
        for entry in app.cloth._impl.click_cb:
            entry.callback(SimpleNamespace(ray_origin=(0.0, 0.0, 0.5), ray_direction=(0.0, 0.0, -1.0)))
        time.sleep(0.3)
        assert app.runner._model_serial == serial
    finally:
        app.stop()


def test_colouring_is_the_library_convention_on_a_fixed_scale():
    """The app colours P - P_o with wetcloth.colour's map: white at 0, blue at -limit, clipped beyond; the
    scale is the scene's or the user's fixed one; the gap height's is fixed from the pull height."""
    from wetcloth.colour import STOPS, PressureScale
    from wetcloth_app.colour import MODES, PRESSURE_SCALES, colormap, gap_scale_mm, pressure_scale, vertex_colors

    scene = PressureScale(5.0, 5.0, "the scene's entry pressure")
    rgb = vertex_colors(MODES[0], pressure_pa=np.array([0.0, -5000.0, -1e6, 5000.0]), scale=scene, n=4)
    np.testing.assert_allclose(rgb[0], (1.0, 1.0, 1.0))  # atmospheric: white
    np.testing.assert_allclose(rgb[1], STOPS[0])  # the suction end
    np.testing.assert_allclose(rgb[2], STOPS[0])  # beyond it: clipped, not wrapped
    np.testing.assert_allclose(rgb[3], STOPS[-1])  # overpressure: the red end
    assert pressure_scale(PRESSURE_SCALES[0], scene) is scene
    assert pressure_scale("±2 kPa", scene).limit_kpa == 2.0
    with pytest.raises(ValueError, match="pressure scale = '3 kPa' is not allowed"):
        pressure_scale("3 kPa", scene)
    gap = vertex_colors("gap height", gap_mm=np.array([0.0, 50.0, 80.0]), gap_max_mm=gap_scale_mm(0.05), n=3)
    np.testing.assert_allclose(gap, colormap(np.array([0.0, 1.0, 1.0])))
    assert gap_scale_mm(0.0) == 10.0  # at least 1 cm
    touching = np.array([True, False])
    c = vertex_colors("contact / lifted", touching=touching, n=2)
    assert not np.allclose(c[0], c[1])


def test_the_default_resolution_is_the_finest_that_plays_in_real_time_by_the_cost_table():
    from wetcloth_app.runner import (DEFAULT_INTEGRATOR, DEFAULT_RESOLUTION, FALLBACK_RESOLUTION,
                                     MEASURED_COST_S_PER_S, REALTIME_BUDGET, realtime_resolution)

    table = MEASURED_COST_S_PER_S[DEFAULT_INTEGRATOR]
    assert DEFAULT_RESOLUTION == realtime_resolution(table)
    assert table[DEFAULT_RESOLUTION] <= REALTIME_BUDGET
    assert all(c > REALTIME_BUDGET for r, c in table.items() if r > DEFAULT_RESOLUTION)
    faster = {r: c / 10.0 for r, c in table.items()}  # a faster integrator's table: a finer default
    assert realtime_resolution(faster) > DEFAULT_RESOLUTION
    assert realtime_resolution({10: 5.0, 12: 7.0}) == 10  # nothing plays in real time: the coarsest
    assert realtime_resolution(None) == FALLBACK_RESOLUTION
    r = SimulationRunner("one_pinch", [], playing=False)
    assert r.applied["resolution"] == DEFAULT_RESOLUTION and r.sim.model.n == DEFAULT_RESOLUTION


def test_a_waiting_run_stays_at_t_zero_until_released_and_applies_events_meanwhile():
    r = SimulationRunner("one_pinch", SMALL, realtime=False, waiting=True)
    try:
        r.start()
        r.channel.set("pull_height_cm", 9.0)
        assert wait_for(lambda: r.sim.control.pull_height_m == 0.09)
        time.sleep(0.3)
        assert r.sim.state.t_s == 0.0 and r.latest().waiting and not r.latest().playing
        r.release()
        assert wait_for(lambda: r.sim.state.t_s > 0.05)
        assert not r.latest().waiting
        r.channel.command("reset")  # a reset starts again at once: somebody is watching
        assert wait_for(lambda: 0.0 < r.sim.state.t_s)
    finally:
        r.stop()


def test_the_app_starts_the_run_when_its_first_browser_connects():
    from wetcloth_app.runner import START_DELAY_S
    from wetcloth_app.server import App

    app = App("one_pinch", SMALL, port=0, record_button=False, realtime=False)
    try:
        time.sleep(1.0)
        assert app.runner.sim.state.t_s == 0.0, "the run started with nobody watching"
        app._client_connected(None)  # what viser calls when a browser connects
        time.sleep(0.5 * START_DELAY_S)
        assert app.runner.sim.state.t_s == 0.0  # the page is given time to draw the start shape
        assert wait_for(lambda: app.runner.sim.state.t_s > 0.05, 10.0 + START_DELAY_S)
    finally:
        app.stop()


def test_the_camera_pose_holds_the_cloth_and_the_profile_follows_the_pinch():
    from wetcloth_app.profile import ProfileLine
    from wetcloth_app.server import camera_pose, cloth_view

    from wetcloth import Simulation

    sim = Simulation.from_scene("sphere_drape", {"cloth.resolution": 10})
    line = ProfileLine(sim.model)
    s = np.linspace(-0.05, 0.05, 5)
    # The sphere's top below the line: its centre's height plus sqrt(r^2 - s^2), from the reference point.
    c, r = sim.model.collider.center, sim.model.collider.radius
    want = c[2] + np.sqrt(r * r - s * s) - sim.model.ref_point[2]
    np.testing.assert_allclose(line.surface_at(s), want, atol=1e-4)  # interpolated between samples 3 mm apart
    dist, height = line.cloth(sim.state.x)
    assert dist.min() == pytest.approx(-0.15, abs=1e-9) and dist.max() == pytest.approx(0.15, abs=1e-9)
    np.testing.assert_allclose(height, sim.state.x[0, 2] - sim.model.ref_point[2], atol=1e-9)  # flat at the start
    table = ProfileLine(Simulation.from_scene("one_pinch", {"cloth.resolution": 8}).model)
    np.testing.assert_allclose(table.surface_at(s), 0.0, atol=1e-6)
    assert ProfileLine(Simulation.from_scene("one_pinch", {"cloth.resolution": 8, "object.kind": "none"}).model
                       ).surface_at(s) is None
    from types import SimpleNamespace

    f = SimpleNamespace(vertices=sim.state.x + [0.0, 0.0, 0.3], pinch_positions=np.zeros((0, 3)))
    centre, radius = cloth_view(f)
    position, look_at = camera_pose(centre, radius, (1.0, -1.0, 1.0), np.radians(75.0))
    np.testing.assert_allclose(look_at, centre)
    assert np.linalg.norm(position - centre) * np.sin(np.radians(37.5)) > radius  # the whole cloth in view
    assert centre[2] == pytest.approx(sim.state.x[:, 2].mean() + 0.3, abs=0.01)  # it follows a lifted cloth


def test_a_handle_a_user_just_moved_is_not_overwritten_by_a_stale_sync():
    from wetcloth_app.server import App

    app = App("one_pinch", SMALL, port=0, playing=False, record_button=False)
    try:
        slider, _ = app._handles["wetness"]
        app._sync_controls()
        slider._impl.value = 0.25  # the browser's new value has arrived; its callback has not run yet
        app._sync_controls()  # the streamer syncs in between: the channel still says 0.8
        assert slider.value == 0.25
        app.channel.sync({"pull_height_cm": 12.0})  # a value the simulation decided is shown
        app._sync_controls()
        assert app._handles["pull_height_cm"][0].value == 12.0 and slider.value == 0.25
    finally:
        app.stop()


def test_command_line_overrides_win_even_at_the_schema_default():
    # cloth.resolution = 30 is the schema's default, and still the user's explicit choice.
    r = SimulationRunner("one_pinch", ["cloth.resolution=30", "cloth.wetness=0.6"], playing=False)
    assert r.applied["resolution"] == 30 and r.sim.model.n == 30
    assert r.applied["wetness"] == 0.6 and r.sim.model.wetness == 0.6
    default = SimulationRunner("one_pinch", [], playing=False)
    from wetcloth_app.runner import DEFAULT_RESOLUTION

    assert default.sim.model.n == DEFAULT_RESOLUTION
